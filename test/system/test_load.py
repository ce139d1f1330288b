"""
The node set beside other work: what must hold whatever the load, asserted as outcomes only.

A recorded lockstep run beside eight busy processes loses nothing and its bag equals the offline
simulator; a recorder stopped for longer than the writers keep holds the loop back (back-pressure,
`plumbing.back_pressure`) instead of losing messages; Ctrl-C while the set starts is an
interruption, not a failure; no node complains about /rosout as it shuts down.
"""

import os
from pathlib import Path
import signal
import subprocess
import sys

from helpers.processes import busy_processes, ROSOUT_COMPLAINT
from pendulum3d_ros import bag
from pendulum3d_ros.analysis.metrics import bag_metrics
from pendulum3d_ros.core.config import load_scenario
from pendulum3d_ros.core.simulation import dt_nanoseconds, simulate
from pendulum3d_ros.plumbing.run_spec import RunSpec
from pendulum3d_ros.ros.environment import executable, ros_environment
from pendulum3d_ros.ros.launch import run_closed_loop
from pendulum3d_ros.ros.node_process.scheduling import normal_scheduling
from pendulum3d_ros.ros.processes import node_pids, reports
from pendulum3d_ros.ros.qos import HISTORY
import pytest


METRICS = ('steps', 'settling_time_s', 'attitude_error_at_tc', 'final_attitude_error',
           'max_sliding_norm', 'peak_torque_norm', 'overshoot_pct', 'torque_tv_after_settle')


def logs_text(logs: Path) -> str:
    return '\n'.join(p.read_text(errors='replace') for p in sorted(logs.glob('*.log')))


def test_a_recorded_lockstep_run_beside_eight_busy_processes_loses_nothing(
        domain_id, tmp_path):
    record, logs = tmp_path / 'bag', tmp_path / 'logs'
    duration = 1.5
    with busy_processes(8):
        run = subprocess.run(
            [str(executable('pendulum3d')), 'run', '--scenario', 'tracking', '--duration',
             str(duration), '--record', str(record), '--logs', str(logs)],
            env=ros_environment(domain_id), capture_output=True, text=True, timeout=1200)
    assert run.returncode == 0, run.stderr[-3000:]
    assert 'lost' not in run.stderr, run.stderr[-3000:]
    assert ROSOUT_COMPLAINT not in logs_text(logs)
    scenario = load_scenario('tracking', duration=duration)
    offline = simulate(scenario).summary
    from_bag = bag_metrics(record)
    for key in METRICS:
        assert from_bag[key] == (None if offline[key] is None else pytest.approx(
            offline[key], rel=1e-9, abs=1e-12)), key
    # Every step's state, torque, x1 and s is in the bag (the first state may be there more
    # than once: it is re-sent until the first torque comes).
    dt_ns = dt_nanoseconds(scenario.dt)
    steps = {k * dt_ns for k in range(offline['steps'])}
    for topic in ('/state', '/torque', '/x1', '/s'):
        stamps = [bag.leading_stamp_ns(m.data) for m in bag.read_messages(record, [topic])]
        assert set(stamps) == steps, topic
        assert len(stamps) - len(steps) == (stamps.count(0) - 1), topic


@pytest.mark.parametrize('window', [500, 0], ids=['back-pressure', 'none'])
def test_a_stopped_recorder_holds_the_lockstep_loop_back(domain_id, tmp_path, window,
                                                         monkeypatch):
    """
    SIGSTOP the recorder until the loop is further ahead than the writers keep, or held.

    With back-pressure the loop waits at `listener_window` steps and the bag is complete;
    without it (window 0) the loop runs on, and what the recorder missed is lost and counted.
    The nodes log their messages only (no `[node]: `): the run reads their reports anyway.
    """
    monkeypatch.setenv('RCUTILS_CONSOLE_OUTPUT_FORMAT', '{message}')
    stop = {}
    ahead_ns = (HISTORY + 500) * 1_000_000          # past the writers' history, at dt = 1 ms
    plant_log = tmp_path / 'logs' / 'plant.log'

    def stop_the_recorder(monitor, elapsed):
        if 'ns' not in stop and monitor.latest_ns > 300_000_000:
            stop.update(ns=monitor.latest_ns, pid=node_pids(tmp_path / 'logs')['recorder'])
            os.kill(stop['pid'], signal.SIGSTOP)
        elif 'ns' in stop and 'resumed' not in stop and (
                monitor.latest_ns - stop['ns'] > ahead_ns
                or 'waiting for /recorder' in plant_log.read_text()):   # held for 1 s
            stop['resumed'] = monitor.latest_ns
            os.kill(stop['pid'], signal.SIGCONT)

    record = tmp_path / 'bag'
    outcome = run_closed_loop(RunSpec('upright', duration=5.0, domain=domain_id,
                                      record=str(record), logs=str(tmp_path / 'logs'),
                                      parameters={'torque_timeout': 120.0,
                                                  'listener_window': window}, viz=False),
                              progress=False, during=stop_the_recorder)
    plant = reports(tmp_path / 'logs')['plant']
    lost = reports(tmp_path / 'logs')['recorder'].lost
    assert 'resumed' in stop
    if window:
        assert stop['resumed'] - stop['ns'] <= (window + 50) * 1_000_000, stop
        assert plant.held >= 1 and lost == {}, (plant, lost)
        assert outcome.messages == [] and outcome.exit_codes['recorder'] == 0
        counts = bag.read_metadata(record)['topics_with_message_count']
        assert {t['topic_metadata']['name']: t['message_count'] for t in counts
                if t['topic_metadata']['name'] in ('/torque', '/x1', '/s')} == {
            '/torque': 5000, '/x1': 5000, '/s': 5000}
    else:
        assert plant.held == 0 and sum(lost.values()) > 0, (plant, lost)
        assert any(f'the recorder lost {sum(lost.values())} messages' in m
                   for m in outcome.messages), outcome.messages
    assert outcome.reports['plant'] == plant and '[plant]' not in plant_log.read_text()


def test_ctrl_c_while_the_set_starts_is_an_interruption(domain_id, tmp_path):
    """Ctrl-C on the whole process group ends the set, nodes still importing included."""
    logs = tmp_path / 'logs'
    with busy_processes(2):
        run = subprocess.Popen(
            [str(executable('pendulum3d')), 'run', '--duration', '5', '--logs', str(logs)],
            env=ros_environment(domain_id), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
            text=True, start_new_session=True)
        try:
            deadline = 120
            while not (logs / 'controller.log').exists():
                assert run.poll() is None, run.communicate()
                deadline -= 0.05
                assert deadline > 0, 'the set did not start'
                subprocess.run(['sleep', '0.05'])
            os.killpg(run.pid, signal.SIGINT)
            out, err = run.communicate(timeout=120)
        finally:
            if run.poll() is None:
                os.killpg(run.pid, signal.SIGKILL)
    assert run.returncode == 130, err
    assert 'interrupted before the run started: nothing ran' in err
    assert 'exited with' not in err and 'error' not in err, err
    assert ROSOUT_COMPLAINT not in logs_text(logs)


def test_a_background_process_is_put_back_to_normal_scheduling_to_stop():
    idle = subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(60)'])
    try:
        os.sched_setscheduler(idle.pid, os.SCHED_IDLE, os.sched_param(0))
        lifted = normal_scheduling(idle.pid)
        policy = os.sched_getscheduler(idle.pid)
        # Root (as here and in CI) may leave SCHED_IDLE; without CAP_SYS_NICE or an
        # RLIMIT_NICE of 20 it is refused, and said so.
        assert (lifted, policy) in ((True, os.SCHED_OTHER), (False, os.SCHED_IDLE))
        assert lifted == (os.geteuid() == 0 or policy == os.SCHED_OTHER)
    finally:
        idle.kill()
        idle.wait()
