"""
The run monitor: the launcher's in-process node that summarizes a run from what travels.

It joins x1, s and the torque by stamp into the streaming run summary (constant memory,
however long the run), follows the newest torque stamp for the progress line and the law names
on `active_controller`. With `keep_samples` it also keeps every sample of the `WATCHED` topics
keyed by stamp, which the tests and the benchmark compare with the offline simulator.

The per-step topics are not dispatched message by message: the launcher calls `take`, which
empties their readers in one go (as the recorder does), between its turns of the executor.
"""

from typing import Dict, List

from pendulum3d_ros.core.summary import RunSummary, StampJoin
from pendulum3d_ros.ros import convert, qos, topics
from pendulum3d_ros.ros.node_main import take_waiting
from rclpy.node import Node
from rclpy.parameter import Parameter

# What keep_samples keeps; x1, s and torque are always read (the summary needs them).
WATCHED = ('state', 'torque', 'x1', 's', 'attitude_mrp', 'disturbance', 'applied_torque')
_SUMMARIZED = {'x1': 'x1', 's': 's', 'torque': 'u'}


class Monitor(Node):
    """Summarizes x1, s and the torque as they come; optionally keeps every sample."""

    def __init__(self, context, summary: RunSummary, keep_samples: bool = False):
        self.summary = summary
        self.join = StampJoin(summary)
        self.keep_samples = keep_samples
        self.samples: Dict[str, Dict[int, tuple]] = {name: {} for name in WATCHED}
        self.active: List[str] = []
        self.latest_ns = -1
        self.torque_wall = [None, None]     # when the first and the latest torque came [s]
        self.bad_messages = 0
        self._polled = {}                    # before Node's: `subscriptions` reads it
        super().__init__('monitor', context=context,
                         parameter_overrides=[Parameter('use_sim_time', value=False)])
        for name in WATCHED if keep_samples else tuple(_SUMMARIZED):
            self._polled[name] = topics.create_subscription(
                self, name, lambda msg, info, name=name: self.on_message(
                    name, msg, info['received_timestamp']), qos.LISTENER, raw=True)
        topics.create_subscription(self, 'active_controller',
                                   lambda msg: self.active.append(msg.data))

    @property
    def subscriptions(self):
        """Return the subscriptions an executor dispatches: not the polled ones (`take`)."""
        polled = set(self._polled.values())
        return (s for s in super().subscriptions if s not in polled)

    def take(self) -> int:
        """Take every message waiting in the per-step readers; return how many."""
        count = 0
        for subscription in self._polled.values():
            for msg, info in take_waiting(subscription):
                subscription.callback(msg, info)
                count += 1
        return count

    def on_message(self, name: str, msg, received_ns: int) -> None:
        try:
            if name == 'state':
                ns, p, w = convert.state_from_bytes(msg)
                value = (p, w)
            elif name == 'torque':
                ns, value = convert.torque_from_bytes(msg)
                self.latest_ns = max(self.latest_ns, ns)
                now = received_ns * 1e-9
                self.torque_wall = [self.torque_wall[0] or now, now]
            else:
                ns, value = convert.vector_from_bytes(msg)
        except ValueError:                   # the nodes refuse it too; the run goes on
            self.bad_messages += 1
            return
        part = _SUMMARIZED.get(name)
        if part is not None:
            self.join.add(part, ns, value)
        if self.keep_samples:
            self.samples[name][ns] = value
