"""The `pendulum3d` command line: simulate, run, param, bag, demo, study."""

import argparse
import importlib
import sys

from pendulum3d_ros.core.exceptions import Interrupted, Pendulum3dError

#: Subcommand -> the module of `pendulum3d_ros.cli` that registers it. Each module's parser
#: imports no implementation (that comes when the command runs), and only the module of the
#: command given is loaded, so `simulate` never loads the bag floor nor `bag info` rclpy.
COMMANDS = {'simulate': 'simulate', 'compare': 'simulate', 'run': 'run', 'demo': 'run',
            'param': 'param', 'bag': 'bag', 'study': 'study'}


def build_parser(argv=None) -> argparse.ArgumentParser:
    """
    Build the parser; each tool module registers its own subcommand.

    With ``argv`` naming a subcommand first, only that subcommand's module registers (the
    others are not imported); otherwise (no argv, ``--help``, an unknown command) all do.
    """
    parser = argparse.ArgumentParser(
        prog='pendulum3d',
        description='3D pendulum under predefined-time global sliding mode control.')
    sub = parser.add_subparsers(dest='command', required=True)
    given = COMMANDS.get(argv[0]) if argv else None
    names = [given] if given else list(dict.fromkeys(COMMANDS.values()))
    for name in names:
        importlib.import_module(f'pendulum3d_ros.cli.{name}').register(sub)
    return parser


def main(argv=None) -> int:
    """Entry point of `pendulum3d`."""
    argv = sys.argv[1:] if argv is None else list(argv)
    args = build_parser(argv).parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except Interrupted as error:
        print(f'pendulum3d: {error}', file=sys.stderr)
        return error.exit_code
    except Pendulum3dError as error:
        print(f'pendulum3d: error: {error}', file=sys.stderr)
        return 2


if __name__ == '__main__':
    sys.exit(main())
