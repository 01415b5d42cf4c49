"""THE one pattern-row builder: what every report (REST, the viewer, `voxplore analyse`) shows of
a periodic motor pattern found in a run's recorded steps.

    rows = pattern_summaries(motors, sensors, com_position_m, start_com_m)

Each row has the pattern's key, period, cycles and occurrences, its motor prototype (the cycle a
replay plays), its travel per cycle during the run (`analysis.travel`) and the sensor-motor mutual
information over its steps, in bits, by the estimator named in `IN_RUN_MI_ESTIMATOR`. Estimates
the data cannot support (too few steps, constant channels) are None, never errors.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Final

import numpy as np

from analysis.errors import AnalysisError
from analysis.information import gaussian_mi, nats_to_bits
from analysis.patterns import Occurrence, Pattern, find_patterns
from analysis.travel import cycle_displacement_m, horizontal_distance_m

IN_RUN_MI_ESTIMATOR: Final = "gaussian"
"""The estimator of the in-run MI: `analysis.information.gaussian_mi` (bias-corrected) between
the motor commands and the sensor vectors of the pattern's steps, one sample per step."""

MIN_STEPS = 2
"""Fewer recorded steps than this hold no pattern."""


@dataclass(frozen=True, eq=False)
class PatternSummary:
    """One row of a pattern table.

    Attributes:
        key: the canonical cycle's motor symbols joined by '-' (the pattern's id in URLs).
        period: cycle length (steps).
        total_cycles: whole cycles over all its occurrences.
        occurrences: where the run repeats it (rows of the run's steps, end exclusive).
        motor_prototype: (period, n_motors) one cycle of motor commands, to replay open-loop.
        displacement_per_cycle_m: (3,) mean over occurrences of the centre of mass's
            displacement per whole cycle (m), NaN where unknown.
        travel_per_cycle_m: mean over occurrences of the horizontal distance per whole cycle (m),
            None where unknown.
        mi_bits: sensor-motor MI over its steps (bits, `IN_RUN_MI_ESTIMATOR`), None where the
            data cannot support an estimate.
    """

    key: str
    period: int
    total_cycles: int
    occurrences: tuple[Occurrence, ...]
    motor_prototype: np.ndarray
    displacement_per_cycle_m: np.ndarray
    travel_per_cycle_m: float | None
    mi_bits: float | None


def pattern_key(pattern: Pattern) -> str:
    """A pattern's id: its canonical cycle of symbols joined by '-' ("1-4-2")."""
    return "-".join(str(symbol) for symbol in pattern.key)


def find_run_patterns(motors: np.ndarray) -> list[Pattern]:
    """The periodic motor patterns of a run, in order of first occurrence."""
    if len(motors) < MIN_STEPS:
        return []
    return find_patterns(motors)


def pattern_summaries(
    motors: np.ndarray,
    sensors: np.ndarray,
    com_position_m: np.ndarray,
    start_com_m: np.ndarray | None,
) -> list[PatternSummary]:
    """The rows of a run's patterns, in order of first occurrence.

    Args:
        motors: (n_steps, n_motors) motor command of each step.
        sensors: (n_steps, n_sensors) sensor vector at the end of each step.
        com_position_m: (n_steps, 3) centre of mass at the end of each step (m; NaN unknown).
        start_com_m: (3,) centre of mass before the first step (m), None if unknown.
    """
    return [
        summarise(pattern, motors, sensors, com_position_m, start_com_m)
        for pattern in find_run_patterns(motors)
    ]


def summarise(
    pattern: Pattern,
    motors: np.ndarray,
    sensors: np.ndarray,
    com_position_m: np.ndarray,
    start_com_m: np.ndarray | None,
) -> PatternSummary:
    """One pattern's row (see `pattern_summaries`)."""
    start = np.full(3, np.nan) if start_com_m is None else np.asarray(start_com_m, dtype=float)
    displacements = np.array(
        [
            cycle_displacement_m(com_position_m, start, o.start_step, o.cycles, pattern.period)
            for o in pattern.occurrences
        ]
    )
    distances = [horizontal_distance_m(d) for d in displacements]
    known = [d for d in distances if math.isfinite(d)]
    finite = displacements[np.all(np.isfinite(displacements), axis=1)]
    rows = np.concatenate([np.arange(o.start_step, o.end_step) for o in pattern.occurrences])
    return PatternSummary(
        key=pattern_key(pattern),
        period=pattern.period,
        total_cycles=pattern.total_cycles,
        occurrences=pattern.occurrences,
        motor_prototype=pattern.motor_prototype,
        displacement_per_cycle_m=finite.mean(axis=0) if len(finite) else np.full(3, np.nan),
        travel_per_cycle_m=float(np.mean(known)) if known else None,
        mi_bits=in_run_mi_bits(motors[rows], sensors[rows]),
    )


def in_run_mi_bits(motors: np.ndarray, sensors: np.ndarray) -> float | None:
    """Sensor-motor MI of steps of a run (bits, `IN_RUN_MI_ESTIMATOR`), None where the data
    cannot support it."""
    try:
        value = float(nats_to_bits(gaussian_mi(motors, sensors)))
    except (AnalysisError, ValueError, np.linalg.LinAlgError):
        return None
    return value if math.isfinite(value) else None
