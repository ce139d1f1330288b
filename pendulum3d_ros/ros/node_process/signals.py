"""
Stop signals noted, not acted on at any instant; and the end of a node with its launcher.

SIGINT and SIGTERM are noted only (`note_stop_signals`): the spin loop ends at its next turn
(`stop_if_asked`), and from the signal on the process's end is bounded (`stack_dumps`).
"""

import ctypes
import os
import signal
import sys
import threading

from pendulum3d_ros.ros.node_process.stack_dumps import bound_the_end
from rclpy.executors import ExternalShutdownException

#: Set by a launcher of the package's own (`pendulum3d run`) to its pid: see end_with_launcher.
LAUNCHER_ENV = 'PENDULUM3D_LAUNCHER_PID'
_PR_SET_PDEATHSIG = 1                   # linux/prctl.h
#: This process's parent as this module was imported: its launcher, unless that already died.
_PARENT_AT_IMPORT = os.getppid()


def end_with_launcher() -> None:
    """
    Be sent SIGTERM when the process that started this one dies, by any signal (Linux only).

    The kernel's parent-death signal (prctl PR_SET_PDEATHSIG): a node started by `ros2 launch`
    or `pendulum3d run` then ends through its SIGTERM handler (the recorder finishing its bag)
    even when its launcher is killed with SIGKILL, or ends on SIGTERM without passing it on
    (upstream launch does so). The signal comes when the launcher's thread that started the
    node ends: launchers start their processes from the thread that lives as long as they do.
    A launcher that died before the request is no longer this process's parent (LAUNCHER_ENV,
    else the parent at this module's import): the process then ends at once, exit code 143.
    """
    try:
        prctl = ctypes.CDLL(None, use_errno=True).prctl
    except (OSError, AttributeError):
        return                          # not Linux: a killed launcher leaves its nodes
    if prctl(_PR_SET_PDEATHSIG, signal.SIGTERM) != 0:
        return
    launcher = os.environ.get(LAUNCHER_ENV, '')
    launcher = int(launcher) if launcher.isdigit() else _PARENT_AT_IMPORT
    if os.getppid() != launcher:
        print(f'[{os.path.basename(sys.argv[0])}] its launcher (pid {launcher}) has ended: '
              'not starting', file=sys.stderr)
        raise SystemExit(128 + signal.SIGTERM)


# The stop signals this process received (`_note_signal`).
_signals = []
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


def _note_signal(number, _frame) -> None:
    _signals.append(number)


def stop_if_asked() -> None:
    """Raise ExternalShutdownException once a stop signal has come (a spin loop calls it)."""
    if _signals:
        raise ExternalShutdownException()


def note_stop_signals() -> None:
    """Note SIGINT and SIGTERM (`stop_if_asked`), each bounding the process's end as it comes."""
    for signum in STOP_SIGNALS:
        signal.signal(signum, _note_signal)
    _bound_the_end_on_stop_signal()


def stop_signal_came() -> bool:
    """Return whether a stop signal has come."""
    return bool(_signals)


def _bound_the_end_on_stop_signal() -> None:
    """Call `bound_the_end` from a thread of its own as soon as a stop signal is caught."""
    # Python's C-level handler writes each signal it catches to the wakeup fd at once, on any
    # thread: a main thread stuck in C code still has its end bounded.
    read_fd, write_fd = os.pipe()
    os.set_blocking(write_fd, False)
    signal.set_wakeup_fd(write_fd, warn_on_full_buffer=False)

    def watch():
        os.read(read_fd, 1)
        bound_the_end()

    threading.Thread(target=watch, name='end-watchdog', daemon=True).start()
