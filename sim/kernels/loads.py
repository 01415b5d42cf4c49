"""Time-varying boundary loads: the external force and moment of every profiled voxel at the
start of a substep (`sim.loads`); a separate pass, run only for a model with load profiles."""

from __future__ import annotations

import math

from sim.kernels import kernel


@kernel
def profile_factor(model, profile, time_s):
    """factor(t) of one profile: its table, linear between points and held beyond the ends
    (0 without points), plus its sine (`sim.description.LoadProfile`)."""
    first = model.load_profile_first_point[profile]
    last = model.load_profile_first_point[profile + 1] - 1
    points = model.load_profile_points
    table = 0.0
    if last >= first:
        if time_s <= points[first, 0]:
            table = points[first, 1]
        elif time_s >= points[last, 0]:
            table = points[last, 1]
        else:
            # The segment [points[low], points[high]] holding t, by bisection.
            low, high = first, last
            while high - low > 1:
                middle = (low + high) // 2
                if points[middle, 0] <= time_s:
                    low = middle
                else:
                    high = middle
            share = (time_s - points[low, 0]) / (points[high, 0] - points[low, 0])
            table = points[low, 1] + (points[high, 1] - points[low, 1]) * share
    amplitude = model.load_profile_sine[profile, 0]
    if amplitude == 0.0:
        return table
    frequency, phase = model.load_profile_sine[profile, 1], model.load_profile_sine[profile, 2]
    return table + amplitude * math.sin(2.0 * math.pi * frequency * time_s + phase)


@kernel
def apply_load_profiles(model, time_s):
    """Write the external loads at `time_s` into the model's `voxel_external_force` and
    `voxel_external_moment`, which `sim.advance` makes scratch copies for a model with profiles:
    the constant loads plus each profiled share scaled by its profile's factor."""
    force, moment = model.voxel_external_force, model.voxel_external_moment
    entries, constant = model.load_entry, model.load_constant
    for entry in range(entries.shape[0]):
        voxel = entries[entry, 0]
        for axis in range(3):
            force[voxel, axis] = constant[voxel, axis]
            moment[voxel, axis] = constant[voxel, 3 + axis]
    profile, factor = -1, 0.0
    for entry in range(entries.shape[0]):
        voxel = entries[entry, 0]
        if entries[entry, 1] != profile:  # entries come profile after profile
            profile = entries[entry, 1]
            factor = profile_factor(model, profile, time_s)
        share = model.load_entry_share
        for axis in range(3):
            force[voxel, axis] += factor * share[entry, axis]
            moment[voxel, axis] += factor * share[entry, 3 + axis]
