"""
The campaign's faults through the set's interfaces.

Bad parameter sets through the parameter services; hostile messages from a second publisher.
"""

from collections import Counter
import math
from pathlib import Path
import threading
import time

from benchmarks.checks import summary_problems
from benchmarks.fault_campaign.runs import DT_NS, Family, final_reports, missing_states
from benchmarks.fault_campaign.runs import tracebacks
from pendulum3d_ros.bag import read_messages
from pendulum3d_ros.core.config import load_scenario
from pendulum3d_ros.core.error_dynamics import Command
from pendulum3d_ros.core.simulation import simulate
from pendulum3d_ros.plumbing.run_spec import RunSpec
from pendulum3d_ros.ros import msg_convert, topics
from pendulum3d_ros.ros.launch import run_closed_loop
from pendulum3d_ros.ros.param_client import ParameterClient, ParameterServiceError
from pendulum3d_ros.ros.param_declaration import value_texts
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message

# --- parameters ------------------------------------------------------------------------

# The parameter family's run is paced to this real-time factor: its sets, made one after
# another while it runs, must all reach the nodes before the run ends, also under load.
PARAMETER_RATE = 1.0
PARAMETER_TIMEOUT = 30.0     # [s] for a node's parameter service to appear or answer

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
    """
    Random bad sets (1-3 at once) during one lockstep run; compare it with offline.

    The run is paced (`PARAMETER_RATE`) so that it outlasts the attack on a loaded machine.
    A node whose parameter service cannot be reached while the run goes on is a finding; sets
    not tried because the run had ended are counted, and a problem too: the attack must fit.
    """
    trials = 20 if args.quick else 200
    duration = 6.0 if args.quick else 20.0
    rng = args.random
    sets = []
    for _ in range(trials):
        node = rng.choice(('controller', 'plant', 'reference'))
        pool = [(name, v) for n, name, v in BAD if n == node]
        sets.append((node, dict(rng.sample(pool, rng.randint(1, 3)))))
    domain = next(domains)
    results, unreached, thread, ended = [], [], [], threading.Event()

    def attack() -> None:
        clients = {node: ParameterClient(f'/{node}', timeout=PARAMETER_TIMEOUT,
                                         domain_id=domain)
                   for node in ('controller', 'plant', 'reference')}
        try:
            for node, values in sets:
                if ended.is_set():
                    unreached.append((node, 'the run had ended'))
                    continue
                try:
                    answers = clients[node].set_values(values, coerce=False)
                except ParameterServiceError as error:
                    unreached.append((node, str(error) if not ended.is_set()
                                      else 'the run had ended'))
                    continue
                results.extend((node, name, values[name], answers[name]) for name in values)
        finally:
            for client in clients.values():
                client.close()

    def start(monitor, elapsed) -> None:
        if not thread and monitor.latest_ns > 0.2e9:
            thread.append(threading.Thread(target=attack))
            thread[0].start()

    outcome = run_closed_loop(RunSpec('upright', duration=duration, domain=domain, logs=str(tmp),
                                      rate=PARAMETER_RATE,
                                      parameters={'torque_timeout': 120.0},
                                      viz=False), progress=False, during=start)
    ended.set()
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
    for node, why in unreached:
        family.outcomes[f'set not made: {why}'] += 1
        family.problem(f'a set of {node} was not made: {why}')
    if not thread:
        family.problem('the run ended before the attack began')
    differences = summary_problems(outcome.summary, simulate(load_scenario(
        'upright', duration=duration)).summary)
    family.outcomes['loop equals the undisturbed run' if not differences
                    else 'loop changed'] += 1
    for text in differences:
        family.problem(text)


# --- messages --------------------------------------------------------------------------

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
READERS = {'state': ('controller',), 'command': ('controller',),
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
    msg = {'state': lambda: msg_convert.state_to_msg(stamp, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)),
           'command': lambda: msg_convert.command_to_msg(stamp, [Command(p=(0.0, 0.0, 0.0))],
                                                         DT_NS),
           'torque': lambda: msg_convert.torque_msg(stamp, (1.0, 1.0, 1.0))}[topic]()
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
                state['x2'].publish(msg_convert.vector_bytes(5000 * 10 ** 9 + i * DT_NS,
                                                             (0.0, 0.0, 0.0)))
        else:
            for topic in pubs:                     # bursts of future stamps
                data = hostile(topic, 'future stamp', now)
                for _ in range(burst):
                    pubs[topic].publish(data)
                sent[(topic, 'burst')] += burst

    duration = 8.0
    bag = tmp / 'bag'
    outcome = run_closed_loop(RunSpec('upright', duration=duration, domain=domain,
                                      logs=str(tmp / 'logs'), record=str(bag),
                                      parameters={'torque_timeout': 120.0},
                                      viz=False), progress=False, during=attack)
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
    if reports['recorder'].get('unparsable_stamps') != cut:
        family.problem(f'recorder: {reports["recorder"].get("unparsable_stamps")} unparsable '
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
