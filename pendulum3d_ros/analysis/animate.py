"""
`pendulum3d bag animate`: the pendulum in 3D beside a running ‖x1‖ trace, from bags alone.

Each bag gives its attitude (/attitude_mrp), its command (/command_mrp, drawn as a
translucent ghost) and ‖x1‖ (/error_norm x), all at the plot rate; the rod goes from the
pivot to the centre of mass r_cm of the bag's scenario (the default model when the bag names
none). Several bags are drawn side by side, one 3D view each, over one shared ‖x1‖ axis (log
scale) in the bag's colour, all at the same sim time. GIF through pillow; MP4 through the
ffmpeg binary that imageio-ffmpeg ships; PNG: the single frame at `at` (default the end).
"""

import math
from pathlib import Path

from matplotlib import animation
from matplotlib import pyplot as plt
import numpy as np
from pendulum3d_ros.analysis.recording import read_recording
from pendulum3d_ros.core import config
from pendulum3d_ros.core.exceptions import BagError, ParameterError
from pendulum3d_ros.plumbing.scene import pose
from tqdm import tqdm

FORMATS = ('.gif', '.mp4', '.png')
_SERIES = ('attitude_mrp', 'command_mrp', 'error_norm')
_CAPACITY = 1_000_000          # samples per series kept exactly (10^4 s at the plot rate)
_COLOURS = ('#1f77b4', '#d62728', '#2ca02c', '#9467bd', '#ff7f0e', '#8c564b')
_AXIS_COLOURS = ('#e34a33', '#31a354', '#3182bd')


class _Run:
    """One bag's series, sampled at any sim time (the newest sample at or before it)."""

    def __init__(self, bag_dir, **note):
        recording = read_recording(bag_dir, names=_SERIES, capacity=_CAPACITY, **note)
        missing = [n for n in _SERIES if recording.arrays(n) is None]
        if missing:
            raise BagError(f'bag {bag_dir} has no /{", /".join(missing)}: nothing to animate')
        self.label = f'{recording.scenario} {recording.label}'
        self.t, self.p = recording.arrays('attitude_mrp')
        self.t_c, self.p_c = recording.arrays('command_mrp')
        self.t_e, norms = recording.arrays('error_norm')
        self.x1 = np.maximum(norms[:, 0], 1e-12)
        try:
            self.r_cm = tuple(config.load_scenario(recording.scenario).plant.r_cm)
        except Exception:           # a scenario not shipped here: the default model's
            self.r_cm = tuple(config.load_scenario('upright').plant.r_cm)

    @staticmethod
    def _at(t, values, time):
        return values[max(0, int(np.searchsorted(t, time, side='right')) - 1)]

    def at(self, time):
        """Return (attitude p, command p_c) at sim time `time`."""
        return tuple(self._at(self.t, self.p, time)), tuple(self._at(self.t_c, self.p_c, time))


def _body_lines(ax, r_cm, alpha):
    """Return the artists of one body: rod, centre of mass, three axes."""
    rod, = ax.plot([], [], [], color='0.35', lw=3, alpha=alpha)
    cm, = ax.plot([], [], [], 'o', color='#f28e2b', ms=12, alpha=alpha)
    axes = [ax.plot([], [], [], color=c, lw=2, alpha=alpha)[0] for c in _AXIS_COLOURS]
    return rod, cm, axes


def _draw_body(lines, p, r_cm):
    rod, cm, axes = lines
    where, body_axes = pose(p, r_cm)
    rod.set_data_3d([0.0, where[0]], [0.0, where[1]], [0.0, where[2]])
    cm.set_data_3d([where[0]], [where[1]], [where[2]])
    length = 0.5 * math.sqrt(sum(c * c for c in r_cm))
    for line, axis in zip(axes, body_axes):
        line.set_data_3d(*([where[i], where[i] + length * axis[i]] for i in range(3)))


def animate(bags, out, speed: float = 1.0, fps: int = 20, at=None, note=None) -> Path:
    """
    Render `bags` into `out` (.gif, .mp4, or .png for the frame at sim time `at`).

    `speed` is sim seconds per second of the clip; `fps` its frames per second.
    """
    out = Path(out)
    if out.suffix.lower() not in FORMATS:
        raise ParameterError(f'--out {out}: the format is taken from the extension, one of '
                             f'{", ".join(FORMATS)}')
    if not speed > 0 or not math.isfinite(speed) or not fps >= 1:
        raise ParameterError(f'need speed > 0 and fps >= 1, got speed {speed}, fps {fps}')
    kwargs = {} if note is None else {'note': note}
    runs = [_Run(b, **kwargs) for b in bags]
    end = max(run.t[-1] for run in runs)
    n = len(runs)
    single = n == 1
    figure = plt.figure(figsize=(3.4 * (n + single), 3.6 if single else 6.0), dpi=72)
    grid = figure.add_gridspec(1 if single else 2, n + single,
                               height_ratios=None if single else (2.8, 1))
    views, trace_lines = [], []
    trace = figure.add_subplot(grid[0, 1] if single else grid[1, :])
    trace.set_yscale('log')
    trace.set_xlim(0.0, end)
    trace.set_ylim(max(1e-10, min(run.x1.min() for run in runs) / 2),
                   2 * max(run.x1.max() for run in runs))
    trace.set_xlabel('t [s]')
    trace.set_ylabel('||x1||')
    trace.grid(True, which='major', alpha=0.3)
    cursor = trace.axvline(0.0, color='0.5', lw=1)
    for i, run in enumerate(runs):
        colour = _COLOURS[i % len(_COLOURS)]
        ax = figure.add_subplot(grid[0, i], projection='3d')
        reach = 1.05 * math.sqrt(sum(c * c for c in run.r_cm))
        for setter in (ax.set_xlim, ax.set_ylim, ax.set_zlim):
            setter(-reach, reach)
        ax.set_box_aspect((1, 1, 1))
        ax.view_init(elev=20, azim=35)
        ax.set_title(run.label, color=colour, fontsize=9)
        ax.plot([0], [0], [0], 'ko', ms=5)
        ax.quiver(-reach, -reach, 0.6 * reach, 0, 0, -0.4 * reach, color='0.4')   # gravity
        for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
            axis.set_ticklabels([])
            axis.set_pane_color((0.96, 0.96, 0.96, 1.0))
        views.append((_body_lines(ax, run.r_cm, 1.0), _body_lines(ax, run.r_cm, 0.25)))
        trace_lines.append(trace.plot([], [], color=colour, lw=1.5, label=run.label)[0])
    trace.legend(loc='upper right', fontsize=8)
    clock = figure.text(0.01, 0.97, '', fontsize=11, va='top')
    figure.tight_layout()
    frames = int(math.floor(end * fps / speed)) + 1

    def draw(frame: int):
        time = min(end, frame * speed / fps) if at is None else at
        for run, (body, ghost), line in zip(runs, views, trace_lines):
            p, p_c = run.at(time)
            _draw_body(body, p, run.r_cm)
            _draw_body(ghost, p_c, run.r_cm)
            shown = run.t_e <= time
            line.set_data(run.t_e[shown], run.x1[shown])
        cursor.set_xdata([time, time])
        clock.set_text(f't = {time:5.2f} s')

    out.parent.mkdir(parents=True, exist_ok=True)
    try:
        if out.suffix.lower() == '.png':
            at = end if at is None else at
            draw(0)
            figure.savefig(out)
            return out
        writer = _writer(out.suffix.lower(), fps)
        clip = animation.FuncAnimation(figure, draw, frames=frames, blit=False)
        with tqdm(total=frames, unit='frame', desc=out.name) as bar:
            clip.save(out, writer=writer, progress_callback=lambda i, total: bar.update(1))
    finally:
        plt.close(figure)
    return out


def _writer(suffix: str, fps: int):
    if suffix == '.gif':
        return animation.PillowWriter(fps=fps)
    import imageio_ffmpeg
    plt.rcParams['animation.ffmpeg_path'] = imageio_ffmpeg.get_ffmpeg_exe()
    # yuv420p (what players expect) needs even sizes: pad by a pixel where odd.
    return animation.FFMpegWriter(fps=fps, codec='libx264', extra_args=[
        '-vf', 'pad=ceil(iw/2)*2:ceil(ih/2)*2', '-pix_fmt', 'yuv420p'])
