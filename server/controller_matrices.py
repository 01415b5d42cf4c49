"""TiPI's matrices after each recorded step: what the controller views (heatmaps, norms) show.

    matrices = matrices_of(exploration.controller)   # None for a controller without a model
    storage.append_step(session_id, stored, state, matrices)

Only TiPI (behind its noise stage or not) has a controller matrix C and a model matrix A; the
baselines (sine, babbling, a pattern replay) have none, and nothing is stored for them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controller.noise import NoisyController
from controller.protocol import Controller
from controller.tipi import TipiController

FLOAT_BYTES = 8
"""The matrices are stored as float64: a stored C is the controller's C bit for bit."""


@dataclass(frozen=True, eq=False)
class ControllerMatrices:
    """TiPI's learnt parameters after one control step (read-only float64 copies).

    They are the values the step's learning left, i.e. the ones that choose the next step's
    motors (the same as the controller state stored with the step).

    Attributes:
        C: (n_motors, n_sensors) controller matrix: motor i's drive by (scaled) sensor j.
        A: (n_sensors, n_motors) model matrix: the predicted effect of motor j on sensor i.
        h: (n_motors,) controller bias.
        b: (n_sensors,) model bias.
    """

    C: np.ndarray
    A: np.ndarray
    h: np.ndarray
    b: np.ndarray

    @classmethod
    def of(
        cls,
        C: np.ndarray,  # the paper's symbols
        A: np.ndarray,
        h: np.ndarray,
        b: np.ndarray,
    ) -> ControllerMatrices:
        """Read-only float64 copies, shapes checked against each other."""
        arrays = [np.array(value, dtype=np.float64) for value in (C, A, h, b)]
        c, a, bias_h, bias_b = arrays
        n_motors, n_sensors = c.shape
        if a.shape != (n_sensors, n_motors) or bias_h.shape != (n_motors,):
            raise ValueError(f"A {a.shape} and h {bias_h.shape} do not fit C {c.shape}")
        if bias_b.shape != (n_sensors,):
            raise ValueError(f"b {bias_b.shape} does not fit C {c.shape}")
        for array in arrays:
            array.flags.writeable = False
        return cls(c, a, bias_h, bias_b)

    @property
    def n_sensors(self) -> int:
        """Sensor channels (columns of C)."""
        return int(self.C.shape[1])

    @property
    def n_motors(self) -> int:
        """Motor channels (rows of C)."""
        return int(self.C.shape[0])

    @property
    def c_norm(self) -> float:
        """Frobenius norm ‖C‖."""
        return float(np.linalg.norm(self.C))

    @property
    def a_norm(self) -> float:
        """Frobenius norm ‖A‖."""
        return float(np.linalg.norm(self.A))


def matrices_of(controller: Controller) -> ControllerMatrices | None:
    """TiPI's C, A, h and b now, or None for a controller that has no model (a baseline)."""
    inner = controller.controller if isinstance(controller, NoisyController) else controller
    if not isinstance(inner, TipiController):
        return None
    return ControllerMatrices.of(inner.C, inner.A, inner.h, inner.b)


def stored_bytes(n_sensors: int, n_motors: int) -> int:
    """Bytes of matrix data stored per step: C, A (n·m each), h (m) and b (n), float64 (the
    SQLite row adds its key and a few bytes of header)."""
    return FLOAT_BYTES * (2 * n_sensors * n_motors + n_sensors + n_motors)
