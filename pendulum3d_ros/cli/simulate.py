"""
`pendulum3d simulate`: one scenario through the offline simulator, summarized.

The simulator and the run summary are imported when a command runs; the parser needs only
the scenario, law and integrator names.
"""

import sys

from pendulum3d_ros.cli.options import BAD_INPUT, leaf, spec_option
from pendulum3d_ros.core import run_spec
from pendulum3d_ros.core.config import load_scenario, SCENARIOS
from pendulum3d_ros.core.controllers import ControllerKind
from pendulum3d_ros.core.jsonfile import write as write_json

TABLE_COLUMNS = (('scenario', 'scenario', '{}'), ('controller', 'controller', '{}'),
                 ('settling_time_s', 'settle [s]', '{:.3f}'),
                 ('attitude_error_at_tc', '|x1|(T_c)', '{:.2e}'),
                 ('final_attitude_error', '|x1| end', '{:.2e}'),
                 ('max_sliding_norm', 'max |s|', '{:.2e}'),
                 ('peak_torque_norm', 'peak |u| [N m]', '{:.1f}'),
                 ('overshoot_pct', 'overshoot [%]', '{:.3f}'),
                 ('torque_tv_after_settle', 'TV(u) settled', '{:.3g} N m/s'))


def add_scenario_arguments(parser, default_duration=None, every=False) -> None:
    """Add the options of `simulate` and `run`; `every`: of `compare` (one or all of each)."""
    if every:
        parser.add_argument('--scenario', help=f'{" | ".join(SCENARIOS)} or a params file '
                            '(default: every scenario)')
        parser.add_argument('--controller', choices=[k.value for k in ControllerKind],
                            help='one law (default: all three)')
    else:
        spec_option(parser, 'scenario')
        spec_option(parser, 'controller')
    spec_option(parser, 'integrator')
    spec_option(parser, 'dt')
    spec_option(parser, 'duration', **({} if default_duration is None
                                       else {'default': default_duration}))
    spec_option(parser, 'parameters', '--set', action='append', metavar='NAME=VALUE')
    spec_option(parser, 'settle_tol')
    parser.add_argument('--json', metavar='FILE', help='write the summary as JSON')


def parse_assignments(items) -> dict:
    """Return {'gptsmc.variant': 'printed', ...} from NAME=VALUE strings (values as YAML)."""
    return dict(run_spec.parse_assignments(items))


def scenario_from_args(args):
    return load_scenario(args.scenario, controller=args.controller, integrator=args.integrator,
                         dt=args.dt, duration=args.duration,
                         parameters=parse_assignments(args.parameters))


def format_summary(summary: dict) -> str:
    """Return a readable block of one run's summary."""
    from pendulum3d_ros.core.summary import explain_unjoined, format_laws
    laws = summary.get('laws') or []
    # One law: its name; after a switch, each law and when it took over.
    named = format_laws(laws) if len(laws) > 1 else summary['controller']
    lines = [f'{summary["scenario"]} / {named} ({summary["integrator"]}, '
             f'dt = {summary["dt"]:g} s, {summary["steps"]} steps, '
             f'{summary["wall_time_s"]:.2f} s wall)']
    for key, label, fmt in TABLE_COLUMNS[2:]:
        value = summary[key]
        lines.append(f'  {label:<16} {"never" if value is None else fmt.format(value)}')
    for i, line in enumerate(explain_unjoined(summary.get('unjoined') or {}, summary['steps'])):
        lines.append(f'  {"unjoined" if i == 0 else "":<16} {line}')
    paced = summary.get('paced')
    if paced:
        lines.append(f'  paced            at most {paced["rate"]:g} x wall time; fell behind '
                     f'{paced["fell_behind"]} times, {paced["lost_s"]:.2f} s (the loop or a '
                     'listener was slower than the rate)')
    realtime = summary.get('realtime')
    if realtime:
        steps = max(realtime['steps'], 1)
        lines.append(f'  real time        {realtime["steps_per_s_wall"]:.0f} steps/s wall; on '
                     f'time {realtime["on_time"] / steps:.2%}, late {realtime["late"]}, missing '
                     f'{realtime["missing"]}; latency p50 {_ms(realtime["latency_p50_ms"])}, '
                     f'p99 {_ms(realtime["latency_p99_ms"])}; {realtime["scheduling"]}')
    return '\n'.join(lines)


def _ms(value) -> str:
    # None: past the histogram's last bin (the report's JSON holds no infinity).
    return 'beyond the histogram' if value is None else f'{value:.3f} ms'


def format_table(summaries) -> str:
    """Return a Markdown table, one row per run."""
    header = '| ' + ' | '.join(label for _, label, _ in TABLE_COLUMNS) + ' |'
    rule = '|' + '|'.join('---' for _ in TABLE_COLUMNS) + '|'
    rows = []
    for summary in summaries:
        cells = []
        for key, _, fmt in TABLE_COLUMNS:
            value = summary[key]
            cells.append('never' if value is None else fmt.format(value))
        rows.append('| ' + ' | '.join(cells) + ' |')
    return '\n'.join([header, rule] + rows)


def simulate_command(args) -> int:
    from pendulum3d_ros.core.simulation import simulate
    result = simulate(scenario_from_args(args), settle_tol=args.settle_tol)
    print(format_summary(result.summary))
    if args.json:
        write_json(args.json, result.summary)
        print(f'summary written to {args.json}', file=sys.stderr)
    return 0


def compare_command(args) -> int:
    """Run every scenario (or the one given) with every law (or the one) offline; tabulate."""
    from pendulum3d_ros.core.simulation import simulate
    scenarios = [args.scenario] if args.scenario else list(SCENARIOS)
    kinds = [args.controller] if args.controller else [k.value for k in ControllerKind]
    summaries = []
    for scenario in scenarios:
        for kind in kinds:
            args.scenario, args.controller = scenario, kind
            summaries.append(simulate(scenario_from_args(args),
                                      settle_tol=args.settle_tol).summary)
            print(f'  {scenario} / {kind} done', file=sys.stderr)
    print(format_table(summaries))
    if args.json:
        write_json(args.json, summaries)
    return 0


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        'simulate', help='run a scenario offline (no DDS)',
        description='Run one scenario through the offline simulator (the control step the '
                    'controller node runs) and print its summary.',
        **leaf(('0', 'summary printed'), BAD_INPUT))
    add_scenario_arguments(parser)
    parser.set_defaults(func=simulate_command)
    parser = subparsers.add_parser(
        'compare', help='both scenarios x three controllers offline, as a table',
        description='Run both scenarios (or the one given) under each of the three laws (or the '
                    'one given) offline and print the summaries as one table.',
        **leaf(('0', 'table printed'), BAD_INPUT))
    add_scenario_arguments(parser, every=True)
    parser.set_defaults(func=compare_command)
