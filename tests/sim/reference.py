"""Slow, obviously correct NumPy references of the link kernel, written with rotation matrices
(scipy's `Rotation`) straight from specs/physics.md §1.3, and a potential-energy function."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from sim.model import VoxelModel
from sim.state import VoxelState


def permutation(axis: int) -> np.ndarray:
    """Columns: the world axes that play link-frame x, y, z (a cyclic, proper rotation)."""
    return np.eye(3)[:, [axis, (axis + 1) % 3, (axis + 2) % 3]]


def rotation_matrix(quaternion_wxyz: np.ndarray) -> np.ndarray:
    w, x, y, z = quaternion_wxyz
    return Rotation.from_quat([x, y, z, w]).as_matrix()


def rotation_vector(matrix: np.ndarray) -> np.ndarray:
    return Rotation.from_matrix(matrix).as_rotvec()


def chord_rotation(direction: np.ndarray) -> np.ndarray:
    """The smallest rotation taking e_x to the unit vector `direction`."""
    axis = np.cross([1.0, 0.0, 0.0], direction)
    sine = np.linalg.norm(axis)
    if sine == 0.0:
        return np.eye(3)
    angle = np.arctan2(sine, direction[0])
    return Rotation.from_rotvec(axis / sine * angle).as_matrix()


def link_frame(model: VoxelModel, state: VoxelState, link: int):
    """Permutation P, link frame R_L (permuted coords), and the deformation of one link."""
    n, p = model.link_voxel_neg[link], model.link_voxel_pos[link]
    perm = permutation(int(model.link_axis[link]))
    r = perm.T @ (state.voxel_position[p] - state.voxel_position[n])
    rot_n = perm.T @ rotation_matrix(state.voxel_orientation[n]) @ perm
    rot_p = perm.T @ rotation_matrix(state.voxel_orientation[p]) @ perm
    u = rot_n.T @ r
    length = np.linalg.norm(u)
    frame = rot_n @ chord_rotation(u / length)
    theta_n = rotation_vector(frame.T @ rot_n)
    theta_p = rotation_vector(frame.T @ rot_p)
    rest = 0.5 * model.voxel_size_m * (state.voxel_rest_scale[n] + state.voxel_rest_scale[p])
    return perm, frame, length, rest, theta_n, theta_p


def link_loads(model: VoxelModel, state: VoxelState):
    """(force on neg, moment on neg, moment on pos, strain) of every link, world frame."""
    k = model.link_count
    force, moment_n, moment_p, strain = (
        np.zeros((k, 3)),
        np.zeros((k, 3)),
        np.zeros((k, 3)),
        np.zeros(k),
    )
    velocity = state.voxel_linear_momentum / model.voxel_mass[:, None]
    spin = state.voxel_angular_momentum / model.voxel_inertia[:, None]
    for link in range(k):
        n, p = model.link_voxel_neg[link], model.link_voxel_pos[link]
        perm, frame, length, rest, theta_n, theta_p = link_frame(model, state, link)
        to_link = (perm @ frame).T
        v = to_link @ (velocity[p] - velocity[n])
        w_n, w_p = to_link @ spin[n], to_link @ spin[p]
        chord = np.cross([1.0, 0.0, 0.0], v) / length
        rate_n, rate_p = w_n - chord, w_p - chord
        kb = model.link_bending_stiffness[link]
        cb = model.link_bending_damping[link]
        eps = (length - rest) / rest
        axial = model.link_youngs_modulus[link] * model.link_area[link] * eps
        axial += model.link_axial_damping[link] * v[0]
        twist = model.link_torsion_stiffness[link] * (theta_p[0] - theta_n[0])
        twist += model.link_torsion_damping[link] * (w_p[0] - w_n[0])
        # Bending acts on the y and z components; x is the twist.
        m_n = -kb * (2 * theta_n + theta_p) - cb * (2 * rate_n + rate_p)
        m_p = -kb * (theta_n + 2 * theta_p) - cb * (rate_n + 2 * rate_p)
        m_n[0], m_p[0] = twist, -twist
        shear = np.array([axial, (m_n[2] + m_p[2]) / length, -(m_n[1] + m_p[1]) / length])
        to_world = perm @ frame
        force[link], moment_n[link], moment_p[link] = (
            to_world @ shear,
            to_world @ m_n,
            to_world @ m_p,
        )
        strain[link] = eps
    return force, moment_n, moment_p, strain


def elastic_energy(model: VoxelModel, state: VoxelState) -> float:
    """Strain energy of all links (J): axial, torsion and the frame element's bending form."""
    energy = 0.0
    for link in range(model.link_count):
        _, _, length, rest, theta_n, theta_p = link_frame(model, state, link)
        ka = model.link_youngs_modulus[link] * model.link_area[link] / rest
        kb = model.link_bending_stiffness[link]
        kt = model.link_torsion_stiffness[link]
        energy += 0.5 * ka * (length - rest) ** 2
        energy += 0.5 * kt * (theta_p[0] - theta_n[0]) ** 2
        for axis in (1, 2):
            a, b = theta_n[axis], theta_p[axis]
            energy += kb * (a * a + a * b + b * b)
    return energy
