"""
Per-step bytes: `wire.Template` against rosbags' CDR serializer and rclpy, and template builds.

Times, for an Odometry state (the largest per-step message), writing its bytes from the
numbers and reading the numbers back: `Template.write`/`read`; rosbags' `serialize_cdr` of a
message object built from the numbers (and of one built beforehand, its lower bound) and
`deserialize_cdr` (with and without taking the numbers out); rclpy's `serialize_message`/
`deserialize_message` of a message object. Each is the best of `--repeat` rounds of
`--number` calls. Then the builds of the templates the nodes use, the first in a fresh
process (as a node starts). The bytes of all three are checked equal before timing.

    .venv/bin/python -m benchmarks.speed.wire [--number 20000] [--repeat 5]
"""

import argparse
import subprocess
import sys
import timeit

import numpy as np
from pendulum3d_ros.ros import msg_convert
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.typesys import get_typestore, Stores

BUILDS = {
    'state_template()': 'msg_convert.state_template()',
    'command_template(10)': 'msg_convert.command_template(10)',
    'viz scene_template (MarkerArray)': 'viz.scene_template((0.0, 0.0, 0.5))',
}
_BUILD = """
from nav_msgs.msg import Odometry
from pendulum3d_ros.ros import msg_convert
from pendulum3d_ros.ros.nodes import viz
import time
from trajectory_msgs.msg import MultiDOFJointTrajectory
from visualization_msgs.msg import MarkerArray
for cls in (Odometry, MultiDOFJointTrajectory, MarkerArray):    # as creating a reader does
    cls.__class__.__import_type_support__()
start = time.perf_counter()
{build}
first = time.perf_counter() - start
start = time.perf_counter()
for _ in range(20):
    {rebuild}
print(first, (time.perf_counter() - start) / 20)
"""
_REBUILD = {
    'msg_convert.state_template()': 'msg_convert.state_template.__wrapped__()',
    'msg_convert.command_template(10)': 'msg_convert.command_template.__wrapped__(10)',
    'viz.scene_template((0.0, 0.0, 0.5))': 'viz.scene_template((0.0, 0.0, 0.5))',
}


def _rosbags_state(store, values):
    """Return the rosbags Odometry of the template's values (as msg_convert.state_to_msg)."""
    t = store.types
    sec, nanosec, qw, qx, qy, qz, wx, wy, wz = values
    zero = t['geometry_msgs/msg/Vector3'](x=0.0, y=0.0, z=0.0)
    return t['nav_msgs/msg/Odometry'](
        header=t['std_msgs/msg/Header'](
            stamp=t['builtin_interfaces/msg/Time'](sec=sec, nanosec=nanosec), frame_id='world'),
        child_frame_id='body',
        pose=t['geometry_msgs/msg/PoseWithCovariance'](
            pose=t['geometry_msgs/msg/Pose'](
                position=t['geometry_msgs/msg/Point'](x=0.0, y=0.0, z=0.0),
                orientation=t['geometry_msgs/msg/Quaternion'](x=qx, y=qy, z=qz, w=qw)),
            covariance=np.zeros(36)),
        twist=t['geometry_msgs/msg/TwistWithCovariance'](
            twist=t['geometry_msgs/msg/Twist'](
                linear=zero, angular=t['geometry_msgs/msg/Vector3'](x=wx, y=wy, z=wz)),
            covariance=np.zeros(36)))


def _numbers(msg):
    q, w = msg.pose.pose.orientation, msg.twist.twist.angular
    return (msg.header.stamp.sec, msg.header.stamp.nanosec, q.w, q.x, q.y, q.z, w.x, w.y, w.z)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--number', type=int, default=20000)
    parser.add_argument('--repeat', type=int, default=5)
    args = parser.parse_args(argv)
    store = get_typestore(Stores.ROS2_JAZZY)
    template = msg_convert.state_template()
    ns, p, w = 1_234_567_890_123, (0.1, -0.2, 0.3), (1.0, -2.0, 0.5)
    values = (ns // 10 ** 9, ns % 10 ** 9, *msg_convert.mrp_to_quat(p), *w)
    msg = msg_convert.state_to_msg(ns, p, w)
    theirs = _rosbags_state(store, values)
    data = template.write(values)
    typename = 'nav_msgs/msg/Odometry'
    assert bytes(store.serialize_cdr(theirs, typename)) == data
    assert _numbers(store.deserialize_cdr(data, typename)) == template.read(data) == values
    assert deserialize_message(data, type(msg)) == msg

    cases = {
        'Template.write': lambda: template.write(values),
        'rosbags build + serialize_cdr': lambda: store.serialize_cdr(
            _rosbags_state(store, values), typename),
        'rosbags serialize_cdr (built object)': lambda: store.serialize_cdr(theirs, typename),
        'rclpy serialize_message': lambda: serialize_message(msg),
        'Template.read': lambda: template.read(data),
        'rosbags deserialize_cdr + numbers': lambda: _numbers(
            store.deserialize_cdr(data, typename)),
        'rosbags deserialize_cdr': lambda: store.deserialize_cdr(data, typename),
        'rclpy deserialize_message': lambda: deserialize_message(data, type(msg)),
    }
    times = {name: min(timeit.repeat(call, number=args.number, repeat=args.repeat))
             / args.number for name, call in cases.items()}
    print(f'Odometry, {len(data)} bytes, best of {args.repeat} x {args.number}:')
    for name, seconds in times.items():
        side = times['Template.read' if 'read' in name or 'deserial' in name
                     else 'Template.write']
        print(f'  {name:40s} {seconds * 1e6:7.2f} us  ({seconds / side:5.1f} x the template)')

    print('template builds (first in a fresh process, type support loaded; then a rebuild):')
    for name, build in BUILDS.items():
        code = _BUILD.format(build=build, rebuild=_REBUILD[build])
        first, again = map(float, subprocess.run(
            [sys.executable, '-c', code], check=True, capture_output=True,
            text=True).stdout.split())
        print(f'  {name:40s} first {first * 1e3:7.2f} ms, rebuild {again * 1e3:7.2f} ms')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
