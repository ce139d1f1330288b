"""
Tracking error in regular form (eq. 9-18).

x1 = p~, the MRP of D~ = D^{b/n} (D_c)' (eq. 9, 10); x2 = w~ = w - D~ w_c (eq. 11), with w_c the
commanded body rate. Then (eq. 15-18)

    dx1/dt = f1(x1, x2) = 1/4 Sigma(x1) x2
    dx2/dt = f2(x1, x2) + B u + B d,   B = J^-1
    f2 = J^-1 (-w x J w + l_b) + [x2 x] D~ w_c - D~ dw_c/dt.

The 180 degree crossing: eq. (10) always returns the short MRP (|x1| <= 1), so when the
attitude error passes 180 degrees x1 jumps to its shadow -x1 / |x1|^2 and every sliding
variable built on x1 jumps with it (s leaves zero). `lift_mrp` keeps x1 continuous along the
run instead: of the two MRPs of the same error it takes the one nearer the previous x1 (the
regular form, eq. 15-18, holds on either set), and only when that one's norm exceeds a limit
does it fall back to the short set, telling the caller to re-anchor the law (s := 0 there).
This is the memory-state-with-hysteresis construction of Mayhew, Sanfelice and Teel,
"Quaternion-based hybrid control for robust global attitude tracking", IEEE Trans. Automatic
Control 56(11), 2011, written for the MRP's two sets (Schaub and Junkins, "Analytical
Mechanics of Space Systems", section on the shadow set).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Tuple

from pendulum3d_ros.core.attitude import dcm_to_mrp, error_dcm, mrp_rate, sigma
from pendulum3d_ros.core.plant import angular_acceleration, PlantParams
from pendulum3d_ros.core.vec3 import (add, cross, dot, FloatMath, is_zero, Mat, matvec, scale,
                                      sub, Vec, ZERO)

# |x1| beyond which the continuous lift falls back to the short MRP and the law re-anchors:
# an error of 4 atan(3) = 287 degrees, never reached from rest or from |w| <= 3 rad/s.
DEFAULT_LIFT_LIMIT = 3.0


@dataclass(frozen=True)
class Command:
    """An attitude command: MRP p_c, body rate w_c [rad/s], its derivative [rad/s^2]."""

    p: Vec
    w: Vec = ZERO
    w_dot: Vec = ZERO


@dataclass(frozen=True)
class ErrorState:
    """x1, x2 and the regular-form terms the control laws need, at one instant."""

    x1: Vec          # attitude error MRP (eq. 10)
    x2: Vec          # angular velocity error [rad/s] (eq. 11)
    f1: Vec          # 1/4 Sigma(x1) x2 (eq. 17)
    f2: Vec          # drift of x2 (eq. 18) [rad/s^2]
    sigma: Mat       # Sigma(x1): df1/dx2 = Sigma(x1) / 4
    df1_dx1: Mat     # d f1 / d x1 (derived below)
    # On a batch x1 ... df1_dx1 hold arrays of N, and the flags False or a bool array of N.
    crossed: bool = False    # x1 passed 180 degrees since the previous step (see lift_mrp)
    reanchor: bool = False   # the lift fell back to the short MRP: re-anchor the law here


def lift_mrp(q: Vec, previous: Optional[Vec], limit: Optional[float],
             xp=FloatMath) -> Tuple[Vec, bool, bool]:
    """
    Return (x1, crossed, reanchor) for the short error MRP `q` of eq. (10).

    `previous` is the last x1 (None at the first step: x1 = q). With `limit` None, x1 = q as
    the paper prints it and `crossed` tells whether q jumped to the other set (its shadow is
    nearer the previous x1). Otherwise x1 is whichever of q and its shadow -q / |q|^2 is
    nearer `previous` (a continuous x1), unless that one has |x1| > limit: then x1 = q and
    `reanchor` is set. `crossed` is then whether x1 moved between |x1| <= 1 and |x1| > 1.
    """
    if previous is None:
        return q, False, False
    qq = dot(q, q)
    nonzero = qq != 0.0                          # q = 0 has no shadow: x1 = q
    f = -1.0 / xp.where(nonzero, qq, 1.0)
    shadow = scale(f, q)
    d_short, d_shadow = sub(q, previous), sub(shadow, previous)
    closer = (dot(d_shadow, d_shadow) < dot(d_short, d_short)) & nonzero
    if limit is None:
        return q, closer, False
    too_far = closer & (-f > limit * limit)
    take = closer & (-f <= limit * limit)
    x1 = (xp.where(take, shadow[0], q[0]), xp.where(take, shadow[1], q[1]),
          xp.where(take, shadow[2], q[2]))
    return x1, (dot(x1, x1) > 1.0) != (dot(previous, previous) > 1.0), too_far


def error_state(p: Vec, w: Vec, command: Command, params: PlantParams,
                previous: Optional[Vec] = None, lift_limit: Optional[float] = None,
                xp=FloatMath) -> ErrorState:
    """
    Return the regular-form error state of the plant (p, w) against `command`.

    `previous` and `lift_limit` select the 180 degree handling of `lift_mrp` (by default none:
    x1 is eq. (10)'s short MRP). `command` is one command (floats), on a batch too; a zero
    command rate and acceleration skip their products.
    """
    d_error = error_dcm(p, command.p)                                    # eq. (9)
    x1, crossed, reanchor = lift_mrp(dcm_to_mrp(d_error, xp), previous,  # eq. (10)
                                     lift_limit, xp)
    drift = angular_acceleration(p, w, ZERO, params)     # J^-1 (-w x J w + l_b)
    if is_zero(command.w) and is_zero(command.w_dot):
        x2, f2 = w, drift
    else:
        w_c_body = matvec(d_error, command.w)
        x2 = sub(w, w_c_body)                                            # eq. (11)
        f2 = add(drift, sub(cross(x2, w_c_body), matvec(d_error, command.w_dot)))  # eq. (18)
    return ErrorState(x1=x1, x2=x2, f1=mrp_rate(x1, x2), f2=f2, sigma=sigma(x1),
                      df1_dx1=df1_dx1(x1, x2), crossed=crossed, reanchor=reanchor)


def df1_dx1(x1: Vec, x2: Vec) -> Mat:
    """
    Return d/dx1 of f1 = 1/4 Sigma(x1) x2.

    With Sigma(p) w = (1 - p'p) w + 2 p x w + 2 p (p'w):
    d/dp = 1/4 (-2 w p' - 2 [w x] + 2 (p'w) I + 2 p w').
    """
    # Written out without the zeros of [w x] and I (y + 0 = y), as attitude.sigma is.
    d2 = 2.0 * dot(x1, x2)
    a = [[-2.0 * (x2[i] * x1[j]) for j in range(3)] for i in range(3)]     # -2 w p'
    b = [[2.0 * (x1[i] * x2[j]) for j in range(3)] for i in range(3)]      # 2 p w'
    return ((0.25 * (a[0][0] + (d2 + b[0][0])), 0.25 * ((a[0][1] + -2.0 * -x2[2]) + b[0][1]),
             0.25 * ((a[0][2] + -2.0 * x2[1]) + b[0][2])),
            (0.25 * ((a[1][0] + -2.0 * x2[2]) + b[1][0]), 0.25 * (a[1][1] + (d2 + b[1][1])),
             0.25 * ((a[1][2] + -2.0 * -x2[0]) + b[1][2])),
            (0.25 * ((a[2][0] + -2.0 * -x2[1]) + b[2][0]),
             0.25 * ((a[2][1] + -2.0 * x2[0]) + b[2][1]), 0.25 * (a[2][2] + (d2 + b[2][2]))))
