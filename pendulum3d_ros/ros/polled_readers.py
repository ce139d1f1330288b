"""Readers no executor dispatches, emptied in batches, and the progress their node reports."""

import time

from pendulum3d_ros.bag.schema import leading_stamp_ns
from pendulum3d_ros.core.exceptions import BagError
from pendulum3d_ros.plumbing.back_pressure import newest_common_ns
from pendulum3d_ros.plumbing.topic_table import PROGRESS_TOPIC
from pendulum3d_ros.ros import qos
from std_msgs.msg import Header


class PolledReaders:
    """
    Mixin of a node whose readers in `self.polled` ({key: subscription}) no executor dispatches.

    The recorder and the run monitor empty them in batches (`take_waiting`): a wake-up per
    batch instead of a callback per message. Set `polled` before Node's __init__, which reads
    `subscriptions`.

    Both are listeners that must see every sample: after each batch they report how far they
    have taken the per-step topics (`report_progress`), which the lockstep plant waits for
    (plumbing.back_pressure). `took(key, data)` notes the newest message of a reader.
    """

    polled: dict
    _per_step = frozenset()
    _newest = None
    _progress_sent = (None, 0.0)     # (ns, monotonic time) of the last progress report
    #: [s] between two reports of unchanged progress: how the plant learns of a new listener.
    PROGRESS_PERIOD = 0.5

    @property
    def subscriptions(self):
        """Return the subscriptions an executor dispatches: not the polled ones."""
        polled = set(self.polled.values())
        return (s for s in super().subscriptions if s not in polled)

    def init_progress(self, per_step_keys) -> None:
        """Report progress on the keys of `polled` that are per-step topics (`PER_STEP`)."""
        self._per_step = frozenset(per_step_keys)
        self._newest = {}
        self._progress_pub = self.create_publisher(Header, PROGRESS_TOPIC, qos.PROGRESS)

    def took(self, key, data: bytes) -> None:
        """Note `data` as the newest message taken from reader `key`."""
        if key in self._per_step:
            self._newest[key] = data

    def report_progress(self) -> None:
        """Publish the newest step held on every per-step topic that has a publisher."""
        if self._newest is None:
            return
        newest = []
        for key in self._per_step:
            subscription = self.polled.get(key)
            if subscription is not None and subscription.get_publisher_count() > 0:
                data = self._newest.get(key)
                newest.append(-1 if data is None else _stamp_or_none(data))
        ns = newest_common_ns(n for n in newest if n is not None)
        now = time.monotonic()
        if ns is None or (ns == self._progress_sent[0]
                          and now - self._progress_sent[1] < self.PROGRESS_PERIOD):
            return
        self._progress_sent = (ns, now)
        msg = Header(frame_id=self.get_fully_qualified_name())
        # -1 ns (sec -1, nanosec 999999999) when nothing was taken yet: before t = 0.
        msg.stamp.sec, msg.stamp.nanosec = divmod(ns, 1_000_000_000)
        self._progress_pub.publish(msg)


def _stamp_or_none(data: bytes):
    try:
        return leading_stamp_ns(data)
    except BagError:
        return None


def take_waiting(subscription):
    """Yield (message, info) of every message waiting in `subscription`'s reader."""
    with subscription.handle:
        while (taken := subscription.handle.take_message(subscription.msg_type,
                                                         subscription.raw)) is not None:
            yield taken
