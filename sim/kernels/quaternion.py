"""Quaternion and rotation-vector arithmetic on scalars (w, x, y, z), for use inside kernels.

A quaternion q maps voxel-frame vectors to the world frame: v_world = q v q*.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.polynomial import Chebyshev, Polynomial

from sim.kernels import kernel

# Largest rotation (rad) `from_small_rotation_vector` takes; its series coefficients.
MAX_SERIES_ANGLE_RAD = 1.0
COS_SERIES = tuple((-1) ** k / math.factorial(2 * k) for k in range(8))
SINC_SERIES = tuple((-1) ** k / math.factorial(2 * k + 1) for k in range(8))


def _atan_ratio_coefficients(degree: int = 13) -> tuple[float, ...]:
    """Power-series coefficients c of h(z) = (atan(√z)/√z − 1)/z ≈ Σ c_k z^k on 0 ≤ z ≤ 1.

    They come from the Chebyshev interpolant of h (nearly minimax), so that atan(t)/t =
    1 + z·h(z), z = t², holds with neither a division nor a square root: see `atan_ratio`.
    The degree trades flops in the link kernel's hottest line for accuracy: the relative error
    is below 2e-14 for t ≤ 0.1 (a link end turned up to 23°), 1e-13 for t ≤ 0.26 (60°) and
    1.2e-12 up to t = 1 (a full half turn).
    """

    def h(z: np.ndarray) -> np.ndarray:
        root = np.sqrt(z)
        return (np.arctan(root) / root - 1.0) / z

    interpolant = Chebyshev.interpolate(h, degree, domain=[0.0, 1.0])
    power = interpolant.convert(kind=Polynomial, domain=[0.0, 1.0], window=[0.0, 1.0])
    return tuple(float(c) for c in power.coef)


ATAN_RATIO_COEFFICIENTS = _atan_ratio_coefficients()


@kernel
def multiply(aw, ax, ay, az, bw, bx, by, bz):
    """Hamilton product a ⊗ b (rotate by b, then by a)."""
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


@kernel
def rotate(qw, qx, qy, qz, vx, vy, vz):
    """q v q* for a unit quaternion q."""
    tx = 2.0 * (qy * vz - qz * vy)
    ty = 2.0 * (qz * vx - qx * vz)
    tz = 2.0 * (qx * vy - qy * vx)
    return (
        vx + qw * tx + qy * tz - qz * ty,
        vy + qw * ty + qz * tx - qx * tz,
        vz + qw * tz + qx * ty - qy * tx,
    )


@kernel
def to_matrix(qw, qx, qy, qz, inverse_norm_sq=1.0):
    """Rotation matrix entries (row-major r00..r22) of the unit quaternion q / |q|, given
    1 / |q|² (1 for a unit quaternion): q itself need not be normalised."""
    s = 2.0 * inverse_norm_sq
    xx, yy, zz = qx * qx, qy * qy, qz * qz
    xy, xz, yz = qx * qy, qx * qz, qy * qz
    wx, wy, wz = qw * qx, qw * qy, qw * qz
    return (
        1.0 - s * (yy + zz), s * (xy - wz), s * (xz + wy),
        s * (xy + wz), 1.0 - s * (xx + zz), s * (yz - wx),
        s * (xz - wy), s * (yz + wx), 1.0 - s * (xx + yy),
    )  # fmt: skip


@kernel
def atan_ratio(z):
    """atan(t)/t of t = √z, for 0 ≤ z ≤ 1, without a branch, division or square root, so that
    a loop calling it vectorises (accuracy: see `_atan_ratio_coefficients`).

    Evaluates 1 + z·h(z) by Estrin's scheme: pairs of coefficients, then pairs of pairs with
    z², z⁴, z⁸, a dependency chain of 5 steps instead of Horner's 14.
    """
    c = ATAN_RATIO_COEFFICIENTS
    z2 = z * z
    z4 = z2 * z2
    z8 = z4 * z4
    pair_0, pair_1, pair_2 = c[0] + c[1] * z, c[2] + c[3] * z, c[4] + c[5] * z
    pair_3, pair_4, pair_5 = c[6] + c[7] * z, c[8] + c[9] * z, c[10] + c[11] * z
    pair_6 = c[12] + c[13] * z
    quad_0, quad_1 = pair_0 + pair_1 * z2, pair_2 + pair_3 * z2
    quad_2, quad_3 = pair_4 + pair_5 * z2, pair_6
    h = quad_0 + quad_1 * z4 + (quad_2 + quad_3 * z4) * z8
    return 1.0 + z * h


@kernel
def to_rotation_vector(qw, qx, qy, qz):
    """The rotation vector (axis × angle, rad) of a unit quaternion, angle in [0, π]."""
    sign = -1.0 if qw < 0.0 else 1.0
    return rotation_vector_given(qx, qy, qz, sign / (1.0 + sign * qw))


@kernel
def rotation_vector_given(qx, qy, qz, signed_inverse):
    """The rotation vector (axis × angle, rad, angle in [0, π]) of the unit quaternion q / k
    for a quaternion q = (qw, qx, qy, qz) of norm k, given sign(qw) / (k + |qw|), so that a
    caller can take that division together with another one.

    With s = |(qx, qy, qz)| / k = sin(angle/2) and |qw| / k = cos(angle/2), the quarter-angle
    tangent t = |(qx, qy, qz)| / (k + |qw|) lies in [0, 1] and angle = 4·atan(t), so angle / s
    = 4·atan_ratio(t²)·k / (k + |qw|): no division by s, no singularity at the identity or at
    a half turn.
    """
    quarter_tangent_sq = (qx * qx + qy * qy + qz * qz) * signed_inverse * signed_inverse
    factor = 4.0 * atan_ratio(quarter_tangent_sq) * signed_inverse
    return qx * factor, qy * factor, qz * factor


@kernel
def from_small_rotation_vector(rx, ry, rz):
    """The unit quaternion of a rotation vector (rad) of at most `MAX_SERIES_ANGLE_RAD`, by the
    Taylor series of cos(h) and sin(h)/h in h² (h = angle/2) to h¹⁴: no branch, so a loop over
    voxels vectorises; the first term left out is below 1e-18."""
    c = COS_SERIES
    s = SINC_SERIES
    z = 0.25 * (rx * rx + ry * ry + rz * rz)
    cos_half = c[0] + z * (
        c[1] + z * (c[2] + z * (c[3] + z * (c[4] + z * (c[5] + z * (c[6] + z * c[7])))))
    )
    sinc_half = s[0] + z * (
        s[1] + z * (s[2] + z * (s[3] + z * (s[4] + z * (s[5] + z * (s[6] + z * s[7])))))
    )
    half = 0.5 * sinc_half
    return cos_half, rx * half, ry * half, rz * half
