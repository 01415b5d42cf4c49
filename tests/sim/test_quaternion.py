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
