"""Time-varying boundary loads (`LoadProfile`) as the model arrays the kernels read.

A boundary condition with a load profile does not add its force and moment to the model's
constant `voxel_external_force` / `voxel_external_moment`; each of its voxels gets an entry
(voxel, profile, force and moment share) instead, and `sim.kernels.loads.apply_load_profiles`
writes constant + Σ factor(t)·share into scratch copies of the two arrays at the start of every
substep (`sim.advance`), only for a model whose `loads_time_varying` is set. The arrays are
plain fields of `VoxelModel` (numba's parallel regions take no nested tuples).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from sim.description import LoadProfile


class LoadProfileArrays(NamedTuple):
    """The `VoxelModel` fields of its load profiles. n voxels, p profiles, q points, e entries.

    Attributes:
        load_profile_first_point (p + 1,) int: profile j's table points are
            first[j] .. first[j + 1] − 1.
        load_profile_points (q, 2): (time s, factor) of the points, profile after profile.
        load_profile_sine (p, 3): amplitude, frequency (Hz) and phase (rad) of each sine.
        load_entry (e, 2) int: (voxel, profile) of each profiled voxel, profile after profile.
        load_entry_share (e, 6): the voxel's share of its condition's force (N) and moment
            (N·m), world axes.
        load_constant (n, 6): the constant force (N) and moment (N·m) of every voxel (what
            `voxel_external_force` and `voxel_external_moment` hold).
    """

    load_profile_first_point: np.ndarray
    load_profile_points: np.ndarray
    load_profile_sine: np.ndarray
    load_entry: np.ndarray
    load_entry_share: np.ndarray
    load_constant: np.ndarray


class ProfiledLoad(NamedTuple):
    """One boundary condition's profiled load: its voxels and its whole force and moment."""

    voxels: np.ndarray
    profile: LoadProfile
    force_n: Sequence[float]
    moment_nm: Sequence[float]


def load_profile_arrays(
    loads: Sequence[ProfiledLoad], constant_force: np.ndarray, constant_moment: np.ndarray
) -> LoadProfileArrays:
    """The arrays of `loads`, each spread evenly over its voxels as a constant load is."""
    first = [0]
    points: list[tuple[float, float]] = []
    sines = []
    entries, shares = [], []
    for index, load in enumerate(loads):
        profile = load.profile
        points.extend(zip(profile.time_s, profile.factor, strict=True))
        first.append(len(points))
        sines.append((profile.sine_amplitude, profile.sine_frequency_hz, profile.sine_phase_rad))
        count = load.voxels.size
        entries.append(np.column_stack((load.voxels, np.full(count, index))))
        share = np.concatenate((load.force_n, load.moment_nm)).astype(np.float64) / count
        shares.append(np.tile(share, (count, 1)))
    return LoadProfileArrays(
        load_profile_first_point=np.array(first, dtype=np.int64),
        load_profile_points=np.array(points, dtype=np.float64).reshape(len(points), 2),
        load_profile_sine=np.array(sines, dtype=np.float64).reshape(len(loads), 3),
        load_entry=np.concatenate(entries).astype(np.int64)
        if entries
        else np.zeros((0, 2), np.int64),
        load_entry_share=np.concatenate(shares) if shares else np.zeros((0, 6)),
        load_constant=np.ascontiguousarray(np.hstack((constant_force, constant_moment))),
    )
