"""Has the robot fallen over? The body's up axis against gravity, from the accelerometer.

The accelerometer is fixed to the body (sim: the voxel at the centre; rig: the inchworm's
board), so at rest it reads gravity's reaction along the body's up axis: ≈ (0, 0, 1) g. A step's
tilt is the angle between that reading and the body's up axis, arccos(a_z / |a|). A robot lying on
its side reads a tilt near 90°, one on its back near 180°.
"""

from __future__ import annotations

import numpy as np

FALLEN_TILT_DEG = 60.0
"""A step tilted more than this has the body's up axis closer to horizontal than to vertical."""

SUSTAINED_STEPS = 3
"""Steps in a row that must be tilted past `FALLEN_TILT_DEG` before the robot counts as fallen
(one rocking step is not a fall)."""


def tilt_deg(acceleration_g: np.ndarray) -> np.ndarray:
    """(n_steps,) angle between each step's accelerometer reading and the body's up axis (°).

    Args:
        acceleration_g: (n_steps, 3) accelerometer x, y, z in the body frame (g); NaN where
            unknown gives NaN.
    """
    reading = np.asarray(acceleration_g, dtype=np.float64).reshape(-1, 3)
    length = np.linalg.norm(reading, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        cosine = np.clip(reading[:, 2] / length, -1.0, 1.0)
    return np.degrees(np.arccos(cosine))


def fell_over_step(
    acceleration_g: np.ndarray,
    first_step: int = 1,
    threshold_deg: float = FALLEN_TILT_DEG,
    sustained: int = SUSTAINED_STEPS,
) -> int | None:
    """The first step of the first run of `sustained` steps tilted past `threshold_deg`, in the
    run's step numbering (`first_step` for the first row), or None if the robot never fell."""
    fallen = tilt_deg(acceleration_g) > threshold_deg
    run = 0
    for row, tilted in enumerate(fallen):
        run = run + 1 if tilted else 0
        if run == sustained:
            return first_step + row - sustained + 1
    return None


class FallWatch:
    """`fell_over_step` one step at a time, for a run in progress: feed each step's
    accelerometer reading to `add`; `fell_over_step` is then what `fell_over_step` gives on every
    reading so far (the same detector, on the last `sustained` steps, until it fires).

        watch = FallWatch()
        for step, reading in enumerate(readings, start=1):
            watch.add(step, reading)
        watch.fell_over_step   # None, or the first step of the fall
    """

    def __init__(
        self, threshold_deg: float = FALLEN_TILT_DEG, sustained: int = SUSTAINED_STEPS
    ) -> None:
        self.threshold_deg = threshold_deg
        self.sustained = sustained
        self.fell_over_step: int | None = None
        self._steps: list[int] = []
        self._readings: list[np.ndarray] = []

    def add(self, step: int, acceleration_g: np.ndarray) -> int | None:
        """Take one step's (3,) accelerometer reading (g); returns `fell_over_step`.

        Steps must come in order, one apart (a run's numbering); once the robot has fallen,
        later readings change nothing (the first fall is the one reported)."""
        if self.fell_over_step is None:
            self._steps = [*self._steps[1 - self.sustained :], int(step)]
            self._readings = [*self._readings[1 - self.sustained :], np.asarray(acceleration_g)]
            if len(self._readings) == self.sustained:
                self.fell_over_step = fell_over_step(
                    np.array(self._readings),
                    first_step=self._steps[0],
                    threshold_deg=self.threshold_deg,
                    sustained=self.sustained,
                )
        return self.fell_over_step
