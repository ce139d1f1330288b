"""
`pendulum3d run` and `demo` as a user drives them, each the installed script in a process.

From a second terminal, until Ctrl-C, when a node dies, beside another set on the same
domain, and a second demo; all over loopback DDS. The timing a run gets from --mode, --rate
and --foxglove.
"""

import fcntl
import json
import os
from pathlib import Path
import re
import signal
import subprocess
import time

from helpers.processes import finish, node_pid, pendulum3d, wait_for_log
from pendulum3d_ros import bag
from pendulum3d_ros.cli.main import build_parser
from pendulum3d_ros.cli.run import spec_from_args
from pendulum3d_ros.core.exceptions import ParameterError
from pendulum3d_ros.plumbing.run_spec import LIVE_RATE, RunSpec
from pendulum3d_ros.ros.environment import executable, ros_environment
from pendulum3d_ros.ros.launch import run_closed_loop
from pendulum3d_ros.ros.progress import ProgressLine
import pytest


@pytest.fixture
def own_network():
    """Return the command prefix of a network namespace of this test's own (root only)."""
    if os.geteuid() != 0:
        pytest.skip('a network namespace of its own needs root (domain 0 may be in use)')
    name = f'p3d_domain0_{os.getpid()}'
    subprocess.run(['ip', 'netns', 'add', name], check=True, timeout=30)
    try:
        subprocess.run(['ip', '-n', name, 'link', 'set', 'lo', 'up'], check=True, timeout=30)
        yield ['ip', 'netns', 'exec', name]
    finally:
        subprocess.run(['ip', 'netns', 'delete', name], capture_output=True, timeout=30)


def test_switch_from_a_second_terminal_with_no_domain_set(tmp_path, own_network):
    """
    The README's two-terminal flow: no ROS_DOMAIN_ID anywhere, both find domain 0.

    In a network namespace of their own, whose loopback no other set on this machine shares.
    """
    env = ros_environment()
    env.pop('ROS_DOMAIN_ID', None)
    logs = tmp_path / 'logs'
    run = subprocess.Popen(own_network + [str(executable('pendulum3d')), 'run', '--scenario',
                                          'upright', '--duration', '0', '--logs', str(logs)],
                           env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        wait_for_log(logs / 'plant.log', 'starting')
        switch = subprocess.run(own_network + [str(executable('pendulum3d')), 'param', 'set',
                                               '/controller', 'controller', 'gsmc',
                                               '--timeout', '60'],
                                env=env, capture_output=True, text=True, timeout=120)
        assert switch.returncode == 0, switch.stderr
        assert switch.stdout.strip() == 'Set parameter successful'
        wait_for_log(logs / 'controller.log', 'gsmc anchored at t = ')
    finally:
        run.send_signal(signal.SIGINT)
        code, out, err = finish(run)
    assert code == 0, err
    assert 'ROS_DOMAIN_ID=0' in err


@pytest.mark.parametrize('signum', [signal.SIGINT, signal.SIGTERM], ids=['ctrl-c', 'kill'])
def test_duration_0_runs_until_ctrl_c_then_summarizes(tmp_path, domain_id, signum):
    env = ros_environment(domain_id)
    logs = tmp_path / 'logs'
    run = pendulum3d('run', '--duration', '0', '--logs', str(logs), '--json',
                     str(tmp_path / 'summary.json'), env=env)
    wait_for_log(logs / 'plant.log', 'unlimited steps')
    wait_for_log(logs / 'plant.log', 'starting')
    time.sleep(3.0)
    run.send_signal(signum)
    code, out, err = finish(run)
    assert code == 0, err
    assert 'interrupted' in err
    summary = json.loads((tmp_path / 'summary.json').read_text())
    assert summary['duration'] == 0.0 and summary['steps'] > 100
    assert f'ROS_DOMAIN_ID={domain_id}' in err


@pytest.mark.parametrize('node', ['controller', 'reference'])
def test_a_dead_node_ends_the_run_at_once_and_is_named(tmp_path, domain_id, node):
    env = ros_environment(domain_id)
    logs = tmp_path / 'logs'
    run = pendulum3d('run', '--duration', '600', '--logs', str(logs), env=env)
    wait_for_log(logs / 'plant.log', 'starting')
    os.kill(node_pid(logs, node), signal.SIGKILL)
    code, out, err = finish(run, timeout=120)     # long before the 600 s the run would take
    assert code != 0, err
    assert re.search(rf'{node} exited with -9; see {re.escape(str(logs / node))}\.log', err)


def test_a_second_set_on_the_same_domain_is_refused(tmp_path, domain_id):
    env = ros_environment(domain_id)
    first = pendulum3d('run', '--duration', '0', '--logs', str(tmp_path / 'first'), env=env)
    try:
        wait_for_log(tmp_path / 'first' / 'plant.log', 'starting')
        second = pendulum3d('run', '--duration', '5', '--logs', str(tmp_path / 'second'),
                            env=env)
        code, out, err = finish(second)
        assert code == 2, err
        assert f'another node set is running on ROS_DOMAIN_ID={domain_id}' in err
        assert re.search(r'\d+ other publisher\(s\) of (state|/clock|torque|command)', err)
        assert first.poll() is None, 'the first set must not be disturbed'
    finally:
        first.send_signal(signal.SIGINT)
        code, out, err = finish(first)
    assert code == 0, err


def test_demo_twice_lands_in_two_folders(tmp_path, domain_id):
    env = ros_environment(domain_id)
    folders = []
    for _ in range(2):
        demo = pendulum3d('demo', '--duration', '0.05', env=env, cwd=tmp_path)
        code, out, err = finish(demo, timeout=600)
        assert code == 0, err
        folders.append(Path(re.search(r'writing into (\S+)', err).group(1)))
        time.sleep(1.0)                          # folder names are by the second
    first, second = (tmp_path / f for f in folders)
    assert first != second
    for folder in (first, second):
        assert len(json.loads((folder / 'summary.json').read_text())) == 6
        assert len(list((folder / 'bags').iterdir())) == 6
    assert (tmp_path / 'runs' / 'demo' / 'latest').resolve() == second.resolve()


def test_ctrl_c_ends_the_demo_not_only_its_run(tmp_path, domain_id):
    out = tmp_path / 'demo'
    demo = pendulum3d('demo', '--duration', '60', '--out', str(out),
                      env=ros_environment(domain_id), cwd=tmp_path)
    wait_for_log(out / 'logs' / 'upright_gptsmc' / 'plant.log', 'starting', timeout=120)
    demo.send_signal(signal.SIGINT)
    code, _, err = finish(demo, timeout=120)
    assert code == 130, err                   # before or after the first step: interrupted
    assert 'interrupted' in err, err
    assert [p.name for p in (out / 'logs').iterdir()] == ['upright_gptsmc'], err   # no next run


def test_a_progress_line_stuck_in_a_full_pipe_holds_nothing_up():
    """
    A progress line blocked in its write holds up neither the monitor nor the run's end.

    A launcher waiting on a pipe nobody reads would stop taking its readers
    (doc/decisions/0014). Off a terminal: whole lines.
    """
    read_end, write_end = os.pipe()
    fcntl.fcntl(write_end, fcntl.F_SETPIPE_SZ, 4096)
    os.set_blocking(write_end, False)
    filler = 0
    try:
        while True:
            filler += os.write(write_end, b'.' * 512)
    except BlockingIOError:
        pass
    os.set_blocking(write_end, True)
    stream = os.fdopen(write_end, 'w')
    line = ProgressLine(stream, period=0.01)
    line.show('  t = 1.000 s sim')
    time.sleep(0.2)                          # its thread is now blocked in the write
    started = time.monotonic()
    line.show('  t = 2.000 s sim')
    line.close()
    assert time.monotonic() - started < 5.0  # returns without the write (joined for 1 s)
    assert line.thread.is_alive()            # still in the write
    os.set_blocking(read_end, False)
    drained = b''
    deadline = time.monotonic() + 10.0
    while line.thread.is_alive() or len(drained) <= filler:
        try:
            drained += os.read(read_end, 65536)
        except BlockingIOError:
            assert time.monotonic() < deadline, drained[filler:]
            time.sleep(0.01)
    lines = drained[filler:].decode().splitlines(keepends=True)
    assert lines and all(text.startswith('  t = ') and text.endswith(' s sim\n')
                         for text in lines), lines


@pytest.mark.parametrize('given, expected', [
    ([], ('lockstep', 0.0)),
    (['--rate', '2.5'], ('lockstep', 2.5)),
    (['--foxglove'], ('lockstep', LIVE_RATE)),          # the live view: paced lockstep
    (['--foxglove', '--rate', '0.5'], ('lockstep', 0.5)),
    (['--foxglove', '--mode', 'lockstep'], ('lockstep', 0.0)),
    (['--foxglove', '--mode', 'realtime'], ('realtime', 0.0)),
])
def test_the_timing_a_run_gets(given, expected):
    spec = spec_from_args(build_parser().parse_args(['run', *given]))
    assert (spec.mode.value, spec.rate) == expected


@pytest.mark.parametrize('given, expected', [
    ([], False),
    (['--mode', 'realtime'], True),                  # real time: one process by default
    (['--mode', 'realtime', '--separate'], False),
    (['--composed'], True),
    (['--separate'], False),
])
def test_real_time_runs_composed_unless_told_separate(given, expected):
    assert spec_from_args(build_parser().parse_args(['run', *given])).composed is expected


def test_composed_and_separate_exclude_each_other(capsys):
    with pytest.raises(SystemExit) as exit_code:
        build_parser().parse_args(['run', '--composed', '--separate'])
    assert exit_code.value.code == 2
    assert 'not allowed with argument --composed' in capsys.readouterr().err


def test_rate_with_real_time_is_refused_before_anything_starts(tmp_path, domain_id):
    with pytest.raises(ParameterError, match='rate 2 paces lockstep'):
        spec_from_args(build_parser().parse_args(['run', '--mode', 'realtime', '--rate', '2']))
    code, out, err = finish(pendulum3d('run', '--mode', 'realtime', '--rate', '2', '--logs',
                                       str(tmp_path / 'logs'), env=ros_environment(domain_id)))
    assert code == 2 and 'error: rate 2 paces lockstep' in err, err
    assert not (tmp_path / 'logs').exists()
    with pytest.raises(ParameterError, match='rate 1 paces lockstep; realtime'):
        run_closed_loop(RunSpec(mode='realtime', rate=1.0, domain=domain_id, viz=False))
    code, out, err = finish(pendulum3d('run', '--rate', '-1', env=ros_environment(domain_id)))
    assert code == 2 and '-1 is outside [0, 1e+06] (rate)' in err, err


def test_real_time_says_it_degrades_under_load(tmp_path, domain_id):
    code, out, err = finish(pendulum3d('run', '--mode', 'realtime', '--duration', '0.5',
                                       '--no-viz', '--logs', str(tmp_path / 'logs'),
                                       env=ros_environment(domain_id)))
    assert code == 0, err
    assert 'pendulum3d run: note: real time degrades under load' in err
    assert '--rate 1 paces lockstep instead' in err
    # Composed by default: one process runs plant, controller and reference.
    assert sorted(p.name for p in (tmp_path / 'logs').glob('*.log')) == ['composed.log']


# Log formats without the `[node]: ` a reader of log lines would look for.
ODD_FORMATS = ['{message}', '{time} {severity} {name} | {message} ({function_name}:{line_number})']


@pytest.mark.parametrize('log_format', ODD_FORMATS, ids=['message only', 'reordered'])
def test_the_nodes_reports_reach_run_whatever_the_log_format(tmp_path, domain_id, log_format):
    """The recorder's count, the plant's states and the exit code come from report files."""
    env = {**ros_environment(domain_id), 'RCUTILS_CONSOLE_OUTPUT_FORMAT': log_format}
    record, logs = tmp_path / 'bag', tmp_path / 'logs'
    code, out, err = finish(pendulum3d('run', '--duration', '1', '--no-viz', '--record',
                                       str(record), '--logs', str(logs), '--json',
                                       str(tmp_path / 'summary.json'), env=env))
    assert code == 0, err
    assert 'final report: {' in (logs / 'recorder.log').read_text()      # the format applied
    assert '[recorder]: final report' not in (logs / 'recorder.log').read_text()
    messages = bag.read_metadata(record)['message_count']
    assert f'recorded {messages} messages in {record}' in err
    states = {bag.leading_stamp_ns(m.data) for m in bag.read_messages(record, ['/state'])}
    summary = json.loads((tmp_path / 'summary.json').read_text())
    assert summary['unjoined']['plant_steps'] == len(states) == summary['steps'] == 1000
    assert summary['laws'] == [{'controller': 'gptsmc', 'from_s': 0.0}]
