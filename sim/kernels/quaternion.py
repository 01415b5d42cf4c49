"""Quaternion and rotation-vector arithmetic on scalars (w, x, y, z), for use inside kernels.

A quaternion q maps voxel-frame vectors to the world frame: v_world = q v q*.
"""

from __future__ import annotations

import math

from sim.kernels import kernel

# Below this rotation angle (rad) the series forms are exact to double precision.
SMALL_ANGLE_RAD = 1e-6

# Below this tangent of a half angle, atan(t)/t is a series (next term t⁸/9 < 1e-11).
SERIES_TANGENT = 0.05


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
def to_matrix(qw, qx, qy, qz):
    """Rotation matrix entries (row-major r00..r22) of a unit quaternion."""
    xx, yy, zz = qx * qx, qy * qy, qz * qz
    xy, xz, yz = qx * qy, qx * qz, qy * qz
    wx, wy, wz = qw * qx, qw * qy, qw * qz
    return (
        1.0 - 2.0 * (yy + zz), 2.0 * (xy - wz), 2.0 * (xz + wy),
        2.0 * (xy + wz), 1.0 - 2.0 * (xx + zz), 2.0 * (yz - wx),
        2.0 * (xz - wy), 2.0 * (yz + wx), 1.0 - 2.0 * (xx + yy),
    )  # fmt: skip


@kernel
def atan_ratio(tangent):
    """atan(t) / t, by its series below `SERIES_TANGENT` (relative error < 1e-10) to spare the
    atan2 of the hot path, exactly above."""
    if tangent < SERIES_TANGENT:
        t2 = tangent * tangent
        return 1.0 - t2 * (1.0 / 3.0 - t2 * (0.2 - t2 / 7.0))
    return math.atan(tangent) / tangent


@kernel
def to_rotation_vector(qw, qx, qy, qz):
    """The rotation vector (axis × angle, rad) of a unit quaternion, angle in [0, π]."""
    if qw < 0.0:
        qw, qx, qy, qz = -qw, -qx, -qy, -qz
    sin_half = math.sqrt(qx * qx + qy * qy + qz * qz)
    if qw < SMALL_ANGLE_RAD:  # a half turn: the tangent is unbounded
        factor = math.pi / max(sin_half, SMALL_ANGLE_RAD)
    else:
        factor = 2.0 / qw * atan_ratio(sin_half / qw)
    return qx * factor, qy * factor, qz * factor


@kernel
def from_rotation_vector(rx, ry, rz):
    """The unit quaternion of a rotation vector (rad)."""
    angle = math.sqrt(rx * rx + ry * ry + rz * rz)
    if angle < SMALL_ANGLE_RAD:
        half = 0.5 - angle * angle / 48.0
        return 1.0 - angle * angle / 8.0, rx * half, ry * half, rz * half
    half = math.sin(0.5 * angle) / angle
    return math.cos(0.5 * angle), rx * half, ry * half, rz * half
