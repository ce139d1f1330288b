"""
The `viz` node: the pendulum as markers and a transform, for Foxglove's (or RViz's) 3D view.

From the attitude, the command and the torque the plant applied (attitude_mrp, command_mrp,
applied_torque: the plot rate) it publishes, `rate` times per second of sim time (stamps
crossing a multiple of 1/rate), `viz/markers` (visualization_msgs/MarkerArray in `world`: the
pivot, the rod to the centre of mass r_cm, the body and its axes, a translucent ghost of the
commanded attitude, the torque as an arrow at the centre of mass, gravity pointing down) and
`viz/body` (geometry_msgs/TransformStamped world → body). A TransformStamped topic rather than /tf:
Foxglove's 3D panel reads transforms from either, and tf2_msgs has no wheel on the pip path.

The first frame is drawn at start, at t = 0 from the initial state (`initial.euler123_deg`), before
the loop runs; both topics are transient local (`qos.VIEW`), so a reader matching later (a
recorder, a live view) has the world frame and the scene from the first instant. With `every_frame`
(a recorded lockstep run) the readers keep all, each frame due is drawn with the torque and command
of its own stamp (waiting for the torque), and the node reports how far it has drawn on
`_progress`, as a recorder does (`plumbing.back_pressure`): the loop waits for the view, so the bag
holds every frame, the same ones each run. Otherwise the paragraphs below hold, and a frame due but
not drawn is counted (`frames_dropped`, final report).

Off the critical path. Its process runs under SCHED_IDLE (`background`): only on CPU time
the loop leaves, so its wake-ups never preempt the loop's processes (doc/decisions/0007). A
live view of paced lockstep (`pendulum3d run --foxglove`) runs it at normal scheduling instead
(`background` false): there the CPU it takes changes the loop's pace, never its result, and
under SCHED_IDLE a busy machine leaves the 3D view far behind the loop
(benchmarks/speed/live_lag.py).
Every reader a writer has costs its `publish`, so it reads only plot-rate topics
(one step in `plot_period`; the rate shown is at most theirs), the torque too: the plant's
applied_torque rather than the per-step torque. The readers are newest-only and best effort
(`qos.VIEWER`: no acknowledgements owed to the writers), and no executor dispatches them: the
node polls them, `poll_rate` times per wall second, taking the newest sample of each
(`Subscription.handle.take_message`, what rclpy's executors call), so its Python work does not
grow with the loop's rate (a callback per message on state, command and torque: 0.72-0.74 of
the loop's steps per second without it, two pairs of runs at a load of 13-17). The torque shown
is the newest received (the one held over a step at most `plot_period` before the attitude).
It keeps no sim-time clock of its own (`use_sim_time` off: the stamps are the messages'), and
its parameters are read at start (no parameter services while it polls).
"""

import math
import time
from typing import NamedTuple

from geometry_msgs.msg import Point, TransformStamped
from pendulum3d_ros.bag.schema import leading_stamp_ns
from pendulum3d_ros.core import config
from pendulum3d_ros.core.attitude import euler123_to_mrp, mrp_to_quat
from pendulum3d_ros.core.vec3 import add, norm, scale
from pendulum3d_ros.plumbing.scene import pose, to_world, TORQUE_SCALE
from pendulum3d_ros.plumbing.topic_table import BODY_FRAME, WORLD_FRAME
from pendulum3d_ros.ros import diagnostics, msg_convert, param_declaration, qos, topics
from pendulum3d_ros.ros.cdr_templates import Template
from pendulum3d_ros.ros.final_report import FinalReportFile, Process, VizReport
from pendulum3d_ros.ros.node_process.run import run
from pendulum3d_ros.ros.node_process.signals import stop_if_asked
from pendulum3d_ros.ros.polled_readers import PolledReaders
from pendulum3d_ros.ros.polled_readers import take_waiting
from pendulum3d_ros.ros.set_node import SetNode
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

SPECS = param_declaration.specs('viz')
_AXIS_COLOURS = ((0.9, 0.2, 0.2), (0.2, 0.8, 0.2), (0.2, 0.4, 0.95))
_GHOST = 0.3        # alpha of the commanded attitude
_XYZ = 'xyz'
_STAMP = ['header.stamp.sec', 'header.stamp.nanosec']
_READ = ('applied_torque', 'command_mrp', 'attitude_mrp')      # the attitude last


def _colour(rgb, alpha: float = 1.0) -> ColorRGBA:
    return ColorRGBA(r=float(rgb[0]), g=float(rgb[1]), b=float(rgb[2]), a=float(alpha))


def _point(v) -> Point:
    return Point(x=float(v[0]), y=float(v[1]), z=float(v[2]))


class Viz(PolledReaders, FinalReportFile, Node, SetNode):
    """Publishes `viz/markers` and `viz/body` at `rate` Hz of sim time."""

    NODE_NAME = 'viz'
    background = True       # SCHED_IDLE (node_process.scheduling.run_in_background)

    def __init__(self):
        self.polled = {}            # topic name -> reader (PolledReaders), no executor's
        super().__init__(self.NODE_NAME,
                         parameter_overrides=[Parameter('use_sim_time', value=False)])
        self.init_done()
        param_declaration.declare(self, SPECS)
        values = param_declaration.values(self, SPECS)
        self.r_cm = tuple(config.plant_from_values(values).r_cm)
        self.period_ns = max(1, round(1e9 / values['rate']))
        self.poll_s = 1.0 / values['poll_rate']
        self.background = values['background']
        self.every_frame = values['every_frame']
        self.next_ns = 0
        self.drawn = self.dropped = 0
        self.drawn_ns = 0             # the sim time of the last frame drawn
        self.tables = {name: {} for name in _READ}      # topic -> {stamp ns: message}
        # Messages as bytes from templates (cdr_templates.py): building a MarkerArray each frame
        # would be the node's costliest work.
        self.scene = scene_template(self.r_cm)
        self.transform = body_template()
        self.markers = topics.create_publisher(self, 'viz/markers')
        self.body = topics.create_publisher(self, 'viz/body')
        for name in _READ:
            self.polled[name] = topics.create_subscription(
                self, name, lambda data: None,
                qos.LISTENER if self.every_frame else qos.VIEWER, raw=True)
        if self.every_frame:
            self.init_progress(('attitude_mrp',))       # the loop waits for the view
        # Its clock is the wall's (it follows no /clock): its status is stamped in sim time.
        self.health = diagnostics.Health(self, self.view_health, timer=False,
                                         now_ns=lambda: self.drawn_ns)
        # The first frame, at the first state (t = 0): a bag or a live view has the world
        # frame and the scene from its first instant (transient local: also a late reader).
        p0 = euler123_to_mrp(tuple(math.radians(a) for a in values['initial.euler123_deg']))
        self.draw(0, p0, p0, (0.0, 0.0, 0.0))

    def spin(self, executor) -> None:
        """Poll the readers until stopped (the node leaves the executor: nothing to run)."""
        executor.remove_node(self)
        while self.context.ok() and not self.done.done():
            stop_if_asked()
            time.sleep(self.poll_s)
            for name, reader in self.polled.items():
                table = self.tables[name]
                for data, _ in take_waiting(reader):
                    if not self.every_frame:
                        table.clear()                   # live: the newest only
                    table[leading_stamp_ns(data)] = data
            attitudes = self.tables['attitude_mrp']
            for ns in sorted(attitudes):
                torques = self.tables['applied_torque']
                if self.every_frame and not (torques and max(torques) >= ns):
                    break                               # its torque is on the way
                self.show(ns, attitudes.pop(ns))
            self.report_progress()
            self.health.tick()

    def show(self, ns: int, data: bytes) -> None:
        """Draw the attitude `data` stamped `ns` if its stamp reached the next one due."""
        if ns < self.next_ns - self.period_ns:       # sim time went back: a new run
            self.next_ns = 0
        if ns >= self.next_ns:
            try:
                p = msg_convert.vector_from_bytes(data)[1]
                torque = _at(self.tables['applied_torque'], ns)
                command = _at(self.tables['command_mrp'], ns)
                u = msg_convert.vector_from_bytes(torque)[1] if torque else (0.0, 0.0, 0.0)
                p_c = msg_convert.vector_from_bytes(command)[1] if command else p
            except ValueError as error:
                self.get_logger().warning(f'not shown: {error}')
            else:
                self.dropped += (ns - self.next_ns) // self.period_ns    # frames due, not drawn
                self.draw(ns, p, p_c, u)
        self.took('attitude_mrp', data)

    def draw(self, ns: int, p, p_c, u) -> None:
        """Publish the scene and the transform of attitude p, command p_c, torque u at `ns`."""
        stamp = (ns // 1_000_000_000, ns % 1_000_000_000)
        self.markers.publish(self.scene.write(tuple(
            v for shape in scene(p, p_c, u, self.r_cm) for v in stamp + _numbers(shape))))
        self.body.publish(self.transform.write(stamp + mrp_to_quat(p)))
        self.next_ns = ns - ns % self.period_ns + self.period_ns
        self.drawn += 1
        self.drawn_ns = ns

    def view_health(self) -> tuple:
        """Return the view's health for /diagnostics: frames drawn and dropped."""
        figures = {'frames_drawn': self.drawn, 'frames_dropped': self.dropped,
                   'every_frame': self.every_frame}
        if self.dropped:
            return 'WARN', f'{self.dropped} frames dropped', figures
        return 'OK', f'{self.drawn} frames drawn', figures

    def final_report(self) -> VizReport:
        """Return the final report: frames drawn, and those due but not drawn (live)."""
        return VizReport(self.drawn, self.dropped, self.every_frame, Process.now())


def _at(table: dict, ns: int):
    """Return the message stamped at or next before `ns` (else the newest); drop older ones."""
    if not table:
        return None
    before = [k for k in table if k <= ns]
    key = max(before) if before else max(table)
    for old in before:
        if old < key:
            del table[old]
    return table[key]


class Shape(NamedTuple):
    """One marker of the scene, in plain numbers (`marker` makes the message)."""

    kind: int
    points: tuple = ()
    colour: tuple = (0.6, 0.6, 0.6)
    alpha: float = 1.0
    size: tuple = (0.01, 0.0, 0.0)
    position: tuple = (0.0, 0.0, 0.0)
    colours: tuple = ()


def scene(p, p_c, u, r_cm) -> list:
    """Return the shapes of attitude `p`, command `p_c` and torque `u` (body frame)."""
    length = norm(r_cm) or 1.0
    shapes = [Shape(Marker.SPHERE, colour=(0.2, 0.2, 0.2), size=(0.12 * length,) * 3)]

    def body(attitude, alpha):
        cm, axes = pose(attitude, r_cm)
        ends = tuple(v for axis in axes for v in (cm, add(cm, scale(0.5 * length, axis))))
        shapes.extend((
            Shape(Marker.LINE_LIST, ((0.0, 0.0, 0.0), cm), (0.55, 0.6, 0.7), alpha,
                  (0.06 * length, 0.0, 0.0)),
            Shape(Marker.SPHERE, colour=(0.95, 0.55, 0.15), alpha=alpha,
                  size=(0.35 * length,) * 3, position=cm),
            Shape(Marker.LINE_LIST, ends, alpha=alpha, size=(0.03 * length, 0.0, 0.0),
                  colours=tuple(c for c in _AXIS_COLOURS for _ in (0, 1)))))
        return cm

    cm = body(p, 1.0)
    body(p_c, _GHOST)
    tip = add(cm, scale(TORQUE_SCALE * length, to_world(p, u)))
    g0 = (-1.2 * length, 0.0, 0.5 * length)
    shapes.extend((
        Shape(Marker.ARROW, (cm, tip), (0.85, 0.1, 0.6),
              size=(0.04 * length, 0.08 * length, 0.1 * length)),
        Shape(Marker.ARROW, (g0, add(g0, (0.0, 0.0, -0.5 * length))), (0.3, 0.3, 0.3),
              size=(0.03 * length, 0.06 * length, 0.08 * length))))
    return shapes


def marker(index: int, shape: Shape, stamp) -> Marker:
    """Return `shape` as marker `index` of namespace `pendulum` in `world`."""
    msg = Marker(ns='pendulum', id=index, type=shape.kind, action=Marker.ADD)
    msg.header.stamp = stamp
    msg.header.frame_id = WORLD_FRAME
    msg.pose.position = _point(shape.position)
    msg.pose.orientation.w = 1.0
    msg.scale.x, msg.scale.y, msg.scale.z = (float(s) for s in shape.size)
    msg.color = _colour(shape.colour, shape.alpha)
    msg.points = [_point(v) for v in shape.points]
    msg.colors = [_colour(c, shape.alpha) for c in shape.colours]
    return msg


def _numbers(shape: Shape) -> tuple:
    """Return what moves in a shape: its position, then its points, x y z each."""
    return tuple(shape.position) + tuple(c for v in shape.points for c in v)


def _paths(index: int, shape: Shape) -> list:
    """Return the field paths of `_numbers` in marker `index`."""
    points = [f'points[{j}].{c}' for j in range(len(shape.points)) for c in _XYZ]
    return [f'markers[{index}].{path}' for path in
            _STAMP + [f'pose.position.{c}' for c in _XYZ] + points]


def scene_template(r_cm) -> Template:
    """Return the MarkerArray template of `scene`: stamps, positions and points replaceable."""
    shapes = scene((0.1, 0.2, 0.3), (0.3, 0.2, 0.1), (1.0, 2.0, 3.0), r_cm)
    prototype = MarkerArray(markers=[marker(i, s, msg_convert.ns_to_stamp(1)) for i, s in
                                     enumerate(shapes)])
    return Template(prototype, [path for i, s in enumerate(shapes) for path in _paths(i, s)])


def body_template() -> Template:
    """Return the TransformStamped template of world -> body: stamp, rotation w x y z."""
    transform = TransformStamped(child_frame_id=BODY_FRAME)
    transform.header.frame_id = WORLD_FRAME
    return Template(transform, _STAMP + [f'transform.rotation.{c}' for c in 'wxyz'])


def main(args=None) -> int:
    return run(Viz, args=args)


if __name__ == '__main__':
    raise SystemExit(main())
