"""
Loop health on /diagnostics, where ROS tools look for it, as diagnostic_updater publishes it.

`Health(node, check)` publishes a diagnostic_msgs/DiagnosticArray on /diagnostics once per
second of wall time (`PERIOD`): one DiagnosticStatus named ``<node>: loop health`` (as
diagnostic_updater names a task, ``node name: task name``), its level (OK, WARN or ERROR), a
one-line message, the host as hardware_id and the node's figures as key-value texts, all from
`check()`, which returns (level, message, {key: value}) from the node's own counters; the
level is one of the names 'OK', 'WARN', 'ERROR' (so a ROS-free core can say it). The
header is stamped with the node's clock (sim time under use_sim_time), as diagnostic_updater
stamps it, or by `now_ns()` for a node whose clock is not the run's (the viz: the sim time of
its last frame). A node with an executor gets a wall timer; one that polls without an executor
(the viz) calls `tick()` in its loop.
"""

import socket
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from pendulum3d_ros.ros import topics
from rclpy.clock import Clock, ClockType

LEVELS = {'OK': DiagnosticStatus.OK, 'WARN': DiagnosticStatus.WARN,
          'ERROR': DiagnosticStatus.ERROR}
PERIOD = 1.0        # [s] of wall time, diagnostic_updater's default


def text(value) -> str:
    """Return `value` as a key-value text: floats to 6 significant digits."""
    return f'{value:.6g}' if isinstance(value, float) else str(value)


class Health:
    """Publishes `check()` on /diagnostics every `PERIOD` s of wall time (see the module)."""

    def __init__(self, node, check, timer: bool = True, now_ns=None):
        self.node, self.check, self.now_ns = node, check, now_ns
        self.name = f'{node.get_name()}: loop health'
        self.hardware_id = socket.gethostname()
        self.publisher = topics.create_publisher(node, '/diagnostics')
        self.due = time.monotonic() + PERIOD
        if timer:
            node.create_timer(PERIOD, topics.quiet_at_shutdown(node, self.publish),
                              clock=Clock(clock_type=ClockType.STEADY_TIME))

    def tick(self) -> None:
        """Publish if a period has passed since the last time (a node without an executor)."""
        now = time.monotonic()
        if now >= self.due:
            self.due = now + PERIOD
            self.publish()

    def publish(self) -> None:
        """Publish the node's status now."""
        level, message, values = self.check()
        status = DiagnosticStatus(
            level=LEVELS[level], name=self.name, message=message, hardware_id=self.hardware_id,
            values=[KeyValue(key=key, value=text(value)) for key, value in values.items()])
        array = DiagnosticArray(status=[status])
        if self.now_ns is None:
            array.header.stamp = self.node.get_clock().now().to_msg()
        else:
            array.header.stamp.sec, array.header.stamp.nanosec = divmod(self.now_ns(),
                                                                        1_000_000_000)
        self.publisher.publish(array)
