"""The topic table of `pendulum3d_ros.plumbing.topic_table`, with message classes and QoS."""

from pendulum3d_ros.plumbing.topic_table import topic
from pendulum3d_ros.ros import qos
from pendulum3d_ros.ros.msg_convert import message_class


def message_type(name: str):
    """Return the message class of topic `name`."""
    return message_class(topic(name).type_name)


def create_publisher(node, name: str):
    """Create `node`'s publisher of topic `name` with the table's type and QoS."""
    entry = topic(name)
    return node.create_publisher(message_class(entry.type_name), entry.name,
                                 qos.PROFILES[entry.qos])


def create_subscription(node, name: str, callback, profile=None, raw: bool = False):
    """Subscribe `node` to topic `name` (the table's QoS unless `profile` is given)."""
    entry = topic(name)
    return node.create_subscription(message_class(entry.type_name), entry.name,
                                    quiet_at_shutdown(node, callback),
                                    profile or qos.PROFILES[entry.qos], raw=raw)


def quiet_at_shutdown(node, callback):
    """
    Return a subscription's or a timer's `callback`, ending quietly when a shutdown cuts it short.

    A signal shuts the context down at any instant, a callback's publish then raises; the
    executor would log that as a FATAL error with a traceback (and fail to send the log to
    /rosout), though the node is only stopping. The spin ends right after, as for any stop.
    """
    context = node.context

    def call(*args):
        try:
            callback(*args)
        except RuntimeError:
            if context.ok():
                raise
    return call
