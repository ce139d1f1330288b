"""
`pendulum3d bag replay-controller`: a controller re-driven from a recording, open loop.

Two short closed-loop runs over DDS are recorded (upright and tracking, each with the law its
params file names). Replayed with the recorded law, offline and through a controller node over
DDS, every step's torque equals the one recorded, as rosbags decodes it from the bag, to
1e-9 N m. Replayed with another law, the first step (the initial state, the same whatever
the law) equals the first torque of the offline simulator's run with that law.
"""

import csv
from pathlib import Path

from helpers.paths import FIXTURES
from pendulum3d_ros.cli.main import main as cli_main
from pendulum3d_ros.core.config import load_scenario
from pendulum3d_ros.core.simulation import simulate
from pendulum3d_ros.plumbing.run_spec import RunSpec
from pendulum3d_ros.ros.launch import run_closed_loop
import pytest
from rosbags.highlevel import AnyReader
from rosbags.typesys import get_typestore
from rosbags.typesys import Stores


SCENARIOS = ('upright', 'tracking')


@pytest.fixture(scope='module')
def recordings(module_domain_id, tmp_path_factory):
    """Record one second of each scenario with its own law; return scenario -> bag."""
    root = tmp_path_factory.mktemp('replay')
    bags = {}
    for scenario in SCENARIOS:
        bags[scenario] = root / scenario
        outcome = run_closed_loop(RunSpec(scenario, duration=1.0, domain=module_domain_id,
                                          record=str(bags[scenario]),
                                          logs=str(root / f'{scenario}_logs'),
                                          parameters={'torque_timeout': 120.0},
                                          viz=False), progress=False)
        assert not outcome.messages, outcome.messages
    return bags


def rosbags_torques(bag_dir) -> dict:
    """Return stamp ns -> torque of /torque, as rosbags decodes the bag."""
    out = {}
    with AnyReader([Path(bag_dir)],
                   default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        connections = [c for c in reader.connections if c.topic == '/torque']
        for connection, _, raw in reader.messages(connections=connections):
            msg = reader.deserialize(raw, connection.msgtype)
            stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            torque = msg.wrench.torque
            out.setdefault(stamp, (torque.x, torque.y, torque.z))
    return out


def replayed(path: Path) -> dict:
    """Return stamp ns -> replayed torque of a --csv table."""
    with open(path, newline='') as stream:
        return {round(float(row['t_s']) * 1e9): tuple(float(row[f'u_replayed_{c}'])
                                                      for c in 'xyz')
                for row in csv.DictReader(stream)}


def replay(*args) -> int:
    return cli_main(['bag', 'replay-controller', *map(str, args)])


@pytest.mark.parametrize('scenario', SCENARIOS)
@pytest.mark.parametrize('how', ['offline', 'dds'])
def test_the_recorded_law_reproduces_the_recorded_torques(recordings, module_domain_id,
                                                          tmp_path, scenario, how):
    table = tmp_path / 'steps.csv'
    extra = ['--dds', '--domain-id', module_domain_id] if how == 'dds' else []
    assert replay(recordings[scenario], '--tolerance', '1e-9', '--csv', table, *extra) == 0
    recorded = rosbags_torques(recordings[scenario])
    got = replayed(table)
    assert len(recorded) == 1000
    assert set(got) == set(recorded)
    for ns, u in recorded.items():
        assert got[ns] == pytest.approx(u, abs=1e-9, rel=0), ns


@pytest.mark.parametrize('scenario, law', [('upright', 'gsmc'), ('tracking', 'gfntsmc')])
def test_another_law_gives_the_difference(recordings, tmp_path, capsys, scenario, law):
    table = tmp_path / 'steps.csv'
    figure = tmp_path / 'steps.png'
    assert replay(recordings[scenario], '--controller', law, '--csv', table,
                  '--plot', figure) == 0
    out = capsys.readouterr().out
    assert 'Open loop' in out and f'replayed with {law}' in out
    got = replayed(table)
    recorded = rosbags_torques(recordings[scenario])
    assert max(max(abs(a - b) for a, b in zip(got[ns], recorded[ns])) for ns in got) > 1e-3
    # The first state is the initial one whatever the law: the other law's own run starts so.
    first = simulate(load_scenario(scenario, controller=law, duration=0.002)).series.u[0]
    assert got[0] == pytest.approx(first, abs=1e-9, rel=0)
    assert figure.stat().st_size > 10_000
    assert replay(recordings[scenario], '--controller', law, '--tolerance', '1e-9') == 1


@pytest.mark.parametrize(('args', 'message'), [
    (['{missing}'], 'no bag at'),
    (['{talker}', '--scenario', 'upright'], 'holds no state, command, torque topic'),
    (['{upright}', '--set', 'gsmc.kappa=-1', '--controller', 'gsmc'], 'kappa'),
    (['{upright}', '--scenario', 'nowhere'], 'nowhere'),
    (['{upright}', '--set', 'nope.x=1'], 'nope.x: no node of the set has this parameter'),
    (['{upright}', '--set', 'gsmc.kapa=1'], '(did you mean gsmc.kappa'),
], ids=['missing-bag', 'no-state-topic', 'bad-set', 'bad-scenario', 'unknown-set',
        'near-set'])
def test_bad_input_is_named(recordings, tmp_path, capsys, args, message):
    names = {'missing': tmp_path / 'missing', 'talker': FIXTURES / 'talker',
             'upright': recordings['upright']}
    if not (FIXTURES / 'talker').is_dir() and '{talker}' in args:
        pytest.skip(f'rosbag2 fixture {FIXTURES / "talker"} is not there')
    assert replay(*[a.format(**names) for a in args]) == 2
    error = capsys.readouterr().err
    assert error.startswith('pendulum3d: error: ') and message in error, error
