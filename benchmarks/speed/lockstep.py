"""
Speed of the node set against its ceiling, measured in one run.

Prints, each as the median of `--repeat` rounds with the spread (the machine is shared and
noisy: every round measures everything back to back, and the ratios are taken within a round):

(a) the round trips per second of a bare two-process rclpy ping-pong with the loop's message
    types as message objects (Odometry out, WrenchStamped back), its QoS and the nodes'
    executor: the baseline the loop is measured against; and the same exchange as raw bytes
    (`publish(bytes)`, `raw=True`), the higher ceiling (`pingpong.measure_round_trips`);
(b) the lockstep loop as `pendulum3d run` runs it (upright, dt = 1 ms): steps per second over
    the loop itself (first to last torque) and the real-time factor; and the same with
    controller, reference and plant composed in one process (`--composed`); and with the
    nodes on the rmw's own LOCALHOST transports instead of the package's loopback profile
    (the profile's effect; this process's monitor keeps the profile);
(c) (b) / (a);
(d) the loop with the recorder writing a bag, and the recorder's cost as the ratio of steps
    per second with and without it; the cost of back-pressure (`plumbing.back_pressure`: the loop
    waits for its listeners) as the recorded loop with / without it (`listener_window` 0), and how
    often and how long it held; likewise the viz node's cost (with / without it, no recorder, the
    two runs back to back in each round);
(e) real time at 1 kHz with the recorder and viz on for `--realtime-seconds`: the fraction of
    steps whose torque was on time, late and missing counts, the state -> torque latency p99;
    as three processes (`run --mode realtime --separate`), composed (`run --mode realtime`, its
    default), composed without the recorder (what recording costs in real time), and three
    processes with plant and controller under SCHED_FIFO
    (`--realtime-priority 10`: what the priority buys); next to the physical limit measured
    just before, the bare raw ping-pong paced at 1 kHz (`pingpong.measure_paced`); and the
    CPU each process used (its final report's `process.cpu_s`), in ms per step against the
    cores' 1 ms each per step at 1 kHz: what the set asks of the machine;
(f) the offline simulator (`simulate`, same scenario) for scale.

A run only counts if it did what it is for: its summary equals the offline simulator's
(every metric, bit for bit: the loop is deterministic), no torque timed out, and (d) the bag
holds every step of the per-step topics and its `bag metrics` equal the run's summary. A failed
check is printed and makes the exit code 1. `--json FILE` writes the keys the README quotes.

    .venv/bin/python -m benchmarks.speed.lockstep [--sim-seconds 5] [--repeat 3]
        [--realtime-seconds 60] [--json FILE]
"""

import argparse
from importlib import metadata
import json
import os
from pathlib import Path
import platform
import re
import statistics
import sys
import tempfile
import time
from unittest import mock

from benchmarks.checks import summary_problems
from benchmarks.speed.pingpong import format_paced, measure_paced, measure_round_trips
from pendulum3d_ros.analysis.metrics import bag_metrics
from pendulum3d_ros.core.config import load_scenario, scenario_path
from pendulum3d_ros.core.simulation import simulate
from pendulum3d_ros.plumbing.run_spec import RunSpec
from pendulum3d_ros.plumbing.topic_table import TOPICS
from pendulum3d_ros.ros import environment
from pendulum3d_ros.ros.environment import REALTIME_PRIORITY
from pendulum3d_ros.ros.launch import run_closed_loop
from pendulum3d_ros.ros.processes import reports
import yaml

SCENARIO = 'upright'
PATIENT = {'torque_timeout': 120.0}     # a stall on the shared machine must not change the run
UNHELD = {'listener_window': 0}         # no back-pressure: the loop never waits for a listener
START = 0.05    # [s] sim time of a short run: the CPU the processes spend starting and ending
# Topics the recorder must hold once per step.
PER_STEP = tuple('/' + t.name.lstrip('/') for t in TOPICS if t.rate.startswith('per step'))


def _version(package: str) -> str:
    try:
        return metadata.version(package)
    except metadata.PackageNotFoundError:
        return '?'


def machine() -> dict:
    model = 'unknown CPU'
    try:
        for line in Path('/proc/cpuinfo').read_text().splitlines():
            if line.startswith('model name'):
                model = line.split(':', 1)[1].strip()
                break
    except OSError:
        pass
    from pendulum3d_ros.ros.node_process.executor import make_executor
    import rclpy
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        executor = type(make_executor(context)).__name__
    finally:
        context.try_shutdown()
    return {'nproc': len(os.sched_getaffinity(0)), 'cpu_count': os.cpu_count(), 'cpu': model,
            'python': platform.python_version(), 'rclpy': _version('ros-jazzy-rclpy'),
            'fastdds': _version('ros-fastrtps'),
            'rmw': os.environ.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp (default)'),
            'executor': executor, 'load_average_start': os.getloadavg()[0]}


def _offline(sim_seconds: float) -> dict:
    return simulate(load_scenario(SCENARIO, duration=sim_seconds)).summary


def _timeouts(plant_log: Path) -> list:
    final = re.findall(r'final: .*', plant_log.read_text())
    if not final or ' timeouts 0,' not in final[-1]:
        return [f'plant: {final[-1] if final else "no final report"}']
    return []


def _bag_problems(bag: Path, summary: dict) -> list:
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    counts = {t['topic_metadata']['name']: t['message_count']
              for t in info['topics_with_message_count']}
    steps = summary['steps']
    problems = [f'bag {topic}: {counts.get(topic, 0)} of {steps} messages'
                for topic in PER_STEP if counts.get(topic, 0) < steps]
    batch = yaml.safe_load(scenario_path(SCENARIO).read_text())['/**']['ros__parameters'][
        'command_batch']
    if counts.get('/command', 0) * batch < steps:        # a trajectory of `batch` steps each
        problems.append(f'bag /command: {counts.get("/command", 0)} batches of {batch} for '
                        f'{steps} steps')
    from_bag = bag_metrics(bag, note=lambda text: None)
    problems += [f'bag metrics {key}: {from_bag[key]!r}, run {summary[key]!r}'
                 for key in from_bag if key != 'wall_time_s' and from_bag[key] != summary[key]]
    return problems


def _stock_dds(tmp: str) -> dict:
    """Return the environment that leaves the nodes on the rmw's own LOCALHOST transports."""
    empty = Path(tmp, 'no_profile.xml')      # a profile file of the user's: ours stays out
    empty.write_text('<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"/>')
    return {'FASTRTPS_DEFAULT_PROFILES_FILE': str(empty),
            'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}


def closed_loop(sim_seconds: float, domain_id: int, offline: dict, record: bool = False,
                composed: bool = False, mode: str = 'lockstep', stock_dds: bool = False,
                viz: bool = False, realtime_priority: int = 0,
                plant_parameters: dict = None) -> dict:
    """Run the loop once as `pendulum3d run` does; return its rates and what went wrong."""
    with tempfile.TemporaryDirectory(prefix='lockstep-bench-') as tmp:
        logs = Path(tmp, 'logs')
        bag = Path(tmp, 'bag')
        launcher_cpu = time.process_time()
        with mock.patch.dict(os.environ, _stock_dds(tmp) if stock_dds else {}):
            outcome = run_closed_loop(RunSpec(SCENARIO, duration=sim_seconds, domain=domain_id,
                                              logs=str(logs), mode=mode,
                                              record=str(bag) if record else None,
                                              composed=composed,
                                              parameters={**PATIENT, **(plant_parameters or {})},
                                              viz=viz,
                                              realtime_priority=realtime_priority), progress=False)
        launcher_cpu = time.process_time() - launcher_cpu
        summary = outcome.summary
        problems = list(outcome.messages)
        if mode == 'lockstep' and offline is not None:
            problems += summary_problems(summary, offline) + _timeouts(
                logs / ('composed.log' if composed else 'plant.log'))
            if record and not problems:
                problems += _bag_problems(bag, summary)
        node_reports = reports(logs)
        plant = node_reports.get('plant')
    rate = summary['steps'] / summary['wall_time_s']
    return {'steps': summary['steps'], 'wall_time_s': summary['wall_time_s'],
            'cpu_s': cpu_by_process(node_reports, launcher_cpu),
            'held': plant and plant.held, 'held_s': plant and plant.held_s,
            'steps_per_s': rate, 'real_time_factor': rate * summary['dt'],
            'realtime': summary.get('realtime'), 'summary': summary, 'problems': problems}


def cpu_by_process(node_reports: dict, launcher_s: float) -> dict:
    """
    Return {process: CPU seconds over its life}.

    Each node process's own figure (its final report; composed nodes share one) and the
    launcher's, which holds the run monitor.
    """
    by_pid = {}
    for node, report in sorted(node_reports.items()):
        process = getattr(report, 'process', None)      # a node without a schema: none
        if process:
            names, _ = by_pid.get(process.pid, ((), 0.0))
            by_pid[process.pid] = (names + (node,), process.cpu_s)
    return {**{'+'.join(names): cpu for names, cpu in by_pid.values()}, 'launcher': launcher_s}


def cpu_per_step(run: dict, start: dict) -> dict:
    """Return {process: ms of CPU per step} of `run` beyond a short run's (`START`)."""
    steps = run['steps'] - start['steps']
    return {name: (seconds - start['cpu_s'].get(name, 0.0)) / steps * 1e3
            for name, seconds in run['cpu_s'].items()}


def per_step_line(per_step: dict) -> str:
    """Return `cpu_per_step`'s figures as `total = process a + ...` [ms]."""
    parts = ' + '.join(f'{name} {ms:.3f}' for name, ms in
                       sorted(per_step.items(), key=lambda kv: -kv[1]))
    return f'{sum(per_step.values()):.3f} = {parts}'


def cpu_line(run: dict, cores: int) -> str:
    """Return how much of the cores the run's processes used, and who used it."""
    cpu, steps = run['cpu_s'], (run['realtime'] or run)['steps']     # the plant's steps
    total = sum(cpu.values())
    return (f'CPU {total:.1f} s over {run["wall_time_s"]:.1f} s on {cores} cores '
            f'({total / (run["wall_time_s"] * cores):.0%} of them, start-up included); ms '
            'per step: ' + per_step_line({name: seconds / steps * 1e3
                                          for name, seconds in cpu.items()}))


def on_time_fraction(rt: dict):
    """Return the fraction of a real-time run's steps with their torque on time (None: none)."""
    return rt['on_time'] / max(rt['steps'], 1) if rt else None


def _latency(ms) -> str:
    # None: past the plant's histogram (its report holds no infinity).
    return 'beyond the histogram' if ms is None else f'{ms:.3f} ms'


def realtime_line(run: dict) -> str:
    """Return one line of a real-time run's figures (or why there are none)."""
    rt = run['realtime']
    if not rt:
        return 'no final report from the plant'
    return (f"on time {on_time_fraction(rt):.2%} ({rt['on_time']} of "
            f"{rt['steps']}), late {rt['late']}, missing {rt['missing']}; latency p50 "
            f"{_latency(rt['latency_p50_ms'])}, p99 {_latency(rt['latency_p99_ms'])}; "
            f"{rt['steps_per_s_wall']:.0f} steps/s wall, {rt['scheduling']}; settle "
            f"{run['summary']['settling_time_s']} s, max |s| "
            f"{run['summary']['max_sliding_norm']:.2e}")


def spread(values, digits: int = 0) -> str:
    values = [v for v in values if v is not None]
    if not values:
        return 'n/a'
    return (f'{statistics.median(values):.{digits}f} '
            f'({min(values):.{digits}f}-{max(values):.{digits}f})')


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--sim-seconds', type=float, default=5.0,
                        help='sim time of each lockstep run [s] (default %(default)s)')
    parser.add_argument('--realtime-seconds', type=float, default=60.0,
                        help='sim (= wall) time of the real-time run [s] (default %(default)s)')
    parser.add_argument('--repeat', type=int, default=3,
                        help='rounds; medians and spreads over them (default %(default)s)')
    parser.add_argument('--round-trips', type=int, default=3000,
                        help='measured ping-pong round trips per round (default %(default)s)')
    parser.add_argument('--domain-id', type=int, default=None,
                        help='ROS_DOMAIN_ID (default: $ROS_DOMAIN_ID, else 0)')
    parser.add_argument('--json', metavar='FILE', help='write the figures as JSON')
    args = parser.parse_args(argv)
    if args.repeat < 1 or args.sim_seconds <= 0 or args.realtime_seconds <= 0:
        parser.error('need --repeat >= 1, --sim-seconds > 0 and --realtime-seconds > 0')
    domain = environment.apply_to_this_process(args.domain_id)

    host = machine()
    print(f"machine: nproc {host['nproc']} (cpu_count {host['cpu_count']}), {host['cpu']}; "
          f"Python {host['python']}, rclpy {host['rclpy']}, Fast DDS {host['fastdds']}, "
          f"{host['rmw']}; nodes spin {host['executor']}")
    offline = _offline(args.sim_seconds)
    dt = offline['dt']
    print(f'run: {SCENARIO}, dt = {dt * 1e3:g} ms, {args.sim_seconds:g} s sim per lockstep '
          f'run, {args.realtime_seconds:g} s in real time, {args.repeat} rounds, ROS_DOMAIN_ID '
          f'{domain}; load average {host["load_average_start"]:.1f} at the start', flush=True)

    rounds = []
    for i in range(args.repeat):
        r = {'pingpong': measure_round_trips(args.round_trips, domain, executor='nodes',
                                             messages='loop'),
             'raw_pingpong': measure_round_trips(args.round_trips, domain, executor='nodes',
                                                 messages='raw'),
             'loop': closed_loop(args.sim_seconds, domain, offline),
             'loop_start': closed_loop(START, domain, None),
             'loop_stock_dds': closed_loop(args.sim_seconds, domain, offline, stock_dds=True),
             'viz': closed_loop(args.sim_seconds, domain, offline, viz=True),
             'composed': closed_loop(args.sim_seconds, domain, offline, composed=True),
             'recorded': closed_loop(args.sim_seconds, domain, offline, record=True),
             'recorded_start': closed_loop(START, domain, None, record=True),
             'recorded_unheld': closed_loop(args.sim_seconds, domain, offline, record=True,
                                            plant_parameters=UNHELD),
             'composed_recorded': closed_loop(args.sim_seconds, domain, offline, record=True,
                                              composed=True)}
        r['loop_cpu'] = cpu_per_step(r['loop'], r['loop_start'])
        r['recorded_cpu'] = cpu_per_step(r['recorded'], r['recorded_start'])
        sim = simulate(load_scenario(SCENARIO, duration=args.sim_seconds)).summary
        r['offline_steps_per_s'] = sim['steps'] / sim['wall_time_s']
        r['load_average'] = os.getloadavg()[0]
        rounds.append(r)
        print(f"  round {i + 1}: ping-pong {r['pingpong']['round_trips_per_s']:.0f}/s (raw "
              f"{r['raw_pingpong']['round_trips_per_s']:.0f}/s), loop "
              f"{r['loop']['steps_per_s']:.0f} steps/s (stock DDS "
              f"{r['loop_stock_dds']['steps_per_s']:.0f}, viz "
              f"{r['viz']['steps_per_s']:.0f}), composed "
              f"{r['composed']['steps_per_s']:.0f}, recorded {r['recorded']['steps_per_s']:.0f} "
              f"(no back-pressure {r['recorded_unheld']['steps_per_s']:.0f}, composed "
              f"{r['composed_recorded']['steps_per_s']:.0f}),"
              f" offline {r['offline_steps_per_s']:.0f}, load {r['load_average']:.1f}",
              flush=True)
    limit = measure_paced(args.realtime_seconds, 1 / dt, domain, executor='nodes',
                          messages='raw')
    realtime_run = closed_loop(args.realtime_seconds, domain, offline, record=True,
                               mode='realtime', viz=True)
    rt = realtime_run['realtime'] or {}
    composed_realtime = closed_loop(args.realtime_seconds, domain, offline, record=True,
                                    mode='realtime', composed=True, viz=True)
    crt = composed_realtime['realtime'] or {}
    unrecorded_realtime = closed_loop(args.realtime_seconds, domain, offline, mode='realtime',
                                      composed=True, viz=True)
    urt = unrecorded_realtime['realtime'] or {}
    fifo_realtime = closed_loop(args.realtime_seconds, domain, offline, record=True,
                                mode='realtime', realtime_priority=REALTIME_PRIORITY, viz=True)
    frt = fifo_realtime['realtime'] or {}
    problems = [f'{what}: {p}' for r in rounds
                for what in ('loop', 'loop_stock_dds', 'viz', 'composed', 'recorded',
                             'recorded_unheld', 'composed_recorded')
                for p in r[what]['problems']]
    problems += [f'realtime: {p}' for p in realtime_run['problems']]
    problems += [f'composed realtime: {p}' for p in composed_realtime['problems']]
    problems += [f'unrecorded realtime: {p}' for p in unrecorded_realtime['problems']]
    problems += [f'SCHED_FIFO realtime: {p}' for p in fifo_realtime['problems']]
    if not rt:
        problems.append('realtime: the plant wrote no final report')

    def column(*keys):
        values = []
        for r in rounds:
            value = r
            for key in keys:
                value = value[key]
            values.append(value)
        return values

    ping = column('pingpong', 'round_trips_per_s')
    raw = column('raw_pingpong', 'round_trips_per_s')
    loop = column('loop', 'steps_per_s')
    composed = column('composed', 'steps_per_s')
    stock = column('loop_stock_dds', 'steps_per_s')
    profile_over = [a / b for a, b in zip(loop, stock)]
    recorded = column('recorded', 'steps_per_s')
    over = [a / b for a, b in zip(loop, ping)]
    composed_over = [a / b for a, b in zip(composed, ping)]
    rec_over = [a / b for a, b in zip(recorded, loop)]
    unheld = column('recorded_unheld', 'steps_per_s')
    held_over = [a / b for a, b in zip(recorded, unheld)]
    viz_over = [a / b for a, b in zip(column('viz', 'steps_per_s'), loop)]
    composed_recorded = column('composed_recorded', 'steps_per_s')
    composed_rec_over = [a / b for a, b in zip(composed_recorded, composed)]
    print('median (min-max) over the rounds:')
    print(f'(a) ping-pong, loop types + QoS, {host["executor"]}: message objects '
          f'{spread(ping)} round trips/s (latency median '
          f'{spread(column("pingpong", "median_ms"), 3)} ms); raw bytes {spread(raw)}/s')
    print(f'(b) lockstep loop, dt = {dt * 1e3:g} ms: {spread(loop)} steps/s, real-time factor '
          f'{spread(column("loop", "real_time_factor"), 2)}; composed {spread(composed)} '
          f'steps/s; on the rmw LOCALHOST transports {spread(stock)} steps/s (loopback '
          f'profile / stock {spread(profile_over, 2)})')
    print(f'(c) lockstep / ping-pong: {spread(over, 2)}; composed / ping-pong '
          f'{spread(composed_over, 2)}')
    print(f'(d) lockstep + recorder: {spread(recorded)} steps/s; with / without recorder '
          f'{spread(rec_over, 2)}; composed {spread(composed_recorded)} steps/s, with / without '
          f'{spread(composed_rec_over, 2)}; with / without the viz node {spread(viz_over, 3)}')
    loop_cpu = [sum(r['loop_cpu'].values()) for r in rounds]
    recorded_cpu = [sum(r['recorded_cpu'].values()) for r in rounds]
    cpu_over = [a / b for a, b in zip(loop_cpu, recorded_cpu)]
    print(f'    CPU per step beyond start-up [ms], round {len(rounds)}: lockstep '
          f'{per_step_line(rounds[-1]["loop_cpu"])}; recorded '
          f'{per_step_line(rounds[-1]["recorded_cpu"])}')
    print(f'    CPU per step without / with the recorder {spread(cpu_over, 2)} (the speed ratio '
          f'{spread(rec_over, 2)}); cores busy: lockstep '
          f'{spread([c * v / 1e3 for c, v in zip(loop_cpu, loop)], 2)}, recorded '
          f'{spread([c * v / 1e3 for c, v in zip(recorded_cpu, recorded)], 2)} of '
          f'{host["nproc"]}')
    print(f'    back-pressure: recorded with / without (listener_window 0) '
          f'{spread(held_over, 2)}; the loop held for its listeners '
          f'{spread(column("recorded", "held"))} times, {spread(column("recorded", "held_s"), 3)}'
          f' s in all')
    print(f'(e) real time at {1 / dt:.0f} Hz, recorder and viz on, {args.realtime_seconds:g} s '
          f'(lockstep settles at {offline["settling_time_s"]} s):')
    print(f'    the physical limit, {format_paced(limit)}')
    for label, run in (('three processes (--separate)', realtime_run),
                       ('composed (the default of run --mode realtime)', composed_realtime),
                       ('composed, no recorder (what recording costs)', unrecorded_realtime),
                       ('three processes, SCHED_FIFO', fifo_realtime)):
        print(f'    {label}: {realtime_line(run)}')
        print(f'      {cpu_line(run, host["nproc"])}')
    print(f'(f) offline simulator: {spread(column("offline_steps_per_s"))} steps/s')
    print(f'load average at the end {os.getloadavg()[0]:.1f}')
    for problem in problems:
        print(f'  problem: {problem}')
    print('checks: ' + ('every lockstep run equal to the offline simulator, no timeout, every '
                        'step in the bag, bag metrics equal the run' if not problems
                        else f'{len(problems)} problem(s): these numbers do not count'))
    if args.json:
        med = statistics.median
        Path(args.json).write_text(json.dumps({
            'pingpong_round_trips_per_s': med(ping),
            'raw_pingpong_round_trips_per_s': med(raw),
            'lockstep_steps_per_s': med(loop),
            'lockstep_over_pingpong': med(over),
            'stock_dds_steps_per_s': med(stock),
            'loopback_profile_over_stock_dds': med(profile_over),
            'composed_steps_per_s': med(composed),
            'composed_over_pingpong': med(composed_over),
            'recorded_steps_per_s': med(recorded),
            'recorded_over_lockstep': med(rec_over),
            'recorded_unheld_steps_per_s': med(unheld),
            'backpressure_cost': med(held_over),
            'recorded_held': med(column('recorded', 'held')),
            'recorded_held_s': med(column('recorded', 'held_s')),
            'viz_steps_per_s': med(column('viz', 'steps_per_s')),
            'viz_over_lockstep': med(viz_over),
            'realtime_on_time_fraction': on_time_fraction(rt),
            'realtime_latency_p99_ms': rt.get('latency_p99_ms'),
            'realtime': rt,
            'composed_recorded_steps_per_s': med(composed_recorded),
            'composed_recorded_over_composed': med(composed_rec_over),
            'composed_realtime_on_time_fraction': on_time_fraction(crt),
            'composed_realtime': crt,
            'unrecorded_realtime_on_time_fraction': on_time_fraction(urt),
            'unrecorded_realtime': urt,
            'fifo_realtime_on_time_fraction': on_time_fraction(frt),
            'fifo_realtime': frt,
            'paced_raw_pingpong': limit,
            'cpu_s': {'realtime': realtime_run['cpu_s'],
                      'composed_realtime': composed_realtime['cpu_s'],
                      'unrecorded_realtime': unrecorded_realtime['cpu_s'],
                      'fifo_realtime': fifo_realtime['cpu_s']},
            'cpu_ms_per_step': {'lockstep': [r['loop_cpu'] for r in rounds],
                                'recorded': [r['recorded_cpu'] for r in rounds]},
            'cpu_without_over_with_recorder': med(cpu_over),
            'offline_steps_per_s': med(column('offline_steps_per_s')),
            'load_average': med(column('load_average')),
            'machine': host, 'problems': problems,
        }, indent=2) + '\n')
    return 1 if problems else 0


if __name__ == '__main__':
    sys.exit(main())
