"""
The set's topics, live in Foxglove: a WebSocket server (foxglove-sdk) on 127.0.0.1.

`FoxgloveBridge` is a node of the launcher's process (`pendulum3d run --foxglove`): one raw
reader per topic of the table, each message forwarded with its CDR bytes untouched, on a
channel whose schema is the one the recorder writes (`bag.schema_for`: ``ros2msg``, the type
name as ``pkg/msg/Type``). Log times are sim time (the message's leading stamp, else the newest
/clock), and /clock is broadcast as the server's time (capability ``time``), so the app's clock
runs with the simulation. Foxglove app: Open connection → Foxglove WebSocket → the printed
``ws://127.0.0.1:PORT``.

The readers are emptied in batches (`take`, between the launcher's turns, as the run monitor's
are), /clock last so that the server's time never runs ahead of what it has sent; a callback
per message would forward one message per turn of the launcher, too few to keep up with the
loop under load. After each batch the bridge reports its progress on the per-step topics like
the recorder: a lockstep plant holds the loop within `listener_window` steps of what the live
view has been sent (the steps of `node_set.LIVE_WINDOW_S` of sim time).

`subscribed()` says whether a client has subscribed to a channel yet (the SDK's
`ServerListener.on_subscribe`): `pendulum3d run --wait-for-viewer` starts the set only then,
so a viewer who connects first sees the whole run, the swing-up included.
"""

import threading

import foxglove
from foxglove.websocket import Capability, ServerListener
from pendulum3d_ros.bag.schema import has_leading_stamp, leading_stamp_ns, schema_for
from pendulum3d_ros.core.exceptions import Pendulum3dError
from pendulum3d_ros.plumbing.topic_table import PER_STEP, TOPICS
from pendulum3d_ros.ros import qos, topics
from pendulum3d_ros.ros.polled_readers import PolledReaders, take_waiting
from rclpy.node import Node
from rclpy.parameter import Parameter

HOST = '127.0.0.1'


class _FirstSubscription(ServerListener):
    """Sets `event` when a client first subscribes to a channel (the SDK's own thread)."""

    def __init__(self):
        self.event = threading.Event()

    def on_subscribe(self, client, channel) -> None:
        self.event.set()


class FoxgloveBridge(PolledReaders, Node):
    """Forwards every topic of the table to a Foxglove WebSocket server on `HOST`."""

    def __init__(self, context, port: int):
        self.polled = {}                     # topic name -> reader, /clock last (PolledReaders)
        self.routes = {}                     # topic name -> (channel, stamped, clock)
        self.listener = _FirstSubscription()     # `subscribed`: a viewer is watching
        super().__init__('foxglove_bridge', context=context,
                         parameter_overrides=[Parameter('use_sim_time', value=False)])
        try:
            self.server = foxglove.start_server(name='pendulum3d', host=HOST, port=port,
                                                capabilities=[Capability.Time],
                                                server_listener=self.listener,
                                                supported_encodings=['cdr'])
        except RuntimeError as error:
            raise Pendulum3dError(f'cannot serve Foxglove on {HOST}:{port}: {error}') from None
        self.url = f'ws://{HOST}:{self.server.port}'
        self.now_ns = 0
        for entry in sorted(TOPICS, key=lambda t: t.name == '/clock'):
            encoding, text = schema_for(entry.type_name)
            channel = foxglove.Channel(
                self.resolve_topic_name(entry.name), message_encoding='cdr',
                schema=foxglove.Schema(name=entry.type_name, encoding=encoding,
                                       data=text.encode()))
            self.routes[entry.name] = (channel, has_leading_stamp(entry.type_name),
                                       entry.name == '/clock')
            # A listener's readers of the per-step topics keep all, as the monitor's do.
            self.polled[entry.name] = topics.create_subscription(
                self, entry.name, lambda data: None,
                qos.LISTENER if entry.name in PER_STEP else None, raw=True)
        self.init_progress(PER_STEP)

    def subscribed(self) -> bool:
        """Return True once a WebSocket client has subscribed to a channel."""
        return self.listener.event.is_set()

    def take(self) -> None:
        """Forward every message waiting in the readers; report the progress."""
        for name, reader in self.polled.items():
            data = None
            channel, stamped, clock = self.routes[name]
            for data, _ in take_waiting(reader):
                self.forward(channel, data, stamped, clock)
            if data is not None:
                self.took(name, data)
        self.report_progress()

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
