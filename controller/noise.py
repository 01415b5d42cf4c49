"""Exploration noise on the sensors: the stage that sits in front of a controller.

As in the reference setting (lpzrobots' coloured uniform noise on the wiring), each channel keeps
a noise value ``m`` that follows ``m ← m + √τ·U(−1, 1)·strength − τ·m`` and the controller sees
``x + m``. ``tau = 1`` gives white uniform noise U(−strength, strength); a small ``tau`` gives
slowly varying noise with stationary variance ``strength² / (3 (2 − τ))``.

Usage::

    noise = ColouredUniformNoise(n_channels=6, params=NoiseParams(strength=0.01), seed=1)
    ctrl = NoisyController(TipiController(6, 3), noise)   # a controller like any other
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from controller import checks
from controller.base import HasParams
from controller.errors import ControllerError, ParameterError, StateError
from controller.flat_state import prefixed, unprefixed
from controller.params import Params
from controller.protocol import Controller
from controller.random_state import generator_state, restore_generator, seeded_generator


@dataclasses.dataclass(frozen=True)
class NoiseParams(Params):
    """Parameters of the coloured uniform sensor noise.

    Attributes:
        strength: amplitude of the uniform innovations (the "noise" slider), ≥ 0; 0 = no noise.
        tau: colour, in (0, 1]: the rate at which the noise forgets its past (1 = white).
    """

    strength: float = 0.01
    tau: float = 0.1

    def _checked(self) -> dict[str, Any]:
        return {
            "strength": checks.real_in_range("strength", self.strength, low=0.0),
            "tau": checks.positive_real("tau", self.tau, 1.0),
        }


class ColouredUniformNoise(HasParams[NoiseParams]):
    """Seeded coloured uniform noise for ``n_channels`` sensor channels.

    Assign new :class:`NoiseParams` to ``params`` to change strength and colour live.
    """

    _params_type = NoiseParams

    def __init__(self, n_channels: int, params: NoiseParams | None = None, *, seed: int) -> None:
        self._n_channels = checks.channel_count("n_channels", n_channels)
        super().__init__(params)
        self._generator = seeded_generator(seed)
        self._initial_generator_state = generator_state(self._generator)
        self._noise = np.zeros(self._n_channels)

    @property
    def n_channels(self) -> int:
        """Number of sensor channels."""
        return self._n_channels

    @property
    def noise(self) -> np.ndarray:
        """The noise values added by the last call of :meth:`apply` (copy)."""
        return self._noise.copy()

    def apply(self, sensors: np.ndarray) -> np.ndarray:
        """``sensors`` plus one new draw of the noise (a new array)."""
        x = checks.sensor_vector(sensors, self._n_channels)
        tau, strength = self._params.tau, self._params.strength
        innovation = self._generator.uniform(-1.0, 1.0, self._n_channels)
        self._noise = self._noise + math.sqrt(tau) * innovation * strength - tau * self._noise
        return x + self._noise

    def reset(self) -> None:
        """Back to zero noise and the random stream of construction."""
        restore_generator(self._generator, self._initial_generator_state)
        self._noise = np.zeros(self._n_channels)

    def state_dict(self) -> dict[str, Any]:
        """Noise values, random streams and parameters as plain values."""
        return {
            "n_channels": self._n_channels,
            "noise": self._noise.copy(),
            **prefixed("rng", generator_state(self._generator)),
            **prefixed("initial_rng", self._initial_generator_state),
            **prefixed("params", self._params.as_dict()),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Resume exactly from :meth:`state_dict` output."""
        if state.get("n_channels") != self._n_channels:
            raise StateError(
                f"the noise state is for {state.get('n_channels')} channels, this noise has "
                f"{self._n_channels}; build ColouredUniformNoise({state.get('n_channels')}, ...)"
            )
        noise = checks.finite_array("noise", state.get("noise"), (self._n_channels,))
        params = NoiseParams.from_dict(unprefixed("params", state))
        initial = unprefixed("initial_rng", state)
        restore_generator(seeded_generator(0), initial)  # validates before anything changes
        restore_generator(self._generator, unprefixed("rng", state))
        self._initial_generator_state = {key: int(value) for key, value in initial.items()}
        self._noise = noise
        self._params = params


class NoisyController:
    """A controller behind a sensor-noise stage: ``step(x) = controller.step(noise.apply(x))``."""

    def __init__(self, controller: Controller, noise: ColouredUniformNoise) -> None:
        if noise.n_channels != controller.n_sensors:
            raise ParameterError(
                f"the noise has {noise.n_channels} channels but the controller reads "
                f"{controller.n_sensors} sensors; build the noise with n_channels="
                f"{controller.n_sensors}"
            )
        self.controller = controller
        self.noise = noise

    @property
    def n_sensors(self) -> int:
        """Number of sensor channels."""
        return self.controller.n_sensors

    @property
    def n_motors(self) -> int:
        """Number of motor channels."""
        return self.controller.n_motors

    @property
    def stats(self) -> dict[str, float]:
        """The wrapped controller's statistics."""
        return self.controller.stats

    def step(self, sensors: np.ndarray) -> np.ndarray:
        """Motors for the noisy version of ``sensors``."""
        return self.controller.step(self.noise.apply(sensors))

    def reset(self) -> None:
        """Reset the controller and the noise."""
        self.controller.reset()
        self.noise.reset()

    def state_dict(self) -> dict[str, Any]:
        """Both states in one flat dict (``controller.*`` and ``noise.*`` keys)."""
        return {
            "n_sensors": self.n_sensors,
            "n_motors": self.n_motors,
            **prefixed("controller", self.controller.state_dict()),
            **prefixed("noise", self.noise.state_dict()),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Resume both from :meth:`state_dict` output; on error neither changes."""
        before = self.state_dict()
        try:
            self.controller.load_state_dict(unprefixed("controller", state))
            self.noise.load_state_dict(unprefixed("noise", state))
        except ControllerError:
            self.controller.load_state_dict(unprefixed("controller", before))
            self.noise.load_state_dict(unprefixed("noise", before))
            raise
