"""
Where the predefined time survives the real world: the laws under one perturbation's values.

`robustness` runs, for each law and each value of one field of `core.perturbation`, the Monte
Carlo of `study.montecarlo` (the same seeded starts, the batch engine, the same runner) with
the plant perturbed, and summarizes per law and value: within T_c, within the design's bound,
settling, final error, max |s|, peak torque, the torque's total variation after settling.
Every perturbation at zero is `study montecarlo`, number for number.

What the switching gain covers (eq. 37-41): the s-dynamics s' = df1/dx2 B d - kappa sat(s)
(eq. 37) keep the sliding when kappa > |df1/dx2| |B| rho (eq. 40), df1/dx2 = Sigma(x1) / 4 with
|Sigma(x1)| = 1 + |x1|^2 and |B| = 1 / lambda_min(J). So kappa covers disturbances up to
rho_max(|x1|) = 4 kappa lambda_min(J) / (1 + |x1|^2), whatever their frequency; with
sat(s) = s / (|s| + epsilon) instead of s / |s|, s stays in a layer of about
epsilon a / (kappa - a), a = |df1/dx2 B d|, not at zero. All three laws use the GPTSMC's
kappa and epsilon. No bound covers saturation, model error, noise or delay: the paper assumes
none of them.
"""

from __future__ import annotations

from typing import Optional, Sequence

import numpy as np
from pendulum3d_ros.analysis.study import (design_bound_sup, initial_conditions,
                                           montecarlo_summary, run_batch, Runner,
                                           settling_summary, SLIDING_LOST, study_scenario)
from pendulum3d_ros.core.error_dynamics import DEFAULT_LIFT_LIMIT
from pendulum3d_ros.core.perturbation import Perturbation, with_value
from pendulum3d_ros.core.summary import SETTLE_TOL


def kappa_bound(scenario) -> dict:
    """Return the disturbance bound of eq. (40) for the scenario's kappa and plant."""
    gains, plant = scenario.controller.gptsmc, scenario.plant
    j_min = float(np.linalg.eigvalsh(np.array(plant.inertia)).min())
    rho = plant.disturbance.bound()

    def rho_max(x1_norm):
        return 4.0 * gains.kappa * j_min / (1.0 + x1_norm ** 2)      # eq. (40) solved for rho

    return {'kappa': gains.kappa, 'epsilon': gains.epsilon, 'rho': rho,
            'rho_max_at_x1_0': rho_max(0.0), 'rho_max_at_x1_1': rho_max(1.0),
            'disturbance_scale_max': [rho_max(1.0) / rho, rho_max(0.0) / rho] if rho else None,
            'text': (f'kappa = {gains.kappa:g}, epsilon = {gains.epsilon:g} (all three laws): '
                     f'eq. (40) kappa > |Sigma(x1)/4| |J^-1| rho holds for rho < '
                     f'{rho_max(1.0):.3g} N m at |x1| = 1 and {rho_max(0.0):.3g} N m at '
                     f"x1 = 0, any frequency; the paper's rho = |d| = {rho:.4g} N m, so "
                     f'disturbance_scale up to {rho_max(1.0) / rho:.3g} ... '
                     f'{rho_max(0.0) / rho:.3g} is within the design. No bound covers '
                     'saturation, model error, noise or delay.')}


def as_parameter(name: str, value: float):
    """Return a value of perturbation `name` as its parameter's type (delay_steps: int)."""
    with_value(Perturbation(), name, value)        # refuses an unknown name, 1.5 steps
    return int(value) if name == 'delay_steps' else float(value)


def robustness_row(controller: str, value, outcome: dict, T_c: float, bound_sup: float) -> dict:
    """Return the JSON row of one law and value: shares settled, settling, final error, ..."""
    m = outcome['metrics']
    settling = np.nan_to_num(m['settling_time_s'], nan=np.inf)
    n = len(settling)
    summary = montecarlo_summary(outcome, T_c)
    final = m['final_attitude_error']
    return {
        'controller': controller, 'value': value, 'n': n,
        'within_tc': float(np.sum(settling <= T_c)) / n,
        'within_bound': float(np.sum(settling <= bound_sup)) / n,
        'never': summary['never_settled'],
        'settling_time_s': settling_summary(m['settling_time_s']),
        'final_error': {'median': float(np.median(final)), 'max': float(np.max(final))},
        'max_s': summary['max_sliding_norm'],
        'sliding_lost': summary['sliding_lost'],
        'peak_torque': summary['peak_torque_norm'],
        'tv_after_settle': summary['torque_tv_after_settle'],
        'wall_time_s': outcome['wall_time_s'],
    }


def robustness(controllers: Sequence[str], perturb: str, values: Sequence, n: int, seed: int,
               runner: Runner, omega_max: float = 1.0, duration: float = 10.0,
               parameters: Optional[dict] = None, settle_tol: float = SETTLE_TOL,
               lift_limit: Optional[float] = DEFAULT_LIFT_LIMIT) -> dict:
    """
    Return {'perturb', 'rows': [...], ...}: each law under each value of `perturb`.

    `parameters` may hold controller parameters and fixed ``perturbation.*`` settings (the
    per_axis flag, the noise seed, a second perturbation) under the swept one.
    """
    values = [as_parameter(perturb, v) for v in values]
    p0, w0 = initial_conditions(n, seed, omega_max)
    rows, bound = [], None
    for name in controllers:
        for value in values:
            scenario = study_scenario(name, duration, {**(parameters or {}),
                                                       f'perturbation.{perturb}': value})
            gains = scenario.controller.gptsmc
            bound_sup = design_bound_sup(gains.T, gains.T_c, gains.p1, settle_tol)
            bound = bound or kappa_bound(scenario)
            outcome = run_batch(scenario, p0, w0, runner, settle_tol, lift_limit,
                                desc=f'{name} {perturb}={value:g}')
            rows.append(robustness_row(name, value, outcome, gains.T_c, bound_sup))
    return {'perturb': perturb, 'values': values, 'n': int(n), 'seed': seed,
            'omega_max': omega_max, 'duration': duration, 'settle_tol': settle_tol,
            'lift_limit': lift_limit, 'T_c': gains.T_c, 'bound_sup_s': bound_sup,
            'sliding_lost_above': SLIDING_LOST, 'kappa_bound': bound, 'rows': rows}


def thresholds(result: dict, fraction: float = 0.99) -> dict:
    """
    Return per law the first value away from the paper's setting with within_tc < fraction.

    None: no value falls below. Away from the paper's setting is downwards for the saturation
    (none = infinitely high), else by the distance from the field's default (0 or scale 1).
    """
    name = result['perturb']
    default = getattr(Perturbation(), name)

    def distance(value):
        return -value if name == 'saturation' else abs(value - default)

    out = {}
    for row in sorted(result['rows'], key=lambda r: distance(r['value'])):
        law = row['controller']
        if out.get(law) is None:
            out[law] = row['value'] if row['within_tc'] < fraction else None
    return out
