"""What the service reports about a session, computed from its recorded steps.

* `patterns(steps)`: the periodic motor patterns (`controller.patterns.find_patterns`).
* `pattern_public(pattern, steps, start_com_m)`: a pattern as the REST schema shows it, with its
  in-run travel per cycle and the Gaussian sensor-motor MI over its steps.
* `find_pattern(steps, key)`: one pattern by its key ("1-2-4"), or `NotFound`.
* `analyse(steps, start_com_m)`: the whole-run report (`AnalysisPublic`).

Estimates the data cannot support (too few steps, constant channels) are null, not errors. The
paper's full analysis, with open-loop replays and surrogates, is `server.run_analysis`.
"""

from __future__ import annotations

import math

import numpy as np

from controller.errors import ControllerError
from controller.information import gaussian_mi
from controller.patterns import Occurrence, Pattern, find_patterns
from server.errors import NotFound
from server.schemas import AnalysisPublic, OccurrencePublic, PatternPublic
from server.storage import StepArrays

TIPI_CURVE_POINTS = 500
"""At most this many [step, TiPI] pairs in a report (evenly thinned)."""


def pattern_key(pattern: Pattern) -> str:
    """A pattern's id in URLs: its canonical cycle of symbols joined by '-'."""
    return "-".join(str(symbol) for symbol in pattern.key)


def patterns(steps: StepArrays) -> list[Pattern]:
    """The periodic motor patterns of a run, in order of first occurrence."""
    if len(steps.step) < 2:
        return []
    return find_patterns(steps.motors)


def find_pattern(steps: StepArrays, key: str) -> Pattern:
    """The pattern with this key, or `NotFound`."""
    for pattern in patterns(steps):
        if pattern_key(pattern) == key:
            return pattern
    raise NotFound(
        f"no pattern {key!r} in this session; GET /sessions/{{id}}/patterns lists the patterns"
    )


def pattern_public(
    pattern: Pattern, steps: StepArrays, start_com_m: list[float] | None = None
) -> PatternPublic:
    """A pattern with its travel per cycle and its sensor-motor MI (steps 1-based, end
    exclusive)."""
    rows = np.concatenate([np.arange(o.start_step, o.end_step) for o in pattern.occurrences])
    start = _start(start_com_m)
    travel = [_cycle_travel(o, pattern.period, steps, start) for o in pattern.occurrences]
    finite = [value for value in travel if math.isfinite(value)]
    return PatternPublic(
        key=pattern_key(pattern),
        period=pattern.period,
        total_cycles=pattern.total_cycles,
        occurrences=[
            OccurrencePublic(
                start_step=int(steps.step[o.start_step]),
                end_step=int(steps.step[o.end_step - 1]) + 1,
                cycles=o.cycles,
            )
            for o in pattern.occurrences
        ],
        motor_prototype=pattern.motor_prototype.tolist(),
        travel_per_cycle_m=_finite(float(np.mean(finite))) if finite else None,
        sensor_motor_mi_nats=_mi(steps.motors[rows], steps.sensors[rows]),
    )


def analyse(steps: StepArrays, start_com_m: list[float] | None) -> AnalysisPublic:
    """TiPI over time, travel, sensor-motor MI and the patterns of a run."""
    count = len(steps.step)
    displacement = steps.com_position_m[-1] - _start(start_com_m) if count else np.full(3, np.nan)
    tipi = [s.get("tipi", math.nan) for s in steps.stats]
    every = max(1, math.ceil(count / TIPI_CURVE_POINTS))
    found = patterns(steps)
    return AnalysisPublic(
        steps=count,
        duration_s=float(steps.time_s[-1]) if count else 0.0,
        travel_distance_m=_finite(_horizontal(displacement)),
        com_displacement_m=[_finite(float(v)) for v in displacement],
        tipi_final=_finite(tipi[-1]) if tipi else None,
        tipi_curve=[[int(steps.step[i]), _finite(tipi[i])] for i in range(0, count, every)],
        sensor_motor_mi_nats=_mi(steps.motors, steps.sensors) if count else None,
        pattern_count=len(found),
        patterns=[pattern_public(p, steps, start_com_m) for p in found],
    )


def _cycle_travel(
    occurrence: Occurrence, period: int, steps: StepArrays, start: np.ndarray
) -> float:
    """Horizontal COM travel per cycle over the occurrence's whole cycles: from the end of the
    step before it (the session's start for the first step) to the end of its last whole cycle."""
    first = occurrence.start_step
    before = steps.com_position_m[first - 1] if first > 0 else start
    after = steps.com_position_m[first + occurrence.cycles * period - 1]
    return _horizontal(after - before) / occurrence.cycles


def _start(start_com_m: list[float] | None) -> np.ndarray:
    return np.array(start_com_m if start_com_m is not None else [np.nan] * 3, dtype=np.float64)


def _horizontal(displacement: np.ndarray) -> float:
    return float(np.hypot(displacement[0], displacement[1]))


def _mi(motors: np.ndarray, sensors: np.ndarray) -> float | None:
    """Gaussian sensor-motor MI (bias-corrected), None where the data cannot support it."""
    try:
        return _finite(gaussian_mi(motors, sensors))
    except (ControllerError, ValueError, np.linalg.LinAlgError):
        return None


def _finite(value: float) -> float | None:
    return value if math.isfinite(value) else None
