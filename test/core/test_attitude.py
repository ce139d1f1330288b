"""Attitude math against scipy's Rotation and finite differences."""

import math

import numpy as np
from pendulum3d_ros.core import attitude as att
import pytest
from scipy.spatial.transform import Rotation

ROTATIONS = Rotation.random(300, random_state=7)


def as_tuple_matrix(m):
    return tuple(tuple(float(v) for v in row) for row in m)


def test_skew_is_cross_product():
    rng = np.random.default_rng(1)
    a, b = rng.normal(size=3), rng.normal(size=3)
    np.testing.assert_allclose(np.array(att.skew(tuple(a))) @ b, np.cross(a, b), atol=1e-15)


@pytest.mark.parametrize('rotation', list(ROTATIONS[:50]))
def test_mrp_to_dcm_matches_scipy(rotation):
    p = tuple(rotation.as_mrp())
    np.testing.assert_allclose(att.mrp_to_dcm(p), rotation.as_matrix().T, atol=1e-14)


def test_dcm_to_mrp_matches_scipy_everywhere():
    for rotation in ROTATIONS:
        d = as_tuple_matrix(rotation.as_matrix().T)
        np.testing.assert_allclose(att.dcm_to_mrp(d), rotation.as_mrp(), atol=1e-13)


@pytest.mark.parametrize('angle_deg', [170.0, 175.0, 179.0, 179.999, 180.0 - 1e-9, 180.0])
def test_dcm_to_mrp_near_half_turn(angle_deg):
    """Eq. (10) divides by zeta (zeta + 2) -> 0; the fallback keeps full precision."""
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    rotation = Rotation.from_rotvec(math.radians(angle_deg) * axis)
    p = np.array(att.dcm_to_mrp(as_tuple_matrix(rotation.as_matrix().T)))
    # The MRP is defined up to its shadow at exactly 180 degrees: compare the attitude.
    np.testing.assert_allclose(att.mrp_to_dcm(tuple(p)), rotation.as_matrix().T, atol=1e-13)
    assert np.linalg.norm(p) <= 1.0 + 1e-12
    if angle_deg < 180.0:
        np.testing.assert_allclose(p, rotation.as_mrp(), atol=1e-12)


def test_eq10_alone_loses_digits_near_half_turn():
    """The reason for the fallback: the printed formula's error grows like eps / zeta^2."""
    axis = np.array([0.0, 0.6, 0.8])
    rotation = Rotation.from_rotvec(math.radians(180.0 - 1e-4) * axis)
    d = rotation.as_matrix().T
    zeta = math.sqrt(np.trace(d) + 1.0)
    eq10 = np.array([d[1, 2] - d[2, 1], d[2, 0] - d[0, 2], d[0, 1] - d[1, 0]]) / (
        zeta * (zeta + 2.0))
    assert np.linalg.norm(eq10 - rotation.as_mrp()) > 1e-8
    np.testing.assert_allclose(att.dcm_to_mrp(as_tuple_matrix(d)), rotation.as_mrp(),
                               atol=1e-12)


def test_quaternion_round_trip_matches_scipy():
    for rotation in ROTATIONS[:100]:
        p = tuple(rotation.as_mrp())
        q = np.array(att.mrp_to_quat(p))
        q_scipy = rotation.as_quat(scalar_first=True)
        q_scipy *= np.sign(q_scipy[0])
        np.testing.assert_allclose(q, q_scipy, atol=1e-14)
        np.testing.assert_allclose(att.quat_to_mrp(tuple(-q)), p, atol=1e-14)
        d = as_tuple_matrix(rotation.as_matrix().T)
        np.testing.assert_allclose(att.dcm_to_quat(d), q_scipy, atol=1e-14)


def test_euler123_is_scipy_intrinsic_xyz_not_extrinsic():
    rng = np.random.default_rng(3)
    for _ in range(50):
        angles = rng.uniform(-math.pi, math.pi, size=3)
        p = np.array(att.euler123_to_mrp(tuple(angles)))
        np.testing.assert_allclose(p, Rotation.from_euler('XYZ', angles).as_mrp(), atol=1e-13)
        assert np.linalg.norm(p - Rotation.from_euler('xyz', angles).as_mrp()) > 1e-6
    # And as the 1-2-3 frame rotations D = M3(t3) M2(t2) M1(t1) of Schaub and Junkins.
    t1, t2, t3 = angles

    def m1(a):
        return np.array([[1, 0, 0], [0, math.cos(a), math.sin(a)], [0, -math.sin(a), math.cos(a)]])

    def m2(a):
        return np.array([[math.cos(a), 0, -math.sin(a)], [0, 1, 0], [math.sin(a), 0, math.cos(a)]])

    def m3(a):
        return np.array([[math.cos(a), math.sin(a), 0], [-math.sin(a), math.cos(a), 0], [0, 0, 1]])

    np.testing.assert_allclose(att.mrp_to_dcm(tuple(p)), m3(t3) @ m2(t2) @ m1(t1), atol=1e-13)


def test_paper_initial_conditions():
    """Upright starts near a half turn (|p| close to 1), tracking well inside."""
    upright = att.euler123_to_mrp(tuple(math.radians(a) for a in (-180.0, 10.0, 10.0)))
    np.testing.assert_allclose(
        upright, Rotation.from_euler('XYZ', [-180, 10, 10], degrees=True).as_mrp(), atol=1e-14)
    assert 0.98 < np.linalg.norm(upright) <= 1.0


def test_shadow_set_is_same_attitude():
    for rotation in ROTATIONS[:50]:
        p = tuple(rotation.as_mrp())
        np.testing.assert_allclose(att.mrp_to_dcm(att.shadow(p)), att.mrp_to_dcm(p), atol=1e-12)
        np.testing.assert_allclose(att.short_mrp(att.shadow(p)), p, atol=1e-12)


def test_sigma_orthogonality_and_inverse():
    """Sigma' Sigma = (1 + p'p)^2 I."""
    rng = np.random.default_rng(5)
    for _ in range(50):
        p = tuple(rng.normal(size=3))
        s = np.array(att.sigma(p))
        np.testing.assert_allclose(s.T @ s, (1 + np.dot(p, p)) ** 2 * np.eye(3), rtol=1e-13,
                                   atol=1e-13)
        np.testing.assert_allclose(np.array(att.sigma_inverse(p)) @ s, np.eye(3), atol=1e-12)


def test_mrp_kinematics_matches_dcm_kinematics():
    """Eq. (4) against D' = -[w x] D by central differences of the attitude matrix."""
    rng = np.random.default_rng(9)
    h = 1e-6
    for _ in range(20):
        p = tuple(Rotation.random(random_state=rng).as_mrp())
        w = tuple(rng.normal(size=3))
        p_dot = np.array(att.mrp_rate(p, w))
        np.testing.assert_allclose(p_dot, 0.25 * np.array(att.sigma(p)) @ w, atol=1e-15)
        d_plus = np.array(att.mrp_to_dcm(tuple(np.array(p) + h * p_dot)))
        d_minus = np.array(att.mrp_to_dcm(tuple(np.array(p) - h * p_dot)))
        d_dot = (d_plus - d_minus) / (2 * h)
        np.testing.assert_allclose(d_dot, -np.array(att.skew(w)) @ att.mrp_to_dcm(p), atol=1e-8)


def test_mrp_error_is_relative_attitude():
    for a, b in zip(ROTATIONS[:30], ROTATIONS[30:60]):
        x1 = att.mrp_error(tuple(a.as_mrp()), tuple(b.as_mrp()))
        relative = Rotation.from_matrix((a.as_matrix().T @ b.as_matrix()).T)
        np.testing.assert_allclose(x1, relative.as_mrp(), atol=1e-12)
