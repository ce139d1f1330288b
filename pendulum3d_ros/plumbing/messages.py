"""
The set's messages read as the core's plain tuples, from any object with ROS message fields.

One reading for every path: the nodes hand in rclpy's message classes (`ros.msg_convert`), the
offline replay of a recording the objects mcap_ros2 decodes from the bag's schemas (the same
field names, no rclpy). What is not finite, not a rotation or in another frame is refused with
a `BadMessage` that names it. Stamps are integer ns.
"""

from __future__ import annotations

import math
from typing import Any, List, Tuple

from pendulum3d_ros.core.attitude import checked_quat_to_mrp
from pendulum3d_ros.core.error_dynamics import Command
from pendulum3d_ros.core.exceptions import BadMessage
from pendulum3d_ros.core.vec3 import Vec
from pendulum3d_ros.plumbing.cdr import stamp_ns
from pendulum3d_ros.plumbing.topic_table import BODY_FRAME, WORLD_FRAME


def stamp_to_ns(stamp: Any) -> int:
    """Return a builtin_interfaces/Time (sec, nanosec) as integer ns."""
    return stamp_ns(int(stamp.sec), int(stamp.nanosec))


def reason(error: ValueError) -> str:
    """Return the short name a node counts a refused message under."""
    return getattr(error, 'reason', 'malformed')


def get_field(msg: Any, path: str) -> Any:
    """Return the field of `msg` at the dotted `path` (``header.frame_id``)."""
    for step in path.split('.'):
        msg = getattr(msg, step)
    return msg


def check_frame(msg: Any, expected: str, what: str, field: str = 'header.frame_id') -> None:
    """Refuse a message whose frame id is not the one the topic table gives."""
    frame = get_field(msg, field)
    if frame != expected:
        raise BadMessage('wrong frame', f'{what} {field} is {frame!r}, expected {expected!r}')


def finite(v: Any, what: str) -> Any:
    """Return `v` if every component is finite; BadMessage naming `what` otherwise."""
    if not all(math.isfinite(x) for x in v):
        raise BadMessage('not finite', f'{what} is not finite: {tuple(v)}')
    return v


def mrp_of(q: Any, what: str) -> Vec:
    """Return the MRP of a Quaternion message; BadMessage if it is not a rotation."""
    return checked_quat_to_mrp((q.w, q.x, q.y, q.z), what)


def state_from_msg(msg: Any) -> Tuple[int, Vec, Vec]:
    """Return (ns, p, w) from an Odometry state; ValueError for a malformed one."""
    check_frame(msg, WORLD_FRAME, 'state')
    check_frame(msg, BODY_FRAME, 'state', 'child_frame_id')
    a = msg.twist.twist.angular
    return (stamp_to_ns(msg.header.stamp), mrp_of(msg.pose.pose.orientation, 'state'),
            finite((a.x, a.y, a.z), 'state angular velocity'))


def vector_from_msg(msg: Any) -> Tuple[int, Vec]:
    """Return (ns, (x, y, z)) of a Vector3Stamped; ValueError if not finite or in another frame."""
    if msg.header.frame_id not in (BODY_FRAME, WORLD_FRAME):
        check_frame(msg, BODY_FRAME, 'vector')
    v = msg.vector
    return stamp_to_ns(msg.header.stamp), finite((v.x, v.y, v.z), 'vector')


def torque_from_msg(msg: Any) -> Tuple[int, Vec]:
    """Return (ns, u) of a WrenchStamped; ValueError for a non-finite torque or another frame."""
    check_frame(msg, BODY_FRAME, 'torque')
    t = msg.wrench.torque
    return stamp_to_ns(msg.header.stamp), finite((t.x, t.y, t.z), 'torque')


def command_from_msg(msg: Any) -> List[Tuple[int, Command]]:
    """Return [(ns, Command)] of each point of a trajectory; ValueError for a malformed one."""
    check_frame(msg, WORLD_FRAME, 'command')
    if not msg.points:
        raise BadMessage('malformed', 'command holds no point')
    start = stamp_to_ns(msg.header.stamp)
    commands = []
    for point in msg.points:
        if not point.transforms or not point.velocities or not point.accelerations:
            raise BadMessage('malformed', 'a command point must carry a transform, a velocity '
                             'and an acceleration')
        w, w_dot = point.velocities[0].angular, point.accelerations[0].angular
        commands.append((start + stamp_to_ns(point.time_from_start), Command(
            p=mrp_of(point.transforms[0].rotation, 'command'),
            w=finite((w.x, w.y, w.z), 'command rate'),
            w_dot=finite((w_dot.x, w_dot.y, w_dot.z), 'command acceleration'))))
    return commands
