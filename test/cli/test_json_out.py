"""
Every command that writes JSON writes valid JSON: NaN and infinity become null.

Each command is run in this process with what it summarizes replaced by a real summary that
holds an infinity (a real-time p99 past the histogram) and a NaN; its file must parse with
NaN/Infinity refused. The stand-in goes where the command finds it, whether it imports the
name with the module or when it runs (`replace`). `compare` uses its --scenario and
--controller.
"""

import importlib
import importlib.util
import json
import math
from pathlib import Path
from types import SimpleNamespace

from helpers.paths import REPO
import numpy as np
from pendulum3d_ros.cli.main import main
from pendulum3d_ros.core import config, jsonfile
from pendulum3d_ros.core.run_report import RunReport
from pendulum3d_ros.core.simulation import simulate
from pendulum3d_ros.ros import launch


def replace(monkeypatch, name: str, stand_in, *modules: str) -> None:
    """Set `name` to `stand_in` in each of `modules` that exists (where a command may read it)."""
    # All imported first: a module imported after the patch would keep the stand-in.
    found = [importlib.import_module(m) for m in modules if importlib.util.find_spec(m)]
    for module in found:
        monkeypatch.setattr(module, name, stand_in, raising=False)


def refuse(constant):
    raise ValueError(f'not JSON: {constant}')


def strict(path) -> object:
    return json.loads(Path(path).read_text(), parse_constant=refuse)


def unbounded_summary() -> dict:
    """Return a real offline summary with an infinite p99 latency and a NaN inside."""
    summary = dict(simulate(config.load_scenario('upright', duration=0.01)).summary)
    summary['realtime'] = {'steps': 10, 'on_time': 10, 'late': 0, 'missing': 0,
                           'steps_per_s_wall': 1000.0, 'latency_p50_ms': 0.1,
                           'latency_p99_ms': math.inf, 'scheduling': 'normal'}
    summary['overshoot_pct'] = float('nan')
    return summary


def test_the_writer_maps_every_non_finite_number_to_null(tmp_path):
    document = {'a': [1.0, math.inf, {'b': -math.inf}], 'c': (math.nan, np.float64('inf')),
                'd': 'inf', 'e': 2}
    jsonfile.write(tmp_path / 'x.json', document)
    assert strict(tmp_path / 'x.json') == {'a': [1.0, None, {'b': None}], 'c': [None, None],
                                           'd': 'inf', 'e': 2}


def expect_nulls(summary: dict) -> None:
    assert summary['realtime']['latency_p99_ms'] is None
    assert summary['overshoot_pct'] is None
    assert summary['realtime']['latency_p50_ms'] == 0.1


def test_simulate_and_compare(tmp_path, monkeypatch):
    replace(monkeypatch, 'simulate',
            lambda scenario, settle_tol: SimpleNamespace(summary=unbounded_summary()),
            'pendulum3d_ros.core.simulation', 'pendulum3d_ros.cli.simulate')
    assert main(['simulate', '--json', str(tmp_path / 's.json')]) == 0
    expect_nulls(strict(tmp_path / 's.json'))
    assert main(['compare', '--json', str(tmp_path / 'c.json')]) == 0
    rows = strict(tmp_path / 'c.json')
    assert len(rows) == 6
    for row in rows:
        expect_nulls(row)


def outcome(*args, **kwargs):
    report = jsonfile.record_of(RunReport, unbounded_summary(), 'the summary')
    assert math.isinf(report.realtime.latency_p99_ms)        # the record holds what it was given
    return launch.RunOutcome(report, {}, [], {}, Path('logs'))


def test_run_and_demo(tmp_path, monkeypatch):
    replace(monkeypatch, 'run_closed_loop', outcome, 'pendulum3d_ros.ros.launch',
            'pendulum3d_ros.cli.run')
    assert main(['run', '--json', str(tmp_path / 'r.json')]) == 0
    expect_nulls(strict(tmp_path / 'r.json'))
    replace(monkeypatch, 'plot_bags', lambda bags, out: [], 'pendulum3d_ros.analysis.figures',
            'pendulum3d_ros.cli.run')
    replace(monkeypatch, 'animate', lambda bags, out, **kwargs: out,
            'pendulum3d_ros.analysis.animate', 'pendulum3d_ros.cli.run')
    assert main(['demo', '--out', str(tmp_path / 'demo')]) == 0
    rows = strict(tmp_path / 'demo' / 'summary.json')
    assert len(rows) == 6
    for row in rows:
        expect_nulls(row)


def test_bag_metrics_and_play(tmp_path, monkeypatch):
    replace(monkeypatch, 'bag_metrics', lambda path, settle_tol: unbounded_summary(),
            'pendulum3d_ros.analysis.figures', 'pendulum3d_ros.analysis.metrics')
    assert main(['bag', 'metrics', str(tmp_path), '--json', str(tmp_path / 'm.json')]) == 0
    expect_nulls(strict(tmp_path / 'm.json'))
    report = SimpleNamespace(line=lambda rate: 'played',
                             figures=lambda: {'lag_p99_ms': math.inf, 'messages': 3})
    replace(monkeypatch, 'play', lambda path, options: report, 'pendulum3d_ros.ros.player')
    assert main(['bag', 'play', str(tmp_path), '--json', str(tmp_path / 'p.json')]) == 0
    assert strict(tmp_path / 'p.json') == {'lag_p99_ms': None, 'messages': 3}


def test_study(tmp_path, monkeypatch):
    result = {'laws': [{'controller': 'gsmc', 'settling_time_s': math.inf}], 'T_c': 4.0}
    replace(monkeypatch, 'compare', lambda runner, **kwargs: result,
            'pendulum3d_ros.analysis.study')
    replace(monkeypatch, 'compare_table', lambda result: 'table',
            'pendulum3d_ros.analysis.study', 'pendulum3d_ros.analysis.study_report')
    assert main(['study', 'compare', '--workers', '1', '--json',
                 str(tmp_path / 'st.json')]) == 0
    assert strict(tmp_path / 'st.json')['laws'][0]['settling_time_s'] is None


def test_no_command_writes_json_itself():
    for path in sorted((REPO / 'pendulum3d_ros' / 'cli').glob('*.py')):
        text = path.read_text()
        assert 'json.dump' not in text, path.name


def test_compare_runs_the_scenario_and_controller_it_is_given(tmp_path):
    out = tmp_path / 'one.json'
    assert main(['compare', '--scenario', 'tracking', '--controller', 'gsmc', '--duration',
                 '0.05', '--json', str(out)]) == 0
    (row,) = strict(out)
    expected = simulate(config.load_scenario('tracking', controller='gsmc',
                                             duration=0.05)).summary
    assert (row['scenario'], row['controller']) == ('tracking', 'gsmc')
    for key, value in expected.items():
        if key != 'wall_time_s':
            assert row[key] == value, key
