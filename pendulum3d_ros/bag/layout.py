"""
The layout of a run for Foxglove and Lichtblick: a 3D view of the pendulum beside Figs. 2-5.

Plain JSON in the classic layout format, the one both apps import: `configById` (a panel's
config by its id, `<panel type>!<name>`), `globalVariables`, `userNodes`, `playbackConfig` and
`layout`, the panels' arrangement as a react-mosaic tree (binary splits: `first`, `second`,
`direction`, `splitPercentage` of the first). Lichtblick refuses a file without the first four
(`validateLayoutData`, `test_layout.py` mirrors it); foxglove-sdk's layout classes write
another format (`version`, `content`), which Lichtblick does not import.

The 3D panel renders `/viz/markers` in `world` and follows `world`: the camera keeps world up
(n3) up. Following `body` ties the camera to the body's axes, upside down at the start
(Lichtblick fixes the camera's orientation at the body's attitude when it first sees the frame,
even in follow-position: CameraStateSettings.ts). The apps' own
axes and labels of `world` and `body` are off: both frames sit at the pivot, and the labelled
axes hide the rod and, once it swings up, the body; the markers draw the body's axes. The
plots: log10 ||x1|| (Fig. 3; the Plot panel has no log axis, the `@log10` modifier of the
message path takes its place), s (Fig. 4), u (Fig. 5), the attitude MRP against the command
(Fig. 2, the command lighter, and dashed where the app draws dashes), two rows of two, each
with axis titles (`xAxisLabel`, `yAxisLabel`) and its legend in a narrow column on the left
(`sidebarDimension` is its width there; on top it is its height, 240 px unless set): a plot
is half the window's height, room for the six entries of Fig. 2 (four stacked plots cut the
last entry off at 900 px). The 3D panel preloads the transforms
(`scene.transforms.enablePreloading`), which Lichtblick recommends on open otherwise. A
panel's title is under both apps' keys (Foxglove's `foxglovePanelTitle`, Lichtblick's
`lichtblickPanelTitle`): each app keeps the key it does not read.

Below the 3D view, the Diagnostics summary panel (`DiagnosticSummary`, both apps' id) lists
each node's loop health from /diagnostics (`ros/diagnostics.py`), worst level first.

The recorder writes it next to every bag (`LAYOUT_NAME`); the package installs the same file
under share/pendulum3d_ros/foxglove/ (`foxglove/` in the source tree; `test_viz.py` checks
the two are equal).
"""

import json
from pathlib import Path

from pendulum3d_ros.plumbing.topic_table import BODY_FRAME, WORLD_FRAME

LAYOUT_NAME = 'pendulum3d.foxglove.json'
_XYZ = 'xyz'
_COLOURS = ('#e34a33', '#31a354', '#3182bd')
_LIGHT = ('#fdbb84', '#a1d99b', '#9ecae1')     # the command's, lighter than the attitude's
_LEGEND_WIDTH = 150                            # px: the left legend, a 10-character label


def _titled(title: str, config: dict) -> dict:
    return {'foxglovePanelTitle': title, 'lichtblickPanelTitle': title, **config}


def _series(path: str, label: str, colour: str, dashed: bool = False) -> dict:
    return {'value': path, 'enabled': True, 'label': label, 'color': colour,
            'timestampMethod': 'headerStamp', 'showLine': True,
            'lineStyle': 'dashed' if dashed else 'solid'}


def _plot(title: str, series: list, y_label: str) -> dict:
    """Return a Plot panel's config: `series` against the header stamp, legend on the left."""
    return _titled(title, {
        'paths': series, 'xAxisVal': 'timestamp', 'isSynced': True,
        'xAxisLabel': 'sim time t [s]', 'yAxisLabel': y_label,
        'showLegend': True, 'legendDisplay': 'left', 'sidebarDimension': _LEGEND_WIDTH,
        'showPlotValuesInLegend': False, 'showXAxisLabels': True, 'showYAxisLabels': True})


def _components(topic: str, field: str, symbol: str) -> list:
    return [_series(f'/{topic}.{field}.{c}', f'{symbol}{i + 1}', _COLOURS[i])
            for i, c in enumerate(_XYZ)]


def _view() -> dict:
    """Return the 3D panel's config."""
    hidden = {'visible': False}
    return _titled('pendulum (ghost: command)', {
        'followTf': WORLD_FRAME, 'followMode': 'follow-pose', 'fixedFrame': WORLD_FRAME,
        'cameraState': {'distance': 1.6, 'perspective': True, 'phi': 70.0, 'thetaOffset': 30.0,
                        'target': [0.0, 0.0, 0.0], 'targetOffset': [0.0, 0.0, 0.0],
                        'targetOrientation': [0.0, 0.0, 0.0, 1.0]},
        # `visible` of all frames is Foxglove's; the per-frame entries below are both apps'.
        # Preloading: every transform of the bag is read at open, so a seek finds the pose
        # (without it both apps recommend it on open).
        'scene': {'transforms': {'showLabel': False, 'visible': False,
                                 'enablePreloading': True}},
        'transforms': {f'frame:{WORLD_FRAME}': hidden, f'frame:{BODY_FRAME}': hidden},
        'topics': {'/viz/markers': {'visible': True}},
        # A floor of 0.1 m squares below the hanging body, level in world.
        'layers': {'grid': {
            'layerId': 'foxglove.Grid', 'instanceId': 'grid', 'label': 'Grid', 'visible': True,
            'frameId': WORLD_FRAME, 'size': 1.5, 'divisions': 15, 'lineWidth': 1.0,
            'color': '#248eff', 'position': [0.0, 0.0, -0.35], 'rotation': [0.0, 0.0, 0.0],
            'order': 1}}})


def _diagnostics() -> dict:
    """Return the Diagnostics summary panel's config: every node's loop health, worst first."""
    return _titled('loop health (/diagnostics)', {
        'topicToRender': '/diagnostics', 'minLevel': 0, 'pinnedIds': [],
        'hardwareIdFilter': '', 'sortByLevel': True})


def _grid(ids: list) -> dict:
    """Return the four plots as two rows of two: tall enough for six legend entries."""
    return {'direction': 'column', 'splitPercentage': 50.0,
            'first': {'direction': 'row', 'first': ids[0], 'second': ids[1],
                      'splitPercentage': 50.0},
            'second': {'direction': 'row', 'first': ids[2], 'second': ids[3],
                       'splitPercentage': 50.0}}


def layout() -> dict:
    """Return the classic layout data of a run."""
    attitude = [_series(f'/attitude_mrp.vector.{c}', f'p{i + 1}', _COLOURS[i])
                for i, c in enumerate(_XYZ)]
    attitude += [_series(f'/command_mrp.vector.{c}', f'p{i + 1} cmd', _LIGHT[i], dashed=True)
                 for i, c in enumerate(_XYZ)]
    plots = {
        'Plot!x1': _plot('log10 ||x1|| (Fig. 3)', [
            _series('/error_norm.vector.x.@log10', 'log ||x1||', _COLOURS[2])], 'log10 ||x1||'),
        'Plot!s': _plot('sliding variable s (Fig. 4)', _components('s', 'vector', 's'),
                        's [1/s]'),
        'Plot!u': _plot('torque u [N m] (Fig. 5)', _components('torque', 'wrench.torque', 'u'),
                        'u [N m]'),
        'Plot!p': _plot('attitude MRP vs command (Fig. 2)', attitude, 'p (MRP)'),
    }
    return {
        'configById': {'3D!pendulum': _view(), 'DiagnosticSummary!health': _diagnostics(),
                       **plots},
        'globalVariables': {},
        'userNodes': {},
        'playbackConfig': {'speed': 1.0},
        'layout': {'direction': 'row',
                   'first': {'direction': 'column', 'first': '3D!pendulum',
                             'second': 'DiagnosticSummary!health', 'splitPercentage': 75.0},
                   'second': _grid(list(plots)), 'splitPercentage': 50.0},
    }


def layout_text() -> str:
    """Return the layout file's text (indented JSON)."""
    return json.dumps(layout(), indent=2) + '\n'


def write_layout(folder) -> Path:
    """Write the layout into `folder` as `LAYOUT_NAME`; return its path."""
    path = Path(folder) / LAYOUT_NAME
    path.write_text(layout_text(), encoding='utf-8')
    return path
