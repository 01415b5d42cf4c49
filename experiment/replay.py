"""Travel distance of a motor pattern by open-loop replay on a fresh simulated body.

`specs/analysis.md` §C.3: reset the body and let it rest (motors at 0, the cells' rest size)
for `rest_steps`, play the pattern's cycle from its canonical phase for `warmup_cycles`
(discarded), then for `measured_cycles`; the centre of mass is read at the end of a step at each
cycle boundary, so intra-cycle wobble cancels. Displacement per cycle is the horizontal vector
``(COM(end) − COM(start)) ÷ cycles`` of the measured cycles, taken in the body's frame at their
start (`analysis.travel.body_frame`): its magnitude is the distance per cycle, its heading the
angle from the body's built +x axis (degrees, counter-clockwise positive), and its components
along and across that axis are kept too. A robot that walks sideways travels. Per second divides
by the cycle's duration.

Each replay also keeps its measured steps' motor symbols and sensor samples, from which
`replay_information` estimates the sensor-motor mutual information at an equal number of steps
for every pattern (§B.4 point 5).

The body axis is the direction of the robot's built +x axis at the start of the measured cycles:
the plane rotation that best maps the voxels as they were at reset onto where they are then
(`analysis.travel.body_axis`), so it is defined for a square base too.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from functools import partial

import numpy as np

from analysis.information import discrete_entropy, nats_to_bits
from analysis.neighbours import discrete_continuous_mi
from analysis.patterns import symbolise
from analysis.surrogates import surrogate_test
from analysis.travel import body_axis, body_frame, heading_deg
from exploration.robots import load_robot
from sim.body import BodyParams, SimBody

SAMPLES_PER_STEP_FOR_MI = 10
"""Sensor sub-samples kept per step for the MI estimate (evenly spaced; they are autocorrelated,
so more mostly cost time)."""

REPLAY_MI_ESTIMATOR = "ross"
"""The estimator of the replay MI: Ross's discrete–continuous nearest-neighbour estimate
(`analysis.neighbours.discrete_continuous_mi`), motor symbols against sensor samples."""

SENSOR_RESOLUTION = 1e-4
"""Channels (g or strain) whose spread over the replays stays below this are left out of the MI:
a symmetric gait keeps e.g. the lateral acceleration at 0 up to rounding, and standardising
rounding noise would add a pure-noise dimension to the neighbour search."""


@dataclass(frozen=True)
class ReplaySettings:
    """How a pattern is replayed.

    Attributes:
        rest_steps: steps with motors at 0 after reset, before the pattern starts.
        warmup_cycles: cycles played and discarded (transition from rest).
        measured_cycles: cycles measured, at least; more are played when needed to give
            `mi_steps` measured steps.
        replays: replays per pattern, each from a different seeded initial jitter.
        control_interval_s: body time per step (s).
        actuation_amplitude: cell rest-size change at |motor| = 1.
        initial_jitter_m: s.d. of the seeded voxel displacement at reset (m), so replays differ.
        mi_steps: measured steps of each replay that enter the MI estimate (equal for every
            pattern, so the estimates share their small-sample bias).
        mi_surrogates: step permutations of the MI surrogate test.
    """

    rest_steps: int = 2
    warmup_cycles: int = 1
    measured_cycles: int = 5
    replays: int = 3
    control_interval_s: float = 2.0
    actuation_amplitude: float = 0.2
    initial_jitter_m: float = 2e-4
    mi_steps: int = 24
    mi_surrogates: int = 100

    def __post_init__(self) -> None:
        counts = ("rest_steps", "warmup_cycles", "measured_cycles", "replays", "mi_steps")
        for name in counts:
            value = getattr(self, name)
            low = 0 if name in ("rest_steps", "warmup_cycles") else 1
            if not (isinstance(value, int) and value >= low):
                raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")
        if not (isinstance(self.mi_surrogates, int) and self.mi_surrogates >= 1):
            raise ValueError(f"mi_surrogates must be a positive integer, got {self.mi_surrogates}")
        self.body_params()

    def replace(self, **changes: object) -> ReplaySettings:
        """A validated copy with some settings changed."""
        return dataclasses.replace(self, **changes)  # type: ignore[arg-type]

    def cycles_measured(self, period: int) -> int:
        """Measured cycles for a cycle of `period` steps (enough for `mi_steps` steps)."""
        return max(self.measured_cycles, math.ceil(self.mi_steps / period))

    def body_params(self) -> BodyParams:
        """The settings of the replay body."""
        return BodyParams(
            control_interval_s=self.control_interval_s,
            actuation_amplitude=self.actuation_amplitude,
            initial_jitter_m=self.initial_jitter_m,
        )


@dataclass(frozen=True, eq=False)
class Replay:
    """What one open-loop replay measured.

    Attributes:
        cycle_displacements_m: (cycles, 3) COM displacement of each measured cycle (m, world).
        body_axis: (3,) unit horizontal direction of the body's built +x axis at the start of
            the measured cycles.
        cycle_duration_s: duration of one cycle (s).
        motors: (measured steps, n_motors) commands of the measured steps.
        sensor_samples: (measured steps, samples, n_sensors) sensor samples of those steps.
    """

    cycle_displacements_m: np.ndarray
    body_axis: np.ndarray
    cycle_duration_s: float
    motors: np.ndarray
    sensor_samples: np.ndarray

    @property
    def displacement_per_cycle_m(self) -> np.ndarray:
        """(2,) mean horizontal displacement per measured cycle in the body's frame: (along the
        body axis, across it to the left), m."""
        return body_frame(np.mean(self.cycle_displacements_m, axis=0), self.body_axis)

    @property
    def distance_per_cycle_m(self) -> float:
        """Magnitude of the horizontal displacement per cycle (m)."""
        return float(np.hypot(*self.displacement_per_cycle_m))

    @property
    def heading_deg(self) -> float:
        """Heading of the displacement from the body's built +x axis (degrees, counter-clockwise
        positive, in (−180, 180]; NaN for none)."""
        return heading_deg(self.displacement_per_cycle_m)

    @property
    def along_axis_per_cycle_m(self) -> float:
        """Signed displacement per cycle along the body axis (m)."""
        return float(self.displacement_per_cycle_m[0])

    @property
    def lateral_per_cycle_m(self) -> float:
        """Signed displacement per cycle across the body axis, positive to the left (m)."""
        return float(self.displacement_per_cycle_m[1])

    @property
    def distance_per_second_m_s(self) -> float:
        """Horizontal speed (m/s): distance per cycle over the cycle's duration."""
        return self.distance_per_cycle_m / self.cycle_duration_s


def replay_pattern(
    robot: str, cycle: np.ndarray, settings: ReplaySettings, seed: int = 0
) -> Replay:
    """Replay one cycle (period, n_motors) open-loop on a fresh `robot`; see the module doc."""
    cycle = np.clip(np.asarray(cycle, dtype=np.float64), -1.0, 1.0)
    if cycle.ndim != 2 or len(cycle) == 0:
        raise ValueError(f"cycle has shape {cycle.shape}; pass (period, n_motors)")
    body = SimBody(load_robot(robot), settings.body_params())
    try:
        _, info = body.reset(seed=seed)
        rest_position = info["voxel_position_m"].copy()
        for _ in range(settings.rest_steps):
            _, info = body.step(np.zeros(body.n_motors))
        for _ in range(settings.warmup_cycles):
            for motors in cycle:
                _, info = body.step(motors)
        axis = body_axis(info["voxel_position_m"], rest_position)
        boundaries = [info["com_position_m"]]
        measured_motors, measured_samples = [], []
        for _ in range(settings.cycles_measured(len(cycle))):
            for motors in cycle:
                _, info = body.step(motors)
                measured_motors.append(motors)
                measured_samples.append(info["sensor_samples"])
            boundaries.append(info["com_position_m"])
    finally:
        body.close()
    return Replay(
        cycle_displacements_m=np.diff(np.array(boundaries), axis=0),
        body_axis=axis,
        cycle_duration_s=len(cycle) * settings.control_interval_s,
        motors=np.array(measured_motors),
        sensor_samples=np.array(measured_samples),
    )


@dataclass(frozen=True)
class ReplayInformation:
    """Sensor-motor mutual information of a pattern's replays (bits).

    Attributes:
        mi_bits: Ross estimate of I(motor symbol; sensor samples), same-step neighbours excluded.
        null_mean_bits: mean of the step-permutation null.
        null_sd_bits: its standard deviation.
        excess_bits: ``mi_bits − null_mean_bits``.
        p_value: one-sided surrogate p-value.
        motor_entropy_bits: H(M) of the symbols used (Miller–Madow), the cap on the MI.
        n_steps: steps that entered the estimate (equal for every pattern).
    """

    mi_bits: float
    null_mean_bits: float
    null_sd_bits: float
    excess_bits: float
    p_value: float
    motor_entropy_bits: float
    n_steps: int

    @property
    def normalised(self) -> float:
        """``mi_bits / motor_entropy_bits`` (NaN for a constant motor)."""
        if self.motor_entropy_bits <= 0:
            return math.nan
        return self.mi_bits / self.motor_entropy_bits


def replay_information(
    replays: list[Replay], settings: ReplaySettings, rng: np.random.Generator
) -> ReplayInformation:
    """MI between the motor symbol of each step and the sensor samples during it.

    The first `settings.mi_steps` measured steps of every replay are pooled, the sensor samples
    thinned to `SAMPLES_PER_STEP_FOR_MI` per step. The estimator is Ross's discrete–continuous
    one (valve symbols against continuous sensors) with a step-permutation null.
    """
    labels, samples = [], []
    for replay in replays:
        steps = slice(0, settings.mi_steps)
        labels.append(symbolise(replay.motors[steps]))
        samples.append(_thinned(replay.sensor_samples[steps], SAMPLES_PER_STEP_FOR_MI))
    symbols = np.concatenate(labels).astype(np.float64)
    sensors = np.concatenate(samples)
    moving = sensors.reshape(-1, sensors.shape[2]).std(axis=0) >= SENSOR_RESOLUTION
    sensors = sensors[:, :, moving]
    # The replayed cycle fixes the symbol frequencies exactly: plug-in, no Miller–Madow term.
    entropy = float(nats_to_bits(discrete_entropy(symbols, miller_madow=False)))
    if np.unique(symbols).size < 2 or not np.any(moving):
        # A constant command (or a body that does not move) carries no information.
        return ReplayInformation(0.0, 0.0, 0.0, 0.0, 1.0, entropy, len(symbols))
    estimator = partial(discrete_continuous_mi, rng=np.random.default_rng(0))
    test = surrogate_test(estimator, symbols, sensors, rng=rng, n_surrogates=settings.mi_surrogates)
    return ReplayInformation(
        mi_bits=float(nats_to_bits(test.value)),
        null_mean_bits=float(nats_to_bits(test.null_mean)),
        null_sd_bits=float(nats_to_bits(test.null_sd)),
        excess_bits=float(nats_to_bits(test.excess)),
        p_value=test.p_value,
        motor_entropy_bits=entropy,
        n_steps=len(symbols),
    )


def _thinned(sensor_samples: np.ndarray, keep: int) -> np.ndarray:
    """Keep `keep` evenly spaced samples of each step (the last one included)."""
    n_samples = sensor_samples.shape[1]
    index = np.unique(np.linspace(n_samples - 1, 0, min(keep, n_samples)).round().astype(int))
    return sensor_samples[:, index]
