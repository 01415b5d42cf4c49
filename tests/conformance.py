"""Body-contract conformance suite, shared by the simulated body and the rig.

A body has ``reset(seed=None) -> (sensors, info)``, ``step(motors) -> (sensors, info)``,
``close()``, and channel tables ``sensor_channels`` / ``motor_channels``: tuples of
``(name, unit, low, high)`` in index order. Sensors are accelerometer x, y, z in g, then one
strain/bend value per actuated cell; motors are one value in [-1, 1] per cell.

Each ``check_*`` function asserts one property on a fresh body from `make_body` and closes it;
`check_body_conformance` runs them all. Only the body contract is used, so the suite runs against
any body: ``check_body_conformance(lambda: MyBody(...), deterministic=True)``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np
import pytest

from exploration.body import Body

REQUIRED_INFO_KEYS = ("time_s", "sensor_samples")


MakeBody = Callable[[], Body]


@contextmanager
def _opened(make_body: MakeBody) -> Iterator[Body]:
    body = make_body()
    try:
        yield body
    finally:
        body.close()


def _motor_sequence(body: Body, n_steps: int, seed: int = 1234) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    n_motors = len(body.motor_channels)
    return [rng.uniform(-1.0, 1.0, n_motors) for _ in range(n_steps)]


def _check_result(body: Body, sensors: object, info: object) -> None:
    n_sensors = len(body.sensor_channels)
    assert isinstance(sensors, np.ndarray), f"sensors must be an ndarray, got {type(sensors)}"
    assert sensors.dtype == np.float64, f"sensors must be float64, got {sensors.dtype}"
    assert sensors.shape == (n_sensors,), f"sensors shape {sensors.shape} != ({n_sensors},)"
    assert np.all(np.isfinite(sensors)), f"non-finite sensors {sensors}"
    assert isinstance(info, dict), "info must be a dict"
    for key in REQUIRED_INFO_KEYS:
        assert key in info, f"info lacks {key!r}"
    assert isinstance(info["time_s"], float) and math.isfinite(info["time_s"])
    samples = np.asarray(info["sensor_samples"])
    assert samples.ndim == 2 and samples.shape[1] == n_sensors, (
        f"info['sensor_samples'] shape {samples.shape} must be (n_samples, {n_sensors})"
    )
    assert samples.dtype == np.float64 and np.all(np.isfinite(samples))


def check_channel_tables(make_body: MakeBody) -> None:
    """Tables are tuples of (str, str, low < high); layout: 3 accel axes in g, one per cell."""
    with _opened(make_body) as body:
        for table in (body.sensor_channels, body.motor_channels):
            assert isinstance(table, tuple) and table, "channel tables must be non-empty tuples"
            for channel in table:
                assert isinstance(channel, tuple) and len(channel) == 4, channel
                name, unit, low, high = channel
                assert isinstance(name, str) and name and isinstance(unit, str), channel
                assert math.isfinite(low) and math.isfinite(high) and low < high, channel
            names = [channel[0] for channel in table]
            assert len(set(names)) == len(names), f"duplicate channel names {names}"
        assert [c[1] for c in body.sensor_channels[:3]] == ["g", "g", "g"]
        assert len(body.sensor_channels) == 3 + len(body.motor_channels)
        assert all((c[2], c[3]) == (-1.0, 1.0) for c in body.motor_channels)


def check_reset(make_body: MakeBody) -> None:
    """reset() returns a valid result at body time 0."""
    with _opened(make_body) as body:
        sensors, info = body.reset(seed=0)
        _check_result(body, sensors, info)
        assert info["time_s"] == 0.0


def check_step(make_body: MakeBody, n_steps: int = 3) -> None:
    """Steps return valid results, body time increases, and returned arrays stay untouched."""
    with _opened(make_body) as body:
        body.reset(seed=0)
        previous_time_s = 0.0
        kept: list[tuple[np.ndarray, dict[str, Any], np.ndarray]] = []
        for motors in _motor_sequence(body, n_steps):
            sensors, info = body.step(motors)
            _check_result(body, sensors, info)
            assert info["time_s"] > previous_time_s, "body time must increase with every step"
            previous_time_s = info["time_s"]
            kept.append((sensors, info, np.array(info["sensor_samples"], copy=True)))
            sensors[:] = 1e9  # a caller scribbling on the result must not affect the body
        body.step(np.zeros(len(body.motor_channels)))
        for returned, info, samples in kept:
            assert np.all(returned == 1e9), "the body changed a sensor array it had returned"
            np.testing.assert_array_equal(
                info["sensor_samples"], samples, err_msg="the body changed returned samples"
            )


def check_motor_validation(make_body: MakeBody) -> None:
    """Wrong length, non-finite or out-of-range motors raise ValueError; the body stays usable."""
    with _opened(make_body) as body:
        body.reset(seed=0)
        n_motors = len(body.motor_channels)
        bad_motors = [
            np.zeros(n_motors + 1),
            np.zeros(max(n_motors - 1, 0)),
            np.full(n_motors, np.nan),
            np.full(n_motors, np.inf),
            np.full(n_motors, 1.5),
            np.full(n_motors, -1.0001),
        ]
        for motors in bad_motors:
            with pytest.raises(ValueError, match="motors"):
                body.step(motors)
        sensors, info = body.step(np.full(n_motors, 1.0))
        _check_result(body, sensors, info)
        body.step(np.full(n_motors, -1.0))


def check_reset_restarts_time(make_body: MakeBody) -> None:
    """reset() after some steps brings body time back to 0."""
    with _opened(make_body) as body:
        body.reset(seed=0)
        for motors in _motor_sequence(body, 2):
            body.step(motors)
        _, info = body.reset(seed=0)
        assert info["time_s"] == 0.0
        _, info = body.step(np.zeros(len(body.motor_channels)))
        assert info["time_s"] > 0.0


def check_determinism(make_body: MakeBody, n_steps: int = 3) -> None:
    """Two bodies with the same seed and motors give identical sensors."""

    def run() -> list[np.ndarray]:
        with _opened(make_body) as body:
            sensors, _ = body.reset(seed=7)
            trace = [sensors]
            for motors in _motor_sequence(body, n_steps):
                sensors, _ = body.step(motors)
                trace.append(sensors)
            return trace

    for first, second in zip(run(), run(), strict=True):
        np.testing.assert_array_equal(first, second)


def check_close_idempotent(make_body: MakeBody) -> None:
    """close() may be called twice, before or after reset."""
    body = make_body()
    body.close()
    body.close()
    body = make_body()
    body.reset(seed=0)
    body.step(np.zeros(len(body.motor_channels)))
    body.close()
    body.close()


def check_body_conformance(make_body: MakeBody, *, deterministic: bool) -> None:
    """Every check above; `deterministic` bodies must also reproduce runs for a seed."""
    check_channel_tables(make_body)
    check_reset(make_body)
    check_step(make_body)
    check_motor_validation(make_body)
    check_reset_restarts_time(make_body)
    check_close_idempotent(make_body)
    if deterministic:
        check_determinism(make_body)
