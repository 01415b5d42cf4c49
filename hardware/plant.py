"""The emulated rig's plant: chamber pressures, and the sensors that read them and the body.

Pure functions of the plant state on a `RigPhysics`; the firmware that drives the valves and
reads the sensors is `hardware.device_model.RigDevice`.

Plant model (all gauge pressures, kPa):

* inflate (inlet open): ``dp/dt = (supply - p) / fill_time_constant``
* deflate (exhaust open): ``dp/dt = -p / vent_time_constant``
* hold (both shut): ``dp/dt = -p / leak_time_constant`` (no leak by default)
* bend ADC = ``bend_adc_flat + bend_adc_per_kpa * p`` (+ noise)
* body pitch = ``tilt_rad_per_kpa * (p_first - p_last)``, roll = ``roll_rad_per_kpa *
  (p_middle - mean(p_first, p_last))``; the accelerometer reads gravity in the body frame
  (``-sin pitch, cos pitch sin roll, cos pitch cos roll``, in g) (+ noise).

Two 2/2 valves per chamber, the exhaust normally open, so an unpowered chamber vents.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from hardware.protocol import Action


@dataclass(frozen=True)
class RigPhysics:
    """Parameters of the emulated plant and sensors (SI-ish units as named)."""

    supply_pressure_kpa: float = 30.0
    fill_time_constant_s: float = 0.4
    vent_time_constant_s: float = 0.3
    leak_time_constant_s: float = math.inf
    sensor_full_scale_kpa: float = 50.0  # MPX5050-class gauge sensor, ratiometric
    sensor_adc_at_zero: float = 41.0  # 0.2 V of 5 V
    sensor_adc_at_full_scale: float = 962.0  # 4.7 V of 5 V
    bend_adc_flat: float = 350.0
    bend_adc_per_kpa: float = 10.0
    tilt_rad_per_kpa: float = 0.01
    roll_rad_per_kpa: float = 0.005
    accel_noise_g: float = 0.005
    bend_noise_adc: float = 1.0

    def noiseless(self) -> RigPhysics:
        """The same plant with noise-free sensors (for tests against analytic responses)."""
        return replace(self, accel_noise_g=0.0, bend_noise_adc=0.0)

    def pressure_to_adc(self, pressure_kpa: float) -> int:
        """The raw 10-bit reading of the pressure sensor."""
        span = self.sensor_adc_at_full_scale - self.sensor_adc_at_zero
        raw = self.sensor_adc_at_zero + pressure_kpa / self.sensor_full_scale_kpa * span
        return int(np.clip(round(raw), 0, 1023))

    def adc_to_pressure_dkpa(self, adc: int) -> int:
        """The firmware's linear calibration from ADC to 0.1 kPa."""
        span = self.sensor_adc_at_full_scale - self.sensor_adc_at_zero
        return round((adc - self.sensor_adc_at_zero) / span * self.sensor_full_scale_kpa * 10)


def relax_pressure(
    pressure_kpa: np.ndarray, actions: Sequence[Action], physics: RigPhysics, duration_s: float
) -> None:
    """Advance each chamber's pressure (n_chambers,) kPa by `duration_s` s, in place.

    Exact for constant `actions`: each chamber relaxes exponentially towards its target.
    """
    for chamber, action in enumerate(actions):
        if action is Action.INFLATE:
            target, tau = physics.supply_pressure_kpa, physics.fill_time_constant_s
        elif action is Action.DEFLATE:
            target, tau = 0.0, physics.vent_time_constant_s
        else:
            target, tau = 0.0, physics.leak_time_constant_s
        decay = math.exp(-duration_s / tau)
        pressure_kpa[chamber] = target + (pressure_kpa[chamber] - target) * decay


def accelerometer_g(
    pressure_kpa: np.ndarray, physics: RigPhysics, rng: np.random.Generator
) -> np.ndarray:
    """The accelerometer's reading (3,) g: gravity in the body frame the pressures tilt, + noise.

    Draws 3 normals from `rng`.
    """
    pitch = physics.tilt_rad_per_kpa * (pressure_kpa[0] - pressure_kpa[-1])
    middle = pressure_kpa[len(pressure_kpa) // 2] - (pressure_kpa[0] + pressure_kpa[-1]) / 2
    roll = physics.roll_rad_per_kpa * middle
    gravity_g = np.array(
        [-math.sin(pitch), math.cos(pitch) * math.sin(roll), math.cos(pitch) * math.cos(roll)]
    )
    return gravity_g + physics.accel_noise_g * rng.standard_normal(3)


def bend_sensor_adc(
    pressure_kpa: np.ndarray, physics: RigPhysics, rng: np.random.Generator
) -> np.ndarray:
    """The bend sensors' raw readings (n_chambers,) ADC counts, unrounded, + noise.

    Draws one normal per chamber from `rng`.
    """
    bend = physics.bend_adc_flat + physics.bend_adc_per_kpa * pressure_kpa
    return bend + physics.bend_noise_adc * rng.standard_normal(len(pressure_kpa))
