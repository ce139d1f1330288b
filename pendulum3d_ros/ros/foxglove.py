"""
The set's topics, live in Foxglove: a WebSocket server (foxglove-sdk) on 127.0.0.1.

`FoxgloveBridge` is a node of the launcher's process (`pendulum3d run --foxglove`): one raw
subscription per topic of the table, each message forwarded as it came, CDR bytes untouched,
on a channel whose schema is the one the recorder writes (`bag.schema_for`: ``ros2msg``, the
type name as ``pkg/msg/Type``). Log times are sim time (the message's leading stamp, else the
newest /clock), and /clock is broadcast as the server's time (capability ``time``), so the
app's clock runs with the simulation. Foxglove app: Open connection → Foxglove WebSocket →
the printed ``ws://127.0.0.1:PORT``.
"""

import foxglove
from foxglove.websocket import Capability
from pendulum3d_ros.bag.schema import has_leading_stamp, leading_stamp_ns, schema_for
from pendulum3d_ros.core.exceptions import Pendulum3dError
from pendulum3d_ros.core.topics import TOPICS
from pendulum3d_ros.ros import topics
from rclpy.node import Node
from rclpy.parameter import Parameter

HOST = '127.0.0.1'


class FoxgloveBridge(Node):
    """Forwards every topic of the table to a Foxglove WebSocket server on `HOST`."""

    def __init__(self, context, port: int):
        super().__init__('foxglove_bridge', context=context,
                         parameter_overrides=[Parameter('use_sim_time', value=False)])
        try:
            self.server = foxglove.start_server(name='pendulum3d', host=HOST, port=port,
                                                capabilities=[Capability.Time],
                                                supported_encodings=['cdr'])
        except RuntimeError as error:
            raise Pendulum3dError(f'cannot serve Foxglove on {HOST}:{port}: {error}') from None
        self.url = f'ws://{HOST}:{self.server.port}'
        self.now_ns = 0
        for entry in TOPICS:
            encoding, text = schema_for(entry.type_name)
            channel = foxglove.Channel(
                self.resolve_topic_name(entry.name), message_encoding='cdr',
                schema=foxglove.Schema(name=entry.type_name, encoding=encoding,
                                       data=text.encode()))
            stamped = has_leading_stamp(entry.type_name)
            topics.create_subscription(
                self, entry.name, lambda data, c=channel, s=stamped, n=entry.name:
                self.forward(c, data, s, n == '/clock'), raw=True)

    def forward(self, channel, data: bytes, stamped: bool, clock: bool) -> None:
        if stamped:
            ns = leading_stamp_ns(data)
            if clock:
                self.now_ns = ns
                self.server.broadcast_time(ns)
        else:
            ns = self.now_ns
        channel.log(data, log_time=ns)

    def close(self) -> None:
        self.server.stop()
