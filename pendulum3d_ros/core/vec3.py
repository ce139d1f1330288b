"""
Plain-float 3-vectors and 3x3 matrices for the per-step path.

numpy on single 3-vectors is dominated by call overhead (many times slower per control step
than plain floats), so the core computes with tuples:
a vector is ``(x, y, z)`` and a matrix is a tuple of three row tuples.

The functions here use only indexing, +, - and *, so they run unchanged on a batch whose
components are numpy arrays of shape (N,) (`batch`). What a formula needs beyond that (sqrt,
exp, powers, a branch) it takes from a namespace `xp`: `FloatMath` on floats, `batch.ArrayMath`
on arrays; the attitude math, the error state, the plant, the control laws and the run summary
are written once that way.
"""

from __future__ import annotations

import math
import operator
from typing import Tuple

Vec = Tuple[float, float, float]
Mat = Tuple[Vec, Vec, Vec]

ZERO: Vec = (0.0, 0.0, 0.0)
IDENTITY: Mat = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))


class FloatMath:
    """The elementwise functions a formula takes from `xp`, on floats (`math`'s)."""

    sqrt = staticmethod(math.sqrt)
    exp = staticmethod(math.exp)
    fabs = staticmethod(math.fabs)
    copysign = staticmethod(math.copysign)
    power = staticmethod(operator.pow)        # x ** a
    maximum = staticmethod(max)

    any_of = staticmethod(bool)

    @staticmethod
    def where(condition, a, b):
        """Return a if condition else b (numpy.where's order)."""
        return a if condition else b

    @staticmethod
    def argmax(values) -> int:
        """Return the index of the first largest of `values`."""
        return max(range(len(values)), key=values.__getitem__)

    @staticmethod
    def choose(index: int, cases, *args):
        """Return cases[index](*args, FloatMath): only the case taken is evaluated."""
        return cases[index](*args, FloatMath)

    @staticmethod
    def unless(ok, value, route, arg):
        """Return value if ok, else route(arg, FloatMath): a fallback for ill-posed inputs."""
        return value if ok else route(arg, FloatMath)


def vec(values) -> Vec:
    """Return `values` (any 3-sequence of numbers) as a float 3-tuple."""
    x, y, z = values
    return (float(x), float(y), float(z))


def mat(rows) -> Mat:
    """Return `rows` (any 3x3 nested sequence) as a tuple of float 3-tuples."""
    r0, r1, r2 = rows
    return (vec(r0), vec(r1), vec(r2))


def add(a: Vec, b: Vec) -> Vec:
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


def sub(a: Vec, b: Vec) -> Vec:
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def scale(k: float, a: Vec) -> Vec:
    return (k * a[0], k * a[1], k * a[2])


def dot(a: Vec, b: Vec) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def cross(a: Vec, b: Vec) -> Vec:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def norm(a: Vec, xp=FloatMath) -> float:
    return xp.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])


def hadamard(a: Vec, b: Vec) -> Vec:
    """Componentwise product."""
    return (a[0] * b[0], a[1] * b[1], a[2] * b[2])


def matvec(m: Mat, a: Vec) -> Vec:
    return (dot(m[0], a), dot(m[1], a), dot(m[2], a))


def transpose(m: Mat) -> Mat:
    return ((m[0][0], m[1][0], m[2][0]), (m[0][1], m[1][1], m[2][1]),
            (m[0][2], m[1][2], m[2][2]))


def matmul(a: Mat, b: Mat) -> Mat:
    bt = transpose(b)
    return ((dot(a[0], bt[0]), dot(a[0], bt[1]), dot(a[0], bt[2])),
            (dot(a[1], bt[0]), dot(a[1], bt[1]), dot(a[1], bt[2])),
            (dot(a[2], bt[0]), dot(a[2], bt[1]), dot(a[2], bt[2])))


def mat_add(a: Mat, b: Mat) -> Mat:
    return (add(a[0], b[0]), add(a[1], b[1]), add(a[2], b[2]))


def mat_scale(k: float, m: Mat) -> Mat:
    return (scale(k, m[0]), scale(k, m[1]), scale(k, m[2]))


def outer(a: Vec, b: Vec) -> Mat:
    return (scale(a[0], b), scale(a[1], b), scale(a[2], b))


def is_zero(a: Vec) -> bool:
    """Return whether every component of the float vector `a` is zero."""
    return a[0] == 0.0 and a[1] == 0.0 and a[2] == 0.0


def trace(m: Mat) -> float:
    return m[0][0] + m[1][1] + m[2][2]


def inverse(m: Mat) -> Mat:
    """Inverse by the adjugate; raises ZeroDivisionError for a singular matrix."""
    c0 = cross(m[1], m[2])
    c1 = cross(m[2], m[0])
    c2 = cross(m[0], m[1])
    det = dot(m[0], c0)
    if det == 0.0:
        raise ZeroDivisionError('singular 3x3 matrix')
    return transpose(mat_scale(1.0 / det, (c0, c1, c2)))
