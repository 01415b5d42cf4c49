"""Per-voxel stage: gather link loads, add gravity, drag, floor contact and Coulomb friction,
then integrate one semi-implicit (symplectic) Euler step (specs/physics.md §1.4, §1.5, §1.8):
momenta and positions in `integrate_voxels`, orientations in the vectorised `turn_voxels`;
`advance_voxels` runs both, `advance_voxels_parallel` block by block on all threads."""

from __future__ import annotations

import math

import numpy as np
from numba import prange

from sim.kernels import PARALLEL_BLOCK, kernel, parallel_kernel
from sim.kernels.links import LOAD_FORCE_NEG, LOAD_MOMENT_NEG, LOAD_MOMENT_POS
from sim.kernels.quaternion import MAX_SERIES_ANGLE_RAD, from_small_rotation_vector, multiply

FIX_X, FIX_Y, FIX_Z, FIX_RX, FIX_ROTATION = 0x01, 0x02, 0x04, 0x08, 0x38

# Unsigned index constants (numba types uint64 ± an int literal as signed int64); unsigned loop
# indices spare its negative-index wrap-around and keep the flat accesses affine, so the turn
# pass vectorises.
ONE, TWO, THREE, FOUR = np.uint64(1), np.uint64(2), np.uint64(3), np.uint64(4)


@kernel
def coulomb_friction(px, py, fx, fy, normal_force, static_mu, kinetic_mu, stuck, dt):
    """Horizontal momentum after one step of floor friction, and whether the voxel is stuck.

    Static: the voxel holds unless the horizontal force exceeds μ_s·N. Kinetic: an impulse of
    μ_k·N·dt opposes the end-of-step sliding direction (the implicit form, which never reverses
    the motion); when it can bring the voxel to rest within the step the voxel stops, and sticks
    again if μ_s·N can hold the applied force.

    Returns:
        (new px, new py, stuck) with momenta in kg·m/s.
    """
    applied = math.sqrt(fx * fx + fy * fy)
    holding = static_mu * normal_force
    if stuck and applied <= holding:
        return 0.0, 0.0, True
    free_x = px + fx * dt
    free_y = py + fy * dt
    free = math.sqrt(free_x * free_x + free_y * free_y)
    sliding = kinetic_mu * normal_force * dt
    if free <= sliding:
        return 0.0, 0.0, applied <= holding
    keep = 1.0 - sliding / free
    return free_x * keep, free_y * keep, False


@kernel
def to_world_axes(axis, loads, row, link):
    """Rows row..row+2 of a link's loads (its permuted axes, rest axis first) in world axes."""
    first, second, third = loads[row, link], loads[row + 1, link], loads[row + 2, link]
    if axis == 0:
        return first, second, third
    if axis == 1:
        return third, first, second
    return second, third, first


@kernel
def add_end_loads(fx, fy, fz, mx, my, mz, loads, link, axis, negative_end):
    """The force and moment sums (N, N·m, world axes) plus what `link` puts on one of its end
    voxels; unchanged for no link (−1)."""
    if link < 0:
        return fx, fy, fz, mx, my, mz
    dfx, dfy, dfz = to_world_axes(axis, loads, LOAD_FORCE_NEG, link)
    if negative_end:
        dmx, dmy, dmz = to_world_axes(axis, loads, LOAD_MOMENT_NEG, link)
        return fx + dfx, fy + dfy, fz + dfz, mx + dmx, my + dmy, mz + dmz
    dmx, dmy, dmz = to_world_axes(axis, loads, LOAD_MOMENT_POS, link)
    return fx - dfx, fy - dfy, fz - dfz, mx + dmx, my + dmy, mz + dmz


@kernel
def integrate_voxels(model, state, loads, dt, start, stop, contact_force=None):
    """Sum the loads on voxels start..stop and advance their momenta and positions by `dt`
    (the orientations follow in `turn_voxels`). `contact_force` (n, 3) N: the self-collision
    forces of this substep (`sim.kernels.collision`), or None (omitted) for a model without
    self-collision, whose kernel then has no trace of it (numba prunes the branch)."""
    a = model.voxel_size_m
    mom, ang = state.voxel_linear_momentum, state.voxel_angular_momentum
    x = state.voxel_position
    for i in range(start, stop):
        mass = model.voxel_mass[i]
        inverse_mass = model.voxel_inverse_mass[i]
        inverse_inertia = model.voxel_inverse_inertia[i]
        fx = model.voxel_external_force[i, 0]
        fy = model.voxel_external_force[i, 1]
        fz = model.voxel_external_force[i, 2]
        mx = model.voxel_external_moment[i, 0]
        my = model.voxel_external_moment[i, 1]
        mz = model.voxel_external_moment[i, 2]
        if contact_force is not None:
            # A contact force is a force like the others: it must take part in the friction
            # test below (as an impulse added beforehand it could never break static friction).
            fx += contact_force[i, 0]
            fy += contact_force[i, 1]
            fz += contact_force[i, 2]
        # Slots (−x, +x, −y, +y, −z, +z): the voxel is the positive end of the first link of each
        # pair and the negative end of the second. Written out so that every axis is a constant.
        slots = model.voxel_link[i]
        fx, fy, fz, mx, my, mz = add_end_loads(fx, fy, fz, mx, my, mz, loads, slots[0], 0, False)
        fx, fy, fz, mx, my, mz = add_end_loads(fx, fy, fz, mx, my, mz, loads, slots[1], 0, True)
        fx, fy, fz, mx, my, mz = add_end_loads(fx, fy, fz, mx, my, mz, loads, slots[2], 1, False)
        fx, fy, fz, mx, my, mz = add_end_loads(fx, fy, fz, mx, my, mz, loads, slots[3], 1, True)
        fx, fy, fz, mx, my, mz = add_end_loads(fx, fy, fz, mx, my, mz, loads, slots[4], 2, False)
        fx, fy, fz, mx, my, mz = add_end_loads(fx, fy, fz, mx, my, mz, loads, slots[5], 2, True)

        drag = model.voxel_global_damping[i] * inverse_mass
        fx -= drag * mom[i, 0]
        fy -= drag * mom[i, 1]
        fz -= drag * mom[i, 2] + mass * model.gravity_m_s2
        spin_drag = model.voxel_global_rotational_damping[i] * inverse_inertia
        mx -= spin_drag * ang[i, 0]
        my -= spin_drag * ang[i, 1]
        mz -= spin_drag * ang[i, 2]

        penetration = 0.5 * a * state.voxel_rest_scale[i] - (x[i, 2] + 0.5 * a)
        if model.floor_enabled and penetration > 0.0:
            normal_force = model.voxel_floor_stiffness[i] * penetration
            normal_force -= model.voxel_collision_damping[i] * mom[i, 2] * inverse_mass
            normal_force = max(normal_force, 0.0)
            fz += normal_force
            new_px, new_py, stuck = coulomb_friction(
                mom[i, 0],
                mom[i, 1],
                fx,
                fy,
                normal_force,
                model.voxel_static_friction[i],
                model.voxel_kinetic_friction[i],
                state.voxel_static_friction[i],
                dt,
            )
            state.voxel_static_friction[i] = stuck
        else:
            state.voxel_static_friction[i] = False
            new_px, new_py = mom[i, 0] + fx * dt, mom[i, 1] + fy * dt
        mom[i, 0] = new_px
        mom[i, 1] = new_py
        mom[i, 2] += fz * dt
        ang[i, 0] += mx * dt
        ang[i, 1] += my * dt
        ang[i, 2] += mz * dt

        fixed = model.voxel_fixed_dof[i]
        for axis in range(3):
            if fixed & (FIX_X << axis):
                mom[i, axis] = 0.0
                x[i, axis] = (
                    model.voxel_initial_position[i, axis]
                    + model.voxel_prescribed_displacement[i, axis]
                )
            else:
                x[i, axis] += mom[i, axis] * inverse_mass * dt
        if fixed & FIX_ROTATION:
            # A fixed rotation has no angular velocity about its world axis, so `turn_voxels`
            # turns the voxel about the free axes only; all three fixed hold the orientation the
            # voxel started with (`initial_state`: the prescribed rotation). docs/physics.md.
            for axis in range(3):
                if fixed & (FIX_RX << axis):
                    ang[i, axis] = 0.0


@kernel
def turn_voxels(voxel_inverse_inertia, angular_momentum, orientation, dt, start, stop):
    """Advance the orientations of voxels start..stop by their angular velocities over `dt`;
    return how many turned further than `MAX_SERIES_ANGLE_RAD` in the step (an exploded state).

    A separate pass from `integrate_voxels` because it is branch-free and vectorises. It takes
    the state's momentum (n, 3) and orientation (n, 4) as flat C-order views (3n,) and (4n,):
    with the row lengths known at compile time the compiler sees that voxels do not overlap.
    """
    ang, q = angular_momentum, orientation
    too_fast = 0
    for i in range(np.uint64(start), np.uint64(stop)):
        turn = voxel_inverse_inertia[i] * dt
        a, b = THREE * i, FOUR * i  # first entries of voxel i in the flat views
        rx, ry, rz = ang[a] * turn, ang[a + ONE] * turn, ang[a + TWO] * turn
        too_fast += 0 if rx * rx + ry * ry + rz * rz <= MAX_SERIES_ANGLE_RAD**2 else 1
        step_w, step_x, step_y, step_z = from_small_rotation_vector(rx, ry, rz)
        w, qx, qy, qz = multiply(
            step_w, step_x, step_y, step_z, q[b], q[b + ONE], q[b + TWO], q[b + THREE]
        )
        norm = 1.0 / math.sqrt(w * w + qx * qx + qy * qy + qz * qz)
        q[b] = w * norm
        q[b + ONE] = qx * norm
        q[b + TWO] = qy * norm
        q[b + THREE] = qz * norm
    return too_fast


@kernel
def advance_voxels(
    model, state, loads, flat_angular_momentum, flat_orientation, dt, contact_force=None
):
    """Both per-voxel passes over all voxels; return how many voxels turned too fast.
    `contact_force`: see `integrate_voxels`."""
    voxels = model.voxel_mass.shape[0]
    integrate_voxels(model, state, loads, dt, 0, voxels, contact_force)
    inverse_inertia = model.voxel_inverse_inertia
    return turn_voxels(inverse_inertia, flat_angular_momentum, flat_orientation, dt, 0, voxels)


@parallel_kernel
def advance_voxels_parallel(
    model, state, loads, flat_angular_momentum, flat_orientation, dt, contact_force=None
):
    """Both per-voxel passes on all numba threads, a block of `PARALLEL_BLOCK` voxels at a time
    (one parallel region per step; every voxel writes only its own rows: deterministic).
    `contact_force`: see `integrate_voxels`."""
    voxels = model.voxel_mass.shape[0]
    inverse_inertia = model.voxel_inverse_inertia
    too_fast = 0
    for block in prange((voxels + PARALLEL_BLOCK - 1) // PARALLEL_BLOCK):
        start = block * PARALLEL_BLOCK
        stop = min(start + PARALLEL_BLOCK, voxels)
        integrate_voxels(model, state, loads, dt, start, stop, contact_force)
        too_fast += turn_voxels(
            inverse_inertia, flat_angular_momentum, flat_orientation, dt, start, stop
        )
    return too_fast
