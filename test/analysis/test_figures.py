"""
`pendulum3d bag metrics` and `bag plot` on bags built here, and the recorder's custom_data.

Bags are written with `BagWriter` from real messages serialized by rclpy (no rclpy.init, no
DDS): known arrays, and closed-loop runs of the offline simulator, one message per topic and
control step stamped t_k = k dt. Metrics from the bag must equal `metrics_from_stamped` of the
arrays, and the simulator's own summary, exactly. The last tests start the recorder over
loopback DDS to check that its ``custom_data`` parameter reaches metadata.yaml.
"""

import argparse
import json
from pathlib import Path
import struct
import subprocess

from geometry_msgs.msg import Vector3Stamped
from geometry_msgs.msg import WrenchStamped
from helpers.runs import summarize_series, SUMMARY_KEYS
from matplotlib.image import imread
import numpy as np
from pendulum3d_ros import bag
from pendulum3d_ros.analysis import figures
from pendulum3d_ros.analysis import recording
from pendulum3d_ros.analysis.figures import plot_bags
from pendulum3d_ros.analysis.metrics import bag_metrics
from pendulum3d_ros.cli import bag as bag_cli
from pendulum3d_ros.core.config import load_scenario
from pendulum3d_ros.core.exceptions import BagError
from pendulum3d_ros.core.exceptions import ParameterError
from pendulum3d_ros.core.exceptions import Pendulum3dError
from pendulum3d_ros.core.simulation import simulate
from pendulum3d_ros.core.summary import unjoined_steps
from pendulum3d_ros.ros.environment import executable, ros_environment
from pendulum3d_ros.ros.nodes.recorder import parse_custom_data
import pytest
from rclpy.serialization import serialize_message
from std_msgs.msg import String
import yaml

VECTOR = 'geometry_msgs/msg/Vector3Stamped'


def metrics_from_stamped(x1, s, u, T_c, settle_tol=1e-3):
    """Return (steps, metrics) of the stamps present in all three series, sorted."""
    stamps = sorted(set(x1) & set(s) & set(u))
    return len(stamps), summarize_series([k * 1e-9 for k in stamps], [x1[k] for k in stamps],
                                         [s[k] for k in stamps], [u[k] for k in stamps], T_c,
                                         settle_tol)


TOPICS = {
    '/attitude_mrp': VECTOR, '/command_mrp': VECTOR, '/x1': VECTOR, '/x2': VECTOR,
    '/s': VECTOR, '/error_norm': VECTOR, '/torque': 'geometry_msgs/msg/WrenchStamped',
    '/active_controller': 'std_msgs/msg/String',
}
LATCHED = bag.qos_profile_dict(history='keep_last', depth=1, durability='transient_local')
RELIABLE = bag.qos_profile_dict(history='keep_last', depth=10)
DT_NS = 1_000_000
START_LOG_NS = 1_700_000_000_000_000_000


def vector_msg(ns: int, v) -> Vector3Stamped:
    msg = Vector3Stamped()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(ns), 1_000_000_000)
    msg.header.frame_id = 'body'
    msg.vector.x, msg.vector.y, msg.vector.z = (float(c) for c in v)
    return msg


def torque_msg(ns: int, u) -> WrenchStamped:
    msg = WrenchStamped()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(ns), 1_000_000_000)
    msg.header.frame_id = 'body'
    msg.wrench.torque.x, msg.wrench.torque.y, msg.wrench.torque.z = (float(c) for c in u)
    return msg


def write_run_bag(path, series: dict, controllers=('gptsmc',), custom_data=None,
                  drop=None, log_step_ns=DT_NS) -> Path:
    """
    Write a run: series maps short topic -> list of 3-vectors, one per step k (stamp k dt).

    ``controllers`` are published on /active_controller, the first before step 0, the others
    spread over the run; ``drop`` maps a short topic to step indexes left out of it.
    """
    drop = drop or {}
    steps = len(next(iter(series.values())))
    with bag.BagWriter(path, custom_data=custom_data) as writer:
        for topic, type_name in TOPICS.items():
            if topic[1:] in series or topic == '/active_controller':
                writer.add_topic(topic, type_name, bag.dump_qos_profiles(
                    [LATCHED if topic == '/active_controller' else RELIABLE]))
        switch_at = {0: controllers[0]}
        for number, name in enumerate(controllers[1:], start=1):
            switch_at[number * steps // len(controllers)] = name
        for k in range(steps):
            ns = k * DT_NS
            log = START_LOG_NS + k * log_step_ns
            if k in switch_at:
                writer.write('/active_controller', serialize_message(String(
                    data=switch_at[k])), log)
            for name, values in series.items():
                if k in drop.get(name, ()):
                    continue
                msg = torque_msg(ns, values[k]) if name == 'torque' else vector_msg(
                    ns, values[k])
                writer.write(f'/{name}', serialize_message(msg), log + 1, ns)
    return Path(path)


def synthetic_series(steps=400, seed=3) -> dict:
    """Return known arrays: x1 decaying with noise, s, u, x2, p, p_c, norms."""
    rng = np.random.default_rng(seed)
    t = np.arange(steps) * DT_NS * 1e-9
    x1 = np.outer(np.exp(-8.0 * t), [0.3, -0.2, 0.1]) + 1e-5 * rng.standard_normal((steps, 3))
    x2 = np.gradient(x1, axis=0) / 1e-3
    s = 1e-3 * rng.standard_normal((steps, 3))
    u = 50.0 * rng.standard_normal((steps, 3))
    command = np.column_stack((0.1 * np.cos(0.5 * t), 0.1 * np.cos(0.6 * t),
                               0.1 * np.cos(0.4 * t)))
    norms = np.column_stack((np.linalg.norm(x1, axis=1), np.linalg.norm(x2, axis=1),
                             np.linalg.norm(s, axis=1)))
    return {'x1': x1.tolist(), 'x2': x2.tolist(), 's': s.tolist(), 'torque': u.tolist(),
            'attitude_mrp': (command + x1).tolist(), 'command_mrp': command.tolist(),
            'error_norm': norms.tolist()}


def stamped(values, drop=()) -> dict:
    return {k * DT_NS: tuple(v) for k, v in enumerate(values) if k not in drop}


CUSTOM = {'scenario': 'tracking', 'controller': 'gsmc', 'integrator': 'rk4', 'dt': '0.001',
          'duration': '0.4', 'T_c': '0.15', 'settle_tol': '0.02', 'wall_time_s': '1.25'}


# --------------------------------------------------------------------------------------------
# Metrics


def test_metrics_equal_metrics_from_stamped(tmp_path):
    series = synthetic_series()
    bag_dir = write_run_bag(tmp_path / 'run', series, custom_data=CUSTOM)
    summary = bag_metrics(bag_dir)
    steps, expected = metrics_from_stamped(stamped(series['x1']), stamped(series['s']),
                                           stamped(series['torque']), 0.15, 0.02)
    assert list(summary) == list(SUMMARY_KEYS)
    assert {k: summary[k] for k in expected} == expected
    assert summary['settling_time_s'] is not None
    assert summary['attitude_error_at_tc'] is not None
    assert summary['steps'] == steps == 400
    assert (summary['scenario'], summary['controller'], summary['integrator']) == (
        'tracking', 'gsmc', 'rk4')
    assert (summary['dt'], summary['duration'], summary['wall_time_s']) == (0.001, 0.4, 1.25)


def test_settle_tol_argument_then_custom_data_then_default(tmp_path):
    series = synthetic_series()
    x1, s, u = (stamped(series[n]) for n in ('x1', 's', 'torque'))
    with_custom = write_run_bag(tmp_path / 'a', series, custom_data=CUSTOM)
    without = write_run_bag(tmp_path / 'b', series, custom_data={'T_c': '0.15'})
    for bag_dir, tol, expected in ((with_custom, 0.005, 0.005), (with_custom, None, 0.02),
                                   (without, None, 1e-3)):
        settling = metrics_from_stamped(x1, s, u, 0.15, expected)[1]['settling_time_s']
        assert bag_metrics(bag_dir, settle_tol=tol)['settling_time_s'] == settling
    with pytest.raises(ParameterError, match='settle_tol'):
        bag_metrics(with_custom, settle_tol=-1.0)


def test_missing_custom_data_falls_back_as_documented(tmp_path):
    series = synthetic_series(steps=300)
    bag_dir = write_run_bag(tmp_path / 'run', series, controllers=('gfntsmc', 'gptsmc'),
                            log_step_ns=2 * DT_NS)
    notes = []
    summary = bag_metrics(bag_dir, note=notes.append)
    _, expected = metrics_from_stamped(stamped(series['x1']), stamped(series['s']),
                                       stamped(series['torque']), 4.0, 1e-3)
    assert {k: summary[k] for k in expected} == expected
    assert summary['attitude_error_at_tc'] is None  # T_c = 4 s is past the 0.3 s run
    assert summary['controller'] == 'gfntsmc'  # the first /active_controller
    assert summary['scenario'] is None and summary['integrator'] is None
    assert summary['dt'] == pytest.approx(1e-3, abs=1e-15)
    assert summary['duration'] == pytest.approx(300 * 1e-3)
    metadata = bag.read_metadata(bag_dir)
    assert summary['wall_time_s'] == metadata['duration']['nanoseconds'] * 1e-9
    assert summary['wall_time_s'] == pytest.approx(299 * 2e-3, abs=1e-8)  # log time span
    assert any('T_c = 4.0' in note for note in notes)


def test_a_stamp_missing_from_one_series_is_left_out(tmp_path):
    series = synthetic_series()
    bag_dir = write_run_bag(tmp_path / 'run', series, custom_data=CUSTOM,
                            drop={'s': {0, 57}, 'torque': {399}})
    summary = bag_metrics(bag_dir)
    x1 = stamped(series['x1'])
    s = stamped(series['s'], drop={0, 57})
    u = stamped(series['torque'], drop={399})
    steps, expected = metrics_from_stamped(x1, s, u, 0.15, 0.02)
    assert steps == summary['steps'] == 397
    assert {k: summary[k] for k in expected} == expected
    full = metrics_from_stamped(stamped(series['x1']), stamped(series['s']),
                                stamped(series['torque']), 0.15, 0.02)[1]
    assert summary['final_attitude_error'] != full['final_attitude_error']


@pytest.fixture(scope='module')
def simulated(tmp_path_factory):
    """Return {(scenario, controller): (bag dir, simulate summary)} of short runs (6000 steps)."""
    root = tmp_path_factory.mktemp('simulated')
    runs = {}
    for scenario in ('upright', 'tracking'):
        for controller in ('gptsmc', 'gsmc'):
            loaded = load_scenario(scenario, controller=controller, duration=6.0)
            result = simulate(loaded)
            series = result.series
            custom = {'scenario': scenario, 'controller': controller,
                      'integrator': loaded.integrator.value, 'dt': repr(loaded.dt),
                      'duration': repr(loaded.duration),
                      'T_c': repr(loaded.controller.gptsmc.T_c), 'settle_tol': '0.001',
                      'wall_time_s': repr(result.summary['wall_time_s'])}
            norms = [(np.linalg.norm(a), np.linalg.norm(b), np.linalg.norm(c))
                     for a, b, c in zip(series.x1, series.x2, series.s)]
            bag_dir = write_run_bag(
                root / f'{scenario}_{controller}',
                {'attitude_mrp': series.p, 'command_mrp': series.p_command, 'x1': series.x1,
                 's': series.s, 'torque': series.u, 'error_norm': norms},
                controllers=(controller,), custom_data=custom)
            runs[scenario, controller] = bag_dir, result.summary
    return runs


def test_metrics_of_a_recorded_run_equal_the_simulators_summary(simulated):
    for bag_dir, expected in simulated.values():
        # These bags hold no /state: how many states the plant published is not known.
        assert bag_metrics(bag_dir) == {**expected, 'unjoined': unjoined_steps(None, {})}


def run_cli(argv) -> int:
    """Run `pendulum3d` through its dispatcher; through `bag_cli` alone if it cannot import."""
    try:
        from pendulum3d_ros.cli import main as cli
        cli.build_parser()
    except ImportError:
        parser = argparse.ArgumentParser(prog='pendulum3d')
        bag_cli.register(parser.add_subparsers(dest='command', required=True))
        args = parser.parse_args(argv)
        try:
            return int(args.func(args) or 0)
        except Pendulum3dError:
            return 2
    return cli.main(argv)


def test_cli_bag_metrics_prints_and_writes_json(tmp_path, capsys):
    bag_dir = write_run_bag(tmp_path / 'run', synthetic_series(), custom_data=CUSTOM)
    out = tmp_path / 'summary.json'
    assert run_cli(['bag', 'metrics', str(bag_dir), '--json', str(out)]) == 0
    printed = capsys.readouterr().out
    assert printed.startswith('tracking / gsmc (rk4, dt = 0.001 s, 400 steps, 1.25 s wall)')
    assert '|x1|(T_c)' in printed
    assert json.loads(out.read_text()) == bag_metrics(bag_dir)
    assert run_cli(['bag', 'metrics', str(tmp_path / 'nothing')]) == 2


def test_cli_module_bag_metrics_in_a_process(tmp_path, domain_id):
    bag_dir = write_run_bag(tmp_path / 'run', synthetic_series(), custom_data={})
    out = tmp_path / 'summary.json'
    done = subprocess.run(
        [str(executable('pendulum3d')), 'bag', 'metrics', str(bag_dir),
         '--json', str(out), '--settle-tol', '0.01'],
        capture_output=True, text=True, timeout=120, env=ros_environment(domain_id=domain_id))
    assert done.returncode == 0, done.stderr
    assert '(scenario unknown) / gptsmc' in done.stdout
    assert 'T_c = 4.0' in done.stderr
    assert json.loads(out.read_text()) == bag_metrics(bag_dir, settle_tol=0.01)


def test_malformed_custom_data_number_is_refused(tmp_path):
    bag_dir = write_run_bag(tmp_path / 'run', synthetic_series(50),
                            custom_data={**CUSTOM, 'T_c': 'four'})
    with pytest.raises(BagError, match="custom_data T_c='four' is not a number"):
        bag_metrics(bag_dir)


def test_a_bag_without_a_series_is_refused(tmp_path):
    series = synthetic_series(50)
    del series['s']
    bag_dir = write_run_bag(tmp_path / 'run', series, custom_data=CUSTOM)
    with pytest.raises(BagError, match='no /s messages'):
        bag_metrics(bag_dir)


@pytest.mark.parametrize('frame_id', ['', 'b', 'body', 'world12', 'abcdefgh', 'ü' * 9])
def test_stamped_vector_reads_what_rclpy_decodes(frame_id):
    vector = vector_msg(12_345_678_901, (0.1, -2.5e-300, 3e7))
    vector.header.frame_id = frame_id
    wrench = torque_msg(98_765_432_101, (1.5, -0.25, 7.0))
    wrench.header.frame_id = frame_id
    wrench.wrench.force.x, wrench.wrench.force.z = 11.0, -13.0
    for msg, type_name, expected in (
            (vector, VECTOR, (0.1, -2.5e-300, 3e7)),
            (wrench, TOPICS['/torque'], (1.5, -0.25, 7.0))):
        data = serialize_message(msg)
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        assert recording.stamped_vector(type_name, data) == (stamp, expected)


def test_stamped_vector_big_endian():
    frame = b'body\x00'
    data = (b'\x00\x00\x00\x00' + struct.pack('>iII', 7, 250, len(frame)) + frame
            + b'\x00' * 7 + struct.pack('>ddd', 1.0, -2.0, 0.5))
    assert recording.stamped_vector(VECTOR, data) == (7_000_000_250, (1.0, -2.0, 0.5))


def test_namespaced_topics_are_found(tmp_path):
    bag_dir = tmp_path / 'ns'
    series = synthetic_series(60)
    with bag.BagWriter(bag_dir, custom_data={'T_c': '0.01'}) as writer:
        for name in ('x1', 's'):
            writer.add_topic(f'/robot/{name}', VECTOR)
        writer.add_topic('/robot/torque', TOPICS['/torque'])
        for k in range(60):
            for name in ('x1', 's', 'torque'):
                make = torque_msg if name == 'torque' else vector_msg
                writer.write(f'/robot/{name}', serialize_message(make(k * DT_NS,
                                                                      series[name][k])),
                             START_LOG_NS + k)
    expected = metrics_from_stamped(stamped(series['x1']), stamped(series['s']),
                                    stamped(series['torque']), 0.01)[1]
    summary = bag_metrics(bag_dir, note=lambda _: None)
    assert {k: summary[k] for k in expected} == expected


# --------------------------------------------------------------------------------------------
# Figures


def assert_png(path: Path, width: int, height: int) -> None:
    assert path.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    assert path.stat().st_size > 20_000
    image = imread(path)
    assert image.shape[:2] == (height, width)
    assert image[..., :3].std() > 0.05  # not blank


def test_plot_two_bags_per_scenario_writes_four_pngs_each(simulated, tmp_path, capsys):
    bags = [str(bag_dir) for bag_dir, _ in simulated.values()]
    out = tmp_path / 'figures'
    assert run_cli(['bag', 'plot', *bags, '--out', str(out)]) == 0
    names = sorted(p.name for p in out.iterdir())
    assert names == sorted([
        'upright_fig2_attitude.png', 'upright_fig3_errors.png', 'upright_fig4_sliding.png',
        'upright_fig5_torque.png', 'tracking_fig6_attitude.png', 'tracking_fig7_errors.png',
        'tracking_fig8_sliding.png', 'tracking_fig9_torque.png'])
    assert sorted(Path(line).name for line in capsys.readouterr().out.split()) == names
    sizes = {'attitude': (1200, 1125), 'errors': (1650, 975), 'sliding': (1200, 1125),
             'torque': (1200, 1125)}
    for path in out.iterdir():
        assert_png(path, *sizes[path.stem.rsplit('_', 1)[1]])


def test_plot_of_bags_without_scenario_uses_run_and_figures_2_to_5(tmp_path):
    series = synthetic_series(200)
    first = write_run_bag(tmp_path / 'a', series)
    second = write_run_bag(tmp_path / 'b', series, controllers=('gsmc', 'gptsmc'))
    notes = []
    written = plot_bags([first, second], tmp_path / 'out', note=notes.append)
    assert [p.name for p in written] == ['run_fig2_attitude.png', 'run_fig3_errors.png',
                                         'run_fig4_sliding.png', 'run_fig5_torque.png']
    assert any('T_c' in note for note in notes)
    for path in written:
        assert imread(path).shape[0] > 500


def test_plot_leaves_out_a_bag_missing_a_series(tmp_path):
    series = synthetic_series(100)
    full = write_run_bag(tmp_path / 'full', series, custom_data={'scenario': 'upright'})
    del series['torque']
    partial = write_run_bag(tmp_path / 'partial', series,
                            custom_data={'scenario': 'upright', 'controller': 'gsmc'})
    notes = []
    written = plot_bags([full, partial], tmp_path / 'out', note=notes.append)
    assert len(written) == 4
    assert any('partial has no series for fig. 5' in note for note in notes)


def test_plot_refuses_what_is_not_a_bag(tmp_path):
    (tmp_path / 'empty').mkdir()
    (tmp_path / 'empty' / 'notes.txt').write_text('not a bag')
    with pytest.raises(BagError, match='holds no .mcap file'):
        plot_bags([tmp_path / 'empty'], tmp_path / 'out')
    with pytest.raises(BagError, match='no bag at'):
        plot_bags([tmp_path / 'missing'], tmp_path / 'out')
    with pytest.raises(ParameterError, match='format'):
        plot_bags([tmp_path / 'empty'], tmp_path / 'out', fmt='bmp')


def test_decimate_keeps_ends_and_extremes():
    t = np.arange(20_001) * 1e-3
    y = np.sin(37.0 * t)
    y[12_345] = 5.0
    y[777] = -4.0
    td, yd = figures.decimate(t, y)
    assert len(td) <= recording.MAX_PLOT_POINTS
    assert (td[0], td[-1]) == (t[0], t[-1])
    assert np.all(np.diff(td) > 0)
    assert yd.max() == 5.0 and yd.min() == -4.0
    short = np.arange(10.0)
    assert figures.decimate(short, short)[0] is short


# --------------------------------------------------------------------------------------------
# custom_data: recorder parameter, metadata.yaml, MCAP record


def test_parse_custom_data():
    assert parse_custom_data(['scenario=upright', 'T_c=4.0', 'note=a=b', 'empty=']) == {
        'scenario': 'upright', 'T_c': '4.0', 'note': 'a=b', 'empty': ''}
    assert parse_custom_data([]) == {}
    for item in ('scenario', '=4', 'T c=4'):
        with pytest.raises(ParameterError, match=f'item {item!r} is not key=value'):
            parse_custom_data([item])
    with pytest.raises(ParameterError, match="repeats the key 'dt'"):
        parse_custom_data(['dt=0.001', 'dt=0.002'])


def test_custom_data_round_trip_through_metadata_yaml_and_mcap_record(tmp_path):
    custom = parse_custom_data([f'{k}={v}' for k, v in CUSTOM.items()])
    bag_dir = write_run_bag(tmp_path / 'run', synthetic_series(10), custom_data=custom)
    assert bag.read_metadata(bag_dir)['custom_data'] == CUSTOM
    from mcap.reader import make_reader
    with open(bag.find_mcap(bag_dir), 'rb') as stream:
        records = [r for r in make_reader(stream).iter_metadata() if r.name == 'rosbag2']
    record = yaml.safe_load(records[0].metadata['serialized_metadata'])
    assert record['custom_data'] == CUSTOM
    assert recording.read_recording(bag_dir, ()).custom_data == CUSTOM


# --------------------------------------------------------------------------------------------
# Decimation while reading


def test_series_buffer_is_exact_up_to_capacity_then_keeps_extremes():
    rng = np.random.default_rng(5)
    exact = recording.SeriesBuffer(capacity=100)
    for k in range(100):
        exact.add(k, tuple(rng.standard_normal(3)))
    exact.add(50, (9.0, 9.0, 9.0))                   # a stamp again: the last one wins
    assert len(exact.samples()) == 100
    assert exact.samples()[50] == (9.0, 9.0, 9.0)
    n = 200_000
    values = rng.standard_normal((n, 3))
    values[123_456, 1] = 40.0
    values[7, 2] = -30.0
    values[99_999, 0] = np.nan
    buffer = recording.SeriesBuffer(capacity=500)
    for k in range(n):
        buffer.add(k * 1000, tuple(values[k]))
    kept = buffer.samples()
    assert len(buffer) == n
    assert len(kept) <= 4 * 500
    stamps = sorted(kept)
    assert (stamps[0], stamps[-1]) == (0, (n - 1) * 1000)
    kept_values = np.array([kept[k] for k in stamps])
    for i in range(3):
        assert np.nanmax(kept_values[:, i]) == np.nanmax(values[:, i])
        assert np.nanmin(kept_values[:, i]) == np.nanmin(values[:, i])
    assert kept[123_456_000][1] == 40.0 and kept[7000][2] == -30.0
    # Every kept sample is one that was read, at its own stamp.
    for stamp in stamps[::50]:
        assert np.array_equal(np.array(kept[stamp]), values[stamp // 1000], equal_nan=True)
    # Each stretch of the series keeps its own extremes (chattering stays visible): the kept
    # maximum of every tenth of the run is the true maximum of that tenth, to a bucket.
    tenth = n // 10
    for part in range(10):
        inside = [k for k in stamps if part * tenth <= k // 1000 < (part + 1) * tenth]
        assert max(kept[k][0] for k in inside) >= np.nanmax(
            values[part * tenth + 1024:(part + 1) * tenth - 1024, 0])


def test_plot_reads_a_long_bag_in_bounded_memory(tmp_path):
    steps = 30_000
    series = synthetic_series(steps)
    series['s'][17_777] = [0.9, -0.8, 0.7]                  # a peak the figure must keep
    del series['error_norm']                                # norms from x1 and x2, joined
    bag_dir = write_run_bag(tmp_path / 'long', series, custom_data={'scenario': 'upright'})
    read = recording.read_recording(
        bag_dir, ['s', 'x1', 'x2', 'torque'], note=lambda _: None, norms=True)
    for name in ('s', 'x1', 'x2', 'torque', 'norms'):
        assert len(read.series[name].samples()) <= 4 * recording.MAX_PLOT_POINTS, name
        assert len(read.series[name]) == steps
    t, s = read.arrays('s')
    assert s.max() == 0.9 and s.min() == -0.8 and t[0] == 0.0
    x1 = np.array(series['x1'])
    x2 = np.array(series['x2'])
    t, norms = read.arrays('norms')
    assert norms[:, 0].max() == pytest.approx(np.linalg.norm(x1, axis=1).max(), rel=1e-15)
    assert norms[:, 1].max() == pytest.approx(np.linalg.norm(x2, axis=1).max(), rel=1e-15)
    written = plot_bags([bag_dir], tmp_path / 'out', note=lambda _: None)
    assert [p.name for p in written] == ['upright_fig2_attitude.png', 'upright_fig3_errors.png',
                                         'upright_fig4_sliding.png', 'upright_fig5_torque.png']
