"""The branch-free rotation arithmetic of the kernels against NumPy and scipy."""

from __future__ import annotations

import numpy as np
import pytest
from numba import njit
from scipy.spatial.transform import Rotation

from sim.kernels.quaternion import (
    MAX_SERIES_ANGLE_RAD,
    atan_ratio,
    from_small_rotation_vector,
    multiply,
    rotate,
    rotation_vector_given,
    to_matrix,
    to_rotation_vector,
)


@njit
def atan_ratios(tangents):
    out = np.empty_like(tangents)
    for i in range(tangents.size):
        out[i] = atan_ratio(tangents[i] * tangents[i])
    return out


@pytest.mark.parametrize(
    ("largest_tangent", "tolerance"), [(0.1, 2e-14), (0.26, 1e-13), (1.0, 1.2e-12)]
)
def test_atan_ratio_meets_its_stated_accuracy(largest_tangent, tolerance):
    tangents = np.linspace(1e-9, largest_tangent, 200_001)
    want = np.arctan(tangents) / tangents
    assert np.max(np.abs(atan_ratios(tangents) / want - 1.0)) < tolerance
    assert atan_ratios(np.zeros(1))[0] == 1.0


def random_rotations(largest_angle_rad, count=2000, seed=0):
    rng = np.random.default_rng(seed)
    axes = rng.normal(size=(count, 3))
    axes /= np.linalg.norm(axes, axis=1)[:, None]
    return axes * rng.uniform(0.0, largest_angle_rad, (count, 1))


@pytest.mark.parametrize("largest_angle_rad", [1e-6, 0.5, np.pi - 1e-6])
def test_rotation_vector_of_a_quaternion_and_of_its_negative(largest_angle_rad):
    vectors = random_rotations(largest_angle_rad)
    quaternions = Rotation.from_rotvec(vectors).as_quat()  # x, y, z, w
    for vector, (x, y, z, w) in zip(vectors, quaternions, strict=True):
        for sign in (1.0, -1.0):  # q and −q are the same rotation
            got = np.array(to_rotation_vector(sign * w, sign * x, sign * y, sign * z))
            # atan_ratio's 1.2e-12 relative error at a half turn, times the angle π
            np.testing.assert_allclose(got, vector, rtol=0, atol=4e-12)


def test_small_rotation_series_up_to_its_limit():
    vectors = random_rotations(MAX_SERIES_ANGLE_RAD)
    want = np.roll(Rotation.from_rotvec(vectors).as_quat(), 1, axis=1)  # w, x, y, z
    got = np.array([from_small_rotation_vector(*vector) for vector in vectors])
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-15)


def wxyz(rotation: Rotation) -> np.ndarray:
    """SciPy's scalar-last quaternion as (w, x, y, z), w ≥ 0."""
    x, y, z, w = rotation.as_quat(canonical=True)
    return np.array([w, x, y, z])


def test_multiply_rotate_and_to_matrix_agree_with_scipy():
    """Against SciPy's rotations: the product a ⊗ b is a after b, rotate(q, v) is R(q)v, and
    to_matrix is R(q) row by row, for random rotations and vectors."""
    rng = np.random.default_rng(3)
    firsts = Rotation.random(20, random_state=np.random.default_rng(1))
    seconds = Rotation.random(20, random_state=np.random.default_rng(2))
    for first, second, vector in zip(firsts, seconds, rng.normal(size=(20, 3)), strict=True):
        product = np.array(multiply(*wxyz(first), *wxyz(second)))
        product *= np.sign(product[0])
        np.testing.assert_allclose(product, wxyz(first * second), atol=1e-12)
        np.testing.assert_allclose(rotate(*wxyz(first), *vector), first.apply(vector), atol=1e-12)
        matrix = np.array(to_matrix(*wxyz(first))).reshape(3, 3)
        np.testing.assert_allclose(matrix, first.as_matrix(), atol=1e-12)


@pytest.mark.parametrize("norm", [1e-6, 0.37, 1.0, 250.0])
def test_the_unnormalised_forms_give_the_unit_quaternions_rotation(norm):
    """The link kernel keeps its frame as k·q, q a unit quaternion: to_matrix given 1/k² and
    rotation_vector_given given sign(w)/(k + |w|) of k·q are SciPy's R(q) and rotation vector,
    for any k > 0 and both signs of q."""
    for rotation, vector in zip(
        Rotation.random(50, random_state=np.random.default_rng(4)),
        random_rotations(np.pi - 1e-6, count=50, seed=5),
        strict=True,
    ):
        scaled = norm * wxyz(rotation)
        matrix = np.array(to_matrix(*scaled, 1.0 / norm**2)).reshape(3, 3)
        np.testing.assert_allclose(matrix, rotation.as_matrix(), rtol=0, atol=1e-12)
        w, x, y, z = norm * np.roll(Rotation.from_rotvec(vector).as_quat(), 1)
        for sign in (1.0, -1.0):
            signed_inverse = np.sign(sign * w) / (norm + abs(w))
            got = rotation_vector_given(sign * x, sign * y, sign * z, signed_inverse)
            np.testing.assert_allclose(got, vector, rtol=0, atol=4e-12)
