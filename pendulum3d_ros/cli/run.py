"""
`pendulum3d run` and `pendulum3d demo`: the closed loop through the real nodes over DDS.

The launcher (rclpy) and the figures (matplotlib) are imported when a command runs, not to
build the parser.
"""

import argparse
from pathlib import Path
import sys
import time

from pendulum3d_ros.cli.options import BAD_INPUT, bounded_int, INTERRUPTED, leaf, non_negative
from pendulum3d_ros.cli.simulate import (add_scenario_arguments, format_summary, format_table,
                                         parse_assignments, write_json)
from pendulum3d_ros.core.config import SCENARIOS
from pendulum3d_ros.core.controllers import ControllerKind
from pendulum3d_ros.core.exceptions import ParameterError
from pendulum3d_ros.ros.environment import REALTIME_PRIORITY

DEMO_ROOT = Path('runs/demo')
RACE_CLIP = 'upright_race.gif'      # the three laws on upright, side by side (README)


#: The rate of `run --foxglove` when neither --mode nor --rate is given: a person watching the
#: run live sees the closed loop the offline simulator gives, at the pace of the wall clock.
LIVE_RATE = 1.0
MAX_RATE = 1e6          # the plant's bound on `rate`
REALTIME_NOTE = ('real time degrades under load: on a busy machine (a browser drawing the live '
                 'view is enough) torques come late and the loop is not the offline one; '
                 f'--rate {LIVE_RATE:g} paces lockstep instead')


def timing(args):
    """Return (mode, rate) from --mode, --rate and --foxglove; refuse --rate in real time."""
    if args.rate is not None and args.mode == 'realtime':
        raise ParameterError(f'--rate {args.rate:g} paces lockstep; --mode realtime runs at '
                             'the wall clock by itself (leave one of them out)')
    mode = args.mode or 'lockstep'
    if args.rate is not None:
        return mode, args.rate
    return mode, LIVE_RATE if args.foxglove and args.mode is None else 0.0


def composed(args, mode: str) -> bool:
    """
    Return True to run controller, reference and plant as one process (`nodes/composed.py`).

    --composed or --separate says so; else real time is composed (no transport between
    processes on the critical path: what holds time on a small machine) and lockstep is not.
    """
    if args.composed or args.separate:
        return args.composed
    return mode == 'realtime'


def run_command(args) -> int:
    from pendulum3d_ros.ros.launch import run_closed_loop
    mode, rate = timing(args)
    if args.wait_for_viewer is not None and not args.foxglove:
        raise ParameterError('--wait-for-viewer waits for a Foxglove client: give --foxglove')
    if mode == 'realtime':
        print(f'pendulum3d run: note: {REALTIME_NOTE}', file=sys.stderr)
    outcome = run_closed_loop(
        args.scenario, controller=args.controller, mode=mode, rate=rate, duration=args.duration,
        integrator=args.integrator, dt=args.dt, parameters=parse_assignments(args.parameters),
        record=args.record, domain_id=args.domain_id, log_dir=args.logs,
        settle_tol=args.settle_tol, compression=args.compression,
        composed=composed(args, mode),
        max_bag_size=args.max_bag_size, max_bag_duration=args.max_bag_duration,
        viz=not args.no_viz, foxglove_port=args.foxglove_port if args.foxglove else None,
        realtime_priority=args.realtime_priority, wait_for_viewer=args.wait_for_viewer)
    print(format_summary(outcome.summary))
    for message in outcome.messages + outcome.notes:
        print(f'pendulum3d run: {message}', file=sys.stderr)
    print(f'node logs in {outcome.log_dir}', file=sys.stderr)
    if outcome.interrupted:
        print('pendulum3d run: interrupted; the summary is of what ran', file=sys.stderr)
    if args.json:
        write_json(args.json, outcome.summary)
    if args.record:
        recorder = outcome.reports.get('recorder')      # none: the recorder was killed
        count = f'{recorder["messages"]} messages ' if recorder else ''
        print(f'recorded {count}in {args.record}', file=sys.stderr)
    return 0 if not outcome.messages else 1


def demo_command(args) -> int:
    """Both scenarios x three controllers over DDS, recorded, tabulated and plotted."""
    from pendulum3d_ros.analysis.animate import animate
    from pendulum3d_ros.analysis.figures import plot_bags
    from pendulum3d_ros.ros.launch import run_closed_loop
    if args.out is None:
        # Each demo in a folder of its own; `runs/demo/latest` points at the newest.
        out = DEMO_ROOT / time.strftime('%Y%m%d-%H%M%S')
    else:
        out = Path(args.out)
        if out.exists() and any(out.iterdir()):
            print(f'pendulum3d demo: {out} is not empty; remove it or choose another --out',
                  file=sys.stderr)
            return 2
    out.mkdir(parents=True, exist_ok=args.out is not None)
    print(f'pendulum3d demo: writing into {out}', file=sys.stderr)
    summaries, bags, failures = [], {}, 0
    for scenario in SCENARIOS:
        for kind in ControllerKind:
            name = f'{scenario}_{kind.value}'
            print(f'== {scenario} / {kind.value} (lockstep over DDS, recorded to '
                  f'{out / "bags" / name})', file=sys.stderr)
            outcome = run_closed_loop(scenario, controller=kind.value, duration=args.duration,
                                      record=str(out / 'bags' / name),
                                      log_dir=str(out / 'logs' / name), viz=True)
            summaries.append(outcome.summary)
            bags.setdefault(scenario, []).append(out / 'bags' / name)
            failures += bool(outcome.messages)
            for message in outcome.messages + outcome.notes:
                print(f'  {message}', file=sys.stderr)
            if outcome.interrupted:          # Ctrl-C or SIGTERM ends the demo, not one run
                print(f'pendulum3d demo: interrupted; the runs so far are in {out}',
                      file=sys.stderr)
                return 130
    table = format_table(summaries)
    print(table)
    (out / 'summary.md').write_text(table + '\n')
    write_json(out / 'summary.json', summaries)
    paths = plot_bags([p for group in bags.values() for p in group], out / 'figures')
    print(f'{len(paths)} figures in {out / "figures"}', file=sys.stderr)
    clip = animate(bags['upright'], out / RACE_CLIP, speed=2.0, fps=8)
    print(f'clip of the upright race in {clip}', file=sys.stderr)
    if args.out is None:
        latest = DEMO_ROOT / 'latest'
        if latest.is_symlink():
            latest.unlink()
        if not latest.exists():
            latest.symlink_to(out.name)
    print(f'pendulum3d demo: bags, logs, summary and figures in {out}', file=sys.stderr)
    return 1 if failures else 0


def _positive_rate(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r} is not a number') from None
    if not 0.0 < value <= MAX_RATE:
        raise argparse.ArgumentTypeError(f'{text} is not a real-time factor in (0, {MAX_RATE:g}]')
    return value


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        'run', help='run a scenario through the nodes over DDS',
        description='Start plant, controller, reference (and recorder, viz) as ROS 2 nodes on '
                    'this host, run the scenario to its duration (0: until Ctrl-C) and print '
                    'the summary of what ran.',
        **leaf(('0', 'the run ended at its duration or on Ctrl-C, every node well'),
               ('1', 'a node exited early or the recorder lost messages (named, with its log)'),
               BAD_INPUT, INTERRUPTED))
    add_scenario_arguments(parser)
    parser.add_argument('--mode', choices=('lockstep', 'realtime'),
                        help='lockstep (default): the plant waits for every torque, the '
                        'offline result; realtime: steps on the wall clock with the newest '
                        'torque (late and missing ones counted; degrades under load)')
    parser.add_argument('--rate', type=_positive_rate, metavar='R',
                        help='paced lockstep: sim time runs at most R x wall time (the '
                        'real-time factor; the result stays the offline one, a busy machine '
                        'only slows it down). Default: as fast as possible; with --foxglove '
                        f'{LIVE_RATE:g} unless --mode is given')
    parser.add_argument('--realtime-priority', type=bounded_int(0, 99, 'SCHED_FIFO priority'),
                        metavar='0-99',
                        default=0, help='run plant and controller under SCHED_FIFO at this '
                        'priority, on one CPU (default 0: normal scheduling; Speed in the '
                        f'README measures {REALTIME_PRIORITY})')
    parser.add_argument('--record', metavar='DIR', help='record every topic to this bag')
    parser.add_argument('--compression', choices=('none', 'zstd'), default='none',
                        help='chunk compression of the --record bag (default none)')
    processes = parser.add_mutually_exclusive_group()
    processes.add_argument('--composed', action='store_true',
                           help='controller, reference and plant as three nodes in one '
                           'process (the default in real time; see Speed)')
    processes.add_argument('--separate', action='store_true',
                           help='controller, reference and plant as three processes (the '
                           'default in lockstep)')
    parser.add_argument('--max-bag-size', type=non_negative(int, '0: no split'), default=0,
                        metavar='BYTES',
                        help='split the recording into files of this size, as ros2 bag '
                             'record --max-bag-size (default 0: one file)')
    parser.add_argument('--max-bag-duration', type=non_negative(float, '0: no split'),
                        default=0.0, metavar='S', help='split the recording every S seconds of '
                        'log time, as ros2 bag record --max-bag-duration (default 0: one file)')
    parser.add_argument('--no-viz', action='store_true',
                        help='do not start the viz node (markers and transform for a 3D view)')
    parser.add_argument('--foxglove', action='store_true',
                        help='serve the topics live to Foxglove (WebSocket on 127.0.0.1); '
                        f'runs paced lockstep at --rate {LIVE_RATE:g} unless --mode or --rate '
                        'is given')
    parser.add_argument('--foxglove-port', type=int, default=8765, metavar='P',
                        help='port of --foxglove (default %(default)s; 0: a free one)')
    parser.add_argument('--wait-for-viewer', type=non_negative(float, 'seconds'), nargs='?',
                        const=float('inf'), metavar='S',
                        help='with --foxglove: start the run once a WebSocket client has '
                        'subscribed (a viewer sees the swing-up), or after S seconds without '
                        'one (default: no limit)')
    parser.add_argument('--domain-id', type=int,
                        help='ROS_DOMAIN_ID (default: $ROS_DOMAIN_ID, else 0, as ros2 does)')
    parser.add_argument('--logs', metavar='DIR', help='node logs (default: a temp folder)')
    parser.set_defaults(func=run_command)
    parser = subparsers.add_parser(
        'demo', help='both scenarios x three controllers over DDS: bags, table, figures',
        description='Run both scenarios under each law over DDS, recorded; write the bags, '
                    'node logs, summary.md/json, the figures and the upright race clip.',
        **leaf(('0', 'all six runs ended well'), ('1', 'a run failed (said which)'),
               ('2', 'bad input: --out is not empty, or another error, named'),
               ('130', 'Ctrl-C or SIGTERM: the demo stopped, the runs so far kept')))
    parser.add_argument('--out', help='output folder, new or empty (default: a new '
                        'runs/demo/<date-time>, linked as runs/demo/latest)')
    parser.add_argument('--duration', type=float, help='sim time per run [s]')
    parser.set_defaults(func=demo_command)
