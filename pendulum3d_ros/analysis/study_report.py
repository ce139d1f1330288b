"""
The studies' figures and Markdown tables, from the results of `pendulum3d_ros.analysis.study`.

Matplotlib draws on its Agg canvas (`matplotlib.figure.Figure`, no pyplot).
"""

from __future__ import annotations

from typing import Dict

import numpy as np
from pendulum3d_ros.analysis.figure_style import CONTROLLER_COLOURS
from pendulum3d_ros.analysis.study import EFFORT_GAIN


def _figure(width=7.0, height=4.2):
    from matplotlib.figure import Figure
    figure = Figure(figsize=(width, height), layout='constrained')
    return figure, figure.add_subplot()


def cdf_figure(raw: Dict[str, dict], T_c: float, bound_sup: float, path, title: str):
    """Write the CDF of settling times per law, with T_c and the design's bound marked."""
    figure, ax = _figure()
    for name, metrics in raw.items():
        t = np.sort(np.where(np.isnan(metrics['settling_time_s']), np.inf,
                             metrics['settling_time_s']))
        ax.step(t, np.arange(1, len(t) + 1) / len(t), where='post', label=name)
    ax.axvline(T_c, color='k', linestyle='--', label=f"T_c = {T_c:g} s (paper's claim)")
    ax.axvline(bound_sup, color='C3', linestyle=':',
               label=f'design bound T + T_c e^(-tol^p1) = {bound_sup:.3f} s')
    ax.set_xlabel('settling time [s] (|x1| < tol to the end)')
    ax.set_ylabel('fraction of runs settled')
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend(loc='upper left', fontsize=8)
    figure.savefig(path, dpi=150)
    return path


def sweep_figure(result: dict, path):
    """Write worst and median settling per value against T_c and the design's bound."""
    rows = result['rows']
    v = [r['value'] for r in rows]

    def column(f):
        return [np.nan if f(r) is None else f(r) for r in rows]

    figure, ax = _figure()
    ax.plot(v, column(lambda r: r['settling_time_s']['max']), 'o-', label='worst settling')
    ax.plot(v, column(lambda r: r['settling_time_s']['median']), 's-', label='median settling')
    ax.plot(v, column(lambda r: r['T_c']), 'k--', label="T_c (paper's claim)")
    if any(r.get('bound_s') is not None for r in rows):
        ax.plot(v, column(lambda r: r.get('bound_s')), 'C3:', marker='^',
                label='design bound, worst run')
        ax.plot(v, column(lambda r: r.get('bound_sup_s')), 'C4-.',
                label='design bound over every start')
    ax.set_xlabel(result['param'])
    ax.set_ylabel('settling time [s]')
    ax.set_title(f'sweep of {result["param"]} (n = {rows[0]["n"]} per value)')
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    figure.savefig(path, dpi=150)
    return path


def pareto_figure(result: dict, path):
    """Write settling time against peak |u| of each law over its gain range (upright)."""
    figure, ax = _figure()
    for law, points in result['pareto'].items():
        pts = [(p['peak_torque_norm'], p['settling_time_s'], list(p['gain'].values())[0])
               for p in points if p['settling_time_s'] is not None]
        if not pts:
            continue
        x, y, g = zip(*pts)                       # in gain order: the peak is not monotonic
        line, = ax.plot(x, y, 'o-', label=f'{law}, {EFFORT_GAIN[law]} = {g[0]:.3g} ... '
                        f'{g[-1]:.3g}')
        for end in (0, len(g) - 1):
            ax.annotate(f'{g[end]:.3g}', (x[end], y[end]), textcoords='offset points',
                        xytext=(4, 4), fontsize=7, color=line.get_color())
    ax.set_xscale('log')
    ax.set_xlabel('peak |u| [N m]')
    ax.set_ylabel('settling time [s]')
    ax.set_title("upright: settling time vs peak torque over each law's gain range")
    ax.grid(True, alpha=0.3, which='both')
    ax.legend(fontsize=8)
    figure.savefig(path, dpi=150)
    return path


def _fmt(value, spec='{:.3f}'):
    return 'never' if value is None else spec.format(value)


def montecarlo_table(report: dict) -> str:
    """Return the Monte Carlo summary as a Markdown table, one row per law."""
    lines = ['| law | n | settle median [s] | p90 | p99 | max | over T_c | never | '
             'peak ‖u‖ median / max [N m] | crossed 180° | lost sliding | max ‖s‖ | '
             'runs/s | traj-steps/s |',
             '|---|---|---|---|---|---|---|---|---|---|---|---|---|---|']
    for name, r in report['controllers'].items():
        st = r['settling_time_s']
        runs_per_s = r['n'] / r['wall_time_s'] if r['wall_time_s'] else None
        lines.append(f'| {name} | {r["n"]} | {_fmt(st["median"])} | {_fmt(st["p90"])} | '
                     f'{_fmt(st["p99"])} | {_fmt(st["max"])} | {r["over_tc"]} | '
                     f'{r["never_settled"]} | {r["peak_torque_norm"]["median"]:.1f} / '
                     f'{r["peak_torque_norm"]["max"]:.1f} | {r["shadow_switches"]} | '
                     f'{r["sliding_lost"]} | {r["max_sliding_norm"]:.1e} | '
                     f'{_fmt(runs_per_s, "{:.0f}")} | '
                     f'{_fmt(r["trajectory_steps_per_s"], "{:,.0f}")} |')
    return '\n'.join(lines)


def sweep_table(result: dict) -> str:
    """Return the sweep as a Markdown table."""
    lines = [f'| {result["param"]} | n | over T_c | settle median [s] | worst [s] | T_c [s] | '
             'design bound (worst run) [s] | over own bound |',
             '|---|---|---|---|---|---|---|---|']
    for r in result['rows']:
        st = r['settling_time_s']
        lines.append(f'| {r["value"]:g} | {r["n"]} | {r["over_tc"]} | {_fmt(st["median"])} | '
                     f'{_fmt(st["max"])} | {r["T_c"]:g} | {_fmt(r.get("bound_s"))} | '
                     f'{r.get("over_bound", "-")} |')
    return '\n'.join(lines)


def compare_table(result: dict) -> str:
    """Return the equal-peak-torque comparison as a Markdown table."""
    lines = ['| scenario | law | tuned gain | peak ‖u‖ [N m] | settle [s] | final ‖x1‖ | '
             '∫‖u‖² dt [N² m² s] | TV of u [N m] | TV after settle [N m/s] |',
             '|---|---|---|---|---|---|---|---|---|']
    for scenario, laws in result['scenarios'].items():
        for law, r in laws.items():
            gain = ('paper' if not r['tuned_gain'] else
                    ', '.join(f'{k} = {v:.4g}' for k, v in r['tuned_gain'].items()))
            lines.append(f'| {scenario} | {law} | {gain} | {r["peak_torque_norm"]:.2f} | '
                         f'{_fmt(r["settling_time_s"])} | {r["final_attitude_error"]:.1e} | '
                         f'{r["energy_u2"]:.0f} | {r["torque_tv"]:.1f} | '
                         f'{_fmt(r["torque_tv_after_settle"], "{:.3g}")} |')
    return '\n'.join(lines)


def robustness_figure(result: dict, path):
    """Write the fraction of runs settled within T_c against the perturbation, per law."""
    figure, ax = _figure()
    for law in dict.fromkeys(r['controller'] for r in result['rows']):
        rows = [r for r in result['rows'] if r['controller'] == law]
        ax.plot([r['value'] for r in rows], [r['within_tc'] for r in rows], 'o-', label=law,
                color=CONTROLLER_COLOURS.get(law))
    ax.set_xlabel(f'perturbation.{result["perturb"]}')
    ax.set_ylabel(f'fraction settled within T_c = {result["T_c"]:g} s')
    ax.set_ylim(-0.03, 1.03)
    ax.set_title(f'robustness to {result["perturb"]} (n = {result["n"]} per law and value, '
                 f'seed {result["seed"]})')
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    figure.savefig(path, dpi=150)
    return path


def robustness_table(result: dict) -> str:
    """Return the robustness study as a Markdown table, one row per law and value."""
    lines = [f'| law | {result["perturb"]} | n | within T_c | within bound | never | '
             'settle median / p90 / max [s] | final ‖x1‖ median / max | max ‖s‖ | '
             'peak ‖u‖ [N m] | TV(u) settled median [N m/s] |',
             '|---|---|---|---|---|---|---|---|---|---|---|']
    for r in result['rows']:
        st, fe = r['settling_time_s'], r['final_error']
        lines.append(f'| {r["controller"]} | {r["value"]:g} | {r["n"]} | {r["within_tc"]:.3f} | '
                     f'{r["within_bound"]:.3f} | {r["never"]} | {_fmt(st["median"])} / '
                     f'{_fmt(st["p90"])} / {_fmt(st["max"])} | {fe["median"]:.1e} / '
                     f'{fe["max"]:.1e} | {r["max_s"]:.1e} | {r["peak_torque"]["max"]:.1f} | '
                     f'{_fmt(r["tv_after_settle"]["median"], "{:.3g}")} |')
    return '\n'.join(lines)
