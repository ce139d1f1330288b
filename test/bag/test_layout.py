"""
The layout file against what Foxglove and Lichtblick import: the classic layout data.

`validate_layout_data` mirrors Lichtblick's importer, `validateLayoutData` in
packages/suite-base/src/util/layout.ts (the function that refused the foxglove-sdk file with
"missing or invalid fields: ..."), with `isMosaicNode` and `isLayoutNode` of
packages/suite-base/src/util/layoutTree.ts; it is checked to refuse the old file with the
message Lichtblick showed. The panels' config keys are checked against the types the two
panels read (Lichtblick's panels/ThreeDeeRender/IRenderer.ts `RendererConfig`,
panels/Plot/utils/config.ts `PlotConfig` and `PlotPath`, renderables/FrameAxes.ts for the
frames' `frame:<id>` entries): a series without `enabled: true` is not drawn there.
"""

import json
from numbers import Real
import re

from helpers.paths import REPO
from pendulum3d_ros.bag.layout import layout, LAYOUT_NAME, layout_text, write_layout
import pytest

PANEL_TYPES = {'3D', 'Plot', 'DiagnosticSummary'}
FOLLOW_MODES = {'follow-pose', 'follow-position', 'follow-none'}    # IRenderer.ts FollowMode
LEGENDS = {'floating', 'top', 'left'}                               # PlotLegendDisplay
TIMESTAMP_METHODS = {'receiveTime', 'headerStamp'}                  # util/time.ts


def _object(value) -> bool:
    """Return JS isPlainObject: an object, not null, not an array."""
    return isinstance(value, dict)


def _number(value) -> bool:
    """Return JS `typeof value === 'number'`."""
    return isinstance(value, Real) and not isinstance(value, bool)


def is_mosaic_node(value) -> bool:
    """Mirror layoutTree.ts isMosaicNode: a panel id or a binary row/column split."""
    if isinstance(value, str):
        return True
    return (_object(value) and value.get('direction') in ('row', 'column')
            and is_mosaic_node(value.get('first')) and is_mosaic_node(value.get('second')))


def is_layout_node(value) -> bool:
    """Mirror layoutTree.ts isLayoutNode: a group of tabs or an n-ary split."""
    if not _object(value):
        return False
    if 'panels' in value:
        return (isinstance(value['panels'], list)
                and all(isinstance(i, str) for i in value['panels'])
                and (value.get('active') is None or isinstance(value['active'], str)))
    sizes = value.get('sizes')
    return (value.get('direction') in ('row', 'column') and isinstance(value.get('children'), list)
            and all(is_layout_node(c) for c in value['children'])
            and (sizes is None or (isinstance(sizes, list) and all(map(_number, sizes)))))


def validate_layout_data(data) -> str:
    """Mirror layout.ts validateLayoutData: return its error message, '' when it accepts."""
    if not _object(data):
        return 'expected an object'
    errors = []
    missing = [f for f in ('configById', 'globalVariables') if not _object(data.get(f))]
    if not _object(data.get('playbackConfig')) or not _number(data['playbackConfig'].get('speed')):
        missing.append('playbackConfig')
    if len(missing) == 1:
        errors.append(f'missing or invalid "{missing[0]}"')
    elif missing:
        errors.append('missing or invalid fields: ' + ', '.join(f'"{f}"' for f in missing))
    if 'userNodes' in data and not _object(data['userNodes']):
        errors.append('invalid "userNodes"')
    if data.get('layout') is not None and not (is_layout_node(data['layout'])
                                               or is_mosaic_node(data['layout'])):
        errors.append('invalid "layout"')
    if data.get('version') is not None and not _number(data['version']):
        errors.append('invalid "version"')
    return ', '.join(errors)


def _leaves(node) -> list:
    if isinstance(node, str):
        return [node]
    return _leaves(node['first']) + _leaves(node['second'])


def _splits(node) -> list:
    if isinstance(node, str):
        return []
    return [node] + _splits(node['first']) + _splits(node['second'])


@pytest.fixture(scope='module')
def data():
    return json.loads((REPO / 'foxglove' / LAYOUT_NAME).read_text(encoding='utf-8'))


def test_the_mirror_refuses_the_sdk_format_as_lichtblick_did():
    sdk_file = {'version': 1, 'content': {'type': 'split', 'direction': 'row', 'items': []}}
    assert validate_layout_data(sdk_file) == (
        'missing or invalid fields: "configById", "globalVariables", "playbackConfig"')
    assert validate_layout_data({'configById': {}, 'globalVariables': {}, 'userNodes': [],
                                 'playbackConfig': {'speed': '1'}, 'layout': {'first': 'a'}}) \
        == 'missing or invalid "playbackConfig", invalid "userNodes", invalid "layout"'


def test_the_file_is_the_generated_layout_and_lichtblick_accepts_it(data, tmp_path):
    assert data == layout()
    assert write_layout(tmp_path).read_text(encoding='utf-8') == layout_text()
    assert validate_layout_data(data) == ''
    # The classic data in full, as both apps export it; none of foxglove-sdk's keys.
    assert set(data) == {'configById', 'globalVariables', 'userNodes', 'playbackConfig', 'layout'}
    assert data['globalVariables'] == {} and data['userNodes'] == {}


def test_the_tree_is_a_mosaic_of_the_configured_panels(data):
    tree = data['layout']
    assert is_mosaic_node(tree) and not is_layout_node(tree)    # the tree both apps read
    leaves = _leaves(tree)
    assert sorted(leaves) == sorted(data['configById']), 'each panel once, and only those'
    for panel_id in leaves:
        assert re.fullmatch(r'[A-Za-z0-9]+![A-Za-z0-9_-]+', panel_id), panel_id
        assert panel_id.split('!')[0] in PANEL_TYPES, panel_id
    for split in _splits(tree):
        assert set(split) <= {'direction', 'first', 'second', 'splitPercentage'}, split
        assert _number(split['splitPercentage']) and 0 < split['splitPercentage'] < 100


def test_the_3d_panel_keeps_world_up_and_hides_the_frames(data):
    (view,) = [c for i, c in data['configById'].items() if i.startswith('3D!')]
    assert view['followTf'] == 'world' and view['followMode'] in FOLLOW_MODES
    for key in ('scene', 'transforms', 'topics', 'layers', 'cameraState'):
        assert _object(view[key]), key
    assert view['scene']['transforms']['showLabel'] is False
    # RendererConfig.scene.transforms.enablePreloading: no "activating preloading" notice.
    assert view['scene']['transforms']['enablePreloading'] is True
    assert view['transforms'] == {'frame:world': {'visible': False},
                                  'frame:body': {'visible': False}}
    assert view['topics'] == {'/viz/markers': {'visible': True}}
    for instance_id, layer in view['layers'].items():
        assert layer['instanceId'] == instance_id and layer['layerId'] == 'foxglove.Grid'
        assert layer['frameId'] == 'world' and layer['rotation'] == [0.0, 0.0, 0.0]
    camera = view['cameraState']
    assert camera['perspective'] is True and 0 < camera['phi'] < 90     # above the horizon
    assert all(_number(v) for v in camera['target'] + camera['targetOrientation'])


def test_every_plot_series_is_drawn_and_its_legend_is_beside_it(data):
    plots = {i: c for i, c in data['configById'].items() if i.startswith('Plot!')}
    assert len(plots) == 4
    for panel_id, config in plots.items():
        assert config['foxglovePanelTitle'] == config['lichtblickPanelTitle'] != ''
        assert config['xAxisVal'] == 'timestamp'
        assert config['xAxisLabel'] == 'sim time t [s]' and config['yAxisLabel'] != ''
        assert config['legendDisplay'] in LEGENDS and config['legendDisplay'] != 'top'
        assert config['showLegend'] is True and _number(config['sidebarDimension'])
        for series in config['paths']:
            assert isinstance(series['value'], str) and series['value'].startswith('/')
            assert series['enabled'] is True, (panel_id, series)
            assert series['timestampMethod'] in TIMESTAMP_METHODS
            assert re.fullmatch(r'#[0-9a-f]{6}', series['color'])
            # A label fits the legend column (10 characters, layout._LEGEND_WIDTH).
            assert 0 < len(series['label']) <= 10, series['label']


def test_the_diagnostics_summary_shows_every_level_of_the_loop_health(data):
    # Lichtblick's panels/DiagnosticSummary: DiagnosticSummaryConfig and its defaultConfig.
    (panel,) = [c for i, c in data['configById'].items() if i.startswith('DiagnosticSummary!')]
    assert panel['topicToRender'] == '/diagnostics'
    assert panel['minLevel'] == 0 and panel['hardwareIdFilter'] == ''   # OK and up, any host
    assert panel['pinnedIds'] == [] and panel['sortByLevel'] is True
    assert panel['foxglovePanelTitle'] == panel['lichtblickPanelTitle'] != ''


def test_the_plots_are_two_rows_of_two_each_tall_enough_for_its_legend(data):
    # The plots' share of the window's height: four stacked cut Fig. 2's sixth entry at 900 px.
    def height_shares(node, share=1.0):
        if isinstance(node, str):
            return {node: share}
        first = node['splitPercentage'] / 100 if node['direction'] == 'column' else 1.0
        second = 1 - node['splitPercentage'] / 100 if node['direction'] == 'column' else 1.0
        return {**height_shares(node['first'], share * first),
                **height_shares(node['second'], share * second)}
    shares = height_shares(data['layout'])
    plots = {i: c for i, c in data['configById'].items() if i.startswith('Plot!')}
    assert len(plots) == 4 and all(shares[panel_id] == 0.5 for panel_id in plots), shares
