"""`RigBody`: the real pneumatic inchworm behind the same body contract as the simulated body.

Spec sheet (default three chambers, ``n`` in general):

* motors, one per chamber, each in [-1, 1]: ``m > +motor_deadband`` inflates the chamber for the
  whole control interval, ``m < -motor_deadband`` deflates (vents) it, anything between holds its
  pressure (both valves shut). Each step is one CMD with ``duration = control_interval_s +
  command_margin_s``, so a late next step cannot prolong an inflation by more than the margin.
* sensors: ``accel_x, accel_y, accel_z`` in g (gravity included, frame of the accelerometer at
  the robot's centre), then ``bend_1 .. bend_n``, dimensionless: 0 = the bend sensor's flat
  reading, 1 = its reading with the chamber fully inflated (`RigCalibration`).
* reduction: the returned sensor vector is the mean of the samples in the last `end_window_s` of
  the interval (the state at the end of the step, less sensor noise); every sample of the step is
  in ``info["sensor_samples"]``.
* pacing: `step` blocks for `control_interval_s` of wall-clock time (real time), waking early only
  for a fault; samples are assigned to the step by host receive time. A step is stale (raises
  `StaleSensorsError`) when the newest sample received by its end is older than the driver's
  `stale_after_s`; a step in which no sample arrived (shorter than the link's delay just then)
  but whose newest sample is fresh gets that one sample, received before it.
* faults: a device reset, a link recovery, the watchdog vent, a sensor fault or an e-stop during a
  step raise a typed `RigError` (`StepInterruptedError`, `RigFaultError`, `EStopActiveError`,
  `StaleSensorsError`, `RigDisconnectedError`); the rig is vented by then, steps returned before
  are untouched (every returned array is a fresh copy), and `step` refuses until `reset()`.
  Over-pressure and an expired command only mark the step in ``info["faults"]``.
* ``reset(seed)`` connects if needed, arms (refused while an e-stop is latched), vents every
  chamber for `settle_s` and restarts body time; the seed is accepted for the contract and
  ignored: the rig is not reproducible.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from hardware.driver import RigDriver
from hardware.driver_types import HostEvent, LinkState, ReceivedSample, RigConfig, RigEvent
from hardware.errors import (
    EStopActiveError,
    RigConfigError,
    RigDisconnectedError,
    RigError,
    RigFaultError,
    StaleSensorsError,
    StepInterruptedError,
)
from hardware.protocol import Action, EventCode

_INTERRUPTING = frozenset(
    {
        EventCode.BOOT,
        HostEvent.DEVICE_RESET,
        HostEvent.LINK_LOST,
        HostEvent.DEVICE_SILENT,
        HostEvent.ERROR_RATE,
        HostEvent.RECONNECTED,
    }
)
_FAULTS = frozenset({EventCode.WDOG_VENT, EventCode.SENSOR_FAULT})
_ESTOPS = frozenset({EventCode.ESTOP, HostEvent.ESTOP_REQUESTED})


@dataclass(frozen=True)
class RigCalibration:
    """From raw readings to the body contract's units, per axis and per chamber."""

    accel_offset_g: tuple[float, float, float] = (0.0, 0.0, 0.0)
    accel_gain: tuple[float, float, float] = (1.0, 1.0, 1.0)
    bend_adc_flat: tuple[float, ...] = (350.0, 350.0, 350.0)
    bend_adc_full: tuple[float, ...] = (650.0, 650.0, 650.0)

    def check(self, n_chambers: int) -> None:
        """Raise `RigConfigError` unless there is one bend calibration per chamber."""
        if len(self.bend_adc_flat) != n_chambers or len(self.bend_adc_full) != n_chambers:
            raise RigConfigError(f"RigCalibration needs {n_chambers} bend_adc_flat/full values")
        pairs = zip(self.bend_adc_flat, self.bend_adc_full, strict=True)
        if any(full == flat for flat, full in pairs):
            raise RigConfigError("bend_adc_full must differ from bend_adc_flat for each chamber")

    def sensors(self, samples: Sequence[ReceivedSample]) -> np.ndarray:
        """(n_samples, 3 + n_chambers) float64: accel in g, then bend values."""
        accel_mg = np.array([s.sample.accel_mg for s in samples], dtype=np.float64)
        bend_adc = np.array([s.sample.bend_adc for s in samples], dtype=np.float64)
        accel_g = (accel_mg / 1000 - np.asarray(self.accel_offset_g)) * np.asarray(self.accel_gain)
        flat, full = np.asarray(self.bend_adc_flat), np.asarray(self.bend_adc_full)
        return np.hstack([accel_g, (bend_adc - flat) / (full - flat)]).reshape(len(samples), -1)


def validate_motors(motors: object, n_motors: int) -> np.ndarray:
    """The motors as a float64 vector, or `ValueError` saying what is wrong with them."""
    try:
        array = np.asarray(motors, dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise ValueError(f"motors must be {n_motors} numbers in [-1, 1]: {error}") from error
    if array.shape != (n_motors,):
        raise ValueError(f"motors must have shape ({n_motors},), got {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"motors must be finite, got {array.tolist()}")
    if np.any(np.abs(array) > 1):
        raise ValueError(f"motors must lie in [-1, 1], got {array.tolist()}")
    return array


def motors_to_actions(motors: np.ndarray, deadband: float) -> tuple[Action, ...]:
    """Inflate above `deadband`, deflate below `-deadband`, hold in between."""
    return tuple(
        Action.INFLATE if m > deadband else Action.DEFLATE if m < -deadband else Action.HOLD
        for m in motors
    )


@dataclass(frozen=True)
class _Interval:
    start_s: float
    end_s: float
    samples: list[ReceivedSample]
    marks: list[RigEvent]


class RigBody:
    """The real robot: ``reset/step/close`` with channel tables; see the module docstring.

    `driver` is a `RigDriver` (connected or not); with ``owns_driver=True`` `close()` also
    disconnects it, otherwise it only vents and leaves the driver to its owner (the service).
    """

    def __init__(
        self,
        driver: RigDriver,
        *,
        control_interval_s: float = 2.0,
        command_margin_s: float = 0.5,
        motor_deadband: float = 0.2,
        settle_s: float = 2.0,
        end_window_s: float = 0.1,
        ready_timeout_s: float = 10.0,
        calibration: RigCalibration | None = None,
        owns_driver: bool = True,
    ) -> None:
        if control_interval_s <= 0 or command_margin_s <= 0 or settle_s <= 0:
            raise RigConfigError("control_interval_s, command_margin_s, settle_s must be > 0")
        if not 0 <= motor_deadband < 1:
            raise RigConfigError("motor_deadband must be in [0, 1)")
        n_chambers = driver.config.n_chambers
        self.calibration = calibration or RigCalibration()
        self.calibration.check(n_chambers)
        self.driver = driver
        self.control_interval_s = control_interval_s
        self.command_margin_s = command_margin_s
        self.motor_deadband = motor_deadband
        self.settle_s = settle_s
        self.end_window_s = end_window_s
        self.ready_timeout_s = ready_timeout_s
        self.owns_driver = owns_driver
        self.sensor_channels: tuple[tuple[str, str, float, float], ...] = (
            ("accel_x", "g", -2.0, 2.0),
            ("accel_y", "g", -2.0, 2.0),
            ("accel_z", "g", -2.0, 2.0),
            *((f"bend_{i + 1}", "1", -0.5, 1.5) for i in range(n_chambers)),
        )
        self.motor_channels: tuple[tuple[str, str, float, float], ...] = tuple(
            (f"chamber_{i + 1}", "1", -1.0, 1.0) for i in range(n_chambers)
        )
        self._epoch: int | None = None
        self._event_index: int | None = None
        self._reset_s = 0.0
        self._last_end_s: float | None = None
        self._step_index = 0
        self._fault: str | None = "it was not reset yet"
        self._closed = False

    @classmethod
    def open(cls, port: str, config: RigConfig | None = None, **body_options: Any) -> RigBody:
        """A body owning a new driver on `port` (it connects at the first `reset`)."""
        return cls(RigDriver(port, config), owns_driver=True, **body_options)

    # -- contract ------------------------------------------------------------------------------

    def reset(self, seed: int | None = None) -> tuple[np.ndarray, dict]:
        """Connect if needed, arm, vent for `settle_s`; body time restarts at 0."""
        del seed  # the rig is not reproducible; accepted for the body contract
        self._require_open()
        self._fault = "the last reset() failed"
        self._connect()
        self.driver.arm()
        self._epoch = self.driver.status().link_epoch
        self._event_index = None
        interval = self._run_interval((Action.DEFLATE,) * len(self.motor_channels), self.settle_s)
        self._fault = None
        self._reset_s = interval.end_s
        self._last_end_s = interval.end_s
        self._step_index = 0
        return self._result(interval, "D" * len(self.motor_channels), late_s=0.0)

    def step(self, motors: np.ndarray) -> tuple[np.ndarray, dict]:
        """Apply `motors` for one control interval (real time) and return the sensors."""
        motors = validate_motors(motors, len(self.motor_channels))
        self._require_open()
        if self._fault is not None:
            raise RigFaultError(
                f"the rig body cannot step: {self._fault}; call reset()", "NEEDS_RESET"
            )
        self._check_link()
        actions = motors_to_actions(motors, self.motor_deadband)
        late_s = max(0.0, time.monotonic() - (self._last_end_s or time.monotonic()))
        interval = self._run_interval(actions, self.control_interval_s)
        self._last_end_s = interval.end_s
        self._step_index += 1
        return self._result(interval, "".join(actions), late_s)

    def close(self) -> None:
        """Vent the rig and, if owned, disconnect the driver (idempotent)."""
        if self._closed:
            return
        self._closed = True
        self._fault = "the body is closed"
        if self.owns_driver:
            self.driver.disconnect()
            return
        status = self.driver.status()
        if status.state is LinkState.READY and status.armed:
            with contextlib.suppress(RigError):  # the device vents at the command's deadline
                self.driver.command((Action.DEFLATE,) * len(self.motor_channels), 1.0)

    def __enter__(self) -> RigBody:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    # -- internals -----------------------------------------------------------------------------

    def _require_open(self) -> None:
        if self._closed:
            raise RigDisconnectedError("the rig body is closed; create a new RigBody")

    def _connect(self) -> None:
        state = self.driver.status().state
        if state is LinkState.DISCONNECTED:
            self.driver.connect()
        elif state is not LinkState.READY:
            self.driver.wait_until_ready(self.ready_timeout_s)

    def _check_link(self) -> None:
        status = self.driver.status()
        if status.estop_latched:
            self._fault = f"e-stop latched ({status.latched_reason})"
            raise EStopActiveError(f"e-stop latched ({status.latched_reason})", "ESTOP")
        if status.state is not LinkState.READY or status.link_epoch != self._epoch:
            self._fault = f"the link was re-established ({status.last_fault})"
            raise StepInterruptedError(
                f"the rig link was lost or re-established since the last step "
                f"({status.last_fault}); call reset() to continue",
                "INTERRUPTED",
            )
        if status.sensors_stale:
            raise StaleSensorsError(
                f"no sensor sample for {status.last_sample_age_s} s; check the link "
                "(status()), then step again"
            )

    def _run_interval(self, actions: tuple[Action, ...], duration_s: float) -> _Interval:
        """Command `actions`, wait `duration_s` awake for faults, collect the samples."""
        driver = self.driver
        # events since the last step ended count too (e.g. the command expired in between)
        event_index = self._event_index if self._event_index is not None else driver.event_count
        sample_index = driver.sample_count
        start_s = time.monotonic()
        try:
            driver.command(actions, duration_s + self.command_margin_s)
        except RigError as error:
            self._fault = str(error)
            raise
        end_s = start_s + duration_s
        marks: list[RigEvent] = []
        while (remaining_s := end_s - time.monotonic()) > 0:
            for event in driver.wait_for_events(event_index, remaining_s):
                event_index = event.index + 1
                self._event_index = event_index
                self._raise_if_fatal(event)
                marks.append(event)
        self._event_index = event_index
        samples = self._samples_from(sample_index, end_s)
        if not samples and sample_index > 0:
            # none came during the interval (shorter than the link's delay just then): the
            # last one received before it stands for it, if it is fresh
            samples = self._samples_from(sample_index - 1, end_s)[:1]
        stale_limit_s = driver.config.stale_after_s
        if not samples or end_s - samples[-1].host_time_s > stale_limit_s:
            self._fault = "the sensor stream stopped during the step"
            raise StaleSensorsError(
                "no fresh sensor sample at the end of the step; the step is discarded. Check "
                "the link (status()), then reset()"
            )
        return _Interval(start_s, end_s, samples, marks)

    def _samples_from(self, index: int, end_s: float) -> list[ReceivedSample]:
        """The samples of this link from `index` on, received by `end_s`."""
        return [
            s
            for s in self.driver.samples_after(index)
            if s.host_time_s <= end_s and s.link_epoch == self._epoch
        ]

    def _raise_if_fatal(self, event: RigEvent) -> None:
        text = f"{event.code}: {event.message}"
        if event.code in _ESTOPS:
            self._fault = f"e-stop ({text})"
            raise EStopActiveError(
                f"e-stop during the step ({text}); the rig is vented. Check it, then "
                "driver.arm(clear_estop=True) and reset()",
                "ESTOP",
            )
        if event.code in _INTERRUPTING:
            self._fault = f"step interrupted ({text})"
            raise StepInterruptedError(
                f"step interrupted ({text}); the rig is vented and disarmed; call reset()",
                str(event.code),
            )
        if event.code in _FAULTS:
            self._fault = f"device fault ({text})"
            raise RigFaultError(f"rig fault during the step ({text}); call reset()", event.code)
        if event.code is HostEvent.GAVE_UP:
            self._fault = text
            raise RigDisconnectedError(f"the driver gave up ({text}); reconnect the rig")

    def _result(self, interval: _Interval, actions: str, late_s: float) -> tuple[np.ndarray, dict]:
        samples = interval.samples
        sensor_samples = self.calibration.sensors(samples)
        host_time_s = np.array([s.host_time_s for s in samples]) - self._reset_s
        in_window = host_time_s >= host_time_s[-1] - self.end_window_s
        sensors = sensor_samples[in_window].mean(axis=0)
        status = self.driver.status()
        info = {
            "time_s": float(interval.end_s - self._reset_s),
            "step_index": self._step_index,
            "sensor_samples": sensor_samples,
            "sample_time_s": host_time_s,
            "sample_device_time_ms": np.array([s.sample.device_time_ms for s in samples]),
            "pressure_kpa": np.array([s.sample.pressure_dkpa for s in samples]) / 10.0,
            "valve_actions": actions,
            "faults": tuple(f"{e.code}: {e.message}" for e in interval.marks),
            "late_s": late_s,
            "firmware": f"{status.firmware_name} {status.firmware_version}",
            "boot_id": status.boot_id,
            "samples_lost_total": status.samples_lost,
        }
        return sensors, info
