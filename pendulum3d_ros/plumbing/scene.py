"""
What a 3D view of the pendulum draws, in world coordinates: the viz node and `bag animate`.

The pivot is the world origin; D(p) maps world to body components (attitude.py), so a body
vector v is D(p)ᵀ v in the world, and the body axes are the rows of D(p).
"""

from typing import NamedTuple, Tuple

from pendulum3d_ros.core.attitude import mrp_to_dcm
from pendulum3d_ros.core.vec3 import matvec, transpose, Vec

# Torque arrow length per N m, as a fraction of |r_cm| (60 N m peak -> 1.5 |r_cm|).
TORQUE_SCALE = 0.025


class Pose(NamedTuple):
    """The body at one attitude: centre of mass and the three body axes, in world."""

    cm: Vec
    axes: Tuple[Vec, Vec, Vec]


def pose(p: Vec, r_cm: Vec) -> Pose:
    """Return the world centre of mass and body axes of MRP `p` with the body's `r_cm`."""
    d = mrp_to_dcm(p)
    return Pose(matvec(transpose(d), r_cm), (d[0], d[1], d[2]))


def to_world(p: Vec, v: Vec) -> Vec:
    """Return the body vector `v` in world components at attitude `p`."""
    return matvec(transpose(mrp_to_dcm(p)), v)
