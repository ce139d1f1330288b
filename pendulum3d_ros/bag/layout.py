"""
The Foxglove layout of a run: a 3D view of the pendulum beside the paper's Figs. 2-5.

Built with the SDK's typed layout classes (`foxglove.layouts`), so every key is one the app
reads. The 3D panel shows `/viz/markers` in `world`, following the body (`/viz/body`); the
plots: log10 ‖x1‖ (Fig. 3; Foxglove's Plot panel has no log axis, the `@log10` modifier of
the message path takes its place), s (Fig. 4), u (Fig. 5), the attitude MRP against the
command (Fig. 2). The recorder writes it next to every bag (`LAYOUT_NAME`); the package
installs the same file under share/pendulum3d_ros/foxglove/ (`foxglove/` in the source tree;
`test_viz.py` checks the two are equal).
"""

import json
from pathlib import Path

import foxglove.layouts as fl

LAYOUT_NAME = 'pendulum3d.foxglove.json'
_XYZ = 'xyz'
_COLOURS = ('#e34a33', '#31a354', '#3182bd')


def _plot(title: str, series) -> fl.SplitItem:
    """Return a plot of (path, label, colour, dashed) series against the header stamp."""
    return fl.SplitItem(content=fl.PlotPanel(title=title, config=fl.PlotConfig(
        paths=[fl.PlotSeries(value=path, label=label, color=colour, timestamp_method='headerStamp',
                             line_style='dashed' if dashed else 'solid')
               for path, label, colour, dashed in series],
        show_legend=True, legend_display='top')))


def _components(topic: str, field: str, symbol: str):
    return [(f'/{topic}.{field}.{c}', f'{symbol}{i + 1}', _COLOURS[i], False)
            for i, c in enumerate(_XYZ)]


def layout() -> fl.Layout:
    """Return the layout."""
    view = fl.ThreeDeePanel(title='pendulum (ghost: command)', config=fl.ThreeDeeConfig(
        follow_tf='body', fixed_frame='world', follow_mode='follow-position',
        camera_state=fl.ThreeDeeCameraState(distance=1.6, perspective=True, phi=70.0,
                                            theta_offset=30.0, target=(0.0, 0.0, 0.0)),
        topics={'/viz/markers': fl.BaseRendererRosMarkerTopicSettings(visible=True)}))
    attitude = [(f'/attitude_mrp.vector.{c}', f'p{i + 1}', _COLOURS[i], False)
                for i, c in enumerate(_XYZ)]
    attitude += [(f'/command_mrp.vector.{c}', f'p{i + 1} command', _COLOURS[i], True)
                 for i, c in enumerate(_XYZ)]
    plots = fl.SplitContainer(direction='column', items=[
        _plot('log10 ||x1|| (Fig. 3)', [('/error_norm.vector.x.@log10', 'log10 ||x1||',
                                         _COLOURS[2], False)]),
        _plot('sliding variable s (Fig. 4)', _components('s', 'vector', 's')),
        _plot('torque u [N m] (Fig. 5)', _components('torque', 'wrench.torque', 'u')),
        _plot('attitude MRP vs command (Fig. 2)', attitude)])
    return fl.Layout(content=fl.SplitContainer(direction='row', items=[
        fl.SplitItem(proportion=1.2, content=view), fl.SplitItem(proportion=1, content=plots)]))


def layout_text() -> str:
    """Return the layout file's text (indented JSON)."""
    return json.dumps(json.loads(layout().to_json()), indent=2) + '\n'


def write_layout(folder) -> Path:
    """Write the layout into `folder` as `LAYOUT_NAME`; return its path."""
    path = Path(folder) / LAYOUT_NAME
    path.write_text(layout_text(), encoding='utf-8')
    return path
