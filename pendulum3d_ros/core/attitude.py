"""
Attitude math: skew matrix, MRP kinematics, MRP <-> DCM <-> quaternion, Euler 1-2-3.

Conventions (the paper's, after Schaub and Junkins):

* ``D`` is the attitude matrix D^{b/n}: it maps inertial components to body components,
  a_b = D a_n. In scipy terms ``D = Rotation.as_matrix().T`` (scipy's matrix maps body
  components to inertial ones).
* The MRP is p = tan(phi / 4) e (eq. 3) of that same rotation, so it equals scipy's
  ``Rotation.as_mrp()``; |p| <= 1 is the short rotation, its shadow -p / |p|^2 the long one.
* Quaternions are ``(w, x, y, z)`` with w = cos(phi / 2), the orientation of the body in the
  inertial frame: the same numbers as a ROS ``geometry_msgs/Quaternion`` and scipy's
  ``as_quat(scalar_first=True)``.
"""

from __future__ import annotations

import math

from pendulum3d_ros.core.exceptions import BadMessage
from pendulum3d_ros.core.vec3 import (dot, IDENTITY, Mat, mat_add, mat_scale, matmul, outer, scale,
                                      trace, transpose, Vec)

# Below this value of trace(D) + 1 = zeta^2 (principal angle above about 174 degrees) eq. (10)
# loses digits (its error grows like eps / zeta^2) and the quaternion route takes over.
EQ10_MIN_ZETA_SQUARED = 1e-2


def skew(a: Vec) -> Mat:
    """Return [a x], the matrix of the cross product a x (eq. 2)."""
    return ((0.0, -a[2], a[1]),
            (a[2], 0.0, -a[0]),
            (-a[1], a[0], 0.0))


def sigma(p: Vec) -> Mat:
    """Return Sigma(p) = (1 - p'p) I + 2 [p x] + 2 p p' of the MRP kinematics (eq. 4, 5)."""
    pp = dot(p, p)
    return mat_add(mat_add(mat_scale(1.0 - pp, IDENTITY), mat_scale(2.0, skew(p))),
                   mat_scale(2.0, outer(p, p)))


def sigma_inverse(p: Vec) -> Mat:
    """Return Sigma(p)^-1 = Sigma(p)' / (1 + p'p)^2 (Sigma' Sigma = (1 + p'p)^2 I)."""
    # Squares are products here and below: x * x is correctly rounded, libm's pow(x, 2) is
    # not always, and numpy (the batch engine runs these functions on arrays) squares.
    q = 1.0 + dot(p, p)
    return mat_scale(1.0 / (q * q), transpose(sigma(p)))


def mrp_rate(p: Vec, w: Vec) -> Vec:
    """Return dp/dt = 1/4 Sigma(p) w (eq. 4), with w the body rate."""
    pp = dot(p, p)
    pw = dot(p, w)
    # Sigma(p) w = (1 - p'p) w + 2 p x w + 2 p (p'w), written out to stay cheap.
    return ((0.25 * ((1.0 - pp) * w[0] + 2.0 * (p[1] * w[2] - p[2] * w[1]) + 2.0 * p[0] * pw)),
            (0.25 * ((1.0 - pp) * w[1] + 2.0 * (p[2] * w[0] - p[0] * w[2]) + 2.0 * p[1] * pw)),
            (0.25 * ((1.0 - pp) * w[2] + 2.0 * (p[0] * w[1] - p[1] * w[0]) + 2.0 * p[2] * pw)))


def shadow(p: Vec) -> Vec:
    """Return the shadow MRP -p / |p|^2: the same attitude, the other way round."""
    return scale(-1.0 / dot(p, p), p)


def short_mrp(p: Vec) -> Vec:
    """Return p or its shadow, whichever has |p| <= 1."""
    return shadow(p) if dot(p, p) > 1.0 else p


def mrp_to_dcm(p: Vec) -> Mat:
    """Return D(p) = I + (8 [p x]^2 - 4 (1 - p'p) [p x]) / (1 + p'p)^2."""
    pp = dot(p, p)
    px = skew(p)
    q = 1.0 + pp
    k = 1.0 / (q * q)
    return mat_add(IDENTITY, mat_add(mat_scale(8.0 * k, matmul(px, px)),
                                     mat_scale(-4.0 * (1.0 - pp) * k, px)))


def dcm_to_mrp(d: Mat) -> Vec:
    """
    Return the short MRP (|p| <= 1) of the attitude matrix `d`.

    Uses eq. (10), p = [D23 - D32, D31 - D13, D12 - D21] / (zeta (zeta + 2)) with
    zeta = sqrt(trace(D) + 1), while it is well conditioned; near a 180 degree rotation
    (trace(D) -> -1, zeta -> 0) it goes through Shepperd's quaternion extraction instead.
    """
    zeta_squared = trace(d) + 1.0
    if zeta_squared > EQ10_MIN_ZETA_SQUARED:
        zeta = math.sqrt(zeta_squared)
        k = 1.0 / (zeta * (zeta + 2.0))
        return (k * (d[1][2] - d[2][1]), k * (d[2][0] - d[0][2]), k * (d[0][1] - d[1][0]))
    return quat_to_mrp(dcm_to_quat(d))


def dcm_to_quat(d: Mat) -> tuple:
    """
    Return the quaternion (w, x, y, z), w >= 0, of `d` by Shepperd's method.

    The largest of 4 w^2, 4 x^2, 4 y^2, 4 z^2 (read off the diagonal) is taken first, so the
    division is always by a number of at least 1/2.
    """
    tr = trace(d)
    # D = R', and R = I + 2 w [v x] + 2 [v x]^2 for q = (w, v): hence the signs below.
    candidates = (tr, d[0][0], d[1][1], d[2][2])
    i = max(range(4), key=candidates.__getitem__)
    if i == 0:
        r = math.sqrt(1.0 + tr)
        w = 0.5 * r
        f = 0.5 / r
        q = (w, f * (d[1][2] - d[2][1]), f * (d[2][0] - d[0][2]), f * (d[0][1] - d[1][0]))
    elif i == 1:
        r = math.sqrt(1.0 + 2.0 * d[0][0] - tr)
        f = 0.5 / r
        q = (f * (d[1][2] - d[2][1]), 0.5 * r, f * (d[0][1] + d[1][0]), f * (d[0][2] + d[2][0]))
    elif i == 2:
        r = math.sqrt(1.0 + 2.0 * d[1][1] - tr)
        f = 0.5 / r
        q = (f * (d[2][0] - d[0][2]), f * (d[0][1] + d[1][0]), 0.5 * r, f * (d[1][2] + d[2][1]))
    else:
        r = math.sqrt(1.0 + 2.0 * d[2][2] - tr)
        f = 0.5 / r
        q = (f * (d[0][1] - d[1][0]), f * (d[0][2] + d[2][0]), f * (d[1][2] + d[2][1]), 0.5 * r)
    return q if q[0] >= 0.0 else tuple(-c for c in q)


def mrp_to_quat(p: Vec) -> tuple:
    """Return the quaternion (w, x, y, z) of the MRP p: w = (1 - p'p) / (1 + p'p)."""
    pp = dot(p, p)
    k = 1.0 / (1.0 + pp)
    return ((1.0 - pp) * k, 2.0 * k * p[0], 2.0 * k * p[1], 2.0 * k * p[2])


#: How far |q| of a quaternion read from a message may be from 1 (the plant writes |q| = 1 to
#: the last bits).
UNIT_TOLERANCE = 1e-6


def checked_quat_to_mrp(q, what: str) -> Vec:
    """Return the MRP of the unit quaternion q; BadMessage if q is not finite or not unit."""
    if not all(math.isfinite(v) for v in q):
        raise BadMessage('not finite', f'{what} orientation is not finite: {tuple(q)}')
    norm2 = sum(v * v for v in q)
    if abs(norm2 - 1.0) > UNIT_TOLERANCE:
        raise BadMessage('not a rotation', f'{what} orientation is not a unit quaternion: '
                         f'|q|^2 = {norm2:g}, allowed 1 +- {UNIT_TOLERANCE:g}')
    return quat_to_mrp(q)


def quat_to_mrp(q) -> Vec:
    """Return the short MRP (x, y, z) / (1 + w) of the quaternion (w, x, y, z), any sign."""
    w, x, y, z = q
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if w < 0.0:
        n = -n
    k = 1.0 / (n + w)
    return (k * x, k * y, k * z)


def via_quaternion(p: Vec) -> Vec:
    """Return p after the trip MRP -> quaternion -> MRP that every ROS message makes it take."""
    return quat_to_mrp(mrp_to_quat(p))


def euler123_to_mrp(angles_rad: Vec) -> Vec:
    """
    Return the short MRP of the Euler 1-2-3 angles (theta1, theta2, theta3) in radians.

    The 1-2-3 sequence rotates the frame about body axis 1, then the new axis 2, then the
    newest axis 3: D = M3(theta3) M2(theta2) M1(theta1). Successive rotations about the moving
    axes are *intrinsic*, and D' = Rx(theta1) Ry(theta2) Rz(theta3) is scipy's intrinsic
    ``'XYZ'`` (extrinsic ``'xyz'`` composes the same elementary rotations in the opposite
    order, Rz Ry Rx, and describes a different attitude).
    """
    q = (1.0, 0.0, 0.0, 0.0)
    for axis, angle in enumerate(angles_rad):
        half = 0.5 * angle
        e = [0.0, 0.0, 0.0]
        e[axis] = math.sin(half)
        q = quat_multiply(q, (math.cos(half), e[0], e[1], e[2]))
    return quat_to_mrp(q)


def quat_multiply(a, b) -> tuple:
    """Return the Hamilton product a b of quaternions (w, x, y, z): rotation b, then a."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw)


def mrp_error(p: Vec, p_command: Vec) -> Vec:
    """Return x1, the MRP of the attitude error D~ = D(p) D(p_command)' (eq. 9, 10)."""
    return dcm_to_mrp(matmul(mrp_to_dcm(p), transpose(mrp_to_dcm(p_command))))
