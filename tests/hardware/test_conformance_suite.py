"""The conformance suite itself: a minimal correct body passes, broken bodies are caught."""

from __future__ import annotations

import numpy as np
import pytest

from tests.conformance import (
    check_body_conformance,
    check_determinism,
    check_motor_validation,
    check_reset_restarts_time,
)

INTERVAL_S = 2.0


class ToyBody:
    """Three cells whose strain follows the motors with seeded noise; accel is gravity."""

    sensor_channels = (
        ("accel_x", "g", -2.0, 2.0),
        ("accel_y", "g", -2.0, 2.0),
        ("accel_z", "g", -2.0, 2.0),
        *((f"strain_{i}", "1", -0.5, 0.5) for i in range(3)),
    )
    motor_channels = tuple((f"cell_{i}", "1", -1.0, 1.0) for i in range(3))

    def __init__(self) -> None:
        self.rng = np.random.default_rng(0)
        self.time_s = 0.0

    def reset(self, seed: int | None = None) -> tuple[np.ndarray, dict]:
        self.rng = np.random.default_rng(seed)
        self.time_s = 0.0
        return self._result(np.zeros(3))

    def step(self, motors: np.ndarray) -> tuple[np.ndarray, dict]:
        motors = np.asarray(motors, dtype=np.float64)
        if motors.shape != (3,) or not np.all(np.isfinite(motors)) or np.any(np.abs(motors) > 1):
            raise ValueError(f"motors must be 3 finite values in [-1, 1], got {motors}")
        self.time_s += INTERVAL_S
        return self._result(0.2 * motors)

    def close(self) -> None:
        pass

    def _result(self, strain: np.ndarray) -> tuple[np.ndarray, dict]:
        sensors = np.concatenate([[0.0, 0.0, 1.0], strain + 0.01 * self.rng.standard_normal(3)])
        return sensors, {"time_s": self.time_s, "sensor_samples": sensors[None, :].copy()}


def test_a_correct_body_passes() -> None:
    check_body_conformance(ToyBody, deterministic=True)


def test_missing_motor_validation_is_caught() -> None:
    class Lax(ToyBody):
        def step(self, motors: np.ndarray) -> tuple[np.ndarray, dict]:
            self.time_s += INTERVAL_S
            return self._result(np.zeros(3))

    with pytest.raises(pytest.fail.Exception):
        check_motor_validation(Lax)


def test_time_not_reset_is_caught() -> None:
    class Forgetful(ToyBody):
        def reset(self, seed: int | None = None) -> tuple[np.ndarray, dict]:
            return self._result(np.zeros(3))

    with pytest.raises(AssertionError):
        check_reset_restarts_time(Forgetful)


def test_ignored_seed_is_caught_when_determinism_is_claimed() -> None:
    class Unseeded(ToyBody):
        def reset(self, seed: int | None = None) -> tuple[np.ndarray, dict]:
            return super().reset(seed=None)

    with pytest.raises(AssertionError):
        check_determinism(Unseeded)
