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

Each function runs on floats and on a batch (components that are arrays of N, see `vec3`);
those that branch per value take the branch from `xp`.
"""

from __future__ import annotations

import math
from typing import Optional, Tuple

from pendulum3d_ros.core.exceptions import BadMessage
from pendulum3d_ros.core.vec3 import (dot, FloatMath, is_zero, Mat, mat_scale, matmul, scale,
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
    # Written out without the zeros of I and [p x] (y + 0 = y): the same numbers for less
    # work. Squares are products here and below: x * x is correctly rounded, libm's
    # pow(x, 2) is not always, and numpy squares.
    p0, p1, p2 = p
    a = 1.0 - (p0 * p0 + p1 * p1 + p2 * p2)
    t01, t02, t12 = 2.0 * (p0 * p1), 2.0 * (p0 * p2), 2.0 * (p1 * p2)
    q0, q1, q2 = 2.0 * p0, 2.0 * p1, 2.0 * p2
    return ((a + 2.0 * (p0 * p0), t01 - q2, t02 + q1),
            (t01 + q2, a + 2.0 * (p1 * p1), t12 - q0),
            (t02 - q1, t12 + q0, a + 2.0 * (p2 * p2)))


def sigma_inverse(p: Vec, sigma_p: Optional[Mat] = None) -> Mat:
    """Return Sigma(p)^-1 = Sigma(p)' / (1 + p'p)^2 (Sigma' Sigma = (1 + p'p)^2 I)."""
    if sigma_p is None:
        sigma_p = sigma(p)
    q = 1.0 + dot(p, p)
    return mat_scale(1.0 / (q * q), transpose(sigma_p))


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


def short_mrp(p: Vec, xp=FloatMath) -> Vec:
    """Return p or its shadow, whichever has |p| <= 1."""
    pp = dot(p, p)
    far = pp > 1.0
    if not xp.any_of(far):
        return p
    return scale(xp.where(far, -1.0 / xp.where(far, pp, 1.0), 1.0), p)


def _dcm_factors(p: Vec) -> Tuple[float, float]:
    """Return (8 k, -4 (1 - p'p) k), k = 1 / (1 + p'p)^2: the factors of D(p)."""
    pp = dot(p, p)
    q = 1.0 + pp
    k = 1.0 / (q * q)
    return 8.0 * k, -4.0 * (1.0 - pp) * k


def mrp_to_dcm(p: Vec) -> Mat:
    """Return D(p) = I + (8 [p x]^2 - 4 (1 - p'p) [p x]) / (1 + p'p)^2."""
    # Written out without the zeros of I and [p x] (y + 0 = y), as sigma is.
    p0, p1, p2 = p
    k8, c = _dcm_factors(p)
    s00, s11, s22 = p0 * p0, p1 * p1, p2 * p2
    s01, s02, s12 = p0 * p1, p0 * p2, p1 * p2
    return ((1.0 + k8 * (-s22 - s11), k8 * s01 - c * p2, k8 * s02 + c * p1),
            (k8 * s01 + c * p2, 1.0 + k8 * (-s22 - s00), k8 * s12 - c * p0),
            (k8 * s02 - c * p1, k8 * s12 + c * p0, 1.0 + k8 * (-s11 - s00)))


def up_in_body(p: Vec) -> Vec:
    """Return D(p) e3, the inertial up axis n3 in body components (mrp_to_dcm's third column)."""
    p0, p1, p2 = p
    k8, c = _dcm_factors(p)
    return (k8 * (p0 * p2) + c * p1, k8 * (p1 * p2) - c * p0,
            1.0 + k8 * (-(p1 * p1) - p0 * p0))


def dcm_to_mrp(d: Mat, xp=FloatMath) -> Vec:
    """
    Return the short MRP (|p| <= 1) of the attitude matrix `d`.

    Uses eq. (10), p = [D23 - D32, D31 - D13, D12 - D21] / (zeta (zeta + 2)) with
    zeta = sqrt(trace(D) + 1), while it is well conditioned; near a 180 degree rotation
    (trace(D) -> -1, zeta -> 0) it goes through Shepperd's quaternion extraction instead.
    """
    zeta_squared = trace(d) + 1.0
    well = zeta_squared > EQ10_MIN_ZETA_SQUARED
    zeta = xp.sqrt(xp.where(well, zeta_squared, 1.0))
    k = 1.0 / (zeta * (zeta + 2.0))                                      # eq. (10)
    p = (k * (d[1][2] - d[2][1]), k * (d[2][0] - d[0][2]), k * (d[0][1] - d[1][0]))
    return xp.unless(well, p, _mrp_by_quaternion, d)


def _mrp_by_quaternion(d: Mat, xp) -> Vec:
    return quat_to_mrp(dcm_to_quat(d, xp), xp)


def dcm_to_quat(d: Mat, xp=FloatMath) -> tuple:
    """
    Return the quaternion (w, x, y, z), w >= 0, of `d` by Shepperd's method.

    The largest of 4 w^2, 4 x^2, 4 y^2, 4 z^2 (read off the diagonal) is taken first, so the
    division is always by a number of at least 1/2.
    """
    tr = trace(d)
    i = xp.argmax((tr, d[0][0], d[1][1], d[2][2]))
    q = xp.choose(i, _SHEPPERD, d, tr)
    positive = q[0] >= 0.0
    return tuple(xp.where(positive, c, -c) for c in q)


# D = R', and R = I + 2 w [v x] + 2 [v x]^2 for q = (w, v): hence the signs below.

def _shepperd_w(d: Mat, tr: float, xp) -> tuple:
    r = xp.sqrt(1.0 + tr)
    f = 0.5 / r
    return (0.5 * r, f * (d[1][2] - d[2][1]), f * (d[2][0] - d[0][2]), f * (d[0][1] - d[1][0]))


def _shepperd_x(d: Mat, tr: float, xp) -> tuple:
    r = xp.sqrt(1.0 + 2.0 * d[0][0] - tr)
    f = 0.5 / r
    return (f * (d[1][2] - d[2][1]), 0.5 * r, f * (d[0][1] + d[1][0]), f * (d[0][2] + d[2][0]))


def _shepperd_y(d: Mat, tr: float, xp) -> tuple:
    r = xp.sqrt(1.0 + 2.0 * d[1][1] - tr)
    f = 0.5 / r
    return (f * (d[2][0] - d[0][2]), f * (d[0][1] + d[1][0]), 0.5 * r, f * (d[1][2] + d[2][1]))


def _shepperd_z(d: Mat, tr: float, xp) -> tuple:
    r = xp.sqrt(1.0 + 2.0 * d[2][2] - tr)
    f = 0.5 / r
    return (f * (d[0][1] - d[1][0]), f * (d[0][2] + d[2][0]), f * (d[1][2] + d[2][1]), 0.5 * r)


_SHEPPERD = (_shepperd_w, _shepperd_x, _shepperd_y, _shepperd_z)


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


def quat_to_mrp(q, xp=FloatMath) -> Vec:
    """Return the short MRP (x, y, z) / (1 + w) of the quaternion (w, x, y, z), any sign."""
    w, x, y, z = q
    n = xp.sqrt(w * w + x * x + y * y + z * z)
    n = xp.where(w < 0.0, -n, n)
    k = 1.0 / (n + w)
    return (k * x, k * y, k * z)


def via_quaternion(p: Vec, xp=FloatMath) -> Vec:
    """Return p after the trip MRP -> quaternion -> MRP that every ROS message makes it take."""
    return quat_to_mrp(mrp_to_quat(p), xp)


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


def error_dcm(p: Vec, p_command: Vec) -> Mat:
    """Return D~ = D(p) D(p_command)' (eq. 9); `p_command` is one attitude (floats)."""
    d = mrp_to_dcm(p)
    if is_zero(p_command):
        return d                                                         # D(0) = I
    return matmul(d, transpose(mrp_to_dcm(p_command)))


def mrp_error(p: Vec, p_command: Vec, xp=FloatMath) -> Vec:
    """Return x1, the MRP of the attitude error D~ = D(p) D(p_command)' (eq. 9, 10)."""
    return dcm_to_mrp(error_dcm(p, p_command), xp)
