"""
The node set over real DDS.

Lockstep equals the offline simulator, paced (`rate`) too; run-time switching; refusals and
bad messages leave the loop untouched; signals end every node with 0; the timeout fallback;
real-time mode and its SCHED_FIFO priority (granted and refused), the viz under SCHED_IDLE.
"""

from dataclasses import replace
import os
from pathlib import Path
import re
import signal
import subprocess
import threading
import time

from geometry_msgs.msg import WrenchStamped
from helpers.processes import exit_code, ROSOUT_COMPLAINT
from helpers.runs import offline_states, run_keeping_samples
from nav_msgs.msg import Odometry
import numpy as np
from pendulum3d_ros.analysis.metrics import bag_metrics
from pendulum3d_ros.cli.summary_text import format_summary
from pendulum3d_ros.core.config import load_scenario, scenario_path
from pendulum3d_ros.core.controllers import ControllerKind
from pendulum3d_ros.core.simulation import dt_nanoseconds, simulate
from pendulum3d_ros.plumbing.run_spec import RunSpec
from pendulum3d_ros.plumbing.topic_table import PER_STEP
from pendulum3d_ros.ros import environment
from pendulum3d_ros.ros import qos
from pendulum3d_ros.ros.environment import executable
from pendulum3d_ros.ros.environment import REALTIME_PRIORITY
from pendulum3d_ros.ros.final_report import read, REPORTS_ENV
from pendulum3d_ros.ros.launch import run_closed_loop
from pendulum3d_ros.ros.param_client import ParameterClient
from pendulum3d_ros.ros.processes import node_pids, reports
import pytest


DURATION = 2.0
# Runs compared with the offline simulator must not depend on the shared machine's timing:
# the zero-torque fallback is kept out of their way.
PATIENT = {'torque_timeout': 120.0}
SWITCH_RUN = 8.0        # [s] sim time of the switching run
REFUSAL_RUN = 15.0      # [s] sim time of the run refusing parameters


def max_state_difference(samples, offline):
    """Return the largest |p - p_offline|, |w - w_offline| over every state that arrived."""
    assert set(samples['state']) == set(offline), 'a state is missing or extra'
    plotted = samples['attitude_mrp']            # every plot_period steps, as it is
    assert plotted and set(plotted) <= set(offline)
    worst = max(np.abs(np.subtract(p, offline[ns][0])).max() for ns, p in plotted.items())
    for ns, (p, w) in offline.items():
        worst = max(worst, np.abs(np.subtract(samples['state'][ns][1], w)).max(),
                    np.abs(np.subtract(samples['state'][ns][0], p)).max())
    return worst


def param_set(domain_id, *args):
    # A new process on a loaded machine may need seconds to discover the node.
    return subprocess.run([str(executable('pendulum3d')), 'param', 'set', '--timeout', '60',
                           *args], env=environment.ros_environment(domain_id),
                          capture_output=True, text=True, timeout=120)


def run_matching_offline(domain_id, tmp_path, **fields):
    """Run upright over DDS; check it ended clean on the offline states; return both."""
    outcome = run_keeping_samples('upright', duration=DURATION, domain=domain_id,
                                  logs=str(tmp_path), progress=False,
                                  parameters=PATIENT, viz=False, **fields)
    assert outcome.exit_codes == {'plant': 0, 'controller': 0, 'reference': 0}
    assert outcome.messages == []
    offline = offline_states(load_scenario('upright', duration=DURATION))
    assert max_state_difference(outcome.samples, offline) < 1e-9
    return outcome, offline


def test_lockstep_matches_offline_simulator(domain_id, tmp_path):
    outcome, offline = run_matching_offline(domain_id, tmp_path)
    scenario = load_scenario('upright', duration=DURATION)
    result = simulate(scenario)
    applied = outcome.samples['applied_torque']      # every plot_period = 10 steps
    dt_ns = dt_nanoseconds(scenario.dt)
    assert len(applied) == len(offline) // 10 and all(ns % (10 * dt_ns) == 0 for ns in applied)
    assert max(np.abs(np.subtract(u, result.series.u[ns // dt_ns])).max()
               for ns, u in applied.items()) < 1e-9
    sim = result.summary
    for key in ('steps', 'settling_time_s', 'final_attitude_error', 'max_sliding_norm',
                'peak_torque_norm', 'overshoot_pct'):
        expected = sim[key]
        assert outcome.summary[key] == (expected if expected is None else pytest.approx(
            expected, rel=1e-6, abs=1e-12)), key
    assert outcome.active_controllers == ['gptsmc']
    assert outcome.summary['laws'] == [{'controller': 'gptsmc', 'from_s': 0.0}]
    # Lockstep: every state the plant published is a step of the summary.
    assert outcome.summary['unjoined'] == {'plant_steps': len(offline), 'reasons': {},
                                           'why': {}}


def test_paced_lockstep_matches_offline_simulator_at_its_rate(domain_id, tmp_path):
    rate = 1.0
    outcome, _ = run_matching_offline(domain_id, tmp_path, rate=rate)
    # Pacing can only slow the loop down: an upper bound on its speed, which no load breaks.
    # wall_time_s spans the first to the last answer of the controller, (steps - 1) dt of sim.
    summary = outcome.summary
    sim_span = (summary['steps'] - 1) * summary['dt']
    print(f'paced at {rate:g}: {sim_span:.3f} s sim in {summary["wall_time_s"]:.3f} s wall')
    assert sim_span / summary['wall_time_s'] <= rate * 1.05
    paced = reports(tmp_path)['plant'].paced
    assert paced.rate == rate and paced.fell_behind >= 0


def test_switch_mid_run_reanchors_and_keeps_converging(domain_id, tmp_path):
    results = {}

    def switch_when_due(monitor, elapsed):
        if 'thread' not in results and monitor.latest_ns > 0.5e9:
            results['thread'] = threading.Thread(target=lambda: results.update(
                completed=param_set(domain_id, '/controller', 'controller', 'gsmc')))
            results['thread'].start()

    # Long enough for the parameter client (a new process) to find the node while it runs.
    outcome = run_keeping_samples('upright', duration=SWITCH_RUN, domain=domain_id,
                                  progress=False, record=str(tmp_path / 'bag'),
                                  logs=str(tmp_path), during=switch_when_due,
                                  parameters=PATIENT, viz=False)
    results['thread'].join()
    assert results['completed'].returncode == 0, results['completed'].stderr
    assert outcome.active_controllers == ['gptsmc', 'gsmc']       # the latched topic
    s = outcome.samples['s']
    anchored = sorted(ns for ns, v in s.items() if ns > 0 and v == (0.0, 0.0, 0.0))
    assert len(anchored) == 1, 'the new law is anchored at exactly one step'
    switch_ns = anchored[0]
    # The summary says which law ran from when: the step each answered first, exactly.
    assert outcome.summary['laws'] == [{'controller': 'gptsmc', 'from_s': 0.0},
                                       {'controller': 'gsmc', 'from_s': switch_ns / 1e9}]
    assert f'gptsmc from 0 s, gsmc from {switch_ns / 1e9:.6g} s (' in format_summary(
        outcome.summary).splitlines()[0]
    # The bag's: the same laws, each from the recorder's sim clock when the name came (a
    # /clock every 10 steps; the recorder is at most listener_window = 500 steps off the loop).
    from_bag = bag_metrics(tmp_path / 'bag')
    assert [law['controller'] for law in from_bag['laws']] == ['gptsmc', 'gsmc']
    assert from_bag['laws'][0]['from_s'] == 0.0
    assert abs(from_bag['laws'][1]['from_s'] - switch_ns / 1e9) < 0.6
    print(f"switched at {switch_ns / 1e9} s; the bag says {from_bag['laws'][1]['from_s']} s")
    assert from_bag['unjoined'] == outcome.summary['unjoined']
    dt_ns = dt_nanoseconds(0.001)
    before = s[switch_ns - dt_ns]
    assert 0.0 < np.linalg.norm(before) < 1e-3
    # The DDS run equals the offline run switched at the same step.
    scenario = load_scenario('upright', duration=SWITCH_RUN)
    switches = {switch_ns // dt_ns: replace(scenario.controller, kind=ControllerKind.GSMC)}
    assert max_state_difference(outcome.samples, offline_states(scenario, switches)) < 1e-9
    # The torque jump across the switch: bounded (the two laws' target accelerations differ),
    # against the largest step-to-step change elsewhere.
    u = outcome.samples['torque']
    jump = np.linalg.norm(np.subtract(u[switch_ns], u[switch_ns - dt_ns]))
    others = max(np.linalg.norm(np.subtract(u[ns], u[ns - dt_ns])) for ns in u
                 if ns > 0 and ns != switch_ns)
    peak = max(np.linalg.norm(v) for v in u.values())
    print(f'torque jump at the switch {jump:.3f} N m, elsewhere at most {others:.3f} N m, '
          f'peak {peak:.1f} N m')
    assert jump < 0.15 * peak
    # Elsewhere the torque moves smoothly: at dt = 1 ms a few hundredths of its peak per step.
    assert others < 0.01 * peak
    # Still converging (the switch instant depends on how fast the machine ran the parameter
    # call, so over DDS the run may end before the new law has caught up): in the offline
    # replay, which the DDS run equals, carried on to 10 s.
    replay = simulate(replace(scenario, duration=10.0), switches=switches)
    assert replay.summary['final_attitude_error'] < 1e-3


def test_only_a_set_that_changes_the_running_law_re_anchors_it(domain_id, tmp_path):
    results = {}

    def sets():
        # The running law's value, another law's gain: no-ops for the running law. One client
        # for every set: it finds the node once.
        with ParameterClient('/controller', timeout=60.0, domain_id=domain_id) as client:
            for values in ({'controller': 'gptsmc'}, {'gptsmc.T_c': 4.0}, {'gsmc.c': 2.0}):
                results.setdefault('no-op', []).append(client.set_values(values))
            results['change'] = client.set_values({'gptsmc.kappa': 0.25})

    def set_when_due(monitor, elapsed):
        if 'thread' not in results and monitor.latest_ns > 0.5e9:
            results['thread'] = threading.Thread(target=sets)
            results['thread'].start()

    # Paced (the result stays the offline one): the run outlasts the sets on a loaded machine.
    outcome = run_keeping_samples('upright', duration=SWITCH_RUN, rate=1.0, domain=domain_id,
                                  logs=str(tmp_path), viz=False, during=set_when_due,
                                  parameters=PATIENT)
    results['thread'].join()
    for result in [*results['no-op'], results['change']]:
        assert all(r.successful for r in result.values()), result
    s = outcome.samples['s']
    anchored = sorted(ns for ns, v in s.items() if ns > 0 and v == (0.0, 0.0, 0.0))
    assert len(anchored) == 1, f'one re-anchor (the kappa change), not {len(anchored)}'
    log = (tmp_path / 'controller.log').read_text()
    assert log.count('anchored at') == 1, log
    # The run is the offline run with the one change, at that step.
    scenario = load_scenario('upright', duration=SWITCH_RUN)
    changed = scenario.controller.with_values({'gsmc.c': 2.0, 'gptsmc.kappa': 0.25})
    switches = {anchored[0] // dt_nanoseconds(scenario.dt): changed}
    assert max_state_difference(outcome.samples, offline_states(scenario, switches)) < 1e-9
    assert outcome.summary['laws'] == [{'controller': 'gptsmc', 'from_s': 0.0}]


def test_refused_parameters_and_bad_messages_leave_the_loop_untouched(domain_id, tmp_path):
    results = {}
    bad_torque = WrenchStamped()
    bad_torque.wrench.torque.x = float('nan')
    bad_state = Odometry()
    bad_state.pose.pose.orientation.w = 0.0          # zero quaternion: not a rotation

    def refuse(monitor, elapsed):
        if 'thread' in results or monitor.latest_ns < 0.2e9:
            return

        def cli():
            results['cli'] = param_set(domain_id, '/controller', 'gptsmc.T_c', '0.5')

        def api():
            with ParameterClient('/controller', timeout=60.0, domain_id=domain_id) as client:
                results['api'] = client.set_values({
                    'controller': 'pid', 'gptsmc.p1': 0.7, 'model.mass': 10.0})
        results['thread'] = [threading.Thread(target=cli), threading.Thread(target=api)]
        for thread in results['thread']:
            thread.start()
        # A message published before its reader has matched is lost: publish once matched.
        results['bad'] = [(monitor.create_publisher(WrenchStamped, 'torque', qos.LOOP),
                           bad_torque),
                          (monitor.create_publisher(Odometry, 'state', qos.LOOP), bad_state)]

    def refuse_and_send(monitor, elapsed):
        refuse(monitor, elapsed)
        for publisher, message in results.pop('bad', []) if all(
                p.get_subscription_count() for p, _ in results.get('bad', [])) else []:
            publisher.publish(message)

    # Long enough for both parameter clients to start and find the node while it runs.
    outcome = run_keeping_samples('upright', duration=REFUSAL_RUN, domain=domain_id,
                                  progress=False, logs=str(tmp_path), during=refuse_and_send,
                                  parameters=PATIENT, viz=False)
    for thread in results['thread']:
        thread.join()
    assert results['cli'].returncode != 0
    assert ('Setting parameter failed: gptsmc.T_c must exceed T: T_c = 0.5 s <= T = 0.8 s'
            in results['cli'].stderr), results['cli'].stderr
    for name, reason in (('controller', 'controller must be one of gptsmc, gsmc, gfntsmc, got '
                                        "'pid'"),
                         ('gptsmc.p1', 'p1'), ('model.mass', 'read-only')):
        result = results['api'][name]
        assert not result.successful and reason in result.reason, (name, result.reason)
    offline = offline_states(load_scenario('upright', duration=REFUSAL_RUN))
    assert max_state_difference(outcome.samples, offline) < 1e-9
    assert 'ignoring torque' in (tmp_path / 'plant.log').read_text()
    assert 'ignoring message' in (tmp_path / 'controller.log').read_text()
    assert outcome.exit_codes == {'plant': 0, 'controller': 0, 'reference': 0}


@pytest.fixture
def start_node():
    """Return a function starting a node on the upright scenario; what is left is killed."""
    started = []

    def start(name, env, log, *extra):
        started.append(subprocess.Popen(
            [str(executable(name)), '--ros-args', '--params-file',
             str(scenario_path('upright')), *extra], env=env, stdout=log,
            stderr=subprocess.STDOUT))
        return started[-1]
    yield start
    for proc in started:               # a failed test leaves no node running
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def wait_for_text(path, text, timeout=30.0):
    deadline = time.monotonic() + timeout
    while text not in path.read_text():
        assert time.monotonic() < deadline, f'{text!r} not in {path}:\n{path.read_text()}'
        time.sleep(0.1)


@pytest.mark.parametrize('signum', [signal.SIGINT, signal.SIGTERM])
def test_signal_ends_every_node_with_exit_code_0(domain_id, tmp_path, signum, start_node):
    env = environment.ros_environment(domain_id)
    unlimited = tmp_path / 'unlimited.yaml'          # run until the signal comes
    unlimited.write_text('plant:\n  ros__parameters:\n    duration: 0.0\n')
    procs = {}
    for name, extra in (('controller', ()), ('reference', ()),
                        ('plant', ('--params-file', str(unlimited)))):
        procs[name] = start_node(name, env, open(tmp_path / f'{name}.log', 'w'), *extra)
    wait_for_text(tmp_path / 'plant.log', 'starting')
    time.sleep(1.0)                                   # mid-run
    for proc in procs.values():
        proc.send_signal(signum)
    codes = {name: exit_code(proc, tmp_path / f'{name}.log', 20) for name, proc in procs.items()}
    assert codes == {'controller': 0, 'reference': 0, 'plant': 0}, codes
    for name in procs:                 # stopping is no error: nothing cut short is reported
        log = (tmp_path / f'{name}.log').read_text()
        assert 'FATAL' not in log and ROSOUT_COMPLAINT not in log, log


def test_missing_torque_falls_back_to_zero_and_never_hangs(domain_id, tmp_path, start_node):
    env = environment.ros_environment(domain_id)
    overrides = tmp_path / 'short.yaml'
    # Long enough that the controller dies mid-run however fast the loop runs (2000 steps).
    overrides.write_text('plant:\n  ros__parameters:\n    duration: 2.0\n'
                         '    torque_timeout: 0.01\n')
    controller = start_node('controller', env, open(tmp_path / 'controller.log', 'w'))
    reference = start_node('reference', env, open(tmp_path / 'reference.log', 'w'))
    plant = start_node('plant', env, open(tmp_path / 'plant.log', 'w'),
                       '--params-file', str(overrides))
    wait_for_text(tmp_path / 'plant.log', 'starting')
    time.sleep(0.1)
    os.kill(controller.pid, signal.SIGKILL)           # the controller dies (early) in the run
    assert plant.wait(timeout=120) == 0               # the plant finishes its duration
    log = (tmp_path / 'plant.log').read_text()
    assert 'applying zero torque (fallback)' in log
    final = [line for line in log.splitlines() if 'final:' in line][-1]
    assert 'timeouts 0' not in final and '2000 steps' in final
    reference.send_signal(signal.SIGINT)
    assert reference.wait(timeout=20) == 0
    controller.wait()


def fifo_permitted() -> bool:
    """Return True if this machine lets a process take SCHED_FIFO (asked of chrt(1))."""
    return subprocess.run(['chrt', '-f', '10', 'true'], capture_output=True).returncode == 0


def cpus_allowed(status: Path) -> str:
    """Return the Cpus_allowed_list of a /proc status file, e.g. '0-1'."""
    return [line.split()[1] for line in status.read_text().splitlines()
            if line.startswith('Cpus_allowed_list:')][0]


def thread_policies(pid: int) -> set:
    """Return {(policy, rt_priority, CPUs allowed)} over the threads of `pid`, from /proc."""
    found = set()
    for task in Path(f'/proc/{pid}/task').iterdir():
        fields = (task / 'stat').read_text().rsplit(')', 1)[1].split()
        # policy and rt_priority: fields 41 and 40 of proc(5)
        found.add((int(fields[38]), int(fields[37]), cpus_allowed(task / 'status')))
    return found


def test_realtime_mode_runs_at_1khz_and_reports(domain_id, tmp_path):
    policies = {}
    seen = {'read': set(), 'progress': -1}

    def scheduled(node: str) -> bool:
        log = tmp_path / f'{node}.log'
        return log.exists() and re.search(r'running SCHED_\w+|refused', log.read_text())

    def look(monitor, elapsed):
        # The run monitor reads no per-step topic, and its progress follows the controller's.
        read = monitor.get_subscriber_names_and_types_by_node('monitor', '/')
        seen['read'].update(name for name, _ in read)
        seen['progress'] = max(seen['progress'], monitor.latest_ns)
        # Once each node has said how it is scheduled (on a loaded machine a process may take
        # seconds to get there).
        if not policies and all(scheduled(n) for n in ('plant', 'controller', 'viz')):
            pids = node_pids(tmp_path)
            policies.update({node: thread_policies(pid) for node, pid in pids.items()})

    outcome = run_closed_loop(RunSpec('upright', mode='realtime', duration=3.0, domain=domain_id,
                                      logs=str(tmp_path), realtime_priority=REALTIME_PRIORITY,
                                      viz=True, composed=False),      # three processes
                              progress=False, during=look)
    assert outcome.exit_codes == {'plant': 0, 'controller': 0, 'reference': 0, 'viz': 0}
    assert '/active_controller' in seen['read']
    assert not seen['read'] & {'/' + name for name in PER_STEP}, seen['read']
    assert seen['progress'] > 1e9          # sim time 1 s of the 3 s run, at least, seen live
    # Plant and controller run every thread (theirs and Fast DDS's) under SCHED_FIFO on one and
    # the same CPU, the last of this machine's, where the machine allows it (else at normal
    # scheduling, said in the log); the reference stays normal, on every CPU; the viz runs
    # every thread under SCHED_IDLE (any process may lower its own).
    every = cpus_allowed(Path('/proc/self/status'))
    last = str(max(os.sched_getaffinity(0)))
    if fifo_permitted():
        granted, text = (os.SCHED_FIFO, REALTIME_PRIORITY, last), \
            f'SCHED_FIFO {REALTIME_PRIORITY} on CPU {last}'
    else:
        granted, text = (os.SCHED_OTHER, 0, every), 'SCHED_OTHER 0'
    assert policies['plant'] == policies['controller'] == {granted}
    assert policies['reference'] == {(os.SCHED_OTHER, 0, every)}
    assert policies['viz'] == {(os.SCHED_IDLE, 0, every)}
    report = outcome.summary['realtime']
    assert report['scheduling'] == text

    # How many torques come in time depends on the machine (the benchmark measures it); the
    # report's arithmetic does not: every step is on time, late or missing.
    assert report['steps'] == 3000
    assert report['on_time'] + report['late'] + report['missing'] == report['steps']
    assert 0.0 < report['latency_p50_ms'] <= report['latency_p99_ms']
    assert report['steps_per_s_wall'] > 0.0
    # Every state of the plant is a step of the summary or counted, with its reason, as not.
    unjoined = outcome.summary['unjoined']
    assert unjoined['plant_steps'] == 3000
    assert sum(unjoined['reasons'].values()) == 3000 - outcome.summary['steps']
    assert set(unjoined['why']) == set(unjoined['reasons'])
    print(f"{outcome.summary['steps']} steps joined; unjoined {unjoined['reasons']}")
    log = (tmp_path / 'plant.log').read_text()
    final = [line for line in log.splitlines() if 'final:' in line][-1]
    assert (f"on time {report['on_time']}, late {report['late']}, missing "
            f"{report['missing']}") in final
    # The loop closes in real time: from ~180 degrees off, the attitude error has come down
    # by orders of magnitude in 3 s (lockstep: 1e-8; late torques cost accuracy, not that).
    assert outcome.summary['final_attitude_error'] < 1e-2
    print(final)


def test_refused_realtime_priority_is_said_and_reported(domain_id, tmp_path):
    """Without CAP_SYS_NICE (setpriv drops it) the plant runs on, says so and reports it."""
    env = {**environment.ros_environment(domain_id), REPORTS_ENV: str(tmp_path)}
    asked = tmp_path / 'asked.yaml'
    asked.write_text('plant:\n  ros__parameters:\n    mode: realtime\n'
                     '    realtime_priority: 20\n')
    log = tmp_path / 'plant.log'
    command = ['setpriv', '--inh-caps=-sys_nice', '--bounding-set=-sys_nice',
               str(executable('plant')), '--ros-args', '--params-file',
               str(scenario_path('upright')), '--params-file', str(asked)]
    plant = subprocess.Popen(command, env=env, stdout=open(log, 'w'), stderr=subprocess.STDOUT)
    wait_for_text(log, 'waiting for controller')
    wait_for_text(log, 'SCHED_FIFO priority 20 refused')
    assert {policy[:2] for policy in thread_policies(plant.pid)} == {(os.SCHED_OTHER, 0)}
    plant.send_signal(signal.SIGINT)
    assert plant.wait(timeout=20) == 0
    assert read(tmp_path)['plant'].scheduling == 'SCHED_OTHER 0'
    assert 'Operation not permitted' in log.read_text()


def test_composed_set_equals_the_offline_simulator(domain_id, tmp_path):
    """Controller, reference and plant in one process: the same run, bit for bit."""
    outcome = run_keeping_samples('upright', duration=DURATION, domain=domain_id, composed=True,
                                  logs=str(tmp_path), progress=False,
                                  parameters=PATIENT, viz=False)
    assert outcome.exit_codes == {'composed': 0}
    assert outcome.messages == []
    offline = offline_states(load_scenario('upright', duration=DURATION))
    assert max_state_difference(outcome.samples, offline) < 1e-9
    expected = simulate(load_scenario('upright', duration=DURATION)).summary
    for key in ('steps', 'final_attitude_error', 'max_sliding_norm', 'peak_torque_norm'):
        assert outcome.summary[key] == expected[key], key
