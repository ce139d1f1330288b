"""
The node set's topics in one table: name, message type, QoS, frame, rate, publisher.

The nodes create their publishers and subscriptions from it (`pendulum3d_ros.ros.topics`
turns the type names into message classes and the QoS names into profiles), the launcher
waits for the recorder on the topics it lists, the figures look their series up in it, and the
README's topic table is checked against it. Names are relative (a namespace or a remap moves
the whole set) except /clock and /diagnostics. Stamps are sim time t_k = k dt.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Dict, Tuple

VECTOR3_STAMPED = 'geometry_msgs/msg/Vector3Stamped'
PLOT_RATE = 'every plot_period steps'      # the plot-only topics
VIZ_RATE = 'rate Hz of sim time (50)'     # the viz node's
WORLD_FRAME = 'world'      # inertial frame S_n, n3 up
BODY_FRAME = 'body'        # body frame S_b


@dataclass(frozen=True)
class Topic:
    """One topic of the set."""

    name: str
    type_name: str      # pkg/msg/Type
    qos: str            # a profile name of pendulum3d_ros.ros.qos.PROFILES
    frame: str
    rate: str
    publisher: str
    what: str


TOPICS: Tuple[Topic, ...] = (
    Topic('/clock', 'rosgraph_msgs/msg/Clock', 'clock', '–', 'every clock_period steps',
          'plant', 'sim time t_k'),
    Topic('state', 'nav_msgs/msg/Odometry', 'loop', 'world → body', 'per step', 'plant',
          'orientation of body in world, twist.angular = body rate ω'),
    Topic('attitude_mrp', VECTOR3_STAMPED, 'diagnostics', 'world', PLOT_RATE, 'plant',
          'MRP p'),
    Topic('disturbance', VECTOR3_STAMPED, 'diagnostics', 'body', PLOT_RATE, 'plant',
          'd_b [N m]'),
    Topic('applied_torque', VECTOR3_STAMPED, 'diagnostics', 'body', PLOT_RATE, 'plant',
          'u_b held over [t_k, t_k + dt], zero when missing [N m]'),
    Topic('command', 'trajectory_msgs/msg/MultiDOFJointTrajectory', 'command', 'world',
          'every command_batch steps, ahead', 'reference',
          'a point per step, a step apart: rotation, ω_c, ω̇_c'),
    Topic('command_mrp', VECTOR3_STAMPED, 'diagnostics', 'world', PLOT_RATE, 'reference',
          'commanded MRP'),
    Topic('torque', 'geometry_msgs/msg/WrenchStamped', 'loop', 'body', 'per step',
          'controller', 'wrench.torque = u_b [N m]'),
    Topic('x1', VECTOR3_STAMPED, 'diagnostics', 'body', 'per step', 'controller',
          'attitude error x1 (MRP)'),
    Topic('x2', VECTOR3_STAMPED, 'diagnostics', 'body', PLOT_RATE, 'controller',
          'x2 = ẋ1'),
    Topic('s', VECTOR3_STAMPED, 'diagnostics', 'body', 'per step', 'controller',
          'sliding variable s'),
    Topic('error_norm', VECTOR3_STAMPED, 'diagnostics', 'body', PLOT_RATE, 'controller',
          'x = ‖x1‖, y = ‖x2‖, z = ‖s‖'),
    Topic('active_controller', 'std_msgs/msg/String', 'latched', '–', 'on change',
          'controller', 'the law in use, latched'),
    Topic('viz/markers', 'visualization_msgs/msg/MarkerArray', 'view', 'world',
          VIZ_RATE, 'viz', 'pivot, rod, body, axes, command ghost, torque, gravity'),
    Topic('viz/body', 'geometry_msgs/msg/TransformStamped', 'view', 'world → body',
          VIZ_RATE, 'viz', 'the attitude as a transform, for a 3D view following the body'),
    Topic('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray', 'diagnostics', '–',
          '1 Hz of wall time', 'plant, controller, recorder, viz',
          'loop health, a status per node: OK / WARN / ERROR and its counts'),
)

BY_NAME: Dict[str, Topic] = {t.name: t for t in TOPICS}

#: The topics with a sample every step: what a listener must take all of (plumbing.back_pressure).
PER_STEP: Tuple[str, ...] = tuple(t.name for t in TOPICS if t.rate == 'per step')
#: Hidden (not recorded by default, not in the table): each listener's progress, a
#: std_msgs/Header whose stamp is the newest step it holds and frame_id its node's name.
PROGRESS_TOPIC = '_progress'
#: Hidden too: the controller's run summary of its answers (`core.summary.RunSummary`), a
#: latched std_msgs/String of JSON sent every plot_period steps; the final one is in its report.
SUMMARY_TOPIC = '_run_summary'


def topic(name: str) -> Topic:
    """Return the topic named `name` (KeyError naming the known ones otherwise)."""
    try:
        return BY_NAME[name]
    except KeyError:
        raise KeyError(f'no topic {name!r} in the table; known: {", ".join(BY_NAME)}') from None


def published_by(node: str) -> Tuple[Topic, ...]:
    """Return the topics `node` publishes."""
    return tuple(t for t in TOPICS if t.publisher == node)


def markdown_table() -> str:
    """Return the README's topic table."""
    lines = ['| topic | type | frame | rate | publisher |', '|---|---|---|---|---|']
    for t in TOPICS:
        package, _, name = t.type_name.split('/')
        lines.append(f'| `{t.name}` | {package}/{name} ({t.what}) | {t.frame} | {t.rate} | '
                     f'{t.publisher} |')
    return '\n'.join(lines)
