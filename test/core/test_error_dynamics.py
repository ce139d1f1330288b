"""Regular-form error dynamics (eq. 9-18) against finite differences along real motion."""

import numpy as np
from pendulum3d_ros.core.attitude import euler123_to_mrp
from pendulum3d_ros.core.error_dynamics import df1_dx1, error_state
from pendulum3d_ros.core.plant import dynamics, PlantParams
from pendulum3d_ros.core.reference import SinusoidReference

PLANT = PlantParams()
REFERENCE = SinusoidReference()


def test_df1_dx1_by_finite_differences():
    rng = np.random.default_rng(4)
    h = 1e-6
    from pendulum3d_ros.core.attitude import mrp_rate
    for _ in range(20):
        x1, x2 = rng.normal(size=3) * 0.5, rng.normal(size=3)
        numeric = np.column_stack([
            (np.array(mrp_rate(tuple(x1 + h * e), tuple(x2)))
             - np.array(mrp_rate(tuple(x1 - h * e), tuple(x2)))) / (2 * h) for e in np.eye(3)])
        np.testing.assert_allclose(df1_dx1(tuple(x1), tuple(x2)), numeric, atol=1e-9)


def test_x1_x2_derivatives_along_the_plant_flow():
    """x1' = f1 and x2' = f2 + B (u + d) when plant and command both move (eq. 15, 16)."""
    rng = np.random.default_rng(8)
    h = 1e-6
    for t in (0.3, 1.7, 5.2):
        p = euler123_to_mrp(tuple(rng.uniform(-1.5, 1.5, 3)))
        w, u = tuple(rng.normal(size=3)), tuple(rng.normal(size=3) * 5)

        def at(tt, sign):
            dp, dw = dynamics(t, (p, w), u, PLANT)
            pp = tuple(np.add(p, sign * h * np.array(dp)))
            ww = tuple(np.add(w, sign * h * np.array(dw)))
            return error_state(pp, ww, REFERENCE.at(tt), PLANT)

        e = error_state(p, w, REFERENCE.at(t), PLANT)
        plus, minus = at(t + h, 1.0), at(t - h, -1.0)
        x1_dot = (np.array(plus.x1) - minus.x1) / (2 * h)
        x2_dot = (np.array(plus.x2) - minus.x2) / (2 * h)
        np.testing.assert_allclose(x1_dot, e.f1, atol=1e-8)
        expected = np.array(e.f2) + np.linalg.solve(
            np.array(PLANT.inertia), np.add(u, PLANT.disturbance.at(t)))
        np.testing.assert_allclose(x2_dot, expected, atol=1e-7)
