"""
QoS of every topic of the set, chosen in one place.

Lockstep needs every state and every torque delivered, so the loop topics are reliable with a
deep queue; the attitude command is also transient_local, so a controller that matches late
still gets the commands published before it arrived; the active law's name is latched.
"""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

#: Samples a writer of the set keeps for a reader that has not received them. Lockstep waits
#: for its listeners before it is `flow` window (500 steps) ahead, well inside this; in real
#: time, where the loop never waits, it is what lets a listener starved for about three
#: seconds at 1 kHz catch up (the profile's 0.1 s heartbeat tells it what it missed). The
#: memory it costs is measured by benchmarks/recorder_memory.py.
HISTORY = 3000

# state, torque: one round trip per lockstep step; nothing may be dropped.
LOOP = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=HISTORY,
                  reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)


def newest(depth: int) -> QoSProfile:
    """
    Return the controller's reader of the state: the newest `depth` only.

    In real time a controller that fell behind should answer the newest state instead of
    working through a backlog (a queue of 100 kept its torques ~40 steps late): depth 1. In
    lockstep at most one state is outstanding, but a stray message on the topic must not
    displace it: the loop's depth (the controller's `state_queue_depth` parameter).
    """
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


# command: published ahead by the reference; late joiners get the last hundred.
COMMAND = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)

# Plots (attitude_mrp, command_mrp, x1, x2, s, error_norm, disturbance): reliable, so a
# recording holds every sample.
DIAGNOSTICS = LOOP

# A listener that must see every sample of the topics above (the launcher's monitor; the
# recorder has its own, the same): keep all. A reliable keep-last reader that falls more than
# `depth` samples behind loses the oldest from its queue, and the writer does not wait for it:
# a monitor taking 0.5 ms per message (three times the step) left the loop's rate as it was
# and lost over half the samples with keep last 100, none of those it had time to take with
# keep all. Writers stay keep-last: in lockstep the loop waits for its listeners' progress
# (core.flow), so a stuck listener holds it back only while it is on the graph.
LISTENER = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)

# _progress: each listener's report of how far it has taken the loop's topics (core.flow).
PROGRESS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)

# active_controller: latched, the newest value for anyone who joins later.
LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)

# /clock: reliable towards our own subscribers; rclpy's time source subscribes best effort,
# which matches a reliable publisher.
CLOCK = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                   reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)

# The QoS names of the topic table (pendulum3d_ros.core.topics).
PROFILES = {'loop': LOOP, 'command': COMMAND, 'diagnostics': DIAGNOSTICS, 'latched': LATCHED,
            'clock': CLOCK}

# The viz node's readers of state, command and torque: the newest only, best effort, so a slow
# viewer owes the loop's writers no acknowledgements and gets no resends.
VIEWER = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                    reliability=ReliabilityPolicy.BEST_EFFORT,
                    durability=DurabilityPolicy.VOLATILE)
