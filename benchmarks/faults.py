"""
The fault campaign (issue 10): each family of faults tried N times on a real node set over DDS.

- parameters: random bad sets through the parameter services; each must be refused with a
  reason naming parameter, value and bound, and the loop must equal an undisturbed run.
- messages: a hostile second publisher on state, command and torque (non-finite and huge
  numbers, zero and non-unit quaternions, wrong frame ids, stale, duplicate and future stamps,
  cut-off bytes, bursts); the plant's state and every torque must stay finite, every rejection
  be counted in the nodes' final reports, and the loop resume.
- processes: SIGKILL or SIGSTOP-then-SIGCONT of controller, reference, recorder or run monitor
  at a random instant; `pendulum3d run` must end (never hang) with a message and exit code
  naming the node, and the bag must hold, after `bag reindex` if needed, every state the plant
  published up to its last closed chunk.
- storage: the recorder writing into a full tmpfs and into a folder that disappears; a clear
  error, the bag up to then readable.
- soak: `pendulum3d run --mode realtime --record` for `--soak-minutes`; RSS of every process
  (benchmarks/memory.py), the Fast DDS shared memory the set maps, the step rate per window.

Prints one table (family, trials, outcome counts, crashes, hangs, lost); `--json FILE` writes
{"families": [{"name", "trials", "crashes", "hangs", "lost", "outcomes", ...}]}. Exit code 1
if anything crashed, hung, was lost or came out unexpected. Every run uses a ROS_DOMAIN_ID of its
own from `--domain-id` on, on loopback.

    .venv/bin/python benchmarks/faults.py [--quick] [--json FILE] [--only soak,...]
        [--soak-minutes 30] [--domain-id 150] [--seed 1]
"""

import argparse
from collections import Counter
import json
import math
import os
from pathlib import Path
import random
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time

from pendulum3d_ros.bag import read_messages, reindex, summarize
from pendulum3d_ros.core.config import load_scenario
from pendulum3d_ros.core.error_dynamics import Command
from pendulum3d_ros.core.simulation import simulate
from pendulum3d_ros.ros import convert, topics
from pendulum3d_ros.ros.environment import executable, ros_environment
from pendulum3d_ros.ros.launch import run_closed_loop
from pendulum3d_ros.ros.param_client import ParameterClient
from pendulum3d_ros.ros.params import value_texts
from pendulum3d_ros.ros.processes import reports as final_reports
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message

sys.path.insert(0, str(Path(__file__).resolve().parent))
from lockstep import summary_problems  # noqa: E402, I100
from memory import processes, rss_kib  # noqa: E402, I100

FAMILIES = ('parameters', 'messages', 'processes', 'storage', 'soak')
_REPORT_LINE = re.compile(r'\[INFO\] \[(\d+\.\d+)\] \[plant\]: t = [\d.]+ s, (\d+) steps')
END_TIMEOUT = 120.0         # [s] for a stopped run to end before it counts as hung


class Family:
    """What one family of faults produced: trials, outcome counts, crashes, hangs, lost."""

    def __init__(self, name: str):
        self.name, self.trials, self.crashes, self.hangs, self.lost = name, 0, 0, 0, 0
        self.outcomes = Counter()
        self.problems = []           # what was unexpected, one line each
        self.figures = {}

    def problem(self, text: str) -> None:
        self.problems.append(text)
        print(f'  {self.name}: {text}', file=sys.stderr)

    def as_dict(self) -> dict:
        return {'name': self.name, 'trials': self.trials, 'crashes': self.crashes,
                'hangs': self.hangs, 'lost': self.lost, 'outcomes': dict(self.outcomes),
                'problems': self.problems, **({'figures': self.figures} if self.figures else {})}


def tracebacks(logs: Path) -> list:
    """Return the names of the node logs in `logs` that hold a Python traceback."""
    return sorted(p.stem for p in logs.glob('*.log')
                  if 'Traceback (most recent call last)' in p.read_text(errors='replace'))


def pendulum3d_run(domain: int, *args) -> subprocess.Popen:
    """
    Start `pendulum3d run`; its output goes to a file (`run.output`), read by `end_run`.

    Not a pipe read only at the end: once its 64 KiB were full, the run's progress line
    blocked, and with it the monitor (the soaks' loop fell from 74 % on time to 8 % after
    nine minutes).
    """
    output = tempfile.TemporaryFile('w+')
    run = subprocess.Popen([str(executable('pendulum3d')), 'run', *args],
                           env=ros_environment(domain), stdout=output,
                           stderr=subprocess.STDOUT, text=True)
    run.output = output
    return run


def end_run(run: subprocess.Popen, family: Family, send=signal.SIGINT):
    """Stop `run` (SIGINT) and return (exit code, output); a run that does not end hangs."""
    if send is not None and run.poll() is None:
        run.send_signal(send)
    try:
        run.wait(timeout=END_TIMEOUT)
    except subprocess.TimeoutExpired:
        family.hangs += 1
        family.problem(f'pendulum3d run did not end within {END_TIMEOUT:g} s: killed')
        run.kill()
        run.wait()
    run.output.seek(0)
    text = run.output.read()
    run.output.close()
    return run.returncode, text


def topic_count(bag: Path, topic: str) -> int:
    return next((t.message_count for t in summarize(bag).topics if t.name == topic), 0)


# --- parameters ------------------------------------------------------------------------

NAN, INF = float('nan'), float('inf')
# (node, parameter, bad value): type, non-finite, huge, negative, zero where > 0 is the rule,
# empty and unknown strings, cross-parameter rules (T_c > T, gamma1 > gamma2, p1 < 1/2),
# read-only constants, vectors of another length.
BAD = [(n, name, v) for n, names in (
    ('controller', ('gptsmc.T_c', 'gptsmc.T', 'gptsmc.kappa', 'gptsmc.epsilon', 'gsmc.c',
                    'gsmc.lam', 'gfntsmc.k1', 'gfntsmc.lam', 'gfntsmc.kappa')),
    ('plant', ('torque_timeout', 'report_period', 'torque_limit'))) for name in names
    for v in (NAN, INF, -INF, 1e308, -1.0, 'abc', True)] + [
    ('controller', name, 0.0) for name in ('gptsmc.T_c', 'gptsmc.kappa', 'gptsmc.epsilon',
                                           'gsmc.kappa', 'gfntsmc.k1', 'gfntsmc.epsilon')] + [
    ('controller', 'controller', v) for v in ('', 'pid', 'GPTSMC', 1.5)] + [
    ('controller', 'gptsmc.variant', v) for v in ('', 'exact')] + [
    ('controller', 'gptsmc.T_c', 0.5), ('controller', 'gptsmc.T', 4.0),
    ('controller', 'gptsmc.p1', 0.5), ('controller', 'gptsmc.delta', -1e-6),
    ('controller', 'gfntsmc.gamma1', 1.2), ('controller', 'gfntsmc.gamma2', 2.0),
    ('controller', 'gfntsmc.gamma2', 1.0), ('controller', 'model.mass', 10.0),
    ('plant', 'model.mass', 1e308), ('plant', 'duration', -1.0), ('plant', 'dt', 0.0),
    ('plant', 'integrator', 'rk5')] + [
    ('reference', name, v) for name, v in (
        ('shape', ''), ('shape', 'triangle'), ('constant.p', [1.0]),
        ('constant.p', [NAN, 0.0, 0.0]), ('sinusoid.amplitude', [INF, 0.0, 0.0]),
        ('sinusoid.frequency', [1e308, 1e308, 1e308]), ('sinusoid.phase', 'abc'))]


def names_it(reason: str, name: str, value) -> bool:
    """Tell whether a refusal names the parameter, its value and a rule or bound."""
    values = value if isinstance(value, list) else [value]
    return name in reason and all(any(t in reason for t in value_texts(v)) for v in values) \
        and any(w in reason for w in ('must', 'range', 'one of', 'expected', 'read-only',
                                      'exceed', '<', '>'))


def parameters(family: Family, args, domains, tmp: Path) -> None:
    """Random bad sets (1-3 at once) during one lockstep run; compare it with offline."""
    trials = 20 if args.quick else 200
    duration = 6.0 if args.quick else 20.0
    rng = args.random
    sets = []
    for _ in range(trials):
        node = rng.choice(('controller', 'plant', 'reference'))
        pool = [(name, v) for n, name, v in BAD if n == node]
        sets.append((node, dict(rng.sample(pool, rng.randint(1, 3)))))
    domain = next(domains)
    results, thread = [], []

    def attack() -> None:
        clients = {node: ParameterClient(f'/{node}', timeout=60.0, domain_id=domain)
                   for node in ('controller', 'plant', 'reference')}
        try:
            for node, values in sets:
                answers = clients[node].set_values(values, coerce=False)
                results.extend((node, name, values[name], answers[name]) for name in values)
        finally:
            for client in clients.values():
                client.close()

    def start(monitor, elapsed) -> None:
        if not thread and monitor.latest_ns > 0.2e9:
            thread.append(threading.Thread(target=attack))
            thread[0].start()

    outcome = run_closed_loop('upright', duration=duration, domain_id=domain, progress=False,
                              log_dir=str(tmp), during=start,
                              plant_parameters={'torque_timeout': 120.0})
    if thread:
        thread[0].join()
    family.trials += len(sets)
    family.crashes += len(tracebacks(tmp)) + sum(c != 0 for c in outcome.exit_codes.values())
    for node, name, value, answer in results:
        if answer.successful:
            family.outcomes['accepted'] += 1
            family.problem(f'{node} accepted {name} = {value!r}')
        elif names_it(answer.reason, name, value):
            family.outcomes['refused, reason names parameter, value and rule'] += 1
        else:
            family.outcomes['refused, reason incomplete'] += 1
            family.problem(f'{node} {name} = {value!r}: reason {answer.reason!r}')
    if len(results) != sum(len(v) for _, v in sets):
        family.problem(f'{len(results)} answers for {sum(len(v) for _, v in sets)} values '
                       '(the run ended first?)')
    differences = summary_problems(outcome.summary, simulate(load_scenario(
        'upright', duration=duration)).summary)
    family.outcomes['loop equals the undisturbed run' if not differences
                    else 'loop changed'] += 1
    for text in differences:
        family.problem(text)


# --- messages --------------------------------------------------------------------------

DT_NS = 1_000_000
# What a hostile message of each kind does to the fields of a good one (state, command,
# torque); None: the kind does not apply to the topic.
_ORIENTATION = {'state': 'pose.pose.orientation', 'command': 'points[0].transforms[0].rotation'}
_NUMBERS = {'state': 'twist.twist.angular', 'command': 'points[0].velocities[0].angular',
            'torque': 'wrench.torque'}
KINDS = ('NaN', 'inf', '1e308', 'zero quaternion', 'non-unit quaternion', 'wrong frame',
         'cut off', 'stale stamp', 'duplicate stamp', 'future stamp')
# kind -> (reason the nodes count it under, exactly; None: not a refusal by its values)
EXACT = {'NaN': 'not finite', 'inf': 'not finite', 'zero quaternion': 'not a rotation',
         'non-unit quaternion': 'not a rotation', 'wrong frame': 'wrong frame',
         'cut off': 'undecodable', 'future stamp': 'future'}


def exact_reason(topic: str, kind: str):
    """Return the reason every reader of `topic` must count a `kind` message under, or None."""
    if topic == 'torque':       # the plant: 1e308 is over torque_limit; any other stamp stale
        return {'1e308': 'too large', 'future stamp': None}.get(kind, EXACT.get(kind))
    return EXACT.get(kind)


PACE = 0.05             # [s] wall between two attacks
# Who reads each topic and counts its refusals.
READERS = {'state': ('controller', 'reference'), 'command': ('controller',),
           'torque': ('plant',)}


def _field(msg, path: str):
    for step in path.split('.'):
        name, _, index = step.partition('[')
        msg = getattr(msg, name)
        if index:
            msg = msg[int(index[:-1])]
    return msg


def hostile(topic: str, kind: str, now: int):
    """Return the bytes of a hostile `topic` message of `kind`, stamps around `now` [ns]."""
    stamp = {'stale stamp': now - 200 * DT_NS, 'duplicate stamp': now,
             'future stamp': now + 1000 * 10 ** 9}.get(kind, now + 5 * DT_NS)
    msg = {'state': lambda: convert.state_to_msg(stamp, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)),
           'command': lambda: convert.command_to_msg(stamp, [Command(p=(0.0, 0.0, 0.0))],
                                                     DT_NS),
           'torque': lambda: convert.torque_msg(stamp, (1.0, 1.0, 1.0))}[topic]()
    numbers = _field(msg, _NUMBERS[topic])
    if kind in ('NaN', 'inf', '1e308'):
        target = numbers
        if kind == 'inf' and topic in _ORIENTATION:
            target = _field(msg, _ORIENTATION[topic])
            target.w = INF
        else:
            target.x = {'NaN': NAN, 'inf': INF, '1e308': 1e308}[kind]
    elif kind in ('zero quaternion', 'non-unit quaternion'):
        _field(msg, _ORIENTATION[topic]).w = 0.0 if kind == 'zero quaternion' else 0.9
    elif kind == 'wrong frame':
        msg.header.frame_id = 'map'
    data = bytes(serialize_message(msg))
    return data[:6] if kind == 'cut off' else data      # 8 bytes once DDS pads it


def messages(family: Family, args, domains, tmp: Path) -> None:
    """Hostile publishers on state, command and torque (and x2, best effort) during runs."""
    runs, per_kind = (1, 5) if args.quick else (3, 20)
    for run in range(runs):
        _hostile_run(family, next(domains), tmp / f'run{run}', per_kind, 10000)


def _hostile_run(family: Family, domain: int, tmp: Path, per_kind: int, burst: int) -> None:
    plan = [(topic, kind) for topic in READERS for kind in KINDS
            if not (topic == 'torque' and 'quaternion' in kind)]
    sent = Counter()
    state = {'publishers': None, 'next': 0, 'last': 0.0}
    best_effort_n = per_kind

    def attack(monitor, elapsed) -> None:
        if monitor.latest_ns < 0.3e9 or state['next'] > len(plan) + 1 or \
                time.monotonic() - state['last'] < PACE:
            return
        if state['publishers'] is None:
            state['publishers'] = {t: topics.create_publisher(monitor, t) for t in READERS}
            state['x2'] = monitor.create_publisher(
                topics.message_type('x2'), 'x2',
                QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT))
        pubs = state['publishers']
        # A message published before its readers have matched is lost: wait for them (and
        # the recorder, which reads every topic; x2's once it subscribed best effort again).
        if not all(pubs[t].get_subscription_count() >= len(READERS[t]) + 1 for t in pubs) \
                or state['x2'].get_subscription_count() < 1:
            return
        index = state['next']
        state['next'] += 1
        state['last'] = time.monotonic()
        now = monitor.latest_ns
        if index < len(plan):
            topic, kind = plan[index]
            for _ in range(per_kind):
                pubs[topic].publish(hostile(topic, kind, now))
            sent[(topic, kind)] += per_kind
        elif index == len(plan):
            # Best effort, before the bursts: a reader swamped by them drops best-effort data.
            for i in range(best_effort_n):
                state['x2'].publish(convert.vector_bytes(5000 * 10 ** 9 + i * DT_NS,
                                                         (0.0, 0.0, 0.0)))
        else:
            for topic in pubs:                     # bursts of future stamps
                data = hostile(topic, 'future stamp', now)
                for _ in range(burst):
                    pubs[topic].publish(data)
                sent[(topic, 'burst')] += burst

    duration = 8.0
    bag = tmp / 'bag'
    outcome = run_closed_loop('upright', duration=duration, domain_id=domain, progress=False,
                              log_dir=str(tmp / 'logs'), record=str(bag), during=attack,
                              plant_parameters={'torque_timeout': 120.0})
    logs = tmp / 'logs'
    family.trials += len(sent)
    family.crashes += len(tracebacks(logs)) + sum(c != 0 for c in outcome.exit_codes.values())
    if state['next'] <= len(plan) + 1:
        family.problem(f'the run ended after {state["next"]} of {len(plan) + 2} attacks')
    reports = {n: final_reports(logs).get(n, {})
               for n in ('plant', 'controller', 'reference', 'recorder')}
    for node in ('plant', 'controller', 'reference'):
        rejected = reports[node].get('rejected', {})
        for reason in set(EXACT.values()) | {'too large'}:
            expected = sum(n for (t, k), n in sent.items()
                           if exact_reason(t, k) == reason and node in READERS[t])
            # A burst of future stamps reaches a reader only in part (keep-last queues).
            extra = reason == 'future' and node != 'plant' and burst
            got = rejected.get(reason, 0)
            if not (expected or extra or got):
                continue
            if expected <= got <= expected + extra:
                family.outcomes[f'{node} counted every {reason}'] += 1
            elif 0 < got < expected:
                # A reader starved by the load loses the oldest of its keep-last queue.
                family.outcomes[f'{node} counted {reason}, {got} of {expected}'] += 1
            elif expected or got:
                family.problem(f'{node}: {reason} refused {got}, sent {expected}'
                               + (f' + a burst of {burst}' if extra else ''))
    stale_sent = sum(n for (t, k), n in sent.items() if t == 'torque' and 'stamp' in k)
    stale = reports['plant'].get('rejected', {}).get('stale', 0)
    if stale < stale_sent:
        family.problem(f'plant: {stale} torques with another stamp refused, {stale_sent} sent')
    cut = sum(n for (t, k), n in sent.items() if k == 'cut off')
    if reports['recorder'].get('unparsable stamps') != cut:
        family.problem(f'recorder: {reports["recorder"].get("unparsable stamps")} unparsable '
                       f'stamps counted, {cut} sent')
    plant, controller = reports['plant'], reports['controller']
    limit = 1e5
    finite = (plant.get('state_finite') and math.isfinite(controller.get('max_torque', NAN))
              and plant.get('max_torque', INF) <= limit)
    family.outcomes['plant state and torques finite' if finite else 'NOT finite'] += 1
    if not finite:
        family.problem(f'plant {plant}, controller {controller}')
    steps = round(duration / 0.001)
    resumed = (plant.get('steps') == steps and outcome.exit_codes.get('plant') == 0
               and outcome.summary['final_attitude_error'] < 1e-3)
    family.outcomes['loop resumed and converged' if resumed else 'loop did NOT resume'] += 1
    if not resumed:
        family.problem(f'plant {plant}, summary {outcome.summary}')
    x2 = sum(1 for m in read_messages(bag, topics=['/x2']) if m.publish_time >= 5000 * 10 ** 9)
    family.outcomes['best-effort publisher recorded' if x2 == best_effort_n
                    else 'best-effort publisher NOT recorded'] += 1
    if x2 != best_effort_n:
        family.problem(f'x2 from a best-effort publisher: {x2} of {best_effort_n} in the bag')
    # A run of N steps publishes the states of t_0 ... t_(N-1) (none after the last step).
    missing_states(family, bag, steps, reports['recorder'])


def missing_states(family: Family, bag: Path, expected=None, recorder=None) -> int:
    """
    Count the states missing from the bag: silently lost beyond those the recorder counted.

    `expected` states, else every stamp up to the newest recorded one (a bag cut off by a kill
    holds everything up to its last complete chunk). The recorder's final report counts what
    DDS told it it lost (`lost`, per topic). Return the number missing.
    """
    stamps = {m.publish_time for m in read_messages(bag, topics=['/state'])
              if m.publish_time % DT_NS == 0}
    if expected is None:
        expected = max(stamps, default=-DT_NS) // DT_NS + 1
    missing = expected - sum(1 for ns in stamps if ns < expected * DT_NS)
    counted = min(missing, ((recorder or {}).get('lost') or {}).get('/state', 0))
    if counted:
        family.outcomes['states lost, counted by the recorder'] += counted
    if missing > counted:
        family.lost += missing - counted
        family.problem(f'{missing - counted} states missing from the bag, not counted by the '
                       f'recorder: {missing_ranges(stamps, expected)}')
    return missing


def missing_ranges(stamps, expected: int, most: int = 5) -> str:
    """Describe the steps below `expected` missing from `stamps` as runs of sim time."""
    runs = []
    for k in range(expected):
        if k * DT_NS not in stamps:
            if runs and runs[-1][1] == k - 1:
                runs[-1][1] = k
            else:
                runs.append([k, k])
    text = ', '.join(f't = {a * DT_NS * 1e-9:.3f}' + (f'-{b * DT_NS * 1e-9:.3f}' if b > a else '')
                     + ' s' for a, b in runs[:most])
    return text + (f' and {len(runs) - most} more runs' if len(runs) > most else '')


# --- processes ---------------------------------------------------------------------------

def wait_for(path: Path, text: str, timeout: float = 120.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if path.exists() and text in path.read_text(errors='replace'):
            return True
        time.sleep(0.1)
    return False


def gone(pids, timeout: float = 60.0) -> bool:
    """Tell whether every process of `pids` has ended within `timeout` s."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if not any(Path(f'/proc/{pid}').exists() and 'zombie' not in
                   Path(f'/proc/{pid}/status').read_text(errors='replace') for pid in pids):
            return True
        time.sleep(0.2)
    return False


def processes_family(family: Family, args, domains, tmp: Path) -> None:
    """SIGKILL, or SIGSTOP then SIGCONT, one process of a recorded run at a random instant."""
    rng = args.random
    trials = [(node, how) for how in ('SIGKILL', 'SIGSTOP') for node in
              ('controller', 'reference', 'recorder', 'monitor')] * (1 if args.quick else 3)
    for index, (node, how) in enumerate(trials):
        folder = tmp / f'{index}-{node}-{how}'
        logs, bag = folder / 'logs', folder / 'bag'
        family.trials += 1
        run = pendulum3d_run(next(domains), '--duration', '4', '--record', str(bag),
                             '--logs', str(logs))
        if not wait_for(logs / 'plant.log', 'starting'):
            end_run(run, family)
            family.problem(f'{node} {how}: the set did not start')
            continue
        time.sleep(rng.uniform(0.1, 1.5))
        pids = processes(run.pid, str(logs))
        pid = run.pid if node == 'monitor' else pids[node]
        if how == 'SIGKILL':
            os.kill(pid, signal.SIGKILL)
        else:
            os.kill(pid, signal.SIGSTOP)
            time.sleep(rng.uniform(0.5, 3.0))
            os.kill(pid, signal.SIGCONT)
        code, err = end_run(run, family, send=None)
        if not gone(pids.values()):
            family.hangs += 1
            family.problem(f'{node} {how}: node processes left running')
        family.crashes += len(tracebacks(logs))
        named = f'{node} exited with -9' in err
        if how == 'SIGKILL' and node != 'monitor':
            ok = code == 1 and named
            label = 'exit 1 naming the node' if ok else f'exit {code}, node not named'
        elif how == 'SIGKILL':
            ok, label = code == -9, 'launcher killed, every node ended'
        elif code == 1 and node == 'recorder' and 'the recorder lost' in err:
            # Stopped longer than the writers keep (100 messages a topic): what it missed is
            # counted and the run says so.
            ok, label = True, 'exit 1 naming what the recorder lost'
        else:
            ok, label = code == 0, 'run finished, exit 0' if code == 0 else f'exit {code}'
        if not ok:
            family.problem(f'{node} {how}: {label}: {err.strip()[-300:]}')
        if (bag / 'metadata.yaml').exists() and summarize(bag).complete:
            state = 'bag complete'
        else:
            reindex(bag)
            state = 'bag recovered by reindex'
        recorder = final_reports(logs).get('recorder')
        missing_states(family, bag, recorder=recorder)
        stalled = (recorder or {}).get('stalls')
        family.outcomes[f'{node} {how}: {label}, {state}'
                        + (', the recorder said it stalled' if stalled else '')] += 1


# --- storage -----------------------------------------------------------------------------

def storage(family: Family, args, domains, tmp: Path) -> None:
    """Record into a full 2 MB tmpfs, into a folder removed, and into one moved."""
    for index, case in enumerate(('full filesystem', 'folder removed', 'folder moved')
                                 * (1 if args.quick else 2)):
        folder = tmp / f'{index}'
        target, logs = folder / 'target', folder / 'logs'
        target.mkdir(parents=True)
        family.trials += 1
        if case == 'full filesystem':
            subprocess.run(['mount', '-t', 'tmpfs', '-o', 'size=2m', 'tmpfs', str(target)],
                           check=True)
        try:
            run = pendulum3d_run(next(domains), '--duration', '8', '--record',
                                 str(target / 'bag'), '--logs', str(logs))
            if case != 'full filesystem' and wait_for(logs / 'plant.log', 'starting'):
                time.sleep(1.0)
                if case == 'folder removed':
                    shutil.rmtree(target)
                else:
                    target.rename(folder / 'moved')
            code, err = end_run(run, family, send=None)
            family.crashes += len(tracebacks(logs))
            if not (logs / 'recorder.log').exists():
                family.problem(f'{case}: the set did not start (exit {code}): {err[-600:]}')
                continue
            log = (logs / 'recorder.log').read_text(errors='replace')
            cause = {'full filesystem': 'No space left on device'}.get(
                case, 'removed or moved while it was written')
            clear = (code == 1 and 'recorder exited with 2' in err and cause in log
                     and 'bag reindex' in log)
            bag = {'folder moved': folder / 'moved' / 'bag', 'folder removed': None}.get(
                case, target / 'bag')
            readable = ''
            if bag is not None:
                copy = folder / 'copy'
                shutil.copytree(bag, copy)
                reindex(copy)
                missing = missing_states(family, copy)
                readable = (', bag readable up to the error' if topic_count(copy, '/state')
                            and not missing else ', bag NOT readable')
            family.outcomes[f'{case}: ' + ('clear error, exit 1 naming recorder' if clear
                                           else 'NO clear error') + readable] += 1
            if not clear:
                family.problem(f'{case}: exit {code}; {err.strip()[-300:]}; log: {log[-500:]}')
        finally:
            if case == 'full filesystem':
                subprocess.run(['umount', str(target)], check=False)


# --- soak --------------------------------------------------------------------------------

def shm_mapped(pids) -> dict:
    """Return {path: size} of the /dev/shm files the processes `pids` map."""
    found = {}
    for pid in pids:
        try:
            maps = Path(f'/proc/{pid}/maps').read_text()
        except OSError:
            continue
        for path in {line.split(None, 5)[5] for line in maps.splitlines()
                     if '/dev/shm/' in line and len(line.split(None, 5)) == 6}:
            try:
                found[path] = os.stat(path).st_size
            except OSError:
                pass
    return found


def step_rates(plant_log: Path, window: float) -> list:
    """Return the plant's steps per wall second in consecutive windows of `window` s."""
    points = [(float(t), int(n)) for t, n in _REPORT_LINE.findall(plant_log.read_text())]
    rates, start = [], None
    for t, n in points:
        if start is None:
            start = (t, n)
        elif t - start[0] >= window:
            rates.append((n - start[1]) / (t - start[0]))
            start = (t, n)
    return rates


def soak(family: Family, args, domains, tmp: Path) -> None:
    """One real-time run with the recorder, sampled until `--soak-minutes` have passed."""
    seconds = args.soak_minutes * 60.0
    warm = min(60.0, seconds / 3)            # growth counts from the first minute on
    period = 5.0 if seconds > 300 else 2.0
    logs, bag = tmp / 'soak-logs', tmp / 'soak-bag'
    family.trials += 1
    shm_files_before = len(os.listdir('/dev/shm'))
    run = pendulum3d_run(next(domains), '--mode', 'realtime', '--duration', '0', '--record',
                         str(bag), '--logs', str(logs),
                         '--realtime-priority', str(args.realtime_priority))
    start, samples = time.monotonic(), []
    while time.monotonic() - start < seconds and run.poll() is None:
        time.sleep(period)
        pids = processes(run.pid, str(logs))
        samples.append((time.monotonic() - start, {n: rss_kib(p) for n, p in pids.items()},
                        shm_mapped(pids.values())))
    code, err = end_run(run, family)
    family.crashes += len(tracebacks(logs))
    if code != 0:
        family.crashes += 1
        family.problem(f'pendulum3d run exited with {code}: {err.strip()[-400:]}')
    early = next(((rss, shm) for t, rss, shm in samples if t >= warm), None)
    if early is None:
        family.problem('the run ended before the first minute: nothing to compare')
        return
    _, end, end_shm = samples[-1]
    growth = {n: (end.get(n, 0) - v) / 1024 for n, v in early[0].items()}
    rates = step_rates(logs / 'plant.log', 60.0 if seconds > 300 else 10.0)
    plant = final_reports(logs).get('plant', {})
    states = topic_count(bag, '/state')
    recorder = final_reports(logs).get('recorder', {})
    # Every state up to the newest the plant published (a signal may come between a step
    # and the state after it).
    missing_states(family, bag, plant.get('last_state_ns', -DT_NS) // DT_NS + 1, recorder)
    shm_growth = (len(end_shm) - len(early[1]), (sum(end_shm.values()) - sum(early[1].values()))
                  / 2 ** 20)
    drift = (rates[-1] - rates[0]) if len(rates) >= 2 else float('nan')
    family.figures = {
        'minutes': round((samples[-1][0]) / 60.0, 2), 'mode': 'realtime', 'dt': 0.001,
        'scheduling': plant.get('scheduling'),
        'rss_mib_after_warmup': {n: round(v / 1024, 1) for n, v in early[0].items()},
        'rss_mib_end': {n: round(v / 1024, 1) for n, v in end.items()},
        'rss_growth_mib': {n: round(v, 1) for n, v in growth.items()},
        'shm_files_mapped': [len(early[1]), len(end_shm)],
        'shm_mib_mapped': [round(sum(early[1].values()) / 2 ** 20, 1),
                           round(sum(end_shm.values()) / 2 ** 20, 1)],
        'dev_shm_files_machine': [shm_files_before, len(os.listdir('/dev/shm'))],
        'steps_per_s_first_window': rates[0] if rates else None,
        'steps_per_s_last_window': rates[-1] if rates else None,
        'steps_per_s_min_max': [min(rates), max(rates)] if rates else None,
        'plant': {k: plant.get(k) for k in ('steps', 'on_time', 'late', 'missing',
                                            'latency_p50_ms', 'latency_p99_ms')},
        'bag_states': states, 'recorder_stalls': [recorder.get('stalls'),
                                                  recorder.get('stalled_s')],
        'recorder_lost': recorder.get('lost')}
    checks = {'rss flat (<= 10 MiB)': max(growth.values()) <= 10.0,
              'shm flat': shm_growth[0] <= 0 and shm_growth[1] <= 0.0,
              'rate steady (drift <= 1 %)': abs(drift) <= 0.01 * 1000.0,
              'exit 0, bag complete': code == 0 and summarize(bag).complete}
    for name, ok in checks.items():
        family.outcomes[name if ok else f'NOT {name}'] += 1
        if not ok:
            family.problem(f'{name} failed: {family.figures}')


# --- the campaign --------------------------------------------------------------------------

RUNNERS = {'parameters': parameters, 'messages': messages, 'processes': processes_family,
           'storage': storage, 'soak': soak}


def format_table(families) -> str:
    rows = ['| family | trials | outcomes | crashes | hangs | lost |', '|---|---|---|---|---|---|']
    for f in families:
        outcomes = ', '.join(f'{k} {v}' for k, v in sorted(f.outcomes.items()))
        rows.append(f'| {f.name} | {f.trials} | {outcomes} | {f.crashes} | {f.hangs} | '
                    f'{f.lost} |')
    return '\n'.join(rows)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--quick', action='store_true',
                        help='few trials per family and a short soak (the test suite form)')
    parser.add_argument('--json', metavar='FILE', help='write the families as JSON')
    parser.add_argument('--only', default=','.join(FAMILIES),
                        help='comma-separated families (default: all)')
    parser.add_argument('--soak-minutes', type=float, default=None,
                        help='soak length [min] (default 30, --quick 0.75)')
    parser.add_argument('--realtime-priority', type=int, default=0, metavar='0-99',
                        help="the soak's plant and controller under SCHED_FIFO at this "
                        'priority (pendulum3d run --realtime-priority; default 0: off)')
    parser.add_argument('--domain-id', type=int, default=150,
                        help='first ROS_DOMAIN_ID; each run takes the next')
    parser.add_argument('--seed', type=int, default=1, help='random seed of the faults')
    parser.add_argument('--keep', metavar='DIR', help='keep logs and bags in DIR (new)')
    args = parser.parse_args(argv)
    chosen = [name.strip() for name in args.only.split(',') if name.strip()]
    unknown = sorted(set(chosen) - set(FAMILIES))
    if unknown:
        parser.error(f'unknown families {unknown}: choose from {", ".join(FAMILIES)}')
    if args.soak_minutes is None:
        args.soak_minutes = 0.75 if args.quick else 30.0
    args.random = random.Random(args.seed)
    domains = iter(range(args.domain_id, 233))
    families = []
    if args.keep:
        os.makedirs(args.keep)
    with tempfile.TemporaryDirectory(prefix='faults-') as scratch:
        tmp = args.keep or scratch
        for name in FAMILIES:
            if name not in chosen:
                continue
            family = Family(name)
            print(f'== {name}', file=sys.stderr, flush=True)
            started = time.monotonic()
            folder = Path(tmp) / name
            folder.mkdir()
            RUNNERS[name](family, args, domains, folder)
            family.figures.setdefault('wall_s', round(time.monotonic() - started, 1))
            families.append(family)
    print(format_table(families))
    if args.json:
        Path(args.json).write_text(json.dumps(
            _plain({'families': [f.as_dict() for f in families]}), indent=2) + '\n')
    return 1 if any(f.crashes or f.hangs or f.lost or f.problems for f in families) else 0


def _plain(value):
    """Return `value` with non-finite floats as strings ('inf'), so that the JSON is strict."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return str(value) if isinstance(value, float) and not math.isfinite(value) else value


if __name__ == '__main__':
    sys.exit(main())
