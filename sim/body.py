"""The simulated body: a robot behind the loop contract that the real rig also satisfies.

    body = SimBody("inchworm")
    sensors, info = body.reset(seed=1)
    sensors, info = body.step(np.array([1.0, -1.0, 0.0]))   # one control interval (2 s)

Sensors (channel table `sensor_channels`): accelerometer x, y, z in units of g, fixed to the
voxel at the centre (so it sees tilt and gravity: ≈ (0, 0, 1) g at rest), then the geometric
strain of each actuated cell. Each step's sensor vector is a reduction of the samples taken during
the interval at `sample_rate_hz`: by default their mean ("mean"), or the value at the end of the
interval ("last"); the samples themselves are in `info["sensor_samples"]`.

Pose frames: every step also snapshots every voxel's pose during the interval at
`frame_rate(params, voxel_count)` (by default `frame_rate_hz` = 20 Hz, lowered for very large
robots down to `FRAME_RATE_FLOOR_HZ`), the last frame being the step's end state; they are raw
arrays in `info["frame_time_s"]`, `info["frame_voxel_position_m"]` and
`info["frame_voxel_orientation"]` (`reset` gives its one rest pose there). Taking them changes
no result (`sim.advance.advance_with_poses`).

Motors (`motor_channels`): one value m in [-1, 1] per cell, mapped to the cell's rest size
1 + amplitude·m, reached with a linear ramp of `ramp_duration_s` from the previous target so a
step change does not hit the structure like an impulse.

`should_stop` (e.g. a `threading.Event`'s `is_set`) is asked between the chunks of substeps of
every `reset` and `step` (`sim.advance`); once it answers True the call in flight raises
`SimulationStopped` within one chunk, and the body is left part-way through that interval.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, fields, replace
from typing import Any, Literal, NamedTuple

import numpy as np

from sim.advance import PoseSnapshots, Samples, advance, advance_with_poses
from sim.control import Control, step_to
from sim.description import RobotDescription
from sim.errors import SimInputError
from sim.model import STANDARD_GRAVITY_M_S2, VoxelModel, build_model
from sim.robots import load_robot
from sim.state import VoxelState, centre_of_mass, initial_state

ACCELERATION_RANGE_G = 4.0
STRAIN_RANGE = 0.5

FRAME_RATE_FLOOR_HZ = 10.0
"""The lowest pose frame rate: very large robots are recorded at no less than this."""

FRAME_VOXEL_BUDGET_PER_S = 72_000
"""Voxel poses per simulated second above which the frame rate is lowered (to the floor): 1 MB
of raw recording per simulated second at the recording's 14 bytes per voxel pose: 3,600 voxels
at 20 Hz. The three packaged robots (62–73 voxels) are far below it."""


class StepPlan(NamedTuple):
    """One control step of a `SimBody`, planned by `plan_step` and not yet advanced.

    Attributes:
        state: the body's live state (advance it in place).
        control: the cells' ramp to their new rest sizes.
        duration_s: the control interval (s).
        sample_interval_s: the sensor sample period (s).
        motors: the validated motor vector.
    """

    state: VoxelState
    control: Control
    duration_s: float
    sample_interval_s: float
    motors: np.ndarray


@dataclass(frozen=True)
class BodyParams:
    """Settings of a simulated body.

    Attributes:
        control_interval_s: simulated time per `step` (s).
        sample_rate_hz: sensor sampling rate during a step (Hz).
        actuation_amplitude: rest-size change at |m| = 1 (fraction of the voxel size).
        ramp_duration_s: time to move a cell from its previous to its new rest size (s).
        reduction: how a step's samples become its sensor vector: "mean" or "last".
        settle_s: time the robot settles under gravity at `reset`, motors at 0 (s).
        initial_jitter_m: s.d. of a seeded random displacement of every voxel at reset (m).
        parallel: run the kernels on numba threads where that is faster (`sim.threads`:
            serial below `SERIAL_BELOW_VOXELS`, one thread or all by timing above).
        frame_rate_hz: pose frames per simulated second during a step (Hz), at least
            `FRAME_RATE_FLOOR_HZ`; None records none. See `frame_rate` for the cap.
    """

    control_interval_s: float = 2.0
    sample_rate_hz: float = 100.0
    actuation_amplitude: float = 0.2
    ramp_duration_s: float = 0.25
    reduction: Literal["mean", "last"] = "mean"
    settle_s: float = 1.0
    initial_jitter_m: float = 0.0
    parallel: bool = False
    frame_rate_hz: float | None = 20.0

    def __post_init__(self) -> None:
        positive = ("control_interval_s", "sample_rate_hz")
        non_negative = ("ramp_duration_s", "settle_s", "initial_jitter_m")
        for item in fields(self):
            value = getattr(self, item.name)
            if item.name in positive and not (_is_number(value) and value > 0):
                raise SimInputError(f"{item.name} must be a positive number, got {value!r}")
            if item.name in non_negative and not (_is_number(value) and value >= 0):
                raise SimInputError(f"{item.name} must be a number >= 0, got {value!r}")
        if not (_is_number(self.actuation_amplitude) and 0 <= self.actuation_amplitude < 1):
            raise SimInputError(
                f"actuation_amplitude must be in [0, 1), got {self.actuation_amplitude!r}"
            )
        if self.reduction not in ("mean", "last"):
            raise SimInputError(f"reduction must be 'mean' or 'last', got {self.reduction!r}")
        if self.sample_rate_hz * self.control_interval_s < 1:
            raise SimInputError("sample_rate_hz × control_interval_s must give at least one sample")
        rate = self.frame_rate_hz
        if rate is not None and not (_is_number(rate) and rate >= FRAME_RATE_FLOOR_HZ):
            raise SimInputError(
                f"frame_rate_hz must be None or a number >= {FRAME_RATE_FLOOR_HZ:g}, got {rate!r}"
            )

    def replace(self, **changes: Any) -> BodyParams:
        """A validated copy with some settings changed."""
        return replace(self, **changes)


def frame_rate(params: BodyParams, voxel_count: int) -> float | None:
    """The pose frame rate (Hz) of a robot of `voxel_count` voxels: `params.frame_rate_hz`,
    lowered so that at most `FRAME_VOXEL_BUDGET_PER_S` voxel poses are taken per simulated
    second, but never below `FRAME_RATE_FLOOR_HZ` (beyond 7,200 voxels the recording grows
    with the robot at the floor rate: 14 bytes per voxel per frame before compression)."""
    if params.frame_rate_hz is None:
        return None
    budget_hz = FRAME_VOXEL_BUDGET_PER_S / max(voxel_count, 1)
    return max(FRAME_RATE_FLOOR_HZ, min(params.frame_rate_hz, budget_hz))


def _is_number(value: object) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


class SimBody:
    """A simulated voxel robot with the body contract: reset / step / close + channel tables."""

    def __init__(
        self,
        robot: RobotDescription | str,
        params: BodyParams | None = None,
        should_stop: Callable[[], bool] | None = None,
    ) -> None:
        self.description = load_robot(robot) if isinstance(robot, str) else robot
        if self.description.cell_count == 0:
            raise SimInputError(f"robot {self.description.name!r} has no actuated cells to drive")
        self.model: VoxelModel = build_model(self.description)
        self._params = params or BodyParams()
        self._should_stop = should_stop
        self._state: VoxelState | None = None
        self._cell_scale = np.ones(self.n_motors)
        self._time_origin_s = 0.0
        self._closed = False
        names = self.description.cell_names or tuple(f"cell {c}" for c in range(self.n_motors))
        self.motor_channels: tuple[tuple[str, str, float, float], ...] = tuple(
            (n, "1", -1.0, 1.0) for n in names
        )
        accelerometer = tuple(
            (f"acceleration {axis}", "g", -ACCELERATION_RANGE_G, ACCELERATION_RANGE_G)
            for axis in "xyz"
        )
        strains = tuple((f"strain {n}", "1", -STRAIN_RANGE, STRAIN_RANGE) for n in names)
        self.sensor_channels: tuple[tuple[str, str, float, float], ...] = accelerometer + strains

    @property
    def n_sensors(self) -> int:
        """Length of the sensor vector."""
        return 3 + self.description.cell_count

    @property
    def n_motors(self) -> int:
        """Length of the motor vector (one per actuated cell)."""
        return self.description.cell_count

    @property
    def params(self) -> BodyParams:
        """Current settings; assign a new `BodyParams` to change them between steps."""
        return self._params

    @params.setter
    def params(self, value: BodyParams) -> None:
        if not isinstance(value, BodyParams):
            raise TypeError("params must be a BodyParams")
        self._params = value

    @property
    def state(self) -> VoxelState:
        """A copy of the current physical state."""
        return self._live_state().copy()

    def reset(self, seed: int | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Put the robot back at rest on the floor; let it settle; return its first sensors."""
        self._check_open()
        state = initial_state(self.model)
        jitter = self._params.initial_jitter_m
        if jitter > 0:
            rng = np.random.default_rng(seed)
            state.voxel_position[:] += rng.normal(0.0, jitter, state.voxel_position.shape)
        self._state = state
        self._cell_scale = np.ones(self.n_motors)
        self._time_origin_s = 0.0
        samples = self._run(self._cell_scale, max(self._params.settle_s, self._sample_period()))
        self._time_origin_s = state.time
        rest = PoseSnapshots(
            np.array([state.time]),
            state.voxel_position[None].copy(),
            state.voxel_orientation[None].copy(),
        )
        return self._result(samples, rest, np.zeros(self.n_motors))

    def step(self, motors: np.ndarray) -> tuple[np.ndarray, dict[str, Any]]:
        """Drive the cells with `motors` for one control interval; return the sensors then.

        `motors` must be `n_motors` finite values in [-1, 1]; otherwise `SimInputError`.
        """
        plan = self.plan_step(motors)
        samples, poses = self._advance(plan.control, plan.duration_s, framed=True)
        return self.finish_step(plan, samples, poses)

    def plan_step(self, motors: np.ndarray) -> StepPlan:
        """What `step(motors)` advances (`SimInputError` for bad motors); run it with
        `sim.advance.advance` (or `sim.batch.Batch`, many bodies at once), then `finish_step`."""
        self._live_state()
        motors = self._validated_motors(motors)
        target = 1.0 + self._params.actuation_amplitude * motors
        duration_s = self._params.control_interval_s
        control = self._control(target, duration_s)
        return StepPlan(self._live_state(), control, duration_s, self._sample_period(), motors)

    def finish_step(
        self, plan: StepPlan, samples: Samples, poses: PoseSnapshots | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """The end of a planned step whose interval has been advanced: the cells hold their new
        targets; the step's sensors and info (with pose frames only when `poses` are given)."""
        self._cell_scale = np.array(plan.control.cell_scale_target, dtype=np.float64)
        return self._result(samples, poses, plan.motors)

    def close(self) -> None:
        """Release the body; further steps raise. Idempotent."""
        self._closed = True
        self._state = None

    def _control(self, target: np.ndarray, duration_s: float) -> Control:
        """The cells ramped from their present rest scales to `target`."""
        ramp = min(self._params.ramp_duration_s, duration_s)
        return step_to(self._cell_scale, target, ramp)

    def _run(self, target: np.ndarray, duration_s: float) -> Samples:
        samples, _ = self._advance(self._control(target, duration_s), duration_s, framed=False)
        self._cell_scale = np.array(target, dtype=np.float64)
        return samples

    def _advance(
        self, control: Control, duration_s: float, framed: bool
    ) -> tuple[Samples, PoseSnapshots | None]:
        rate = frame_rate(self._params, self.model.voxel_count) if framed else None
        settings: dict[str, Any] = {
            "sample_interval_s": self._sample_period(),
            "parallel": self._params.parallel,
            "should_stop": self._should_stop,
        }
        state = self._live_state()
        poses = None
        if rate is None:
            samples = advance(self.model, state, control, duration_s, **settings)
        else:
            samples, poses = advance_with_poses(
                self.model, state, control, duration_s, 1.0 / rate, **settings
            )
        return samples, poses

    def _sample_period(self) -> float:
        return 1.0 / self._params.sample_rate_hz

    def _sample_vectors(self, samples: Samples) -> np.ndarray:
        acceleration_g = samples.acceleration_m_s2 / STANDARD_GRAVITY_M_S2
        return np.hstack([acceleration_g, samples.cell_strain])

    def _result(
        self, samples: Samples, poses: PoseSnapshots | None, motors: np.ndarray
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """The step's sensor vector (the reduction of its samples) and its info dict."""
        vectors = self._sample_vectors(samples)
        sensors = vectors[-1].copy() if self._params.reduction == "last" else vectors.mean(axis=0)
        info = self._info(samples, vectors, motors)
        if poses is not None:
            info["frame_time_s"] = poses.time_s - self._time_origin_s
            info["frame_voxel_position_m"] = poses.voxel_position_m
            info["frame_voxel_orientation"] = poses.voxel_orientation
        return sensors, info

    def _info(self, samples: Samples, vectors: np.ndarray, motors: np.ndarray) -> dict[str, Any]:
        state = self._live_state()
        return {
            "time_s": state.time - self._time_origin_s,
            "com_position_m": centre_of_mass(self.model, state),
            "voxel_position_m": state.voxel_position.copy(),
            "voxel_orientation": state.voxel_orientation.copy(),
            "cell_rest_scale": self._cell_scale.copy(),
            "motors": motors.copy(),
            "sensor_samples": vectors,
            "sample_time_s": samples.time_s - self._time_origin_s,
            "com_samples_m": samples.com_position_m.copy(),
        }

    def _validated_motors(self, motors: np.ndarray) -> np.ndarray:
        values = np.asarray(motors, dtype=np.float64)
        if values.shape != (self.n_motors,):
            raise SimInputError(
                f"motors: expected {self.n_motors} values (one per cell), got shape {values.shape}"
            )
        if not np.all(np.isfinite(values)):
            raise SimInputError(f"motors must be finite, got {values}")
        if np.any(np.abs(values) > 1.0):
            raise SimInputError(f"motors must be in [-1, 1], got {values}")
        return values

    def _live_state(self) -> VoxelState:
        self._check_open()
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        return self._state

    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError("this body is closed")
