"""The viewer's patterns table: the rows every report shows (`analysis.summary`, through
`SessionManager.patterns`, the same rows `GET /sessions/{id}/patterns` answers)."""

from __future__ import annotations

from server.schemas import PatternPublic

MAX_PATTERN_ROWS = 12
"""Rows shown (the REST API lists them all)."""


def patterns_markdown(patterns: list[PatternPublic]) -> str:
    """The patterns table: key, period, cycles, travel per cycle and sensor-motor MI."""
    if not patterns:
        return "No patterns yet (cycles of 3–11 steps repeated at least twice)."
    estimator = patterns[0].mi_estimator
    rows = [
        f"| pattern | period | cycles | travel / cycle | MI ({estimator}) |",
        "|---|---:|---:|---:|---:|",
    ]
    for p in patterns[:MAX_PATTERN_ROWS]:
        travel = "–" if p.travel_per_cycle_m is None else f"{p.travel_per_cycle_m * 1e3:.2f} mm"
        mi = "–" if p.sensor_motor_mi_bits is None else f"{p.sensor_motor_mi_bits:.2f} bits"
        rows.append(f"| `{p.key}` | {p.period} | {p.total_cycles} | {travel} | {mi} |")
    if len(patterns) > MAX_PATTERN_ROWS:
        rows.append(f"\n{len(patterns) - MAX_PATTERN_ROWS} more: GET /sessions/{{id}}/patterns")
    return "\n".join(rows)
