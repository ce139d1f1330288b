"""
QoS of every topic of the set, chosen in one place.

Lockstep needs every state and every torque delivered, so the loop topics are reliable with a
deep queue; the attitude command is also transient_local, so a controller that matches late
still gets the commands published before it arrived; the active law's name is latched. And
what a recorder subscribes with to the publishers it finds (rosbag2's rules).
"""

from pendulum3d_ros.bag import qos_profile_dict
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

#: Samples a writer of the set keeps for a reader that has not received them. Lockstep waits
#: for its listeners before it is `flow` window (500 steps) ahead, well inside this; in real
#: time, where the loop never waits, it is what lets a listener starved for about three
#: seconds at 1 kHz catch up (the profile's 0.1 s heartbeat tells it what it missed). The
#: memory it costs is measured by benchmarks/memory/recorder.py.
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
# `depth` samples behind loses the oldest from its queue, and the writer does not wait for it;
# keep all loses none of those the reader has time to take (doc/decisions/0022). Writers
# stay keep-last: in lockstep the loop waits for its listeners' progress
# (plumbing.back_pressure), so a stuck listener holds it back only while it is on the graph.
LISTENER = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)

# _progress: each listener's report of how far it has taken the loop's topics
# (plumbing.back_pressure).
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

# viz/markers, viz/body: reliable and transient local with the loop's depth, so that a reader
# that matches late (a recorder, a live view) still gets the first frame, drawn before the loop
# starts, and every frame a lockstep recording needs.
VIEW = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=HISTORY,
                  reliability=ReliabilityPolicy.RELIABLE,
                  durability=DurabilityPolicy.TRANSIENT_LOCAL)

# The QoS names of the topic table (pendulum3d_ros.plumbing.topic_table).
PROFILES = {'loop': LOOP, 'command': COMMAND, 'diagnostics': DIAGNOSTICS, 'latched': LATCHED,
            'clock': CLOCK, 'view': VIEW}

# The viz node's readers of state, command and torque: the newest only, best effort, so a slow
# viewer owes the loop's writers no acknowledgements and gets no resends.
VIEWER = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                    reliability=ReliabilityPolicy.BEST_EFFORT,
                    durability=DurabilityPolicy.VOLATILE)


# What a recorder subscribes with, by rosbag2's rules, and how it writes what was offered.


def policy_name(policy) -> str:
    """Return an rclpy QoS policy as rosbag2 writes it (the lower-case rmw name)."""
    name = getattr(policy, 'name', None)
    return name.lower() if name else 'unknown'


def offered_qos_dict(profile: QoSProfile) -> dict:
    """Return a publisher's offered QoS profile in rosbag2's metadata version 9 form."""
    return qos_profile_dict(
        history=policy_name(profile.history), depth=profile.depth,
        reliability=policy_name(profile.reliability),
        durability=policy_name(profile.durability),
        deadline_ns=profile.deadline.nanoseconds, lifespan_ns=profile.lifespan.nanoseconds,
        liveliness=policy_name(profile.liveliness),
        liveliness_lease_duration_ns=profile.liveliness_lease_duration.nanoseconds,
        avoid_ros_namespace_conventions=profile.avoid_ros_namespace_conventions)


def subscription_qos(offered, depth: int) -> QoSProfile:
    """
    Return the QoS to subscribe with to publishers offering ``offered`` (QoSProfiles).

    As rosbag2's ``Rosbag2QoS::adapt_request_to_offers``: reliable only if all publishers
    are, transient local only if all publishers are, so that every publisher matches. History:
    keep all when ``depth`` is 0, else keep last ``depth``.
    """
    offered = list(offered)
    reliable = bool(offered) and all(
        p.reliability == ReliabilityPolicy.RELIABLE for p in offered)
    transient_local = bool(offered) and all(
        p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in offered)
    return QoSProfile(
        history=HistoryPolicy.KEEP_ALL if depth == 0 else HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if transient_local
                    else DurabilityPolicy.VOLATILE))
