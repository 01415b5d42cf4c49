"""Baseline controllers with the same interface as TiPI; none of them learns.

* :class:`SineController`: the "simple cyclic input" the paper contrasts TiPI with, a sinusoid per
  motor with a fixed phase lag between neighbouring motors (a travelling wave).
* :class:`RandomBabbling`: seeded uniform random motor commands, each held for some steps.
* :class:`PatternPlayer`: plays a fixed motor pattern open-loop, cyclically (to replay a pattern
  that TiPI discovered).

All of them check the sensor vector like TiPI does and otherwise ignore it.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from controller import checks
from controller.base import ControllerBase, ParamsT
from controller.errors import ParameterError, StateError
from controller.flat_state import prefixed, unprefixed
from controller.params import Params
from controller.random_state import generator_state, restore_generator, seeded_generator

MIN_PERIOD_STEPS = 2.0
"""A sinusoid sampled once per step needs at least two samples per period (Nyquist)."""


@dataclasses.dataclass(frozen=True)
class SineParams(Params):
    """Parameters of the sinusoidal pattern generator.

    Attributes:
        amplitude: peak motor value, in [0, 1].
        period: steps per cycle, ≥ 2 (need not be an integer).
        phase_lag: phase delay of motor i+1 behind motor i, in cycles (0.25 = a quarter period).
    """

    amplitude: float = 1.0
    period: float = 8.0
    phase_lag: float = 0.25

    def _checked(self) -> dict[str, Any]:
        return {
            "amplitude": checks.real_in_range("amplitude", self.amplitude, 0.0, 1.0),
            "period": checks.real_in_range("period", self.period, low=MIN_PERIOD_STEPS),
            "phase_lag": checks.real_in_range("phase_lag", self.phase_lag),
        }


@dataclasses.dataclass(frozen=True)
class BabblingParams(Params):
    """Parameters of random motor babbling.

    Attributes:
        amplitude: motors are drawn from U(−amplitude, amplitude), amplitude in [0, 1].
        hold_steps: number of steps each random command is held, ≥ 1.
    """

    amplitude: float = 1.0
    hold_steps: int = 1

    def _checked(self) -> dict[str, Any]:
        return {
            "amplitude": checks.real_in_range("amplitude", self.amplitude, 0.0, 1.0),
            "hold_steps": checks.integer_in_range("hold_steps", self.hold_steps, 1, 2**31),
        }


@dataclasses.dataclass(frozen=True, eq=False)
class PatternParams(Params):
    """The pattern to play: ``pattern[t % len(pattern)]`` is the motor vector of step t.

    Attributes:
        pattern: (period, n_motors) motor values in [−1, 1]; stored as a read-only copy.
    """

    pattern: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((1, 1)))

    def _checked(self) -> dict[str, Any]:
        try:
            pattern = np.array(self.pattern, dtype=np.float64)
        except (TypeError, ValueError) as error:
            raise ParameterError("pattern must be a (period, n_motors) array of numbers") from error
        if pattern.ndim != 2 or pattern.size == 0:
            raise ParameterError(
                f"pattern must be a non-empty (period, n_motors) array, got shape {pattern.shape}"
            )
        if not np.all(np.isfinite(pattern)) or np.any(np.abs(pattern) > 1.0):
            raise ParameterError("pattern values must be finite and within [-1, 1]")
        pattern.flags.writeable = False
        return {"pattern": pattern}


class _Baseline(ControllerBase[ParamsT]):
    """What the baselines share: dimensions, sensor checks, a step counter, saving."""

    def __init__(self, n_sensors: int, n_motors: int, params: ParamsT | None) -> None:
        super().__init__(n_sensors, n_motors, params)
        self._calls = 0

    @property
    def stats(self) -> dict[str, float]:
        """Baselines report no statistics."""
        return {}

    def step(self, sensors: np.ndarray) -> np.ndarray:
        """The motor vector of this step (values in [−1, 1])."""
        checks.sensor_vector(sensors, self._n_sensors)
        motors = self._motors(self._calls)
        self._calls += 1
        return motors

    def _motors(self, call: int) -> np.ndarray:
        raise NotImplementedError

    def reset(self) -> None:
        """Back to step 0."""
        self._calls = 0

    def state_dict(self) -> dict[str, Any]:
        """Step counter, dimensions and parameters as plain values."""
        return {
            "n_sensors": self._n_sensors,
            "n_motors": self._n_motors,
            "calls": self._calls,
            **prefixed("params", self._params.as_dict()),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Resume exactly from :meth:`state_dict` output."""
        dims = (state.get("n_sensors"), state.get("n_motors"))
        if dims != (self._n_sensors, self._n_motors):
            raise StateError(
                f"the state is for {dims[0]} sensors and {dims[1]} motors, this controller has "
                f"{self._n_sensors} and {self._n_motors}; build one of that size to load it"
            )
        try:
            calls = checks.integer_in_range("calls", state.get("calls"), 0, 2**62)
        except ParameterError as error:
            raise StateError(f"invalid saved step counter: {error}") from error
        self.params = self._params_type.from_dict(unprefixed("params", state))
        self._calls = calls


class SineController(_Baseline[SineParams]):
    """``y_i(t) = amplitude · sin(2π (t / period − i · phase_lag))`` for motor i at step t."""

    _params_type = SineParams

    def __init__(self, n_sensors: int, n_motors: int, params: SineParams | None = None) -> None:
        super().__init__(n_sensors, n_motors, params)

    def _motors(self, call: int) -> np.ndarray:
        p = self._params
        cycles = call / p.period - p.phase_lag * np.arange(self._n_motors)
        return p.amplitude * np.sin(2.0 * math.pi * cycles)


class RandomBabbling(_Baseline[BabblingParams]):
    """Uniform random motors in [−amplitude, amplitude], a new draw every ``hold_steps`` steps."""

    _params_type = BabblingParams

    def __init__(
        self, n_sensors: int, n_motors: int, params: BabblingParams | None = None, *, seed: int
    ) -> None:
        super().__init__(n_sensors, n_motors, params)
        self._generator = seeded_generator(seed)
        self._initial_generator_state = generator_state(self._generator)
        self._held = np.zeros(self._n_motors)
        self._held_for = 0

    def _motors(self, call: int) -> np.ndarray:
        if self._held_for == 0:
            self._held = self._generator.uniform(-1.0, 1.0, self._n_motors)
        self._held_for = (self._held_for + 1) % self._params.hold_steps
        return self._params.amplitude * self._held

    def reset(self) -> None:
        """Back to step 0 and the random stream of construction."""
        super().reset()
        restore_generator(self._generator, self._initial_generator_state)
        self._held = np.zeros(self._n_motors)
        self._held_for = 0

    def state_dict(self) -> dict[str, Any]:
        """Step counter, held command, random streams and parameters as plain values."""
        return {
            **super().state_dict(),
            "held": self._held.copy(),
            "held_for": self._held_for,
            **prefixed("rng", generator_state(self._generator)),
            **prefixed("initial_rng", self._initial_generator_state),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Resume exactly from :meth:`state_dict` output."""
        held = checks.finite_array("held", state.get("held"), (self._n_motors,))
        try:
            held_for = checks.integer_in_range("held_for", state.get("held_for"), 0, 2**31)
        except ParameterError as error:
            raise StateError(f"invalid saved hold counter: {error}") from error
        initial = unprefixed("initial_rng", state)
        restore_generator(seeded_generator(0), initial)  # validates before anything changes
        restore_generator(seeded_generator(0), unprefixed("rng", state))
        super().load_state_dict(state)
        restore_generator(self._generator, unprefixed("rng", state))
        self._initial_generator_state = {key: int(value) for key, value in initial.items()}
        self._held = held
        self._held_for = held_for % self._params.hold_steps


class PatternPlayer(_Baseline[PatternParams]):
    """Plays ``params.pattern`` open-loop, row by row, starting over after the last row."""

    _params_type = PatternParams

    def __init__(self, n_sensors: int, n_motors: int, params: PatternParams) -> None:
        super().__init__(n_sensors, n_motors, params)

    def _accept_params(self, params: PatternParams) -> None:
        columns = params.pattern.shape[1]
        if columns != self._n_motors:
            raise ParameterError(
                f"the pattern has {columns} motor columns but the player drives "
                f"{self._n_motors} motors; pass a (period, {self._n_motors}) pattern"
            )

    def _motors(self, call: int) -> np.ndarray:
        pattern = self._params.pattern
        return pattern[call % len(pattern)].copy()
