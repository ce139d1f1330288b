"""A node process's main: its nodes started in one executor, spun until done, cleaned up."""

import gc
import sys

from pendulum3d_ros.core.exceptions import Pendulum3dError
from pendulum3d_ros.ros import environment
from pendulum3d_ros.ros.node_process.executor import make_executor, SPIN_PERIOD
from pendulum3d_ros.ros.node_process.scheduling import run_at_realtime_priority, run_in_background
from pendulum3d_ros.ros.node_process.signals import (end_with_launcher, note_stop_signals,
                                                     stop_signal_came)
from pendulum3d_ros.ros.node_process.stack_dumps import bound_the_end, enable_stack_dumps
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.signals import SignalHandlerOptions


def start_node_process() -> None:
    """Do what every node's process does first: end with its launcher, loopback DDS, dumps."""
    end_with_launcher()
    environment.apply_to_this_process()     # loopback DDS before the participant exists
    enable_stack_dumps()


def run(*node_types, args=None) -> int:
    """
    Start the nodes of `node_types` in this process, spin them until done, and clean up.

    One executor runs them all; the last node drives the spin (its `spin`) and its `done`
    ends the run (the plant, when several run composed). If a node asks for a real-time
    priority (`realtime_priority`), the process runs under SCHED_FIFO at the highest asked; if
    every node is `background` (the viz), under SCHED_IDLE.
    SIGINT and SIGTERM are noted only (not rclpy's handlers, which shut the context down at
    any instant, a node then logging to a /rosout it can no longer publish on): the spin loop
    ends at its next turn (`stop_if_asked`), each node is destroyed, its `close()` logs its
    final report, the context is shut down last, and the exit code is 0. The launcher's end
    is such a SIGTERM (`end_with_launcher`). A node that meets
    one of the package's errors (parameters refused at start-up, a bag it cannot write) exits
    with 2 and the reason, without a traceback.
    """
    start_node_process()
    note_stop_signals()
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    nodes = []
    executor = None
    try:
        executor = make_executor()
        for node_type in node_types:
            nodes.append(node_type())
            executor.add_node(nodes[-1])
        # The start-up objects (rclpy, numpy, the nodes) live as long as the process: frozen out
        # of the collector, they no longer make each full collection a pause of the loop.
        gc.collect()
        gc.freeze()
        priority = max(node.realtime_priority for node in nodes)
        if priority:
            run_at_realtime_priority(priority, nodes[-1].get_logger())
        elif all(node.background for node in nodes):
            run_in_background(nodes[-1].get_logger())
        nodes[-1].spin(executor)
        return 0
    except (KeyboardInterrupt, ExternalShutdownException):
        return 0
    except Pendulum3dError as error:
        name = node_types[len(nodes)] if len(nodes) < len(node_types) else node_types[-1]
        print(f'[{getattr(name, "NODE_NAME", name.__name__)}] error: {error}', file=sys.stderr)
        return 2
    finally:
        if not stop_signal_came():
            bound_the_end()                 # (a signal bounded it when it came)
        # The executor let go of the nodes and each destroyed before its final report (a node
        # the executor holds is destroyed only later).
        if executor is not None:
            executor.shutdown(timeout_sec=SPIN_PERIOD * 10)
        for node in reversed(nodes):
            node.destroy_node()
            node.close()
        rclpy.try_shutdown()
