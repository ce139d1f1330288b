"""
`pendulum3d run` and `pendulum3d demo`: the closed loop through the real nodes over DDS.

The launcher (rclpy) and the figures (matplotlib) are imported when a command runs, not to
build the parser.
"""

from pathlib import Path
import sys
import time

from pendulum3d_ros.cli.options import (BAD_INPUT, exit_codes_epilog, INTERRUPTED, option_help,
                                        spec_option)
from pendulum3d_ros.cli.scenario_options import add_scenario_arguments
from pendulum3d_ros.cli.summary_text import format_summary, format_table
from pendulum3d_ros.core.config import SCENARIOS
from pendulum3d_ros.core.controllers import ControllerKind
from pendulum3d_ros.core.jsonfile import write as write_json
from pendulum3d_ros.core.node_param_table import Mode
from pendulum3d_ros.plumbing import run_spec
from pendulum3d_ros.plumbing.run_spec import FOXGLOVE_PORT, LIVE_RATE, RunSpec, spec_params
from pendulum3d_ros.ros.environment import REALTIME_PRIORITY

DEMO_ROOT = Path('runs/demo')
RACE_CLIP = 'upright_race.gif'      # the three laws on upright, side by side (README)


REALTIME_NOTE = ('real time degrades under load: on a busy machine (a browser drawing the live '
                 'view is enough) torques come late and the loop is not the offline one; '
                 f'--rate {LIVE_RATE:g} paces lockstep instead')


def spec_from_args(args) -> RunSpec:
    """Return the RunSpec of `run`'s options (each one a RunSpec field, `register`)."""
    given = {p.name: getattr(args, p.name) for p in spec_params() if hasattr(args, p.name)}
    given['parameters'] = run_spec.parse_assignments(args.parameters)
    given['foxglove_port'] = args.foxglove_port if args.foxglove else None
    return RunSpec(**given)


def run_command(args) -> int:
    from pendulum3d_ros.ros.launch import run_closed_loop
    spec = spec_from_args(args)
    if spec.mode is Mode.REALTIME:
        print(f'pendulum3d run: note: {REALTIME_NOTE}', file=sys.stderr)
    outcome = run_closed_loop(spec)
    print(format_summary(outcome.summary))
    for message in outcome.messages + outcome.notes:
        print(f'pendulum3d run: {message}', file=sys.stderr)
    print(f'node logs in {outcome.log_dir}', file=sys.stderr)
    if outcome.interrupted:
        print('pendulum3d run: interrupted; the summary is of what ran', file=sys.stderr)
    if args.json:
        write_json(args.json, outcome.report)
    if spec.record:
        recorder = outcome.reports.get('recorder')      # none: the recorder was killed
        count = f'{recorder.messages} messages ' if recorder else ''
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
            outcome = run_closed_loop(RunSpec(scenario, controller=kind.value,
                                              duration=args.duration,
                                              record=str(out / 'bags' / name),
                                              logs=str(out / 'logs' / name)))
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


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        'run', help='run a scenario through the nodes over DDS',
        description='Start plant, controller, reference (and recorder, viz) as ROS 2 nodes on '
                    'this host, run the scenario to its duration (0: until Ctrl-C) and print '
                    'the summary of what ran.',
        **exit_codes_epilog(('0', 'the run ended at its duration or on Ctrl-C, every node well'),
                            ('1', 'a node exited early or the recorder lost messages (named, '
                                  'with its log)'),
                            BAD_INPUT, INTERRUPTED))
    add_scenario_arguments(parser)
    spec_option(parser, 'mode')
    spec_option(parser, 'rate', metavar='R')
    spec_option(parser, 'realtime_priority', metavar='0-99',
                help=f'{option_help("realtime_priority")} (Speed in the README measures '
                f'{REALTIME_PRIORITY})')
    spec_option(parser, 'record', metavar='DIR')
    spec_option(parser, 'compression')
    processes = parser.add_mutually_exclusive_group()
    spec_option(processes, 'composed', action='store_const', const=True)
    spec_option(processes, 'composed', '--separate', action='store_const', const=False,
                help='controller, reference and plant as three processes (the default in '
                'lockstep)')
    spec_option(parser, 'max_bag_size', metavar='BYTES')
    spec_option(parser, 'max_bag_duration', metavar='S')
    spec_option(parser, 'viz', '--no-viz', action='store_false',
                help='do not start the viz node (markers and transform for a 3D view)')
    parser.add_argument('--foxglove', action='store_true',
                        help='serve the topics live to Foxglove (WebSocket on 127.0.0.1); '
                        f'runs paced lockstep at --rate {LIVE_RATE:g} unless --mode or --rate '
                        'is given')
    spec_option(parser, 'foxglove_port', default=FOXGLOVE_PORT, metavar='P',
                help=f'port of --foxglove (default {FOXGLOVE_PORT}; 0: a free one)')
    spec_option(parser, 'wait_for_viewer', nargs='?', const=float('inf'), metavar='S')
    spec_option(parser, 'domain', '--domain-id', metavar='N')
    spec_option(parser, 'logs', metavar='DIR')
    parser.set_defaults(func=run_command)
    parser = subparsers.add_parser(
        'demo', help='both scenarios x three controllers over DDS: bags, table, figures',
        description='Run both scenarios under each law over DDS, recorded; write the bags, '
                    'node logs, summary.md/json, the figures and the upright race clip.',
        **exit_codes_epilog(('0', 'all six runs ended well'), ('1', 'a run failed (said which)'),
                            ('2', 'bad input: --out is not empty, or another error, named'),
                            ('130', 'Ctrl-C or SIGTERM: the demo stopped, the runs so far kept')))
    parser.add_argument('--out', help='output folder, new or empty (default: a new '
                        'runs/demo/<date-time>, linked as runs/demo/latest)')
    parser.add_argument('--duration', type=float, help='sim time per run [s]')
    parser.set_defaults(func=demo_command)
