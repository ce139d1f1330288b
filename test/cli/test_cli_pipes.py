"""
`pendulum3d` as a Unix tool in a pipeline: a reader that has gone ends it quietly, as `cat`.

The command's stdout (and stderr, as after `2>&1 | head`) is a real pipe whose reading end is
closed before the command writes anything: its first write fails (EPIPE), which Python turns
into BrokenPipeError. It must end with 141 (128 + SIGPIPE, what the shell reports for `cat`
cut off) or 0, and nothing on stderr: no traceback, no "Exception ignored" at exit.
"""

import os
import subprocess

from helpers.bags import write_decaying_run
from pendulum3d_ros.cli.main import CLOSED_PIPE
from pendulum3d_ros.ros.environment import executable
import pytest


@pytest.fixture(scope='module')
def run_bag(tmp_path_factory):
    """Return a bag of 200 control steps: /x1, /s and /torque, enough for `bag metrics`."""
    return write_decaying_run(tmp_path_factory.mktemp('pipes') / 'run', 200, 0.97, '0.1')


def _into_closed_pipe(argv, *, stderr_too=False):
    """Run `pendulum3d ARGV` with stdout a pipe nobody reads any more; return (code, stderr)."""
    read_end, write_end = os.pipe()
    os.close(read_end)                  # the reader has gone before the first write
    try:
        done = subprocess.run(
            [str(executable('pendulum3d')), *map(str, argv)], stdout=write_end,
            stderr=write_end if stderr_too else subprocess.PIPE, timeout=120)
    finally:
        os.close(write_end)
    return done.returncode, (done.stderr or b'').decode()


@pytest.mark.parametrize('command', [
    ['bag', 'metrics', '{bag}'], ['bag', 'info', '{bag}'],
    ['simulate', '--duration', '0.01']])
def test_a_command_whose_reader_has_gone_ends_quietly(run_bag, command):
    argv = [part.format(bag=run_bag) for part in command]
    code, stderr = _into_closed_pipe(argv)
    assert code == CLOSED_PIPE
    # Nothing but the command's own warnings (the paper's inertia is no body's): no traceback.
    assert all(line.startswith('pendulum3d: warning: ') for line in stderr.splitlines()), stderr


def test_with_stderr_in_the_same_closed_pipe_too(run_bag):
    code, stderr = _into_closed_pipe(['bag', 'metrics', run_bag], stderr_too=True)
    assert code == CLOSED_PIPE


def test_help_into_a_closed_pipe_ends_quietly():
    assert _into_closed_pipe(['--help']) in ((0, ''), (CLOSED_PIPE, ''))


def test_bag_metrics_into_head_as_a_shell_runs_it(run_bag):
    done = subprocess.run(
        ['bash', '-c', 'set -o pipefail; "$0" bag metrics "$1" | head -n 1',
         str(executable('pendulum3d')), str(run_bag)], capture_output=True, text=True,
        timeout=120)
    assert done.returncode in (0, CLOSED_PIPE) and done.stderr == '', done.stderr
    assert done.stdout.startswith('upright / gptsmc')
