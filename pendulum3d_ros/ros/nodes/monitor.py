"""
The run monitor: the launcher's in-process node that follows a run without reading its loop.

The run summary is the controller's (`core.summary.AnswerSummary`, kept by the node that has
x1, s and u of every step): the monitor holds the newest one the controller sent on the hidden
latched `_run_summary` (every plot_period steps), whose newest stamp is the progress line's;
the complete one comes in the controller's final report. It also follows the law names on
`active_controller`. So it reads no per-step topic: each reader of one is a delivery the
loop's writers make every step (doc/decisions/0021).

With `keep_samples` (the tests and the benchmark, which compare every sample with the offline
simulator) it also keeps every sample of the `WATCHED` topics keyed by stamp. Those readers
are not dispatched message by message: the launcher calls `take`, which empties them in one
go (as the recorder does), between its turns of the executor, and reports how far it has
taken them (the lockstep plant then waits for it as for a recorder: plumbing.back_pressure).
"""

from typing import Dict, List, Optional

from pendulum3d_ros.core import jsonfile
from pendulum3d_ros.core.run_report import AnswerReport
from pendulum3d_ros.plumbing.topic_table import PER_STEP, SUMMARY_TOPIC
from pendulum3d_ros.ros import msg_convert, qos, topics
from pendulum3d_ros.ros.polled_readers import PolledReaders, take_waiting
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import String

# What keep_samples keeps.
WATCHED = ('state', 'torque', 'x1', 's', 'attitude_mrp', 'disturbance', 'applied_torque')


class Monitor(PolledReaders, Node):
    """Holds the controller's newest run summary and the laws; optionally every sample."""

    def __init__(self, context, keep_samples: bool = False):
        self.keep_samples = keep_samples
        self.samples: Dict[str, Dict[int, tuple]] = {name: {} for name in WATCHED}
        self.active: List[str] = []
        self.answered: Optional[AnswerReport] = None    # the controller's newest
        self.bad_messages = 0
        self.polled = {}                         # the per-step readers (PolledReaders)
        super().__init__('monitor', context=context,
                         parameter_overrides=[Parameter('use_sim_time', value=False)])
        if keep_samples:
            for name in WATCHED:
                self.polled[name] = topics.create_subscription(
                    self, name, lambda msg, info, name=name: self.on_message(name, msg),
                    qos.LISTENER, raw=True)
            self.init_progress(PER_STEP)
        self.create_subscription(String, SUMMARY_TOPIC, self.on_summary, qos.LATCHED)
        topics.create_subscription(self, 'active_controller',
                                   lambda msg: self.active.append(msg.data))

    @property
    def latest_ns(self) -> int:
        """Return the stamp of the newest step the controller has summarized (-1: none)."""
        return -1 if self.answered is None else self.answered.newest_ns

    def on_summary(self, msg) -> None:
        try:
            report = jsonfile.record_of(AnswerReport, jsonfile.loads(msg.data), SUMMARY_TOPIC)
        except ValueError:          # not the controller's: the run goes on
            self.bad_messages += 1
            return
        if report.newest_ns > self.latest_ns:
            self.answered = report

    def take(self) -> None:
        """Take every message waiting in the per-step readers (keep_samples)."""
        for name, subscription in self.polled.items():
            msg = None
            for msg, info in take_waiting(subscription):
                subscription.callback(msg, info)
            if msg is not None:
                self.took(name, msg)
        self.report_progress()

    def on_message(self, name: str, msg) -> None:
        try:
            if name == 'state':
                ns, p, w = msg_convert.state_from_bytes(msg)
                value = (p, w)
            elif name == 'torque':
                ns, value = msg_convert.torque_from_bytes(msg)
            else:
                ns, value = msg_convert.vector_from_bytes(msg)
        except ValueError:                   # the nodes refuse it too; the run goes on
            self.bad_messages += 1
            return
        self.samples[name][ns] = value
