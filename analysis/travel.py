"""Travel of the centre of mass: THE one definition of displacement per cycle, the body axis,
and when a pattern travels.

A pattern's travel per cycle during a run is measured over each occurrence's whole cycles, from
cycle boundary to cycle boundary: from the end of the step before the occurrence (the run's start
for an occurrence at the first step) to the end of its last whole cycle, divided by the number of
cycles. Boundaries cancel the wobble inside a cycle. Travel is horizontal (x, y): a robot that
walks sideways travels too. The same definition serves REST, the viewer and the report.

In the body's frame (`body_frame`), a horizontal displacement is its component along the body's
built +x axis and the one across it (to the body's left, +y as built); its heading
(`heading_deg`) is its angle from the built +x axis in degrees, counter-clockwise positive, in
(−180, 180]. `planar_travel` states whether a set of displacements per cycle (one per replay)
travels.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

TRAVEL_THRESHOLD_M_PER_CYCLE = 1e-4
"""Least distance per cycle of a travelling pattern (0.1 mm per cycle, a fifth of the inchworm's
travelling wave at amplitude 0.2); see `planar_travel`."""


def cycle_displacement_m(
    com_position_m: np.ndarray,
    start_com_m: np.ndarray,
    start_row: int,
    cycles: int,
    period: int,
) -> np.ndarray:
    """(3,) mean centre-of-mass displacement per whole cycle of an occurrence (m).

    Args:
        com_position_m: (n_steps, 3) centre of mass at the end of each step of the run (m).
        start_com_m: (3,) centre of mass when the run started, before its first step (m).
        start_row: row of the occurrence's first step in `com_position_m`.
        cycles: whole cycles of the occurrence (≥ 1).
        period: steps per cycle.
    """
    before = com_position_m[start_row - 1] if start_row > 0 else np.asarray(start_com_m)
    after = com_position_m[start_row + cycles * period - 1]
    return (after - before) / cycles


def horizontal_distance_m(displacement_m: np.ndarray) -> float:
    """Length of the horizontal (x, y) part of a displacement (m)."""
    return float(np.hypot(displacement_m[0], displacement_m[1]))


def body_axis(voxel_position_m: np.ndarray, rest_position_m: np.ndarray) -> np.ndarray:
    """(3,) unit horizontal direction of the body's built +x axis now.

    The plane rotation that best maps the voxels' horizontal positions as built onto the present
    ones (least squares about their centroids, the 2-D Kabsch fit), applied to +x. Unlike the
    principal axis of the voxels it is defined for a body with a square base, and it needs no
    sign convention.

    Args:
        voxel_position_m: (n_voxels, 3) voxel positions now (m).
        rest_position_m: (n_voxels, 3) the same voxels' positions as built, or at reset (m).
    """
    now = voxel_position_m[:, :2] - voxel_position_m[:, :2].mean(axis=0)
    built = rest_position_m[:, :2] - rest_position_m[:, :2].mean(axis=0)
    cross = float(np.sum(built[:, 0] * now[:, 1] - built[:, 1] * now[:, 0]))
    dot = float(np.sum(built * now))
    angle = math.atan2(cross, dot)
    return np.array([math.cos(angle), math.sin(angle), 0.0])


def body_frame(displacement_m: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """(..., 2) horizontal displacement(s) (..., 3) in the body's frame: (along `axis`, across
    it to the left), m. `axis` is a unit horizontal (3,) vector (`body_axis`)."""
    displacement_m = np.asarray(displacement_m, dtype=np.float64)
    along = displacement_m[..., 0] * axis[0] + displacement_m[..., 1] * axis[1]
    across = displacement_m[..., 1] * axis[0] - displacement_m[..., 0] * axis[1]
    return np.stack([along, across], axis=-1)


def heading_deg(body_xy_m: np.ndarray) -> float:
    """Heading of a displacement in the body's frame (`body_frame`): degrees from the built +x
    axis, counter-clockwise positive, in (−180, 180]; NaN for no displacement."""
    along, across = float(body_xy_m[0]), float(body_xy_m[1])
    if along == 0.0 and across == 0.0:
        return math.nan
    heading = math.degrees(math.atan2(across, along))
    return 180.0 if heading == -180.0 else heading


@dataclass(frozen=True)
class PlanarTravel:
    """Whether a pattern travels, from its replays' horizontal displacements per cycle.

    Attributes:
        mean_m: (2,) mean displacement per cycle over the replays, in the body's frame (m).
        distance_m: its magnitude (m per cycle).
        heading_deg: its heading (`heading_deg`), NaN for none.
        spread_m: s.d. over the replays (ddof 1; 0 for one replay) of their projections on the
            mean direction (m per cycle).
        direction_consistent: every replay moved within 90° of the mean direction.
        travels: see `planar_travel`.
    """

    mean_m: np.ndarray
    distance_m: float
    heading_deg: float
    spread_m: float
    direction_consistent: bool
    travels: bool


def planar_travel(
    displacements_m: np.ndarray, threshold_m: float = TRAVEL_THRESHOLD_M_PER_CYCLE
) -> PlanarTravel:
    """Does a pattern travel? From (replays, 2) displacements per cycle in the body's frame.

    The rule: the magnitude of the mean displacement vector over the replays is above
    `threshold_m` (0.1 mm per cycle) and above twice the s.d. of the replays' projections on the
    mean direction, and every replay moved within 90° of that direction (a positive
    projection). The direction is free: a robot that walks sideways or backwards travels too.
    """
    vectors = np.asarray(displacements_m, dtype=np.float64).reshape(-1, 2)
    if len(vectors) == 0:
        raise ValueError("no displacements: pass at least one replay's displacement per cycle")
    mean = vectors.mean(axis=0)
    distance = float(np.hypot(*mean))
    if distance == 0.0 or not math.isfinite(distance):
        return PlanarTravel(mean, distance, math.nan, 0.0, False, False)
    projections = vectors @ (mean / distance)
    spread = float(np.std(projections, ddof=1)) if len(vectors) > 1 else 0.0
    consistent = bool(np.all(projections > 0.0))
    travels = distance > threshold_m and distance > 2.0 * spread and consistent
    return PlanarTravel(mean, distance, heading_deg(mean), spread, consistent, travels)


def net_travel_m(com_position_m: np.ndarray, start_com_m: np.ndarray) -> float:
    """Horizontal distance from the start to the end of a run (m); NaN for a run of no steps."""
    if len(com_position_m) == 0:
        return float("nan")
    return horizontal_distance_m(com_position_m[-1] - np.asarray(start_com_m))


def path_length_m(com_position_m: np.ndarray, start_com_m: np.ndarray) -> float:
    """Horizontal length of the centre of mass's path, step by step, from the start (m): an
    explorer that turns back nets ≈ 0 but still walks its path."""
    points = np.vstack([np.asarray(start_com_m)[None, :], com_position_m])[:, :2]
    return float(np.sum(np.hypot(*np.diff(points, axis=0).T)))
