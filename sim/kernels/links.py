"""Forces and moments of the links, each a co-rotational 3-D Euler–Bernoulli frame element.

The link frame starts from the negative voxel's orientation, with the lattice axes cyclically
permuted so that the link's rest direction is +x, and is then turned by the smallest rotation
that puts the positive voxel exactly on +x. In that frame the only translational deformation is
the stretch, and bending shows as the two ends' rotations θ relative to the chord. This is the
geometrically exact large-rotation form (specs/physics.md §1.3) used at every angle: it equals the
small-angle form to first order and needs no mode switch. Transverse forces follow from moment
balance, so a link conserves linear and angular momentum exactly.
"""

from __future__ import annotations

import math

from numba import prange

from sim.kernels import kernel, parallel_variant
from sim.kernels.quaternion import atan_ratio, multiply, rotate, to_matrix, to_rotation_vector

# Link strain beyond which the state counts as exploded (specs/physics.md §1.3).
STRAIN_LIMIT = 100.0


def _link_forces(model, state, buffers):
    """Evaluate every link; write its loads into `buffers`; return how many links exploded.

    Outputs per link (world frame): `link_force_neg`, the force on the negative voxel (the
    positive one gets the opposite); `link_moment_neg` and `link_moment_pos`, the moments on each
    end; `link_strain`, (length − rest length) / rest length.
    """
    a = model.voxel_size_m
    x, q = state.voxel_position, state.voxel_orientation
    mom, ang = state.voxel_linear_momentum, state.voxel_angular_momentum
    force_neg, moment_neg = buffers.link_force_neg, buffers.link_moment_neg
    moment_pos, strain_out = buffers.link_moment_pos, buffers.link_strain
    exploded = 0
    for link in prange(model.link_voxel_neg.shape[0]):
        n = model.link_voxel_neg[link]
        p = model.link_voxel_pos[link]
        i0 = model.link_axis[link]
        i1 = (i0 + 1) % 3
        i2 = (i0 + 2) % 3

        # Everything below is in permuted coordinates (link rest axis = first component).
        rx, ry, rz = x[p, i0] - x[n, i0], x[p, i1] - x[n, i1], x[p, i2] - x[n, i2]
        nw, nx, ny, nz = q[n, 0], q[n, 1 + i0], q[n, 1 + i1], q[n, 1 + i2]
        pw, px, py, pz = q[p, 0], q[p, 1 + i0], q[p, 1 + i1], q[p, 1 + i2]

        # Positive voxel's centre seen from the negative voxel's frame.
        ux, uy, uz = rotate(nw, -nx, -ny, -nz, rx, ry, rz)
        length = math.sqrt(ux * ux + uy * uy + uz * uz)
        inverse_length = 1.0 / length
        ux, uy, uz = ux * inverse_length, uy * inverse_length, uz * inverse_length

        # Smallest rotation e_x → û, and the negative voxel's rotation relative to the chord (−it).
        inverse_half_norm = 1.0 / math.sqrt(2.0 * (1.0 + ux))
        cw = (1.0 + ux) * inverse_half_norm
        cy, cz = -uz * inverse_half_norm, uy * inverse_half_norm
        # Rotation angle of the chord, 2·atan(|û_yz| / (1 + û_x)), over |û_yz|.
        chord_factor = 2.0 / (1.0 + ux) * atan_ratio(math.sqrt(uy * uy + uz * uz) / (1.0 + ux))
        theta_n_y = uz * chord_factor
        theta_n_z = -uy * chord_factor

        lw, lx, ly, lz = multiply(nw, nx, ny, nz, cw, 0.0, cy, cz)
        rel_w, rel_x, rel_y, rel_z = multiply(lw, -lx, -ly, -lz, pw, px, py, pz)
        theta_p_x, theta_p_y, theta_p_z = to_rotation_vector(rel_w, rel_x, rel_y, rel_z)

        rest_length = 0.5 * a * (state.voxel_rest_scale[n] + state.voxel_rest_scale[p])
        strain = (length - rest_length) / rest_length
        strain_out[link] = strain
        if not abs(strain) < STRAIN_LIMIT:
            exploded += 1

        # Deformation rates from the momenta, in the link frame (its matrix transposed).
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = to_matrix(lw, lx, ly, lz)
        mn, mp = model.voxel_inverse_mass[n], model.voxel_inverse_mass[p]
        jn, jp = model.voxel_inverse_inertia[n], model.voxel_inverse_inertia[p]
        dvx = mom[p, i0] * mp - mom[n, i0] * mn
        dvy = mom[p, i1] * mp - mom[n, i1] * mn
        dvz = mom[p, i2] * mp - mom[n, i2] * mn
        vx = r00 * dvx + r10 * dvy + r20 * dvz
        vy = r01 * dvx + r11 * dvy + r21 * dvz
        vz = r02 * dvx + r12 * dvy + r22 * dvz
        wnx0, wny0, wnz0 = ang[n, i0] * jn, ang[n, i1] * jn, ang[n, i2] * jn
        wpx0, wpy0, wpz0 = ang[p, i0] * jp, ang[p, i1] * jp, ang[p, i2] * jp
        wnx = r00 * wnx0 + r10 * wny0 + r20 * wnz0
        wny = r01 * wnx0 + r11 * wny0 + r21 * wnz0
        wnz = r02 * wnx0 + r12 * wny0 + r22 * wnz0
        wpx = r00 * wpx0 + r10 * wpy0 + r20 * wpz0
        wpy = r01 * wpx0 + r11 * wpy0 + r21 * wpz0
        wpz = r02 * wpx0 + r12 * wpy0 + r22 * wpz0
        # The chord turns at e_x × v / length; end rotation rates are relative to it.
        chord_y, chord_z = -vz * inverse_length, vy * inverse_length
        rate_n_y, rate_n_z = wny - chord_y, wnz - chord_z
        rate_p_y, rate_p_z = wpy - chord_y, wpz - chord_z

        bend = model.link_bending_stiffness[link]
        bend_damp = model.link_bending_damping[link]
        axial = model.link_youngs_modulus[link] * model.link_area[link] * strain
        axial += model.link_axial_damping[link] * vx
        twist = model.link_torsion_stiffness[link] * theta_p_x
        twist += model.link_torsion_damping[link] * (wpx - wnx)
        m_n_y = -bend * (2.0 * theta_n_y + theta_p_y) - bend_damp * (2.0 * rate_n_y + rate_p_y)
        m_p_y = -bend * (theta_n_y + 2.0 * theta_p_y) - bend_damp * (rate_n_y + 2.0 * rate_p_y)
        m_n_z = -bend * (2.0 * theta_n_z + theta_p_z) - bend_damp * (2.0 * rate_n_z + rate_p_z)
        m_p_z = -bend * (theta_n_z + 2.0 * theta_p_z) - bend_damp * (rate_n_z + 2.0 * rate_p_z)
        shear_y = (m_n_z + m_p_z) * inverse_length
        shear_z = -(m_n_y + m_p_y) * inverse_length

        # Back to permuted world coordinates, then un-permute.
        force_neg[link, i0] = r00 * axial + r01 * shear_y + r02 * shear_z
        force_neg[link, i1] = r10 * axial + r11 * shear_y + r12 * shear_z
        force_neg[link, i2] = r20 * axial + r21 * shear_y + r22 * shear_z
        moment_neg[link, i0] = r00 * twist + r01 * m_n_y + r02 * m_n_z
        moment_neg[link, i1] = r10 * twist + r11 * m_n_y + r12 * m_n_z
        moment_neg[link, i2] = r20 * twist + r21 * m_n_y + r22 * m_n_z
        moment_pos[link, i0] = -r00 * twist + r01 * m_p_y + r02 * m_p_z
        moment_pos[link, i1] = -r10 * twist + r11 * m_p_y + r12 * m_p_z
        moment_pos[link, i2] = -r20 * twist + r21 * m_p_y + r22 * m_p_z
    return exploded


link_forces = kernel(_link_forces)
link_forces_parallel = parallel_variant(_link_forces)
