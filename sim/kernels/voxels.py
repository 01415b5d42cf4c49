"""Per-voxel stage: gather link loads, add gravity, drag, floor contact and Coulomb friction,
then integrate one semi-implicit (symplectic) Euler step (specs/physics.md §1.4, §1.5, §1.8)."""

from __future__ import annotations

import math

from numba import prange

from sim.kernels import kernel, parallel_variant
from sim.kernels.quaternion import from_rotation_vector, multiply

FIX_X, FIX_Y, FIX_Z, FIX_ROTATION = 0x01, 0x02, 0x04, 0x38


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


def _integrate_voxels(model, state, buffers, dt):
    """Sum the loads on every voxel and advance its momenta, position and orientation by `dt`."""
    a = model.voxel_size_m
    mom, ang = state.voxel_linear_momentum, state.voxel_angular_momentum
    x, q = state.voxel_position, state.voxel_orientation
    force_neg, moment_neg = buffers.link_force_neg, buffers.link_moment_neg
    moment_pos = buffers.link_moment_pos
    for i in prange(model.voxel_mass.shape[0]):
        mass = model.voxel_mass[i]
        inverse_mass = model.voxel_inverse_mass[i]
        inverse_inertia = model.voxel_inverse_inertia[i]
        fx = model.voxel_external_force[i, 0]
        fy = model.voxel_external_force[i, 1]
        fz = model.voxel_external_force[i, 2]
        mx = model.voxel_external_moment[i, 0]
        my = model.voxel_external_moment[i, 1]
        mz = model.voxel_external_moment[i, 2]
        for slot in range(6):
            link = model.voxel_link[i, slot]
            if link < 0:
                continue
            if slot % 2 == 1:  # this voxel is the link's negative end
                fx += force_neg[link, 0]
                fy += force_neg[link, 1]
                fz += force_neg[link, 2]
                mx += moment_neg[link, 0]
                my += moment_neg[link, 1]
                mz += moment_neg[link, 2]
            else:
                fx -= force_neg[link, 0]
                fy -= force_neg[link, 1]
                fz -= force_neg[link, 2]
                mx += moment_pos[link, 0]
                my += moment_pos[link, 1]
                mz += moment_pos[link, 2]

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
            # Any fixed rotation holds the orientation (partial rotational fixing is not modelled).
            ang[i, 0] = 0.0
            ang[i, 1] = 0.0
            ang[i, 2] = 0.0
            continue
        turn = inverse_inertia * dt
        step_w, step_x, step_y, step_z = from_rotation_vector(
            ang[i, 0] * turn, ang[i, 1] * turn, ang[i, 2] * turn
        )
        w, qx, qy, qz = multiply(step_w, step_x, step_y, step_z, q[i, 0], q[i, 1], q[i, 2], q[i, 3])
        norm = 1.0 / math.sqrt(w * w + qx * qx + qy * qy + qz * qz)
        q[i, 0] = w * norm
        q[i, 1] = qx * norm
        q[i, 2] = qy * norm
        q[i, 3] = qz * norm


integrate_voxels = kernel(_integrate_voxels)
integrate_voxels_parallel = parallel_variant(_integrate_voxels)
