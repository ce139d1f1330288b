"""The executor every node of the set (and the launcher's monitor) spins with, and its loop."""

from pendulum3d_ros.ros.node_process.signals import stop_if_asked
from rclpy.experimental import EventsExecutor
from rclpy.task import Future

# How long one spin_once may wait before the loop checks `done` again [s].
SPIN_PERIOD = 0.1


def make_executor(context=None):
    """
    Return the executor every node of the set (and the launcher's monitor) spins with.

    rclpy's EventsExecutor (experimental in Jazzy, callbacks dispatched from rmw events in C++)
    rather than the SingleThreadedExecutor, which rebuilds a wait set in Python for every
    callback, so that the lockstep loop runs more steps per second at less CPU per step
    (`python -m benchmarks.speed.pingpong` compares them). Spin it with `spin_once(timeout)` in
    a loop (see `spin_until_done`): in rclpy 7.1.6 its `spin()` runs no callback at all and
    holds the GIL until the process is killed.
    """
    return EventsExecutor(context=context)


def spin_until_done(executor, done: Future) -> None:
    """Run callbacks until `done` is set; ExternalShutdownException once asked to stop."""
    while not done.done():
        stop_if_asked()
        executor.spin_once(timeout_sec=SPIN_PERIOD)
