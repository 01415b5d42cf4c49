"""What kind of gait a pattern's cycle is: its cells swell together, or one after another.

A cell's *onset* is the step of the cycle at which it starts to swell (its motor goes from ≤ 0 to
> 0, cyclically). A gait is **synchronous** when all its moving cells' onsets lie within
`SYNCHRONOUS_SPREAD_STEPS` steps of each other around the cycle (the smallest arc that holds them
all), and a **wave** otherwise (a travelling or multi-phase gait). Cells that never switch take
no part; a cycle with fewer than two switching cells is a **one-cell** gait. Note that in a cycle
of 3 steps every set of onsets lies within 2 steps.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

SYNCHRONOUS_SPREAD_STEPS = 2
"""The widest spread of onsets of a synchronous gait (steps)."""

Gait = Literal["synchronous", "wave", "one-cell"]


def swell_onsets(motor_prototype: np.ndarray) -> list[int]:
    """The onset step (0-based, in the cycle) of every cell that switches, one per cell."""
    cycle = np.asarray(motor_prototype, dtype=np.float64) > 0.0
    onsets = []
    for cell in cycle.T:
        rises = np.flatnonzero(cell & ~np.roll(cell, 1))
        if len(rises):
            onsets.append(int(rises[0]))
    return onsets


def onset_spread_steps(onsets: list[int], period: int) -> int:
    """Length (steps) of the smallest arc of the cycle that holds every onset."""
    points = sorted(set(onsets))
    if len(points) < 2:
        return 0
    gaps = np.diff([*points, points[0] + period])
    return int(period - gaps.max())


def gait_kind(motor_prototype: np.ndarray) -> Gait:
    """Synchronous, wave or one-cell (see the module docstring)."""
    onsets = swell_onsets(motor_prototype)
    if len(onsets) < 2:
        return "one-cell"
    period = len(motor_prototype)
    return (
        "synchronous" if onset_spread_steps(onsets, period) <= SYNCHRONOUS_SPREAD_STEPS else "wave"
    )
