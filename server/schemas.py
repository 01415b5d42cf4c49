"""The API's data shapes: one family per resource (Create / Update / Public / list).

`SessionParameters` is the one validated parameter set of a session, used at creation, by
`PATCH /sessions/{id}/parameters` (through `ParametersUpdate`, every field optional) and by the
viewer's sliders; ranges here are the controllers' and the body's own.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field

SessionState = Literal[
    "created",
    "queued",
    "running",
    "paused",
    "finished",
    "stopped",
    "diverged",
    "failed",
    "interrupted",
]
"""created → queued → running ⇄ paused → finished / stopped / diverged / failed; a session that
was live when the server went down is `interrupted` (resumable)."""

Backend = Literal["sim", "rig"]
"""Where a session runs: the simulator, or the lab rig (one rig session at a time)."""

ControllerName = Literal["tipi", "sine", "babbling"]
"""Controllers a session can be created with (a replay session plays a `pattern`)."""

Steps = Annotated[int, Field(ge=1, le=1_000_000, description="control steps to run")]
ControlInterval = Annotated[
    float, Field(ge=0.01, le=10.0, description="simulated time per control step (s)")
]
Amplitude = Annotated[
    float, Field(ge=0.0, lt=1.0, description="cell rest-size change at |motor| = 1 (fraction)")
]
Reduction = Annotated[
    Literal["mean", "last"], Field(description="sensor vector of a step: mean or last sample")
]
NoiseStrength = Annotated[float, Field(ge=0.0, le=10.0, description="sensor noise strength")]
NoiseTau = Annotated[float, Field(gt=0.0, le=1.0, description="noise colour (1 = white)")]
Rate = Annotated[float, Field(ge=0.0, le=100.0, description="learning rate")]
TipiWindow = Annotated[int, Field(ge=2, le=19, description="TiPI time window (steps)")]
UnitInterval = Annotated[float, Field(ge=0.0, le=1.0)]
Period = Annotated[float, Field(ge=2.0, le=10_000.0, description="steps per sine cycle")]
PhaseLag = Annotated[float, Field(ge=-1.0, le=1.0, description="lag between motors (cycles)")]
HoldSteps = Annotated[int, Field(ge=1, le=10_000, description="steps each random command holds")]
Scale = Annotated[float, Field(gt=0.0, le=1000.0, description="sensor scale seen as 1 by TiPI")]
Coupling = Annotated[
    float,
    Field(ge=-10.0, le=10.0, description="initial TiPI gain, used when the controller starts"),
]

_PARAMETERS_CONFIG = ConfigDict(extra="forbid", allow_inf_nan=False)


class SessionParameters(BaseModel):
    """Every parameter of a session, with its default. All may change while it runs."""

    model_config = _PARAMETERS_CONFIG

    steps: Steps = 200
    control_interval_s: ControlInterval = 2.0
    actuation_amplitude: Amplitude = 0.2
    sensor_reduction: Reduction = "mean"
    noise: NoiseStrength = 0.1
    noise_tau: NoiseTau = 0.1
    eps_c: Rate = 10.0
    eps_a: Rate = 0.2
    tipi_tau: TipiWindow = 2
    sine_amplitude: UnitInterval = 1.0
    sine_period_steps: Period = 8.0
    sine_phase_lag: PhaseLag = 0.25
    babbling_amplitude: UnitInterval = 1.0
    babbling_hold_steps: HoldSteps = 1
    acceleration_scale_g: Scale = 0.05
    strain_scale: Scale = 0.15
    initial_feedback: Coupling = 1.0
    initial_rotation: Coupling = 1.0


class ParametersUpdate(BaseModel):
    """Some parameters to change; absent fields keep their value. Effective at the next step."""

    model_config = _PARAMETERS_CONFIG

    steps: Steps | None = None
    control_interval_s: ControlInterval | None = None
    actuation_amplitude: Amplitude | None = None
    sensor_reduction: Reduction | None = None
    noise: NoiseStrength | None = None
    noise_tau: NoiseTau | None = None
    eps_c: Rate | None = None
    eps_a: Rate | None = None
    tipi_tau: TipiWindow | None = None
    sine_amplitude: UnitInterval | None = None
    sine_period_steps: Period | None = None
    sine_phase_lag: PhaseLag | None = None
    babbling_amplitude: UnitInterval | None = None
    babbling_hold_steps: HoldSteps | None = None
    acceleration_scale_g: Scale | None = None
    strain_scale: Scale | None = None

    def changes(self) -> dict[str, Any]:
        """The fields given (not None)."""
        return self.model_dump(exclude_none=True)


class SessionCreate(BaseModel):
    """A new exploration session."""

    model_config = ConfigDict(extra="forbid")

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
    parameters: SessionParameters = Field(default_factory=SessionParameters)
    seed: int | None = Field(
        None, ge=0, le=2**32 - 1, description="random seed; chosen and stored when absent"
    )


class ReplayCreate(BaseModel):
    """A replay of a pattern: its motor prototype played open-loop on a fresh body."""

    model_config = ConfigDict(extra="forbid")

    cycles: int = Field(5, ge=1, le=10_000, description="cycles of the pattern to play")
    seed: int | None = Field(None, ge=0, le=2**32 - 1)


class Channel(BaseModel):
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
    message: str = Field(description="why the session is in its state, what to do next")
    parameters: SessionParameters
    seed: int
    steps_done: int
    created_at: str
    updated_at: str
    replay_of: ReplaySource | None = None
    sensor_channels: list[Channel]
    motor_channels: list[Channel]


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
        description="mean horizontal centre-of-mass travel per cycle over its occurrences (m)"
    )
    sensor_motor_mi_nats: float | None = Field(
        description="Gaussian sensor-motor mutual information over its steps (nats)"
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
    sensor_motor_mi_nats: float | None
    pattern_count: int
    patterns: list[PatternPublic]


class RobotPublic(BaseModel):
    """A robot sessions can be created with."""

    name: str
    source: Literal["built-in", "upload"]
    voxel_count: int
    cell_count: int
    sensor_channels: list[Channel]
    motor_channels: list[Channel]


class RobotsPublic(BaseModel):
    """Every robot, built-in first."""

    data: list[RobotPublic]
    count: int


class RigConnect(BaseModel):
    """Where the rig is; without a port, the server's VOXPLORE_RIG_PORT."""

    model_config = ConfigDict(extra="forbid")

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
    device_flags: list[str] = Field(description="WDOG, OVERP, ESTOP, SENSOR_FAULT, ARMED, PUMP")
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
