"""
The control laws: their Jacobians, their gains' checks, and their s-dynamics in closed loop.

The decisive test: along a closed-loop trajectory the time derivative of s, taken numerically
along the true vector field, must equal the s-dynamics each law is designed to produce
(eq. 37 for GPTSMC and GSMC). The printed form of eq. (32) fails it.
"""

from dataclasses import replace
import math

import numpy as np
from pendulum3d_ros.core.config import load_scenario
from pendulum3d_ros.core.controllers import (ControllerConfig, ControllerKind, g_p, g_p_jacobian,
                                             GfntsmcGains, GptsmcGains, GsmcGains)
from pendulum3d_ros.core.error_dynamics import error_state
from pendulum3d_ros.core.exceptions import ParameterError
from pendulum3d_ros.core.plant import dynamics
from pendulum3d_ros.core.simulation import simulate
import pytest

H = 1e-6


def test_g_p_jacobian_by_finite_differences():
    rng = np.random.default_rng(11)
    for _ in range(30):
        x = rng.normal(size=3) * rng.choice([1e-3, 0.1, 1.0])
        numeric = np.column_stack([
            (np.array(g_p(tuple(x + 1e-7 * abs(x).max() * e), 4.0, 0.45))
             - g_p(tuple(x - 1e-7 * abs(x).max() * e), 4.0, 0.45)) / (2e-7 * abs(x).max())
            for e in np.eye(3)])
        np.testing.assert_allclose(g_p_jacobian(tuple(x), 4.0, 0.45), numeric, rtol=1e-6,
                                   atol=1e-6 * np.abs(numeric).max())


def test_g_p_matches_eq26():
    """dg/dx g = (exp(r^p) / (T_c p))^2 (p x / r^p + (1 - p) x / r^2p) (eq. 26)."""
    x, T_c, p = np.array([0.3, -0.2, 0.1]), 4.0, 0.45
    r = np.linalg.norm(x)
    eq26 = (math.exp(r ** p) / (T_c * p)) ** 2 * (p * x / r ** p + (1 - p) * x / r ** (2 * p))
    np.testing.assert_allclose(np.array(g_p_jacobian(tuple(x), T_c, p)) @ g_p(tuple(x), T_c, p),
                               eq26, rtol=1e-12)


def test_predefined_time_of_the_nominal_system():
    """
    The nominal x' = -g_p(x) settles within T_c from any start (eq. 23).

    Its settling time is T(x0) = T_c (1 - exp(-|x0|^p)).
    """
    for r0 in (0.01, 1.0, 100.0):
        x, t, dt = (r0, 0.0, 0.0), 0.0, 1e-4
        while np.linalg.norm(x) > 1e-9 and t < 5.0:
            x = tuple(np.subtract(x, dt * np.array(g_p(x, 4.0, 0.45))))
            t += dt
        assert t < 4.0
        assert t == pytest.approx(4.0 * (1 - math.exp(-r0 ** 0.45)), abs=0.02)


def sliding_rate_residuals(scenario_name, kind, variant='consistent', samples=40):
    """Return |s'_numeric - s'_designed| at points of a closed-loop run, and the scale of s'."""
    scenario = load_scenario(scenario_name, controller=kind, duration=6.0,
                             parameters={'gptsmc.variant': variant})
    run = simulate(scenario)
    plant, reference = scenario.plant, scenario.reference
    law = scenario.controller.make_law()
    series = run.series
    law.anchor(0.0, error_state(series.p[0], series.w[0], reference.at(0.0), plant))
    residuals, scales = [], []
    indices = np.linspace(1, len(series.t) - 1, samples).astype(int)
    for k in indices:
        t, x = series.t[k], (series.p[k], series.w[k])
        e = error_state(x[0], x[1], reference.at(t), plant)
        if np.linalg.norm(e.x1) < 1e-4:        # g_p's Jacobian is stiff at the origin
            continue
        u = law.output(t, e, plant).u
        dp, dw = dynamics(t, x, u, plant)

        def s_at(tt, sign):
            p = tuple(np.add(x[0], sign * H * np.array(dp)))
            w = tuple(np.add(x[1], sign * H * np.array(dw)))
            return np.array(law.sliding(tt, error_state(p, w, reference.at(tt), plant)))

        numeric = (s_at(t + H, 1.0) - s_at(t - H, -1.0)) / (2 * H)
        designed = np.array(law.designed_s_rate(t, e, plant, plant.disturbance.at(t)))
        residuals.append(np.linalg.norm(numeric - designed))
        scales.append(np.linalg.norm(e.f2))
    return np.array(residuals), np.array(scales)


@pytest.mark.parametrize('scenario', ['upright', 'tracking'])
@pytest.mark.parametrize('kind', ['gptsmc', 'gsmc', 'gfntsmc'])
def test_closed_loop_s_dynamics_are_the_designed_ones(scenario, kind):
    residuals, scales = sliding_rate_residuals(scenario, kind)
    print(f"{scenario} {kind}: max |s'_numeric - s'_designed| = {residuals.max():.2e} "
          f'(|f2| up to {scales.max():.2f})')
    assert len(residuals) >= 10
    assert residuals.max() < 1e-5, residuals.max()
    assert scales.max() > 0.1           # the terms the law cancels are not small


@pytest.mark.parametrize('scenario', ['upright', 'tracking'])
def test_printed_eq32_does_not_produce_eq37(scenario):
    residuals, _ = sliding_rate_residuals(scenario, 'gptsmc', variant='printed')
    print(f"{scenario} gptsmc printed: max |s'_numeric - s'_eq37| = {residuals.max():.2e}")
    assert residuals.max() > 0.1, residuals.max()


@pytest.mark.parametrize('kind', list(ControllerKind))
def test_reanchoring_zeroes_s_anywhere(kind):
    scenario = load_scenario('tracking', controller=kind.value, duration=2.0)
    run = simulate(scenario)
    law = scenario.controller.make_law()
    k = 1234
    t = run.series.t[k]
    e = error_state(run.series.p[k], run.series.w[k], scenario.reference.at(t), scenario.plant)
    law.anchor(t, e)
    np.testing.assert_allclose(law.sliding(t, e), (0.0, 0.0, 0.0), atol=1e-15)


@pytest.mark.parametrize('gains, kwargs, match', [
    (GptsmcGains, {'T_c': 0.8, 'T': 0.8}, r'T_c must exceed T: T_c = 0.8 s <= T = 0.8 s'),
    (GptsmcGains, {'T_c': 0.5}, r'T_c must exceed T'),
    (GptsmcGains, {'p1': 0.5}, r'p1 must lie in \(0, 0.5\), got 0.5'),
    (GptsmcGains, {'p1': 0.0}, r'p1 must lie in \(0, 0.5\)'),
    (GptsmcGains, {'kappa': 0.0}, r'kappa must be > 0, got 0'),
    (GptsmcGains, {'kappa': -1.0}, r'kappa must be > 0'),
    (GptsmcGains, {'epsilon': float('nan')}, r'epsilon must be finite'),
    (GptsmcGains, {'T': float('inf')}, r'T must be finite'),
    (GptsmcGains, {'variant': 'paper'}, r'variant must be one of consistent, printed'),
    (GsmcGains, {'c': 0.0}, r'c must be > 0'),
    (GfntsmcGains, {'gamma2': 2.0}, r'gamma2 must lie in \(1, 2\)'),
    (GfntsmcGains, {'gamma1': 1.2}, r'gamma1 must exceed gamma2'),
])
def test_bad_gains_refused(gains, kwargs, match):
    with pytest.raises(ParameterError, match=match):
        gains(**kwargs)


def test_config_refusals_name_the_parameter():
    config = ControllerConfig()
    with pytest.raises(ParameterError, match=r'gptsmc.T_c must exceed T'):
        config.with_values({'gptsmc.T_c': 0.1})
    with pytest.raises(ParameterError, match=r'controller must be one of gptsmc, gsmc, gfntsmc'):
        config.with_values({'controller': 'pid'})
    with pytest.raises(ParameterError, match=r'unknown gsmc gain'):
        config.with_values({'gsmc.zeta': 1.0})
    assert replace(config).with_values({'controller': 'GSMC'}).kind is ControllerKind.GSMC
