"""
The run monitor: the launcher's in-process node that summarizes a run from what travels.

It joins x1, s and the torque by stamp into the streaming run summary (constant memory,
however long the run), follows the newest torque stamp for the progress line and the law names
on `active_controller`. With `keep_samples` it also keeps every sample of the `WATCHED` topics
keyed by stamp, which the tests and the benchmark compare with the offline simulator.

The per-step topics are not dispatched message by message: the launcher calls `take`, which
empties their readers in one go (as the recorder does), between its turns of the executor, and
reports how far it has taken them (the lockstep plant waits for it: core.flow).
"""

from typing import Dict, List

from pendulum3d_ros.core.summary import RunSummary, StampJoin
from pendulum3d_ros.core.topics import PER_STEP
from pendulum3d_ros.ros import convert, qos, topics
from pendulum3d_ros.ros.node_main import PolledReaders, take_waiting
from rclpy.node import Node
from rclpy.parameter import Parameter

# What keep_samples keeps; x1, s and torque are always read (the summary needs them).
WATCHED = ('state', 'torque', 'x1', 's', 'attitude_mrp', 'disturbance', 'applied_torque')
_SUMMARIZED = {'x1': 'x1', 's': 's', 'torque': 'u'}


class Monitor(PolledReaders, Node):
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
        self.polled = {}                     # the per-step readers (PolledReaders)
        super().__init__('monitor', context=context,
                         parameter_overrides=[Parameter('use_sim_time', value=False)])
        for name in WATCHED if keep_samples else tuple(_SUMMARIZED):
            self.polled[name] = topics.create_subscription(
                self, name, lambda msg, info, name=name: self.on_message(
                    name, msg, info['received_timestamp']), qos.LISTENER, raw=True)
        self.init_progress(PER_STEP)
        topics.create_subscription(self, 'active_controller',
                                   lambda msg: self.active.append(msg.data))

    def take(self) -> None:
        """Take every message waiting in the per-step readers."""
        for name, subscription in self.polled.items():
            msg = None
            for msg, info in take_waiting(subscription):
                subscription.callback(msg, info)
            if msg is not None:
                self.took(name, msg)
        self.report_progress()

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
