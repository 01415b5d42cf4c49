"""The viewer's patterns table: the periodic motor patterns of a session's recorded steps.

Found with `controller.patterns.find_patterns` on the recorded motors, as the REST
`GET /sessions/{id}/patterns` does; each row carries the motor prototype a replay plays.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from controller.errors import ControllerError
from controller.information import gaussian_mi
from controller.patterns import Pattern, find_patterns
from server.storage import StepArrays

MIN_STEPS = 2


@dataclass(frozen=True)
class PatternRow:
    """One row of the table.

    Attributes:
        key: the cycle's motor symbols joined by '-' (the pattern's id in the REST API).
        period: cycle length (steps).
        total_cycles: whole cycles over all its occurrences.
        travel_per_cycle_m: mean horizontal centre-of-mass travel per cycle (m), None if unknown.
        sensor_motor_mi_nats: Gaussian sensor-motor MI over its steps (nats), None if unknown.
        motor_prototype: one cycle of motor vectors, to replay open-loop.
    """

    key: str
    period: int
    total_cycles: int
    travel_per_cycle_m: float | None
    sensor_motor_mi_nats: float | None
    motor_prototype: tuple[tuple[float, ...], ...]


def pattern_rows(steps: StepArrays) -> list[PatternRow]:
    """The table's rows, in order of first occurrence (none for fewer than two steps)."""
    if len(steps.step) < MIN_STEPS:
        return []
    return [_row(pattern, steps) for pattern in find_patterns(steps.motors)]


def travel_per_cycle(com_position_m: np.ndarray, start: int, end: int, period: int) -> float:
    """Horizontal centre-of-mass travel per cycle over rows `start`…`end − 1` of a run: the
    distance between the first and the last position, per step between them, times `period`."""
    if end - 1 <= start:
        return math.nan
    shift = com_position_m[end - 1, :2] - com_position_m[start, :2]
    return float(np.hypot(*shift)) / (end - 1 - start) * period


def _row(pattern: Pattern, steps: StepArrays) -> PatternRow:
    travel = [
        travel_per_cycle(steps.com_position_m, o.start_step, o.end_step, pattern.period)
        for o in pattern.occurrences
    ]
    known = [t for t in travel if math.isfinite(t)]
    indices = np.concatenate([np.arange(o.start_step, o.end_step) for o in pattern.occurrences])
    return PatternRow(
        key="-".join(str(symbol) for symbol in pattern.key),
        period=pattern.period,
        total_cycles=pattern.total_cycles,
        travel_per_cycle_m=float(np.mean(known)) if known else None,
        sensor_motor_mi_nats=_mi(steps.motors[indices], steps.sensors[indices]),
        motor_prototype=tuple(tuple(float(v) for v in row) for row in pattern.motor_prototype),
    )


def _mi(motors: np.ndarray, sensors: np.ndarray) -> float | None:
    try:
        return _finite(gaussian_mi(motors, sensors))
    except (ControllerError, ValueError, np.linalg.LinAlgError):
        return None


def _finite(value: float) -> float | None:
    return value if math.isfinite(value) else None
