"""What the service reports about a session, computed from its recorded steps.

* `pattern_rows(steps, start_com_m)`: the session's patterns as the REST schema shows them, built
  by the one pattern-row builder (`analysis.summary`), the viewer's table uses the same rows.
* `find_pattern(steps, key)`: one pattern by its key ("1-2-4"), or `NotFound`.
* `analyse(steps, start_com_m)`: the whole-run report (`AnalysisPublic`).

Estimates the data cannot support (too few steps, constant channels) are null, not errors. The
paper's full analysis, with open-loop replays and surrogates, is `experiment.run_analysis`.
"""

from __future__ import annotations

import math

import numpy as np

from analysis.patterns import Pattern
from analysis.posture import fell_over_step
from analysis.summary import (
    IN_RUN_MI_ESTIMATOR,
    PatternSummary,
    find_run_patterns,
    in_run_mi_bits,
    pattern_key,
    pattern_summaries,
)
from analysis.travel import horizontal_distance_m
from server.errors import NotFound
from server.records import StepArrays
from server.schemas import AnalysisPublic, OccurrencePublic, PatternPublic

TIPI_CURVE_POINTS = 500
"""At most this many [step, TiPI] pairs in a report (evenly thinned)."""


def summaries(steps: StepArrays, start_com_m: list[float] | None) -> list[PatternSummary]:
    """The pattern rows of a session's recorded steps."""
    start = None if start_com_m is None else np.asarray(start_com_m, dtype=np.float64)
    return pattern_summaries(steps.motors, steps.sensors, steps.com_position_m, start)


def pattern_rows(steps: StepArrays, start_com_m: list[float] | None) -> list[PatternPublic]:
    """The session's patterns as the API shows them, in order of first occurrence."""
    return [pattern_public(row, steps) for row in summaries(steps, start_com_m)]


def find_pattern(steps: StepArrays, key: str) -> Pattern:
    """The pattern with this key, or `NotFound`."""
    for pattern in find_run_patterns(steps.motors):
        if pattern_key(pattern) == key:
            return pattern
    raise NotFound(
        f"no pattern {key!r} in this session; GET /sessions/{{id}}/patterns lists the patterns"
    )


def pattern_public(row: PatternSummary, steps: StepArrays) -> PatternPublic:
    """A pattern row with its occurrences in the session's 1-based step numbers."""
    return PatternPublic(
        key=row.key,
        period=row.period,
        total_cycles=row.total_cycles,
        occurrences=[
            OccurrencePublic(
                start_step=int(steps.step[o.start_step]),
                end_step=int(steps.step[o.end_step - 1]) + 1,
                cycles=o.cycles,
            )
            for o in row.occurrences
        ],
        motor_prototype=row.motor_prototype.tolist(),
        travel_per_cycle_m=row.travel_per_cycle_m,
        displacement_per_cycle_m=[_finite(float(v)) for v in row.displacement_per_cycle_m],
        sensor_motor_mi_bits=row.mi_bits,
        mi_estimator=IN_RUN_MI_ESTIMATOR,
    )


def accelerometer_columns(sensor_units: list[str]) -> list[int] | None:
    """The sensor columns of the accelerometer's x, y, z (unit g), or None without one."""
    columns = [index for index, unit in enumerate(sensor_units) if unit == "g"]
    return columns if len(columns) == 3 else None


def fell_over(steps: StepArrays, sensor_units: list[str]) -> int | None:
    """The step at which the robot fell over (`analysis.posture`), from its accelerometer
    channels (unit g), or None (never, or no accelerometer)."""
    columns = accelerometer_columns(sensor_units)
    if columns is None or len(steps.step) == 0:
        return None
    row = fell_over_step(steps.sensors[:, columns], first_step=0)
    return None if row is None else int(steps.step[row])


def analyse(
    steps: StepArrays, start_com_m: list[float] | None, sensor_units: list[str] | None = None
) -> AnalysisPublic:
    """TiPI over time, travel, sensor-motor MI, the fall (if any) and the patterns of a run;
    `sensor_units` are the units of the session's sensor channels, in order."""
    count = len(steps.step)
    start = np.array(start_com_m if start_com_m is not None else [np.nan] * 3, dtype=np.float64)
    displacement = steps.com_position_m[-1] - start if count else np.full(3, np.nan)
    tipi = [s.get("tipi", math.nan) for s in steps.stats]
    every = max(1, math.ceil(count / TIPI_CURVE_POINTS))
    patterns = pattern_rows(steps, start_com_m)
    return AnalysisPublic(
        steps=count,
        duration_s=float(steps.time_s[-1]) if count else 0.0,
        travel_distance_m=_finite(horizontal_distance_m(displacement)),
        com_displacement_m=[_finite(float(v)) for v in displacement],
        tipi_final=_finite(tipi[-1]) if tipi else None,
        tipi_curve=[[int(steps.step[i]), _finite(tipi[i])] for i in range(0, count, every)],
        sensor_motor_mi_bits=in_run_mi_bits(steps.motors, steps.sensors) if count else None,
        mi_estimator=IN_RUN_MI_ESTIMATOR,
        fell_over_step=fell_over(steps, sensor_units or []),
        pattern_count=len(patterns),
        patterns=patterns,
    )


def _finite(value: float | None) -> float | None:
    return value if value is not None and math.isfinite(value) else None
