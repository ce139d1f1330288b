"""Every thread's Python stack to the node's log: on a signal, and before a bounded end."""

import faulthandler
import os
import signal

#: Sent to a node, it writes every thread's Python stack to its log (how a hang is diagnosed).
DUMP_SIGNAL = signal.SIGUSR1
#: [s] a node may take to end once stopped (a signal, or its spin done): see `bound_the_end`.
END_TIMEOUT = 10.0


def enable_stack_dumps() -> None:
    """Write every thread's Python stack to stderr (the node's log) on DUMP_SIGNAL."""
    faulthandler.register(DUMP_SIGNAL, all_threads=True)


def bound_the_end() -> None:
    """
    End this process END_TIMEOUT s from now, writing every thread's stack to its log first.

    A node that hangs while stopping (in rclpy or DDS) then never outlives its launcher's
    patience, and its log says where it hung. Not under SCHED_IDLE, where a busy machine may
    leave it no CPU time for longer.
    """
    if os.sched_getscheduler(0) != getattr(os, 'SCHED_IDLE', None):
        faulthandler.dump_traceback_later(END_TIMEOUT, exit=True)
