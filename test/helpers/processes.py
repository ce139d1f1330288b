"""Processes of a test: ROS domains of its own, CPU load, `pendulum3d` and its nodes."""

import contextlib
import fcntl
from pathlib import Path
import signal
import subprocess
import sys
import tempfile
import time

from pendulum3d_ros.ros.environment import executable
from pendulum3d_ros.ros.processes import node_pids


#: What rcl prints when a node logs after its context was shut down.
ROSOUT_COMPLAINT = 'Failed to publish log message to rosout'


@contextlib.contextmanager
def busy_processes(n: int):
    """Run `n` processes that only burn CPU (the ordinary load of a shared machine)."""
    procs = [subprocess.Popen([sys.executable, '-c', 'while True: pass'])
             for _ in range(n)]
    try:
        yield procs
    finally:
        for proc in procs:
            proc.kill()
        for proc in procs:
            proc.wait()


# A domain is claimed with a lock file held until this test session ends, so that parallel
# sessions (or a CI run beside a developer's) never share one. 0 is left to users; Fast DDS
# takes ids up to 232.
_LOCKS = Path(tempfile.gettempdir()) / 'pendulum3d-test-domains'
_DOMAINS = range(1, 233)
_held = {}


def claim_domains(count: int = 1) -> int:
    """Claim `count` consecutive free domains for this session; return the first."""
    _LOCKS.mkdir(exist_ok=True)
    for first in _DOMAINS[:len(_DOMAINS) - count + 1]:
        claimed = []
        for domain in range(first, first + count):
            if domain in _held:
                break
            handle = open(_LOCKS / f'{domain}.lock', 'a')
            try:
                fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                handle.close()
                break
            claimed.append((domain, handle))
        if len(claimed) == count:
            _held.update(claimed)
            return first
        for _, handle in claimed:
            handle.close()              # releases its lock
    raise RuntimeError(f'no {count} free ROS domains left in {_DOMAINS} (see {_LOCKS})')


def exit_code(proc, log_path, timeout: float) -> int:
    """
    Return `proc`'s exit code once it ends within `timeout` s; else fail with where it hung.

    A node that hangs is sent SIGUSR1 (node_process.stack_dumps.DUMP_SIGNAL: every thread's stack
    to its log), killed, and the tail of its log is the failure's message.
    """
    try:
        return proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.send_signal(signal.SIGUSR1)
        time.sleep(1.0)
        proc.kill()
        proc.wait()
        raise AssertionError(f'{proc.args[0]} still running {timeout:g} s after the signal; '
                             f'its log:\n{Path(log_path).read_text()[-6000:]}') from None


def pendulum3d(*args, env, **kwargs):
    return subprocess.Popen([str(executable('pendulum3d')), *args], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kwargs)


def wait_for_log(path: Path, text: str, timeout: float = 60.0) -> str:
    deadline = time.monotonic() + timeout
    while True:
        content = path.read_text() if path.exists() else ''
        if text in content:
            return content
        assert time.monotonic() < deadline, f'{text!r} not in {path}:\n{content}'
        time.sleep(0.1)


def node_pid(logs: Path, node: str) -> int:
    """Return the pid of `node` started by the run whose logs are in `logs`."""
    pids = node_pids(logs)
    assert node in pids, f'no {node} process of the run in {logs}: {pids}'
    return pids[node]


def finish(proc, timeout=120):
    out, err = proc.communicate(timeout=timeout)
    return proc.returncode, out, err
