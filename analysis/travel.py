"""Travel of the centre of mass: THE one definition of displacement per cycle, and the body axis.

A pattern's travel per cycle during a run is measured over each occurrence's whole cycles, from
cycle boundary to cycle boundary: from the end of the step before the occurrence (the run's start
for an occurrence at the first step) to the end of its last whole cycle, divided by the number of
cycles. Boundaries cancel the wobble inside a cycle. Travel is horizontal (x, y): a robot that
walks sideways travels too. The same definition serves REST, the viewer and the report.
"""

from __future__ import annotations

import numpy as np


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


def body_axis(voxel_position_m: np.ndarray, rest_x_m: np.ndarray) -> np.ndarray:
    """(3,) unit horizontal principal axis of the voxels, pointing along the robot's built +x.

    `rest_x_m` are the voxels' x positions at rest (as built), used only for the sign.
    """
    horizontal = voxel_position_m[:, :2] - voxel_position_m[:, :2].mean(axis=0)
    _, _, directions = np.linalg.svd(horizontal, full_matrices=False)
    axis = directions[0]
    if np.dot(horizontal @ axis, rest_x_m - rest_x_m.mean()) < 0:
        axis = -axis
    return np.array([axis[0], axis[1], 0.0])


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
