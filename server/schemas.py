"""The API's data shapes: one family per resource (Create / Update / Public / list).

A session's parameters are `exploration.parameters.ExplorationParameters`, the one parameter set
the viewer and the command line use too; `ParametersUpdate` (for `PATCH .../parameters`) is made
from it, every field optional.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal, Optional

from pydantic import BaseModel, ConfigDict, Field, create_model

from exploration.parameters import LIVE_FIELDS, ExplorationParameters
from server.states import SessionState

Backend = Literal["sim", "rig"]
"""Where a session runs: the simulator, or the lab rig (one rig session at a time)."""

ControllerName = Literal["tipi", "sine", "babbling"]
"""Controllers a session can be created with (a replay session plays a `pattern`)."""


class _Changes(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, strict=True)

    def changes(self) -> dict[str, Any]:
        """The fields given (not None)."""
        return self.model_dump(exclude_none=True)


def _optional(name: str) -> Any:
    info = ExplorationParameters.model_fields[name]
    kind = Annotated[info.annotation, *info.metadata] if info.metadata else info.annotation
    return (Optional[kind], Field(None, description=info.description))  # noqa: UP045


ParametersUpdate = create_model(
    "ParametersUpdate",
    __base__=_Changes,
    __doc__="Some parameters to change; absent fields keep their value. Effective at the next "
    "step. The fields are those of the session's parameters that may change while it runs.",
    **{name: _optional(name) for name in LIVE_FIELDS},
)


class SessionCreate(BaseModel):
    """A new exploration session."""

    model_config = ConfigDict(extra="forbid", strict=True)

    robot: str = Field(
        "inchworm",
        min_length=1,
        max_length=200,
        description="a built-in robot or an uploaded one (see GET /robots)",
    )
    backend: Backend = Field(
        "sim", description="sim, or rig: the lab rig's pneumatic inchworm (POST /rig/connect)"
    )
    controller: ControllerName = "tipi"
    parameters: ExplorationParameters = Field(default_factory=ExplorationParameters)
    seed: int | None = Field(
        None, ge=0, le=2**32 - 1, description="random seed; chosen and stored when absent"
    )


class ReplayCreate(BaseModel):
    """A replay of a pattern: its motor prototype played open-loop on a fresh body."""

    model_config = ConfigDict(extra="forbid", strict=True)

    cycles: int = Field(5, ge=1, le=10_000, description="cycles of the pattern to play")
    seed: int | None = Field(None, ge=0, le=2**32 - 1)


class ChannelPublic(BaseModel):
    """One row of a channel table."""

    name: str
    unit: str
    low: float
    high: float


class ReplaySource(BaseModel):
    """The pattern a replay session plays."""

    session_id: str
    pattern_key: str


class SessionPublic(BaseModel):
    """A session as the API shows it."""

    id: str
    robot: str
    backend: Backend
    controller: Literal["tipi", "sine", "babbling", "pattern"]
    state: SessionState
    message: str = Field(
        description="why the session is in its state, what to do next; once the robot has "
        "fallen over, a line saying at which step"
    )
    parameters: ExplorationParameters
    seed: int
    steps_done: int
    fell_over_step: int | None = Field(
        None,
        description="the first step of a sustained tilt past 60° of the body's up axis "
        "(analysis.posture), marked as the session runs; null while the robot has not fallen",
    )
    created_at: str
    updated_at: str
    replay_of: ReplaySource | None = None
    sensor_channels: list[ChannelPublic]
    motor_channels: list[ChannelPublic]
    sensor_scale: list[float] | None = Field(
        None,
        description="what the controller sees as 1 on each sensor channel (channel units): "
        "the calibrated scales once the session has started (null before)",
    )


class SessionsPublic(BaseModel):
    """A page of sessions, newest first, and how many there are in all."""

    data: list[SessionPublic]
    count: int


class StepPublic(BaseModel):
    """One recorded control step (physical units)."""

    step: int
    time_s: float
    motors: list[float]
    sensors: list[float]
    controller_input: list[float]
    stats: dict[str, float | None]
    com_position_m: list[float | None]


class StepsPublic(BaseModel):
    """A page of recorded steps and how many the session has in all."""

    data: list[StepPublic]
    count: int


class FramePublic(BaseModel):
    """One message of `WS /sessions/{id}/stream`: the newest step of a running session."""

    session_id: str
    step: int
    time_s: float
    sensors: list[float | None]
    motors: list[float | None]
    stats: dict[str, float | None]
    com_position_m: list[float | None] = Field(description="m; nulls on the rig (unknown)")
    fell_over_step: int | None = None
    voxel_position_m: list[float | None] | None = Field(
        None, description="with ?voxels=true: flattened (n_voxels, 3), m"
    )
    voxel_orientation: list[float | None] | None = Field(
        None, description="with ?voxels=true: flattened (n_voxels, 4) quaternions"
    )


class RecordingPublic(BaseModel):
    """The recorded voxel poses of a range of steps of a simulated session
    (`GET /sessions/{id}/recording`), f frames of n voxels, in time order. Step 0 is the rest
    pose after reset (one frame); each later step has its frames during the step at the body's
    frame rate (≥ 10 per simulated second), its last frame being the step's end state."""

    session_id: str
    from_step: int
    to_step: int | None = Field(description="the last step asked for (null: to the newest)")
    frame_count: int
    voxel_count: int
    time_s: list[float] = Field(description="(f,) simulated time since the run's start, s")
    step: list[int] = Field(description="(f,) the control step of each frame (0: at rest)")
    voxel_position_m: list[list[list[float]]] = Field(description="(f, n, 3) voxel centres, m")
    voxel_orientation: list[list[list[float]]] = Field(
        description="(f, n, 4) unit quaternions (w, x, y, z), voxel frame → world frame"
    )
    position_error_m: list[float] = Field(
        description="(f,) the most each frame's positions differ from the simulated ones "
        "(int16 quantisation of the offsets from the frame's mean), m"
    )
    orientation_error: float = Field(
        description="the most a quaternion component differs from the simulated one"
    )
    steps_url: str | None = Field(
        description="where the same steps' sensors, motors and statistics are (a page of GET "
        "/sessions/{id}/steps); null for the rest pose alone"
    )


class OccurrencePublic(BaseModel):
    """One stretch of steps that repeats a pattern (steps are 1-based, end exclusive)."""

    start_step: int
    end_step: int
    cycles: int


class PatternPublic(BaseModel):
    """A periodic motor pattern found in a session's recorded motors."""

    key: str = Field(description="the cycle's motor symbols joined by '-' (its id)")
    period: int
    total_cycles: int
    occurrences: list[OccurrencePublic]
    motor_prototype: list[list[float]]
    travel_per_cycle_m: float | None = Field(
        description="mean horizontal centre-of-mass distance per whole cycle over its "
        "occurrences, from cycle boundary to cycle boundary (m)"
    )
    displacement_per_cycle_m: list[float | None] = Field(
        description="mean centre-of-mass displacement (x, y, z) per whole cycle (m)"
    )
    sensor_motor_mi_bits: float | None = Field(
        description="sensor-motor mutual information over its steps (bits), by `mi_estimator`"
    )
    mi_estimator: Literal["gaussian"] = Field(
        description="the MI estimator: gaussian = bias-corrected Gaussian estimate on the "
        "step-level motor and sensor vectors"
    )


class PatternsPublic(BaseModel):
    """The patterns of a session, in order of first occurrence."""

    data: list[PatternPublic]
    count: int


class AnalysisPublic(BaseModel):
    """What the paper reports about a run."""

    steps: int
    duration_s: float
    travel_distance_m: float | None = Field(description="horizontal start-to-end COM distance")
    com_displacement_m: list[float | None]
    tipi_final: float | None
    tipi_curve: list[list[float | None]] = Field(description="[step, TiPI] pairs, at most 500")
    sensor_motor_mi_bits: float | None = Field(
        description="sensor-motor mutual information over every step (bits), by `mi_estimator`"
    )
    mi_estimator: Literal["gaussian"]
    fell_over_step: int | None = Field(
        description="the first step of a sustained tilt past 60° of the body's up axis "
        "(analysis.posture): the robot fell over; null if it never did"
    )
    pattern_count: int
    patterns: list[PatternPublic]


class RobotPublic(BaseModel):
    """A robot sessions can be created with, or a stored one that cannot be used (`broken`)."""

    name: str
    source: Literal["built-in", "upload"]
    status: Literal["ok", "broken"] = Field(
        description="ok, or broken: its stored file cannot be used now (e.g. stored by an older "
        "version, or over a limit); `problem` says why, DELETE /robots/{name} removes it"
    )
    problem: str | None = Field(description="why a broken robot cannot be used; null when ok")
    voxel_count: int | None = Field(description="null when broken")
    cell_count: int | None = Field(description="null when broken")
    sensor_channels: list[ChannelPublic] = Field(description="empty when broken")
    motor_channels: list[ChannelPublic] = Field(description="empty when broken")
    warnings: list[str] = Field(
        default_factory=list,
        description="what the robot's file holds that voxplore changes, ignores or does not "
        "simulate (e.g. self-collision, Poisson's ratio without volume effects), one line each; "
        "empty for built-in robots",
    )


class RobotUploaded(RobotPublic):
    """An uploaded robot as stored: its final `name`, and how it came from the one asked for."""

    requested_name: str = Field(description="the name given, or else the file's name stem")
    naming: str = Field(
        description="one sentence: the stored name is the requested one (sanitised) plus the "
        "first 8 hex digits of the file's SHA-256, so a name always means the same file"
    )


class RobotsPublic(BaseModel):
    """Every robot, built-in first."""

    data: list[RobotPublic]
    count: int


class RigConnect(BaseModel):
    """Where the rig is; without a port, the server's VOXPLORE_RIG_PORT."""

    model_config = ConfigDict(extra="forbid", strict=True)

    port: str | None = Field(
        None,
        min_length=1,
        max_length=200,
        pattern=r"^[^\x00]+$",  # a NUL byte would crash the driver's open(), not fail it
        description="serial device, e.g. /dev/ttyACM0 or the pty `voxplore rig emulator` prints",
    )


class RigEventPublic(BaseModel):
    """A device event (BOOT, WDOG_VENT, OVERP, ESTOP, ...) or one of the driver's own."""

    index: int
    code: str
    detail: int = Field(description="1-based chamber, or 0")
    source: Literal["device", "host"]
    link_epoch: int
    message: str


class RigPublic(BaseModel):
    """The lab rig: link, identity, latest readings, faults, and the session driving it."""

    connected: bool = Field(description="the link is up: handshaken and configured")
    state: Literal["disconnected", "connecting", "ready", "reconnecting", "failed"]
    port: str | None
    firmware_name: str | None
    firmware_version: int | None = Field(description="major·100 + minor·10 + patch")
    boot_id: int | None
    n_chambers: int
    armed: bool = Field(description="the device accepts valve commands")
    estop_latched: bool = Field(description="vented and latched until POST /rig/estop/clear")
    latched_reason: str | None
    last_fault: str | None = Field(description="the latest fault the driver saw, if any")
    session_id: str | None = Field(description="the rig session driving the rig now")
    session_fault: str | None = Field(description="how the last failed rig session ended")
    sensors_stale: bool
    last_sample_age_s: float | None
    pressure_kpa: list[float] | None = Field(description="gauge pressure of each chamber (kPa)")
    accel_g: list[float] | None
    bend_adc: list[int] | None
    device_flags: list[str] = Field(
        description="the device's flags now (WDOG, OVERP, ESTOP, SENSOR_FAULT, ARMED, PUMP): its "
        "latest sample's, updated by the device's events since (an ESTOP event clears ARMED and "
        "PUMP, a vent clears PUMP); empty while the link is not up (the device's state unknown)"
    )
    samples_received: int
    samples_lost: int
    frames_bad: int
    reconnects: int
    device_resets: int
    round_trip_s: float | None
    events: list[RigEventPublic] = Field(description="the latest events, oldest first")


class ErrorMessage(BaseModel):
    """An error: what went wrong and what to do."""

    detail: str


class ControllerStepPublic(BaseModel):
    """TiPI's learnt parameters after one recorded step (they choose the next step's motors)."""

    step: int
    C: list[list[float]] = Field(description="(n_motors, n_sensors) controller matrix")
    A: list[list[float]] = Field(description="(n_sensors, n_motors) model matrix")
    h: list[float] = Field(description="(n_motors,) controller bias")
    b: list[float] = Field(description="(n_sensors,) model bias")
    c_norm: float = Field(description="Frobenius norm of C")
    a_norm: float = Field(description="Frobenius norm of A")


class ControllerStepsPublic(BaseModel):
    """`GET /sessions/{id}/controller`: TiPI's matrices over a range of steps, with the channel
    names of their rows and columns (C: motors × sensors; A: sensors × motors)."""

    session_id: str
    sensor_names: list[str]
    motor_names: list[str]
    first_step: int = Field(description="first step with stored matrices")
    last_step: int = Field(description="last step with stored matrices")
    data: list[ControllerStepPublic]
    count: int
