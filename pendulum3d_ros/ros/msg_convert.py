"""
Conversions between ROS messages and the core's plain tuples; stamps as integer ns.

Each per-step topic comes two ways: as a message object (`state_to_msg`, `state_from_msg`, ...) and
as its serialized bytes (`state_bytes`, `state_from_bytes`, ...), which the nodes publish and take
without building message objects (see `cdr_templates.py`). Both give the same bytes and the same
values; the reading side refuses what is not finite or not a rotation. The readings of message
objects are the plumbing's (`plumbing.messages`), which the offline replay of a recording uses too.
"""

import functools
import importlib
from typing import Dict, List, Sequence, Tuple

from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import Transform, Twist, Vector3Stamped, WrenchStamped
from nav_msgs.msg import Odometry
from pendulum3d_ros.bag.schema import split_type_name
from pendulum3d_ros.core.attitude import checked_quat_to_mrp, mrp_to_quat
from pendulum3d_ros.core.error_dynamics import Command
from pendulum3d_ros.core.exceptions import BadMessage, BagError
from pendulum3d_ros.plumbing.cdr import split_ns, stamp_ns
# The readings of message objects, here for the nodes (convert.reason, convert.stamp_to_ns).
from pendulum3d_ros.plumbing.messages import (command_from_msg, finite as _finite,  # noqa: F401
                                              get_field as _get, reason, stamp_to_ns,
                                              state_from_msg, torque_from_msg, vector_from_msg)
from pendulum3d_ros.plumbing.topic_table import BODY_FRAME, WORLD_FRAME
from pendulum3d_ros.ros.cdr_templates import Template
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock as ClockMsg
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint


def ns_to_stamp(ns: int) -> Time:
    sec, nanosec = split_ns(ns)
    return Time(sec=sec, nanosec=nanosec)


def state_to_msg(ns: int, p, w) -> Odometry:
    """Return the plant state as Odometry: orientation of body in world, twist in body."""
    msg = Odometry()
    msg.header.stamp = ns_to_stamp(ns)
    msg.header.frame_id = WORLD_FRAME
    msg.child_frame_id = BODY_FRAME
    q = msg.pose.pose.orientation
    q.w, q.x, q.y, q.z = mrp_to_quat(p)
    a = msg.twist.twist.angular
    a.x, a.y, a.z = w
    return msg


def torque_msg(ns: int, u) -> WrenchStamped:
    msg = WrenchStamped()
    msg.header.stamp = ns_to_stamp(ns)
    msg.header.frame_id = BODY_FRAME
    msg.wrench.torque.x, msg.wrench.torque.y, msg.wrench.torque.z = u
    return msg


def command_to_msg(ns: int, commands: Sequence[Command], dt_ns: int) -> MultiDOFJointTrajectory:
    """
    Return commands for t = ns, ns + dt, ... as a trajectory, a point per step.

    Each point holds the rotation, the body rate and the body acceleration; its
    time_from_start is j dt from the header's stamp.
    """
    msg = MultiDOFJointTrajectory()
    msg.header.stamp = ns_to_stamp(ns)
    msg.header.frame_id = WORLD_FRAME
    msg.joint_names = [BODY_FRAME]
    for j, command in enumerate(commands):
        transform = Transform()
        q = transform.rotation
        q.w, q.x, q.y, q.z = mrp_to_quat(command.p)
        rate, acceleration = Twist(), Twist()
        rate.angular.x, rate.angular.y, rate.angular.z = command.w
        acceleration.angular.x, acceleration.angular.y, acceleration.angular.z = command.w_dot
        sec, nanosec = split_ns(j * dt_ns)
        msg.points.append(MultiDOFJointTrajectoryPoint(
            transforms=[transform], velocities=[rate], accelerations=[acceleration],
            time_from_start=Duration(sec=sec, nanosec=nanosec)))
    return msg


@functools.lru_cache(maxsize=None)
def message_class(type_name: str):
    """Return the installed Python message class of ``pkg/msg/Type`` (BagError if absent)."""
    package, namespace, name = split_type_name(type_name)
    try:
        return getattr(importlib.import_module(f'{package}.{namespace}'), name)
    except (ImportError, AttributeError):
        raise BagError(f'message type {type_name} is not installed') from None


# --- the per-step topics as bytes (see cdr_templates.py) -----------------------------------------

_STAMP = ('header.stamp.sec', 'header.stamp.nanosec')
_XYZ = ('x', 'y', 'z')


def _prototype(msg, **frames):
    for name, value in frames.items():
        obj, _, field = name.rpartition('.')
        setattr(_get(msg, obj) if obj else msg, field, value)
    return msg


# The templates are built on first use, not at import: a process builds only those it uses.

@functools.lru_cache(maxsize=None)
def state_template() -> Template:
    """Return the template of `state_to_msg`: stamp, orientation w x y z, angular rate."""
    return Template(_prototype(Odometry(), **{'header.frame_id': WORLD_FRAME,
                                              'child_frame_id': BODY_FRAME}),
                    _STAMP + tuple(f'pose.pose.orientation.{c}' for c in 'wxyz')
                    + tuple(f'twist.twist.angular.{c}' for c in _XYZ))


@functools.lru_cache(maxsize=None)
def torque_template() -> Template:
    """Return the template of `torque_msg`: stamp, torque."""
    return Template(_prototype(WrenchStamped(), **{'header.frame_id': BODY_FRAME}),
                    _STAMP + tuple(f'wrench.torque.{c}' for c in _XYZ))


@functools.lru_cache(maxsize=None)
def vector_template(frame: str) -> Template:
    """Return the template of a Vector3Stamped in `frame`: stamp, vector."""
    return Template(_prototype(Vector3Stamped(), **{'header.frame_id': frame}),
                    _STAMP + tuple(f'vector.{c}' for c in _XYZ))


@functools.lru_cache(maxsize=None)
def clock_template() -> Template:
    """Return the template of a Clock: its stamp."""
    return Template(ClockMsg(), ('clock.sec', 'clock.nanosec'))


_POINT = ('time_from_start.sec', 'time_from_start.nanosec') + tuple(
    f'transforms[0].rotation.{c}' for c in 'wxyz') + tuple(
    f'velocities[0].angular.{c}' for c in _XYZ) + tuple(
    f'accelerations[0].angular.{c}' for c in _XYZ)


_COMMAND_BY_LENGTH: Dict[int, Template] = {}     # the templates built, by their length


@functools.lru_cache(maxsize=None)
def command_template(points: int) -> Template:
    """
    Return the template of a command of `points` points (built once per process).

    The reader knows a command by its length (`command_from_bytes`), so the reference and the
    controller build theirs (`command_batch`) as they start.
    """
    template = Template(command_to_msg(0, [Command(p=(0.0, 0.0, 0.0))] * points, 0),
                        _STAMP + tuple(f'points[{j}].{field}' for j in range(points)
                                       for field in _POINT))
    _COMMAND_BY_LENGTH[len(template.base)] = template
    return template


def _values(template: Template, data: bytes):
    """Return the template's values of `data`, or (None, message) decoded by rclpy."""
    values = template.read(data)
    return (values, None) if values is not None else (None, _decode(data, template.type))


def _decode(data: bytes, msg_type):
    try:
        return deserialize_message(data, msg_type)
    except Exception as error:       # rclpy's deserializer raises bare RuntimeErrors
        raise BadMessage('undecodable', f'cannot decode {msg_type.__name__}: {error}') from None


def state_bytes(ns: int, p, w) -> bytes:
    """Return the serialized `state_to_msg(ns, p, w)`."""
    return state_template().write((*split_ns(ns), *mrp_to_quat(p), *w))


def state_from_bytes(data: bytes):
    """Return (ns, p, w) of a serialized state; ValueError for a malformed one."""
    values, msg = _values(state_template(), data)
    if msg is not None:
        return state_from_msg(msg)
    sec, nanosec, qw, qx, qy, qz, wx, wy, wz = values
    return (stamp_ns(sec, nanosec), checked_quat_to_mrp((qw, qx, qy, qz), 'state'),
            _finite((wx, wy, wz), 'state angular velocity'))


def clock_bytes(ns: int) -> bytes:
    return clock_template().write(split_ns(ns))


def vector_bytes(ns: int, v, frame: str = BODY_FRAME) -> bytes:
    """Return a serialized Vector3Stamped of v at ns in `frame` (body or world)."""
    return vector_template(frame).write((*split_ns(ns), *v))


def vector_from_bytes(data: bytes):
    """Return (ns, (x, y, z)) of a serialized Vector3Stamped; ValueError if not finite."""
    values = vector_template(WORLD_FRAME).read(data)
    if values is None:
        values, msg = _values(vector_template(BODY_FRAME), data)
        if msg is not None:
            return vector_from_msg(msg)
    return stamp_ns(values[0], values[1]), _finite(values[2:], 'vector')


def torque_bytes(ns: int, u) -> bytes:
    """Return the serialized `torque_msg(ns, u)`."""
    return torque_template().write((*split_ns(ns), *u))


def torque_from_bytes(data: bytes):
    """Return (ns, u) of a serialized torque; ValueError for a non-finite one."""
    values, msg = _values(torque_template(), data)
    if msg is not None:
        return torque_from_msg(msg)
    return stamp_ns(values[0], values[1]), _finite(values[2:], 'torque')


def command_bytes(ns: int, commands: Sequence[Command], dt_ns: int) -> bytes:
    """Return the serialized `command_to_msg(ns, commands, dt_ns)`."""
    values = [*split_ns(ns)]
    for j, command in enumerate(commands):
        values += (*split_ns(j * dt_ns), *mrp_to_quat(command.p), *command.w,
                   *command.w_dot)
    return command_template(len(commands)).write(values)


def command_from_bytes(data: bytes) -> List[Tuple[int, Command]]:
    """Return [(ns, Command)] of a serialized command; ValueError for a malformed one."""
    template = _COMMAND_BY_LENGTH.get(len(data))
    if template is None:                 # a number of points this process has no template of
        return command_from_msg(_decode(data, MultiDOFJointTrajectory))
    values, msg = _values(template, data)
    if msg is not None:
        return command_from_msg(msg)
    start = stamp_ns(values[0], values[1])
    commands = []
    for j in range(2, len(values), len(_POINT)):
        point = values[j:j + len(_POINT)]
        commands.append((start + stamp_ns(point[0], point[1]), Command(
            p=checked_quat_to_mrp(point[2:6], 'command'),
            w=_finite(point[6:9], 'command rate'),
            w_dot=_finite(point[9:12], 'command acceleration'))))
    return commands
