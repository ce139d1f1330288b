"""
The scenario options the offline and DDS commands share, and the scenario they load.

`simulate`, `compare` and `run` take the same scenario, law, integrator, step, duration and
``--set`` options (`add_scenario_arguments`); `study` and `bag replay-controller` read ``--set``
assignments as they do (`parse_assignments`).
"""

from pendulum3d_ros.cli.options import spec_option
from pendulum3d_ros.core.config import load_scenario, SCENARIOS
from pendulum3d_ros.core.controllers import ControllerKind
from pendulum3d_ros.plumbing import run_spec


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
    """Return the scenario the parsed options name, with their overrides and `--set` values."""
    return load_scenario(args.scenario, controller=args.controller, integrator=args.integrator,
                         dt=args.dt, duration=args.duration,
                         parameters=parse_assignments(args.parameters))
