"""
`pendulum3d simulate` and `pendulum3d compare`: scenarios through the offline simulator.

The simulator and the run summary are imported when a command runs; the parser needs only
the scenario, law and integrator names.
"""

import sys

from pendulum3d_ros.cli.options import BAD_INPUT, exit_codes_epilog
from pendulum3d_ros.cli.scenario_options import add_scenario_arguments, scenario_from_args
from pendulum3d_ros.cli.summary_text import format_summary, format_table
from pendulum3d_ros.core.config import SCENARIOS
from pendulum3d_ros.core.controllers import ControllerKind
from pendulum3d_ros.core.jsonfile import write as write_json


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
        **exit_codes_epilog(('0', 'summary printed'), BAD_INPUT))
    add_scenario_arguments(parser)
    parser.set_defaults(func=simulate_command)
    parser = subparsers.add_parser(
        'compare', help='both scenarios x three controllers offline, as a table',
        description='Run both scenarios (or the one given) under each of the three laws (or the '
                    'one given) offline and print the summaries as one table.',
        **exit_codes_epilog(('0', 'table printed'), BAD_INPUT))
    add_scenario_arguments(parser, every=True)
    parser.set_defaults(func=compare_command)
