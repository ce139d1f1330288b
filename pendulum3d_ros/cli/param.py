"""
`pendulum3d param`: get, set, list and describe the parameters of a running node.

What `ros2 param` does, for the pip path where there is no ros2cli, through
`pendulum3d_ros.ros.param_client` (the standard parameter services every rclpy node offers),
imported when a verb runs: building the parser needs no rclpy.
"""

import argparse
import sys

from pendulum3d_ros.cli.options import BAD_INPUT, exit_codes_epilog
from pendulum3d_ros.core.exceptions import Pendulum3dError
from pendulum3d_ros.ros.environment import DEFAULT_TIMEOUT


def _format_value(value) -> str:
    from pendulum3d_ros.ros.param_client import ARRAY_FIELDS
    from rclpy.parameter import parameter_value_to_python
    python = parameter_value_to_python(value)
    return str(list(python) if value.type in ARRAY_FIELDS else python)


def _client(args):
    from pendulum3d_ros.ros.param_client import ParameterClient
    return ParameterClient(args.node_name, args.timeout, args.domain_id)


def _run_set(args) -> int:
    with _client(args) as client:
        result = client.set_values({args.parameter_name: args.value}, from_text=True)[
            args.parameter_name]
    if result.successful:
        print('Set parameter successful' + (': ' + result.reason if result.reason else ''))
        return 0
    print('Setting parameter failed' + (': ' + result.reason if result.reason else ''),
          file=sys.stderr)
    return 1


def _run_get(args) -> int:
    from pendulum3d_ros.ros.param_client import GET_LABELS
    from rcl_interfaces.msg import ParameterType
    with _client(args) as client:
        values = client.get_values([args.parameter_name])
    value = values.get(args.parameter_name)
    if value is None or value.type == ParameterType.PARAMETER_NOT_SET:
        print('Parameter not set', file=sys.stderr)
        return 1
    text = _format_value(value)
    print(text if args.hide_type else f'{GET_LABELS[value.type]} {text}')
    return 0


def _run_list(args) -> int:
    from pendulum3d_ros.ros.param_client import type_name
    with _client(args) as client:
        names = client.list_names(args.param_prefixes)
        types = {}
        if args.param_type:
            for name in names:
                types.update({n: d.type for n, d in client.describe([name]).items()})
    for name in names:
        if args.param_type:
            print(f'  {name} (type: {type_name(types.get(name, 0))})')
        else:
            print(f'  {name}')
    return 0


def _run_describe(args) -> int:
    from pendulum3d_ros.ros.param_client import type_name
    with _client(args) as client:
        descriptors = client.describe([args.parameter_name])
    descriptor = descriptors.get(args.parameter_name)
    if descriptor is None:
        print('Parameter not set', file=sys.stderr)
        return 1
    print(f'Parameter name: {descriptor.name}')
    print(f'  Type: {type_name(descriptor.type)}')
    if descriptor.description:
        print(f'  Description: {descriptor.description}')
    print('  Constraints:')
    if descriptor.read_only:
        print('    Read only: true')
    if descriptor.dynamic_typing:
        print('    Dynamic typing: true')
    for bound in list(descriptor.floating_point_range) + list(descriptor.integer_range):
        print(f'    Min value: {bound.from_value}')
        print(f'    Max value: {bound.to_value}')
        if bound.step:
            print(f'    Step: {bound.step}')
    if descriptor.additional_constraints:
        print(f'    {descriptor.additional_constraints}')
    return 0


def _add_verbs(parser: argparse.ArgumentParser) -> None:
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument('node_name', metavar='NODE', help='name of the node, e.g. plant')
    common.add_argument(
        '--timeout', type=float, default=DEFAULT_TIMEOUT, metavar='SECONDS',
        help='wait this long for the node to answer (default %(default)s)')
    common.add_argument(
        '--domain-id', type=int, default=None, metavar='N',
        help='ROS domain (default: ROS_DOMAIN_ID, else 0)')
    verbs = parser.add_subparsers(dest='param_command', metavar='VERB', required=True)

    setter = verbs.add_parser('set', parents=[common], help='set a parameter',
                              **exit_codes_epilog(('0', 'set'),
                                                  ('1', 'the node refused it, saying why'),
                                                  BAD_INPUT))
    setter.add_argument('parameter_name', metavar='NAME', help='name of the parameter')
    setter.add_argument('value', metavar='VALUE', help='new value, parsed as YAML')
    setter.set_defaults(func=_run_set)

    getter = verbs.add_parser('get', parents=[common], help='print a parameter',
                              **exit_codes_epilog(('0', 'printed'),
                                                  ('1', 'the node has no such parameter'),
                                                  BAD_INPUT))
    getter.add_argument('parameter_name', metavar='NAME', help='name of the parameter')
    getter.add_argument('--hide-type', action='store_true', help='print the value only')
    getter.set_defaults(func=_run_get)

    lister = verbs.add_parser('list', parents=[common], help="list a node's parameters",
                              **exit_codes_epilog(('0', 'listed'), BAD_INPUT))
    lister.add_argument(
        '--param-prefixes', nargs='+', default=[], metavar='PREFIX',
        help='only parameters under these prefixes')
    lister.add_argument('--param-type', action='store_true', help='print each type too')
    lister.set_defaults(func=_run_list)

    describer = verbs.add_parser(
        'describe', parents=[common], help='print the type, range and flags of a parameter',
        **exit_codes_epilog(('0', 'described'), ('1', 'the node has no such parameter'),
                            BAD_INPUT))
    describer.add_argument('parameter_name', metavar='NAME', help='name of the parameter')
    describer.set_defaults(func=_run_describe)


def register(subparsers) -> None:
    """Add the `param` subcommand (set, get, list, describe) to the `pendulum3d` parser."""
    parser = subparsers.add_parser(
        'param', help="get, set, list or describe a running node's parameters",
        description="Get, set, list or describe a running node's parameters, like ros2 param.")
    _add_verbs(parser)


def main(argv=None) -> int:
    """Run `param` on its own: `python -m pendulum3d_ros.cli.param set NODE NAME VALUE`."""
    parser = argparse.ArgumentParser(
        prog='pendulum3d param', description="Get, set, list or describe a node's parameters.")
    _add_verbs(parser)
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except Pendulum3dError as error:
        print(f'pendulum3d param: error: {error}', file=sys.stderr)
        return 2


if __name__ == '__main__':
    sys.exit(main())
