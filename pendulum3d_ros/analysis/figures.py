"""
The paper's figures (section 4, Fig. 2-9) from recordings alone.

`plot_bags` draws Fig. 2-5 (upright) or Fig. 6-9 (tracking) with several bags overlaid, from
the series `pendulum3d_ros.analysis.recording` reads (decimated while read, so memory does
not grow with the bag).

Matplotlib draws on its Agg canvas (`matplotlib.figure.Figure`, no pyplot): no window ever
opens and no global state is touched.
"""

import math
from pathlib import Path
import re

import numpy as np
from pendulum3d_ros.analysis.figure_style import (CONTROLLER_COLOURS, DPI, FIRST_FIGURE,
                                                  FORMATS, OTHER_COLOURS)
from pendulum3d_ros.analysis.recording import (find_topics, MAX_PLOT_POINTS, read_recording,
                                               Recording, stderr_note, UNKNOWN_SCENARIO)
from pendulum3d_ros.core.exceptions import BagError
from pendulum3d_ros.core.exceptions import ParameterError
from pendulum3d_ros.plumbing.run_spec import DEFAULT_T_C


def decimate(t, y, max_points: int = MAX_PLOT_POINTS):
    """
    Return (t, y) with at most about ``max_points`` points, for plotting one line.

    Short series come back unchanged. Longer ones keep, per bucket of consecutive samples,
    the smallest and the largest y (so chattering and peaks stay visible), plus the first and
    last sample, in time order. NaN samples are never picked unless a bucket holds nothing
    else.
    """
    t = np.asarray(t)
    y = np.asarray(y)
    n = len(t)
    if n <= max_points:
        return t, y
    size = math.ceil(n / max(1, (max_points - 2) // 2))
    full = n // size * size
    keep = [np.array([0, n - 1])]
    for start, block in ((0, y[:full].reshape(-1, size)), (full, y[full:].reshape(1, -1))):
        if block.size == 0:
            continue
        base = start + np.arange(block.shape[0]) * size
        keep.append(base + np.argmin(np.where(np.isnan(block), np.inf, block), axis=1))
        keep.append(base + np.argmax(np.where(np.isnan(block), -np.inf, block), axis=1))
    index = np.unique(np.concatenate(keep))
    return t[index], y[index]


def _colours(recordings) -> list:
    used = set()
    colours = []
    others = iter(OTHER_COLOURS)
    for recording in recordings:
        colour = CONTROLLER_COLOURS.get(recording.controller)
        if colour is None or colour in used:
            colour = next(others, None) or f'C{len(colours) % 10}'
        used.add(colour)
        colours.append(colour)
    return colours


def _labels(recordings) -> list:
    labels = [r.label for r in recordings]
    return [f'{label} ({r.path.name})' if labels.count(label) > 1 else label
            for label, r in zip(labels, recordings)]


def _safe_name(name: str) -> str:
    return re.sub(r'[^A-Za-z0-9_.-]+', '_', name) or UNKNOWN_SCENARIO


def new_figure(rows: int, columns: int, height: float, width: float = 8.0):
    """Return (figure, axes rows x columns, sharing x) on the Agg canvas, no pyplot."""
    from matplotlib.figure import Figure

    figure = Figure(figsize=(width, height), dpi=DPI)
    axes = figure.subplots(rows, columns, sharex=True, squeeze=False)
    return figure, axes


def finish_figure(figure, axes, title: str, path: Path) -> Path:
    """Grid, label t, title and save a `new_figure` to ``path``; return ``path``."""
    for ax in axes.flat:
        ax.grid(True, which='major', alpha=0.4)
    for ax in axes[-1]:
        ax.set_xlabel('t [s] (sim time)')
    figure.suptitle(title)
    figure.tight_layout()
    figure.savefig(path, dpi=DPI)
    return path


def _line(ax, t, values, **style) -> None:
    ax.plot(*decimate(t, values), linewidth=1.1, **style)


def _same_series(a, b) -> bool:
    return a is not None and b is not None and a[0].shape == b[0].shape and bool(
        np.allclose(a[0], b[0]) and np.allclose(a[1], b[1]))


def _figure_attitude(runs, number, scenario, path) -> Path:
    figure, axes = new_figure(3, 1, 7.5)
    first_command = None
    for (recording, label, colour), series in runs:
        t, p = series['attitude_mrp']
        command = series.get('command_mrp')
        for i in range(3):
            _line(axes[i, 0], t, p[:, i], color=colour, label=label)
        if command is None:
            continue
        if first_command is None:
            first_command = command
            style, command_label = {'color': 'black'}, 'command'
        elif _same_series(first_command, command):
            continue
        else:
            style, command_label = {'color': colour}, f'command ({label})'
        for i in range(3):
            _line(axes[i, 0], command[0], command[1][:, i], linestyle='--',
                  label=command_label, **style)
    for i in range(3):
        axes[i, 0].set_ylabel(f'$p_{i + 1}$ [-]')
    axes[0, 0].legend(loc='best', fontsize='small')
    return finish_figure(figure, axes, f'Fig. {number}: controlled attitude (MRP), {scenario}',
                         path)


def _figure_errors(runs, number, scenario, path, t_cs, tol) -> Path:
    figure, axes = new_figure(2, 2, 6.5, width=11.0)
    smallest, largest = [math.inf, math.inf], [0.0, 0.0]
    for (recording, label, colour), series in runs:
        t, norms = series['norms']
        for row in range(2):
            for column in range(2):
                _line(axes[row, column], t, norms[:, row], color=colour, label=label)
            positive = norms[:, row][np.isfinite(norms[:, row]) & (norms[:, row] > 0.0)]
            if positive.size:
                smallest[row] = min(smallest[row], float(positive.min()))
                largest[row] = max(largest[row], float(positive.max()))
    for row in range(2):
        axes[row, 1].set_yscale('log')
        if math.isfinite(smallest[row]):
            # Down to the smallest value, but no further than 12 decades below the peak.
            axes[row, 1].set_ylim(bottom=0.5 * max(smallest[row], largest[row] * 1e-12))
        for column in range(2):
            ax = axes[row, column]
            for t_c in t_cs:
                ax.axvline(t_c, color='0.3', linestyle='--', linewidth=1.0)
                ax.annotate('$T_c$' if len(t_cs) == 1 else f'$T_c$ = {t_c:g} s',
                            xy=(t_c, 1.0), xycoords=('data', 'axes fraction'),
                            xytext=(3, -12), textcoords='offset points', color='0.3')
    for column in range(2):
        axes[0, column].axhline(tol, color='0.3', linestyle=':', linewidth=1.2,
                                label=f'settle tol {tol:g}')
        axes[0, column].set_ylabel(r'$\|x_1\|$ [-]' + (' (log)' if column else ''))
        axes[1, column].set_ylabel(r'$\|x_2\|$ [rad/s]' + (' (log)' if column else ''))
    axes[0, 1].legend(loc='best', fontsize='small')
    return finish_figure(figure, axes,
                         f'Fig. {number}: attitude and angular velocity error norms, '
                         f'{scenario}', path)


def _figure_components(runs, key, symbol, unit, what, number, scenario, path) -> Path:
    figure, axes = new_figure(3, 1, 7.5)
    for (recording, label, colour), series in runs:
        t, values = series[key]
        for i in range(3):
            _line(axes[i, 0], t, values[:, i], color=colour, label=label)
    for i in range(3):
        axes[i, 0].set_ylabel(f'${symbol}_{i + 1}$ {unit}')
    axes[0, 0].legend(loc='best', fontsize='small')
    return finish_figure(figure, axes, f'Fig. {number}: {what}, {scenario}', path)


def _plot_series(recording: Recording) -> dict:
    series = {}
    for name in ('attitude_mrp', 'command_mrp', 's', 'torque'):
        arrays = recording.arrays(name)
        if arrays is not None:
            series[name] = arrays
    norms = recording.arrays('error_norm')
    if norms is not None:
        series['norms'] = (norms[0], norms[1][:, :2])
    else:
        joined = recording.arrays('norms')         # ||x1||, ||x2|| joined while reading
        if joined is not None:
            series['norms'] = (joined[0], joined[1][:, :2])
    return series


def _read_for_plot(bag_dir, note) -> Recording:
    names = ['attitude_mrp', 'command_mrp', 's', 'torque', 'active_controller', 'error_norm']
    if 'error_norm' in find_topics(bag_dir, ['error_norm']):
        return read_recording(bag_dir, names, note)
    return read_recording(bag_dir, names + ['x1', 'x2'], note, norms=True)


def plot_bags(bags, out, fmt: str = 'png', note=stderr_note) -> list:
    """
    Draw the paper's four figures per scenario, every bag of that scenario overlaid.

    Upright: ``OUT/upright_fig2_attitude``, ``fig3_errors``, ``fig4_sliding``,
    ``fig5_torque``; tracking: the same as ``fig6``..``fig9``; a bag whose custom_data names
    no scenario goes to ``run_fig2``..``fig5``, another scenario name gets fig2..fig5 under
    its own name. Fig. 3 shows ||x1|| and ||x2|| (from /error_norm, else from /x1 and /x2 at
    the stamps both have) linear on the left and logarithmic on the right, with T_c
    (custom_data, else `run_spec.DEFAULT_T_C`) as a dashed vertical line and the settle
    tolerance (custom_data, else RunSpec's) dotted on ||x1||.
    A figure whose series a bag lacks leaves that bag out (with a note).

    :param bags: bag folders (or .mcap files).
    :param out: folder for the figures (created if missing).
    :param fmt: one of `FORMATS`.
    :returns: the paths written, in order.
    :raises BagError: when a path is not a bag.
    """
    if fmt not in FORMATS:
        raise ParameterError(f'format must be one of {", ".join(FORMATS)}, not {fmt!r}')
    bags = list(bags)
    if not bags:
        raise BagError('no bag to plot')
    recordings = [_read_for_plot(b, note) for b in bags]
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    groups = {}
    for recording in recordings:
        groups.setdefault(recording.scenario, []).append(recording)
    written = []
    for scenario, members in groups.items():
        written += _plot_scenario(scenario, members, out, fmt, note)
    return written


def _plot_scenario(scenario, members, out: Path, fmt: str, note) -> list:
    first = FIRST_FIGURE.get(scenario, 2)
    stem = _safe_name(scenario)
    runs = [((r, label, colour), _plot_series(r))
            for r, label, colour in zip(members, _labels(members), _colours(members))]
    t_cs = sorted({r.run.t_c for r in members})
    if any(r.run.T_c is None for r in members):
        note(f'scenario {scenario}: a bag has no T_c in custom_data; drawing T_c = '
             f'{DEFAULT_T_C} s for it')
    tols = sorted({r.run.spec.settle_tol for r in members})
    tol = tols[0]
    written = []
    specs = (
        ('attitude_mrp', 'attitude', lambda rs, n, p: _figure_attitude(rs, n, scenario, p)),
        ('norms', 'errors', lambda rs, n, p: _figure_errors(rs, n, scenario, p, t_cs, tol)),
        ('s', 'sliding', lambda rs, n, p: _figure_components(
            rs, 's', 's', '', 'sliding variable', n, scenario, p)),
        ('torque', 'torque', lambda rs, n, p: _figure_components(
            rs, 'torque', 'u', '[N m]', 'control torque', n, scenario, p)),
    )
    for offset, (key, what, draw) in enumerate(specs):
        number = first + offset
        present = [run for run in runs if key in run[1]]
        for (recording, _, _), series in runs:
            if key not in series:
                note(f'bag {recording.path} has no series for fig. {number} ({what}); '
                     'left out of it')
        if not present:
            continue
        written.append(draw(present, number, out / f'{stem}_fig{number}_{what}.{fmt}'))
    return written
