"""The `pendulum3d` command line: simulate, run, param, bag, demo, study."""

import argparse
import importlib
import os
import select
import signal
import sys
import warnings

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


#: Import name -> the extra of setup.py that installs it, for the commands that need one.
EXTRA_OF = {'foxglove': 'live', 'imageio_ffmpeg': 'animate', 'dask': 'cluster',
            'distributed': 'cluster'}
#: ROS 2 packages (with every `*_msgs`): the `ros` extra, or a sourced Jazzy install.
ROS_MODULES = frozenset(('rclpy', 'rcl_interfaces', 'builtin_interfaces', 'ament_index_python',
                         'rosidl_parser', 'rosidl_runtime_py', 'rmw_fastrtps_cpp', 'launch',
                         'launch_ros'))


def missing_module(error: ModuleNotFoundError):
    """Return the one-line reason and remedy for an optional module not installed, or None."""
    top = (error.name or '').partition('.')[0]
    if top in ROS_MODULES or top.endswith('_msgs'):
        return (f'this command needs ROS 2 Jazzy ({error}): pip install '
                "'pendulum3d_ros[ros]' (the pip path), or source /opt/ros/jazzy/setup.bash")
    if top in EXTRA_OF:
        return f"this needs {top} ({error}): pip install 'pendulum3d_ros[{EXTRA_OF[top]}]'"
    return None


#: The exit code of a process ended by SIGPIPE, as a shell reports `cat` cut off by `| head`.
CLOSED_PIPE = 128 + signal.SIGPIPE


def _reader_gone(stream) -> bool:
    """Return True if `stream` is a pipe whose reading end is closed (POLLERR on its fd)."""
    try:
        poller = select.poll()
        poller.register(stream.fileno(), select.POLLOUT)
        return any(events & select.POLLERR for _, events in poller.poll(0))
    except (AttributeError, OSError, ValueError):
        return False


def _end_quietly_on_closed_pipe() -> int:
    """Point stdout and stderr whose reader is gone at /dev/null; return CLOSED_PIPE."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    for stream in (sys.stdout, sys.stderr):
        if _reader_gone(stream):
            os.dup2(devnull, stream.fileno())    # nor does the interpreter's last flush fail
    os.close(devnull)
    return CLOSED_PIPE


def _one_line(message, category, filename, lineno, file=None, line=None) -> None:
    """Show a warning as the command's own line: ``pendulum3d: warning: ...``."""
    print(f'pendulum3d: warning: {message}', file=file or sys.stderr)


def main(argv=None) -> int:
    """
    Entry point of `pendulum3d`.

    A command that needs what an extra of setup.py installs (`missing_module`) says so in one
    line and exits with 2. A command whose output's reader has gone (`pendulum3d bag metrics
    BAG | head`) ends as `cat` does: at once, with no message, exit code CLOSED_PIPE (141).
    Python ignores SIGPIPE (a write fails with BrokenPipeError instead); it is caught here,
    once for every command. A warning (the paper's inertia that is no body's) is one line.
    """
    argv = sys.argv[1:] if argv is None else list(argv)
    warnings.showwarning = _one_line
    try:
        args = build_parser(argv).parse_args(argv)
        try:
            return int(args.func(args) or 0)
        except Interrupted as error:
            print(f'pendulum3d: {error}', file=sys.stderr)
            return error.exit_code
        except Pendulum3dError as error:
            print(f'pendulum3d: error: {error}', file=sys.stderr)
            return 2
        except ModuleNotFoundError as error:
            reason = missing_module(error)
            if reason is None:
                raise
            print(f'pendulum3d: error: {reason}', file=sys.stderr)
            return 2
        finally:
            sys.stdout.flush()
    except BrokenPipeError:
        if not (_reader_gone(sys.stdout) or _reader_gone(sys.stderr)):
            raise                        # a pipe of the command's own (a child's), not ours
        return _end_quietly_on_closed_pipe()


if __name__ == '__main__':
    sys.exit(main())
