"""The `pendulum3d` command line: simulate, run, param, bag, demo, study."""

import argparse
import sys

from pendulum3d_ros.core.exceptions import Interrupted, Pendulum3dError


def build_parser() -> argparse.ArgumentParser:
    """Build the parser; each tool module registers its own subcommand."""
    from pendulum3d_ros.cli import bag, param, run, simulate, study

    parser = argparse.ArgumentParser(
        prog='pendulum3d',
        description='3D pendulum under predefined-time global sliding mode control.')
    sub = parser.add_subparsers(dest='command', required=True)
    for module in (simulate, run, param, bag, study):
        module.register(sub)
    return parser


def main(argv=None) -> int:
    """Entry point of `pendulum3d`."""
    args = build_parser().parse_args(argv)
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
