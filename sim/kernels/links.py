"""Forces and moments of the links, each a co-rotational 3-D Euler–Bernoulli frame element.

The link frame starts from the negative voxel's orientation, with the lattice axes cyclically
permuted so that the link's rest direction is +x, and is then turned by the smallest rotation
that puts the positive voxel exactly on +x. In that frame the only translational deformation is
the stretch, and bending shows as the two ends' rotations θ relative to the chord. This is the
geometrically exact large-rotation form (specs/physics.md §1.3) used at every angle: it equals the
small-angle form to first order and needs no mode switch. Transverse forces follow from moment
balance, so a link conserves linear and angular momentum exactly.

`evaluate_links` runs branch-free over the links, reading each link's two voxels straight from
the state (`noalias_kernel`: the loop vectorises, its reads of the voxels become vector
gathers) and the link constants from `LinkTables.parameters`, and writes the rows of
`LinkTables.loads` (`LOAD_ROWS`, K). Loads stay in the link's permuted axes: the voxel stage,
which knows the axis of each of its six link slots, turns them back to world axes as it sums
them. It takes a range of links, so `link_forces_parallel` runs it block by block on all
threads.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import prange

from sim.kernels import (
    PARALLEL_BLOCK,
    VECTOR_WIDTH_BITS,
    kernel,
    noalias_kernel,
    parallel_kernel,
)
from sim.kernels.quaternion import atan_ratio, multiply, rotate, rotation_vector_given, to_matrix
from sim.model import VoxelModel

# Link strain beyond which the state counts as exploded (specs/physics.md §1.3).
STRAIN_LIMIT = 100.0

# Unsigned index constants: numba types uint64 ± an int literal as (signed) int64, and only
# unsigned indices skip its negative-index wrap-around.
ZERO, ONE, TWO = np.uint64(0), np.uint64(1), np.uint64(2)

# Rows of `LinkTables.inputs` (the link's permuted axes: its rest axis first).
INPUT_OFFSET = 0  # 3 rows: x_pos − x_neg (m)
INPUT_ORIENTATION_NEG = 3  # 4 rows: quaternion (w, x, y, z) of the negative voxel
INPUT_ORIENTATION_POS = 7  # 4 rows: quaternion of the positive voxel
INPUT_VELOCITY = 11  # 3 rows: v_pos − v_neg (m/s)
INPUT_SPIN_NEG = 14  # 3 rows: angular velocity of the negative voxel (rad/s)
INPUT_SPIN_POS = 17  # 3 rows: angular velocity of the positive voxel (rad/s)
INPUT_REST_LENGTH = 20  # rest length (m)
INPUT_ROWS = 21

# Whether the link loop reads the voxels straight from the state (vector gathers), or a first
# pass copies them into `LinkTables.inputs`. Measured (bench/bench_kernels_ab.py, docs/
# benchmarks.md): with AVX-512 the gathers pay (1.2-1.4× a step); compiled for AVX2 alone
# (`NUMBA_CPU_NAME=skylake`) they cost 10-15 % at 72 and 1,000 voxels. A compile-time constant:
# the cache key holds the CPU and `VECTOR_WIDTH_BITS`, from which it follows.
STATE_READING_LINKS = VECTOR_WIDTH_BITS == 512

# Rows of `LinkTables.ends`.
END_NEG, END_POS, END_AXIS = 0, 1, 2  # negative voxel, positive voxel, axis (0, 1, 2)
END_ROWS = 3

# Rows of `link_parameters`, the link constants packed as one table (world-independent).
PARAMETER_AXIAL_STIFFNESS = 0  # E·A (N)
PARAMETER_AXIAL_DAMPING = 1  # N·s/m
PARAMETER_BENDING_STIFFNESS = 2  # N·m/rad
PARAMETER_BENDING_DAMPING = 3  # N·m·s
PARAMETER_TORSION_STIFFNESS = 4  # N·m/rad
PARAMETER_TORSION_DAMPING = 5  # N·m·s
PARAMETER_ROWS = 6

# Rows of `link_loads` (the link's permuted axes).
LOAD_FORCE_NEG = 0  # 3 rows: force on the negative voxel (N); the positive one gets −it
LOAD_MOMENT_NEG = 3  # 3 rows: moment on the negative voxel (N·m)
LOAD_MOMENT_POS = 6  # 3 rows: moment on the positive voxel (N·m)
LOAD_STRAIN = 9  # (length − rest length) / rest length
LOAD_ROWS = 10


# The link tables have a multiple of this many columns, so that the vectorised loop of
# `evaluate_links` (8 links per 512-bit step, 4 per 256-bit one) runs no scalar remainder,
# which takes 5-10 times as long a link (a fifth of the link time of a 72-voxel robot).
LINK_PADDING = 8


class LinkTables(NamedTuple):
    """The link kernel's tables, built from a model once per `advance` call. k links, K
    columns (`padded_link_count`): column j < k is link j, the columns after repeat link k − 1
    (their loads are never read).

    Attributes:
        ends (`END_ROWS`, K) int: each column's voxels and axis, one contiguous row each.
        parameters (`PARAMETER_ROWS`, K): the link constants, one contiguous row each.
        loads (`LOAD_ROWS`, K): the output of `evaluate_links`.
        inputs (`INPUT_ROWS`, K): scratch of `gather_link_inputs` (no columns where
            `STATE_READING_LINKS`).
    """

    ends: np.ndarray
    parameters: np.ndarray
    loads: np.ndarray
    inputs: np.ndarray


def padded_link_count(links: int) -> int:
    """The columns of the link tables: `links` rounded up to a whole number of `LINK_PADDING`."""
    return -(-links // LINK_PADDING) * LINK_PADDING


def link_tables(model: VoxelModel) -> LinkTables:
    """New tables for `link_forces` on `model`."""
    k, columns = model.link_count, padded_link_count(model.link_count)
    link_of_column = np.minimum(np.arange(columns), k - 1)
    ends = np.empty((END_ROWS, columns), dtype=np.int64)
    ends[END_NEG] = model.link_voxel_neg[link_of_column]
    ends[END_POS] = model.link_voxel_pos[link_of_column]
    ends[END_AXIS] = model.link_axis[link_of_column]
    parameters = np.empty((PARAMETER_ROWS, columns))
    parameters[PARAMETER_AXIAL_STIFFNESS] = (model.link_youngs_modulus * model.link_area)[
        link_of_column
    ]
    parameters[PARAMETER_AXIAL_DAMPING] = model.link_axial_damping[link_of_column]
    parameters[PARAMETER_BENDING_STIFFNESS] = model.link_bending_stiffness[link_of_column]
    parameters[PARAMETER_BENDING_DAMPING] = model.link_bending_damping[link_of_column]
    parameters[PARAMETER_TORSION_STIFFNESS] = model.link_torsion_stiffness[link_of_column]
    parameters[PARAMETER_TORSION_DAMPING] = model.link_torsion_damping[link_of_column]
    inputs = np.zeros((INPUT_ROWS, 0 if STATE_READING_LINKS else columns))
    return LinkTables(ends, parameters, np.zeros((LOAD_ROWS, columns)), inputs)


@kernel
def gather_link_inputs(model, state, tables, start, stop):
    """Fill columns start..stop of `tables.inputs` (`INPUT_ROWS`, K) from the voxels at the
    two ends of those columns' links, in each link's permuted axes (where not
    `STATE_READING_LINKS`)."""
    ends, inputs = tables.ends, tables.inputs
    half_size = 0.5 * model.voxel_size_m
    x, q = state.voxel_position, state.voxel_orientation
    mom, ang = state.voxel_linear_momentum, state.voxel_angular_momentum
    for link in range(np.uint64(start), np.uint64(stop)):
        n = np.uint64(ends[END_NEG, link])
        p = np.uint64(ends[END_POS, link])
        mn, mp = model.voxel_inverse_mass[n], model.voxel_inverse_mass[p]
        jn, jp = model.voxel_inverse_inertia[n], model.voxel_inverse_inertia[p]
        i0 = np.uint64(ends[END_AXIS, link])
        i1 = i0 + ONE if i0 < TWO else ZERO
        i2 = i0 - ONE if i0 > ZERO else TWO
        j0, j1, j2 = i0 + ONE, i1 + ONE, i2 + ONE
        inputs[INPUT_OFFSET, link] = x[p, i0] - x[n, i0]
        inputs[INPUT_OFFSET + 1, link] = x[p, i1] - x[n, i1]
        inputs[INPUT_OFFSET + 2, link] = x[p, i2] - x[n, i2]
        inputs[INPUT_ORIENTATION_NEG, link] = q[n, ZERO]
        inputs[INPUT_ORIENTATION_NEG + 1, link] = q[n, j0]
        inputs[INPUT_ORIENTATION_NEG + 2, link] = q[n, j1]
        inputs[INPUT_ORIENTATION_NEG + 3, link] = q[n, j2]
        inputs[INPUT_ORIENTATION_POS, link] = q[p, ZERO]
        inputs[INPUT_ORIENTATION_POS + 1, link] = q[p, j0]
        inputs[INPUT_ORIENTATION_POS + 2, link] = q[p, j1]
        inputs[INPUT_ORIENTATION_POS + 3, link] = q[p, j2]
        inputs[INPUT_VELOCITY, link] = mom[p, i0] * mp - mom[n, i0] * mn
        inputs[INPUT_VELOCITY + 1, link] = mom[p, i1] * mp - mom[n, i1] * mn
        inputs[INPUT_VELOCITY + 2, link] = mom[p, i2] * mp - mom[n, i2] * mn
        inputs[INPUT_SPIN_NEG, link] = ang[n, i0] * jn
        inputs[INPUT_SPIN_NEG + 1, link] = ang[n, i1] * jn
        inputs[INPUT_SPIN_NEG + 2, link] = ang[n, i2] * jn
        inputs[INPUT_SPIN_POS, link] = ang[p, i0] * jp
        inputs[INPUT_SPIN_POS + 1, link] = ang[p, i1] * jp
        inputs[INPUT_SPIN_POS + 2, link] = ang[p, i2] * jp
        inputs[INPUT_REST_LENGTH, link] = half_size * (
            state.voxel_rest_scale[n] + state.voxel_rest_scale[p]
        )


@noalias_kernel
def evaluate_links(model, state, tables, start, stop):
    """Write the loads of the links in columns start..stop of `tables` (`LinkTables`) into
    `tables.loads`; return how many of them exploded. Where `STATE_READING_LINKS`, the links'
    voxels are read from the state; elsewhere from `tables.inputs`, which `gather_link_inputs`
    filled.

    Branch-free, so that it vectorises: `tables.loads`, the only array written, must overlap no
    other argument (`noalias_kernel`). Unsigned indices spare numba's negative-index
    wrap-around.
    """
    ends, parameters, loads, inputs = tables.ends, tables.parameters, tables.loads, tables.inputs
    a = model.voxel_size_m
    x, q = state.voxel_position, state.voxel_orientation
    mom, ang = state.voxel_linear_momentum, state.voxel_angular_momentum
    exploded = 0
    for link in range(np.uint64(start), np.uint64(stop)):
        if STATE_READING_LINKS:  # a compile-time constant: numba drops the other branch
            n = np.uint64(ends[END_NEG, link])
            p = np.uint64(ends[END_POS, link])
            mn, mp = model.voxel_inverse_mass[n], model.voxel_inverse_mass[p]
            jn, jp = model.voxel_inverse_inertia[n], model.voxel_inverse_inertia[p]
            # World axes of the link's permuted axes (a cyclic shift of x, y, z), and the same
            # in the quaternion's (w, x, y, z) rows.
            i0 = np.uint64(ends[END_AXIS, link])
            i1 = i0 + ONE if i0 < TWO else ZERO
            i2 = i0 - ONE if i0 > ZERO else TWO
            j0, j1, j2 = i0 + ONE, i1 + ONE, i2 + ONE
            rx = x[p, i0] - x[n, i0]
            ry = x[p, i1] - x[n, i1]
            rz = x[p, i2] - x[n, i2]
            nw, nx, ny, nz = q[n, ZERO], q[n, j0], q[n, j1], q[n, j2]
            pw, px, py, pz = q[p, ZERO], q[p, j0], q[p, j1], q[p, j2]
        else:
            rx = inputs[INPUT_OFFSET, link]
            ry = inputs[INPUT_OFFSET + 1, link]
            rz = inputs[INPUT_OFFSET + 2, link]
            nw = inputs[INPUT_ORIENTATION_NEG, link]
            nx = inputs[INPUT_ORIENTATION_NEG + 1, link]
            ny = inputs[INPUT_ORIENTATION_NEG + 2, link]
            nz = inputs[INPUT_ORIENTATION_NEG + 3, link]
            pw = inputs[INPUT_ORIENTATION_POS, link]
            px = inputs[INPUT_ORIENTATION_POS + 1, link]
            py = inputs[INPUT_ORIENTATION_POS + 2, link]
            pz = inputs[INPUT_ORIENTATION_POS + 3, link]

        # Positive voxel's centre seen from the negative voxel's frame. Its length is |r| (a
        # rotation keeps lengths): the square root need not wait for the rotation.
        ux, uy, uz = rotate(nw, -nx, -ny, -nz, rx, ry, rz)
        length = math.sqrt(rx * rx + ry * ry + rz * rz)
        # (Each input is read where it is first needed, which keeps the loop's registers free.)
        if STATE_READING_LINKS:
            rest_length = 0.5 * a * (state.voxel_rest_scale[n] + state.voxel_rest_scale[p])
        else:
            rest_length = inputs[INPUT_REST_LENGTH, link]

        # The smallest rotation e_x → u is the quaternion c = (|u| + u_x, 0, −u_z, u_y) / √D,
        # D = 2|u|(|u| + u_x) the squared norm of its numerator. The link frame is kept as
        # the unnormalised n ⊗ √D·c, so that its products need not wait for √D; the rotation
        # vectors and the matrix take the norm out (`rotation_vector_given`, `to_matrix`).
        # The negative voxel's rotation relative to the chord is minus the chord's rotation
        # vector; its factor 1 / (√D + |u| + u_x) and the positive voxel's 1 / (√D + |w|)
        # come from one division, and 1 / length, 1 / rest length, 1 / D from another: the
        # divider (shared with the square roots) and the loop's longest dependency chain
        # bound this loop.
        along = length + ux
        root = math.sqrt(2.0 * length * along)
        inverse_lengths = 1.0 / (length * rest_length * along)
        inverse_product = inverse_lengths * along  # 1 / (length · rest length)
        inverse_length = rest_length * inverse_product
        strain = length * length * inverse_product - 1.0
        # Exploded: overstretched, folded back on itself (root 0) or non-finite (NaN fails both).
        exploded += 0 if abs(strain) < STRAIN_LIMIT and root > 0.0 else 1

        # n ⊗ (|u| + u_x, 0, −u_z, u_y) written out (multiplying the zero would cost four
        # multiply-adds), then the positive voxel relative to it.
        lw = nw * along + ny * uz - nz * uy
        lx = nx * along + ny * uy + nz * uz
        ly = ny * along - nw * uz - nx * uy
        lz = nz * along + nw * uy - nx * uz
        rel_w, rel_x, rel_y, rel_z = multiply(lw, -lx, -ly, -lz, pw, px, py, pz)
        sign = -1.0 if rel_w < 0.0 else 1.0
        chord_sum = root + along
        relative_sum = root + sign * rel_w
        inverse_sums = 1.0 / (chord_sum * relative_sum)
        theta_p_x, theta_p_y, theta_p_z = rotation_vector_given(
            rel_x, rel_y, rel_z, sign * inverse_sums * chord_sum
        )
        quarter = inverse_sums * relative_sum  # 1 / (√D + |u| + u_x)
        # `rotation_vector_given` of the chord's (0, −u_z, u_y), written without the zero.
        chord_factor = 4.0 * atan_ratio((uy * uy + uz * uz) * quarter * quarter) * quarter
        theta_n_y = uz * chord_factor
        theta_n_z = -uy * chord_factor

        # Deformation rates in the link frame (its matrix transposed).
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = to_matrix(
            lw, lx, ly, lz, 0.5 * inverse_lengths * rest_length
        )
        if STATE_READING_LINKS:
            dvx = mom[p, i0] * mp - mom[n, i0] * mn
            dvy = mom[p, i1] * mp - mom[n, i1] * mn
            dvz = mom[p, i2] * mp - mom[n, i2] * mn
        else:
            dvx = inputs[INPUT_VELOCITY, link]
            dvy = inputs[INPUT_VELOCITY + 1, link]
            dvz = inputs[INPUT_VELOCITY + 2, link]
        vx = r00 * dvx + r10 * dvy + r20 * dvz
        vy = r01 * dvx + r11 * dvy + r21 * dvz
        vz = r02 * dvx + r12 * dvy + r22 * dvz
        # Only the twist rate needs the spins' x components, and only as a difference.
        if STATE_READING_LINKS:
            wnx0, wny0, wnz0 = ang[n, i0] * jn, ang[n, i1] * jn, ang[n, i2] * jn
            wpx0, wpy0, wpz0 = ang[p, i0] * jp, ang[p, i1] * jp, ang[p, i2] * jp
        else:
            wnx0 = inputs[INPUT_SPIN_NEG, link]
            wny0 = inputs[INPUT_SPIN_NEG + 1, link]
            wnz0 = inputs[INPUT_SPIN_NEG + 2, link]
            wpx0 = inputs[INPUT_SPIN_POS, link]
            wpy0 = inputs[INPUT_SPIN_POS + 1, link]
            wpz0 = inputs[INPUT_SPIN_POS + 2, link]
        twist_rate = r00 * (wpx0 - wnx0) + r10 * (wpy0 - wny0) + r20 * (wpz0 - wnz0)
        wny = r01 * wnx0 + r11 * wny0 + r21 * wnz0
        wnz = r02 * wnx0 + r12 * wny0 + r22 * wnz0
        wpy = r01 * wpx0 + r11 * wpy0 + r21 * wpz0
        wpz = r02 * wpx0 + r12 * wpy0 + r22 * wpz0
        # The chord turns at e_x × v / length; end rotation rates are relative to it.
        chord_y, chord_z = -vz * inverse_length, vy * inverse_length
        rate_n_y, rate_n_z = wny - chord_y, wnz - chord_z
        rate_p_y, rate_p_z = wpy - chord_y, wpz - chord_z

        bend = parameters[PARAMETER_BENDING_STIFFNESS, link]
        bend_damp = parameters[PARAMETER_BENDING_DAMPING, link]
        axial = parameters[PARAMETER_AXIAL_STIFFNESS, link] * strain
        axial += parameters[PARAMETER_AXIAL_DAMPING, link] * vx
        twist = parameters[PARAMETER_TORSION_STIFFNESS, link] * theta_p_x
        twist += parameters[PARAMETER_TORSION_DAMPING, link] * twist_rate
        m_n_y = -bend * (2.0 * theta_n_y + theta_p_y) - bend_damp * (2.0 * rate_n_y + rate_p_y)
        m_p_y = -bend * (theta_n_y + 2.0 * theta_p_y) - bend_damp * (rate_n_y + 2.0 * rate_p_y)
        m_n_z = -bend * (2.0 * theta_n_z + theta_p_z) - bend_damp * (2.0 * rate_n_z + rate_p_z)
        m_p_z = -bend * (theta_n_z + 2.0 * theta_p_z) - bend_damp * (rate_n_z + 2.0 * rate_p_z)
        shear_y = (m_n_z + m_p_z) * inverse_length
        shear_z = -(m_n_y + m_p_y) * inverse_length

        # Back to the permuted world axes. The positive end's moment follows from the balance
        # of moments about the negative voxel, M_pos = r × F − M_neg (cheaper than rotating it).
        fx = r00 * axial + r01 * shear_y + r02 * shear_z
        fy = r10 * axial + r11 * shear_y + r12 * shear_z
        fz = r20 * axial + r21 * shear_y + r22 * shear_z
        mx = r00 * twist + r01 * m_n_y + r02 * m_n_z
        my = r10 * twist + r11 * m_n_y + r12 * m_n_z
        mz = r20 * twist + r21 * m_n_y + r22 * m_n_z
        loads[LOAD_FORCE_NEG, link] = fx
        loads[LOAD_FORCE_NEG + 1, link] = fy
        loads[LOAD_FORCE_NEG + 2, link] = fz
        loads[LOAD_MOMENT_NEG, link] = mx
        loads[LOAD_MOMENT_NEG + 1, link] = my
        loads[LOAD_MOMENT_NEG + 2, link] = mz
        loads[LOAD_MOMENT_POS, link] = ry * fz - rz * fy - mx
        loads[LOAD_MOMENT_POS + 1, link] = rz * fx - rx * fz - my
        loads[LOAD_MOMENT_POS + 2, link] = rx * fy - ry * fx - mz
        loads[LOAD_STRAIN, link] = strain
    return exploded


@kernel
def link_forces(model, state, tables):
    """All links, on `tables` (`LinkTables`); return how many exploded."""
    columns = tables.loads.shape[1]
    if not STATE_READING_LINKS:
        gather_link_inputs(model, state, tables, 0, columns)
    return evaluate_links(model, state, tables, 0, columns)


@parallel_kernel
def link_forces_parallel(model, state, tables):
    """All links on all numba threads, a block of `PARALLEL_BLOCK` links at a time (one
    parallel region a step for the links). Every link writes only its own column:
    deterministic."""
    columns = tables.loads.shape[1]
    exploded = 0
    for block in prange((columns + PARALLEL_BLOCK - 1) // PARALLEL_BLOCK):
        start = block * PARALLEL_BLOCK
        stop = min(start + PARALLEL_BLOCK, columns)
        if not STATE_READING_LINKS:
            gather_link_inputs(model, state, tables, start, stop)
        exploded += evaluate_links(model, state, tables, start, stop)
    return exploded
