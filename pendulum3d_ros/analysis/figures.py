"""
Run metrics and the paper's figures (section 4, Fig. 2-9) from recordings alone.

`bag_metrics` gives the keys of ``pendulum3d simulate --json`` for one bag; `plot_bags` draws
Fig. 2-5 (upright) or Fig. 6-9 (tracking) with several bags overlaid. Both read nothing but
the bag: the series below, keyed by their header stamp (the sim time t_k = k dt of the control
step they belong to), and the run description the recorder wrote into metadata.yaml's
``custom_data`` (its ``custom_data`` parameter, ``key=value`` strings).

Topics (found as ``/NAME``, else as the one topic whose last name part is ``NAME``, so a run
recorded in a namespace reads too):

- ``x1``, ``x2``, ``s``, ``attitude_mrp``, ``command_mrp``, ``error_norm``: Vector3Stamped;
- ``torque``: WrenchStamped, ``wrench.torque`` is u;
- ``active_controller``: String, in log time order (the law in use; it changes when switched);
- ``state``: Odometry, its stamps only (how many states the plant published, for ``unjoined``).

``custom_data`` keys read (values are strings): ``scenario``, ``controller``, ``integrator``,
``dt`` [s], ``duration`` [s], ``T_c`` [s], ``settle_tol``, ``wall_time_s`` [s]. Without them:

- controller: the first ``/active_controller`` message (None when there is none);
- dt: the median difference of the ``/x1`` stamps; duration: steps * dt;
- T_c: 4.0 s (the paper's), with a note; settle_tol: 1e-3;
- scenario, integrator: None (the figures then go to ``run_fig2..5``);
- wall_time_s: the bag's duration from metadata.yaml, i.e. the span of the log (receive)
  times of its messages. With ``use_sim_time`` that is sim time, not the wall time the run
  took; a recording killed before metadata.yaml was written gives the span of its complete
  chunks.

Memory: metrics stream through the run summary; the figures' series are decimated while
they are read (`SeriesBuffer`: every sample up to `MAX_PLOT_POINTS`, then min and max per
bucket), so neither grows with the bag.

Matplotlib draws on its Agg canvas (`matplotlib.figure.Figure`, no pyplot): no window ever
opens and no global state is touched.
"""

from dataclasses import dataclass
from dataclasses import field
import math
from pathlib import Path
import re
import struct
import sys

import numpy as np
from pendulum3d_ros import bag
from pendulum3d_ros.core.exceptions import BagError
from pendulum3d_ros.core.exceptions import ParameterError
from pendulum3d_ros.core.summary import law_list, RunSummary, StampJoin
from pendulum3d_ros.core.topics import topic

#: T_c [s] assumed when a bag's custom_data has none (the paper's value).
DEFAULT_T_C = 4.0
#: |x1| below which a run counts as settled, when neither asked nor in custom_data.
DEFAULT_SETTLE_TOL = 1e-3
#: Scenario name of bags whose custom_data does not tell it.
UNKNOWN_SCENARIO = 'run'
#: Series longer than this are decimated (min and max per bucket) before plotting.
MAX_PLOT_POINTS = 5000
#: Output formats `plot_bags` writes.
FORMATS = ('png', 'pdf', 'svg')
DPI = 150

#: x1 stamps read for dt when custom_data has none (their median step).
_DT_SAMPLES = 1001

_VECTOR = topic('x1').type_name
_WRENCH = topic('torque').type_name
# Short topic name -> the message type it must have.
TOPIC_TYPES = {name: topic(name).type_name for name in (
    'x1', 'x2', 's', 'attitude_mrp', 'command_mrp', 'error_norm', 'torque', 'active_controller')}
_METRIC_TOPICS = ('x1', 's', 'torque', 'active_controller')
# Read for the number of states the plant published (`unjoined`), by stamp only.
_STATE_TYPE = topic('state').type_name
# First figure number of each scenario (upright: Fig. 2-5, tracking: Fig. 6-9).
_FIRST_FIGURE = {'tracking': 6}
_CONTROLLER_COLOURS = {'gptsmc': 'C0', 'gsmc': 'C1', 'gfntsmc': 'C2'}
_OTHER_COLOURS = ('C3', 'C4', 'C5', 'C6', 'C8', 'C9', 'C7')


def _stderr_note(text: str) -> None:
    print(f'pendulum3d bag: note: {text}', file=sys.stderr)


# --------------------------------------------------------------------------------------------
# Reading


def _value_key(component: int, sign: float):
    def key(sample):
        value = sample[1][component]
        return math.inf if value != value else sign * value     # NaN never wins
    return key


_MIN_KEYS = tuple(_value_key(i, 1.0) for i in range(3))
_MAX_KEYS = tuple(_value_key(i, -1.0) for i in range(3))


class SeriesBuffer:
    """
    A series of stamped 3-vectors, kept for plotting in memory bounded by ``capacity``.

    Up to ``capacity`` distinct stamps every sample is kept as read (a stamp read again keeps
    its last values). Past that the series is decimated while it is read: per bucket of
    consecutive samples (in the order read) it keeps the first and the last sample and, for
    each component, the sample with the smallest and the one with the largest value (NaN only
    if nothing else), so peaks and chattering stay visible; when there are ``capacity // 2``
    buckets, neighbours merge into buckets twice as long. At most about 4 x ``capacity``
    samples are held, whatever the length of the bag; `decimate` then draws them.
    """

    def __init__(self, capacity: int = MAX_PLOT_POINTS):
        self.capacity = max(8, int(capacity))
        self.count = 0
        self._exact = {}
        self._buckets = None       # list of [first, last, mins, maxs] once decimating
        self._size = 1
        self._open = None          # the bucket being filled, and how many samples it has
        self._open_count = 0

    @property
    def decimating(self) -> bool:
        """Tell whether the series outgrew ``capacity`` and is kept per bucket."""
        return self._buckets is not None

    def add(self, stamp: int, values) -> None:
        """Take one sample (stamp ns, (x, y, z))."""
        self.count += 1
        if self._buckets is None:
            self._exact[stamp] = values
            if len(self._exact) > self.capacity:
                samples = sorted(self._exact.items())
                self._exact = None
                self._buckets = []
                for sample in samples:
                    self._take(sample)
            return
        self._take((stamp, values))

    def _take(self, sample) -> None:
        bucket = self._open
        if bucket is None:
            self._open = [sample, sample, [sample] * 3, [sample] * 3]
            self._open_count = 1
        else:
            bucket[1] = sample
            mins, maxs = bucket[2], bucket[3]
            for i in range(3):
                value = sample[1][i]
                if value < mins[i][1][i] or mins[i][1][i] != mins[i][1][i]:
                    mins[i] = sample
                if value > maxs[i][1][i] or maxs[i][1][i] != maxs[i][1][i]:
                    maxs[i] = sample
            self._open_count += 1
        if self._open_count >= self._size:
            self._buckets.append(self._open)
            self._open = None
            if len(self._buckets) >= self.capacity // 2:
                self._merge()

    def _merge(self) -> None:
        merged = []
        for a, b in zip(self._buckets[0::2], self._buckets[1::2]):
            merged.append([a[0], b[1],
                           [min(a[2][i], b[2][i], key=_MIN_KEYS[i]) for i in range(3)],
                           [min(a[3][i], b[3][i], key=_MAX_KEYS[i]) for i in range(3)]])
        if len(self._buckets) % 2:
            merged.append(self._buckets[-1])
        self._buckets = merged
        self._size *= 2

    def samples(self) -> dict:
        """Return stamp -> values of what is kept (every sample while not decimating)."""
        if self._buckets is None:
            return self._exact
        kept = {}
        for bucket in self._buckets + ([self._open] if self._open is not None else []):
            for sample in (bucket[0], bucket[1], *bucket[2], *bucket[3]):
                kept[sample[0]] = sample[1]
        return kept

    def __len__(self) -> int:
        """Return the number of samples read."""
        return self.count


class _NormJoin:
    """
    ||x1|| and ||x2|| of the stamps both series have, into a `SeriesBuffer`, as they come.

    A stamp waits for its other half; once a newer stamp is complete, older halves are
    dropped (the other series lacks them), so only the distance between the topics is held.
    """

    def __init__(self, out: SeriesBuffer):
        self.out = out
        self._pending = {}
        self.newest = None

    def add(self, part: int, stamp: int, values) -> None:
        halves = self._pending.setdefault(stamp, [None, None])
        halves[part] = values
        if halves[1 - part] is None:
            return
        del self._pending[stamp]
        if self.newest is None or stamp > self.newest:
            self.newest = stamp
            for older in [k for k in self._pending if k < stamp]:
                del self._pending[older]
        self.out.add(stamp, (math.sqrt(sum(c * c for c in halves[0])),
                             math.sqrt(sum(c * c for c in halves[1])), 0.0))


@dataclass
class Recording:
    """What one bag holds for metrics and figures (see the module docstring)."""

    path: Path
    custom_data: dict
    log_span_ns: int
    #: short topic name -> `SeriesBuffer` of its (stamp ns, (x, y, z)); 'norms' when joined
    series: dict = field(default_factory=dict)
    #: (log time ns, law name) of every /active_controller message, in log time order
    controllers: list = field(default_factory=list)

    def number(self, key: str, default=None):
        """Return custom_data ``key`` as a float, ``default`` when absent."""
        text = self.custom_data.get(key)
        if text is None or str(text).strip() == '':
            return default
        try:
            value = float(text)
        except ValueError:
            raise BagError(
                f'bag {self.path}: custom_data {key}={text!r} is not a number') from None
        if not math.isfinite(value):
            raise BagError(f'bag {self.path}: custom_data {key}={text!r} is not finite')
        return value

    def text(self, key: str):
        """Return custom_data ``key`` as a string, None when absent or empty."""
        text = self.custom_data.get(key)
        return None if text is None or str(text) == '' else str(text)

    @property
    def controller(self):
        """Return the law of the run: custom_data's, else the first /active_controller."""
        named = self.text('controller')
        if named is not None:
            return named
        return self.controllers[0][1] if self.controllers else None

    def laws(self) -> list:
        """
        Return the summary's `laws`: the names on /active_controller from their log times.

        The first law runs from 0 s (the latched name comes before the first step); without
        /active_controller, custom_data's controller from 0 s.
        """
        if not self.controllers:
            return law_list([(0, self.controller)] if self.controller else [])
        return law_list([(0, self.controllers[0][1])] + self.controllers[1:])

    @property
    def scenario(self) -> str:
        """Return custom_data's scenario, else `UNKNOWN_SCENARIO`."""
        return self.text('scenario') or UNKNOWN_SCENARIO

    @property
    def label(self) -> str:
        """Return the legend label: the controller, then ``→ law`` for each switch."""
        names = [self.controller or self.path.name]
        previous = self.controllers[0][1] if self.controllers else None
        for _, name in self.controllers[1:]:
            if name != previous:
                names.append(name)
            previous = name
        return ' \u2192 '.join(names)

    def arrays(self, name: str):
        """Return (t [s], values N x 3) of a series sorted by stamp, or None if absent."""
        buffer = self.series.get(name)
        samples = buffer.samples() if buffer is not None else None
        if not samples:
            return None
        stamps = sorted(samples)
        t = np.array(stamps, dtype=np.int64) * 1e-9
        return t, np.array([samples[k] for k in stamps], dtype=float).reshape(-1, 3)


def find_topics(bag_dir, names) -> dict:
    """
    Return short name -> full topic name of those of ``names`` the bag holds.

    ``/NAME`` if recorded, else the one topic whose last name part is ``NAME``.

    :raises BagError: when several topics end in ``NAME`` and none is ``/NAME``, or a topic
        has another type than `TOPIC_TYPES` says.
    """
    topics = {t.name: t.type_name for t in bag.summarize(bag_dir).topics}
    found = {}
    for name in names:
        if f'/{name}' in topics:
            full = f'/{name}'
        else:
            matches = sorted(t for t in topics if t.rsplit('/', 1)[-1] == name)
            if not matches:
                continue
            if len(matches) > 1:
                raise BagError(f'bag {bag_dir} holds several {name} topics '
                               f'({", ".join(matches)}); which one is meant is unclear')
            full = matches[0]
        expected = TOPIC_TYPES.get(name)
        if expected is not None and topics[full] != expected:
            raise BagError(f'topic {full} of bag {bag_dir} is {topics[full]}, not {expected}')
        found[name] = full
    return found


def _vector_of(msg):
    return (msg.vector.x, msg.vector.y, msg.vector.z)


def _torque_of(msg):
    torque = msg.wrench.torque
    return (torque.x, torque.y, torque.z)


def _stamp_ns(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


# Where the wanted three float64 sit after the Header, in doubles: Vector3Stamped's vector,
# WrenchStamped's torque (after its force).
_VECTOR_AFTER_HEADER = {_VECTOR: 0, _WRENCH: 3}


def stamped_vector(type_name: str, data: bytes, schema_text: str = None):
    """
    Return (stamp ns, (x, y, z)) of a Vector3Stamped (vector) or WrenchStamped (torque).

    Read straight from the CDR bytes (XCDR1, either byte order): after the 4-byte
    encapsulation header come the stamp (int32 sec, uint32 nanosec), the frame_id (uint32
    length with its NUL, the bytes), padding to 8, then the float64 fields. Anything else
    (another encapsulation, a size that does not fit) is decoded by mcap_ros2 from
    ``schema_text`` (the bag's schema; default the installed definition) instead; both give
    the same numbers, 15 times apart in speed.
    """
    if data[0] == 0 and data[1] in (0, 1) and len(data) >= 16:
        order = '<' if data[1] else '>'
        sec, nanosec, length = struct.unpack_from(order + 'iII', data, 4)
        start = 12 + length
        start += -start % 8
        start += 8 * _VECTOR_AFTER_HEADER[type_name]
        if 4 + start + 24 <= len(data):
            return (sec * 1_000_000_000 + nanosec,
                    struct.unpack_from(order + 'ddd', data, 4 + start))
    msg = bag.decode(type_name, data, schema_text)
    return _stamp_ns(msg), _torque_of(msg) if type_name == _WRENCH else _vector_of(msg)


def _schema_text(message):
    schema = message.schema
    return schema.text if schema is not None and schema.encoding == 'ros2msg' else None


def _metadata(bag_dir: Path, note):
    """Return (custom_data, log span ns) from metadata.yaml, else from the file itself."""
    try:
        metadata = bag.read_metadata(bag_dir)
    except BagError:
        summary = bag.summarize(bag_dir)
        note(f'bag {bag_dir} has no readable metadata.yaml (no custom_data); `pendulum3d bag '
             f'reindex {bag_dir}` writes one')
        return {}, summary.end_time - summary.start_time
    custom = metadata.get('custom_data') or {}
    if not isinstance(custom, dict):
        raise BagError(f'bag {bag_dir}: custom_data in metadata.yaml is not a mapping')
    duration = metadata.get('duration') or {}
    return ({str(k): '' if v is None else str(v) for k, v in custom.items()},
            int(duration.get('nanoseconds', 0) or 0))


def read_recording(bag_dir, names=tuple(TOPIC_TYPES), note=_stderr_note,
                   capacity: int = MAX_PLOT_POINTS, norms: bool = False) -> Recording:
    """
    Read the series ``names`` (short topic names) of a bag; absent topics are left out.

    Each series goes into a `SeriesBuffer` of ``capacity`` as it is read: exact (a stamp seen
    twice on one topic keeps its last message) up to ``capacity`` samples, decimated past
    that, so memory does not grow with the bag. With ``norms``, ||x1|| and ||x2|| of the
    stamps both have are joined while reading into the series ``norms``.

    :raises BagError: when ``bag_dir`` is not a bag, or a topic has an unexpected type.
    """
    source = bag_dir
    bag_dir = bag.bag_folder(bag.bag_files(source)[0])
    custom, span = _metadata(bag_dir, note)
    recording = Recording(bag_dir, custom, span)
    topics = find_topics(source, names)
    by_topic = {full: name for name, full in topics.items()}
    for name in topics:
        if name != 'active_controller':
            recording.series[name] = SeriesBuffer(capacity)
    join = None
    if norms and 'x1' in topics and 'x2' in topics:
        recording.series['norms'] = SeriesBuffer(capacity)
        join = _NormJoin(recording.series['norms'])
    for message in bag.read_messages(source, topics=sorted(by_topic)):
        name = by_topic[message.topic]
        if name == 'active_controller':
            recording.controllers.append(
                (message.log_time, bag.decode_message(message).data))
        else:
            stamp, values = stamped_vector(message.type_name, message.data,
                                           _schema_text(message))
            recording.series[name].add(stamp, values)
            if join is not None and name in ('x1', 'x2'):
                join.add(name == 'x2', stamp, values)
    return recording


# --------------------------------------------------------------------------------------------
# Metrics


def _settle_tol(recording: Recording, settle_tol) -> float:
    if settle_tol is None:
        settle_tol = recording.number('settle_tol', DEFAULT_SETTLE_TOL)
    if not settle_tol > 0.0 or not math.isfinite(settle_tol):
        raise ParameterError(f'settle_tol must be a positive number, not {settle_tol}')
    return float(settle_tol)


def _t_c(recording: Recording, note) -> float:
    value = recording.number('T_c')
    if value is None:
        note(f'bag {recording.path} has no T_c in custom_data; taking T_c = {DEFAULT_T_C} s')
        return DEFAULT_T_C
    return value


def bag_metrics(bag_dir, settle_tol=None, note=_stderr_note) -> dict:
    """
    Return the keys of ``pendulum3d simulate --json`` computed from a recording alone.

    x1 from /x1, s from /s and u from /torque, joined by header stamp (ns), stream through
    the run summary (`pendulum3d_ros.core.summary`) as they are read, so memory stays flat
    whatever the bag's length; only control steps present in all three count (``steps``);
    ``unjoined`` counts the others by reason, against the states on /state (stamps
    0 ... n - 1; None without it). ``laws``: each name on /active_controller from its log
    time, the recorder's sim clock when it received it (a /clock every `clock_period` = 10
    steps: a few ms before or after the step the law answered first, which the run summary
    gives exactly from the controller; in lockstep at most the plant's `listener_window`
    steps off), the first from 0 s.
    The rest comes from custom_data, with the fallbacks of the module docstring.

    :param settle_tol: |x1| below which the run counts as settled; default custom_data's
        ``settle_tol``, else 1e-3.
    :param note: called with a sentence for each fallback worth telling (default: stderr).
    :raises BagError: when the bag is missing, damaged, lacks a series, or has no step with
        all three.
    """
    source = bag_dir
    folder = bag.bag_folder(bag.bag_files(source)[0])
    custom, span = _metadata(folder, note)
    recording = Recording(folder, custom, span)
    run = RunSummary(_t_c(recording, note), _settle_tol(recording, settle_tol))
    join = StampJoin(run)
    topics = find_topics(source, _METRIC_TOPICS)
    for name in ('x1', 's', 'torque'):
        if name not in topics:
            raise BagError(f'bag {recording.path} has no /{name} messages')
    parts = {topics['x1']: 'x1', topics['s']: 's', topics['torque']: 'u'}
    state = find_topics(source, ('state',)).get('state')
    x1_stamps = []           # the first few, for dt when custom_data has none
    newest_state = -1
    wanted = sorted(set(topics.values()) | ({state} if state else set()))
    for message in bag.read_messages(source, topics=wanted):
        if message.topic == state:
            if message.type_name == _STATE_TYPE:
                newest_state = max(newest_state, bag.leading_stamp_ns(message.data))
            continue
        part = parts.get(message.topic)
        if part is None:
            recording.controllers.append(
                (message.log_time, bag.decode_message(message).data))
            continue
        stamp, values = stamped_vector(message.type_name, message.data, _schema_text(message))
        join.add(part, stamp, values)
        if part == 'x1' and len(x1_stamps) < _DT_SAMPLES:
            x1_stamps.append(stamp)
    if not run.steps:
        raise BagError(f'bag {recording.path}: no control step with x1, s and torque all '
                       'present')
    dt = recording.number('dt')
    if dt is None and len(x1_stamps) > 1:
        dt = float(np.median(np.diff(np.array(sorted(x1_stamps), dtype=np.int64)))) * 1e-9
    duration = recording.number('duration')
    if duration is None and dt is not None:
        duration = run.steps * dt
    wall = recording.number('wall_time_s')
    if wall is None:
        wall = recording.log_span_ns * 1e-9
    if recording.controller is None:
        note(f'bag {recording.path} names no controller (no custom_data controller, no '
             '/active_controller)')
    plant_states = None
    if newest_state >= 0 and dt:
        plant_states = round(newest_state / (dt * 1e9)) + 1
    return run.summary(scenario=recording.text('scenario'), controller=recording.controller,
                       integrator=recording.text('integrator'), dt=dt, duration=duration,
                       wall_time_s=wall, laws=recording.laws(), unjoined=join.unjoined(
                           plant_states))


# --------------------------------------------------------------------------------------------
# Figures


def decimate(t, y, max_points: int = MAX_PLOT_POINTS):
    """
    Return (t, y) with at most about ``max_points`` points, for plotting one line.

    Short series come back unchanged. Longer ones keep, per bucket of consecutive samples,
    the smallest and the largest y (so chattering and peaks stay visible), plus the first and
    last sample, in time order. NaN samples are never picked unless a bucket holds nothing
    else.
    """
    t = np.asarray(t)
    y = np.asarray(y)
    n = len(t)
    if n <= max_points:
        return t, y
    size = math.ceil(n / max(1, (max_points - 2) // 2))
    full = n // size * size
    keep = [np.array([0, n - 1])]
    for start, block in ((0, y[:full].reshape(-1, size)), (full, y[full:].reshape(1, -1))):
        if block.size == 0:
            continue
        base = start + np.arange(block.shape[0]) * size
        keep.append(base + np.argmin(np.where(np.isnan(block), np.inf, block), axis=1))
        keep.append(base + np.argmax(np.where(np.isnan(block), -np.inf, block), axis=1))
    index = np.unique(np.concatenate(keep))
    return t[index], y[index]


def _colours(recordings) -> list:
    used = set()
    colours = []
    others = iter(_OTHER_COLOURS)
    for recording in recordings:
        colour = _CONTROLLER_COLOURS.get(recording.controller)
        if colour is None or colour in used:
            colour = next(others, None) or f'C{len(colours) % 10}'
        used.add(colour)
        colours.append(colour)
    return colours


def _labels(recordings) -> list:
    labels = [r.label for r in recordings]
    return [f'{label} ({r.path.name})' if labels.count(label) > 1 else label
            for label, r in zip(labels, recordings)]


def _safe_name(name: str) -> str:
    return re.sub(r'[^A-Za-z0-9_.-]+', '_', name) or UNKNOWN_SCENARIO


def _new_figure(rows: int, columns: int, height: float, width: float = 8.0):
    from matplotlib.figure import Figure

    figure = Figure(figsize=(width, height), dpi=DPI)
    axes = figure.subplots(rows, columns, sharex=True, squeeze=False)
    return figure, axes


def _finish(figure, axes, title: str, path: Path) -> Path:
    for ax in axes.flat:
        ax.grid(True, which='major', alpha=0.4)
    for ax in axes[-1]:
        ax.set_xlabel('t [s] (sim time)')
    figure.suptitle(title)
    figure.tight_layout()
    figure.savefig(path, dpi=DPI)
    return path


def _line(ax, t, values, **style) -> None:
    ax.plot(*decimate(t, values), linewidth=1.1, **style)


def _same_series(a, b) -> bool:
    return a is not None and b is not None and a[0].shape == b[0].shape and bool(
        np.allclose(a[0], b[0]) and np.allclose(a[1], b[1]))


def _figure_attitude(runs, number, scenario, path) -> Path:
    figure, axes = _new_figure(3, 1, 7.5)
    first_command = None
    for (recording, label, colour), series in runs:
        t, p = series['attitude_mrp']
        command = series.get('command_mrp')
        for i in range(3):
            _line(axes[i, 0], t, p[:, i], color=colour, label=label)
        if command is None:
            continue
        if first_command is None:
            first_command = command
            style, command_label = {'color': 'black'}, 'command'
        elif _same_series(first_command, command):
            continue
        else:
            style, command_label = {'color': colour}, f'command ({label})'
        for i in range(3):
            _line(axes[i, 0], command[0], command[1][:, i], linestyle='--',
                  label=command_label, **style)
    for i in range(3):
        axes[i, 0].set_ylabel(f'$p_{i + 1}$ [-]')
    axes[0, 0].legend(loc='best', fontsize='small')
    return _finish(figure, axes, f'Fig. {number}: controlled attitude (MRP), {scenario}', path)


def _figure_errors(runs, number, scenario, path, t_cs, tol) -> Path:
    figure, axes = _new_figure(2, 2, 6.5, width=11.0)
    smallest, largest = [math.inf, math.inf], [0.0, 0.0]
    for (recording, label, colour), series in runs:
        t, norms = series['norms']
        for row in range(2):
            for column in range(2):
                _line(axes[row, column], t, norms[:, row], color=colour, label=label)
            positive = norms[:, row][np.isfinite(norms[:, row]) & (norms[:, row] > 0.0)]
            if positive.size:
                smallest[row] = min(smallest[row], float(positive.min()))
                largest[row] = max(largest[row], float(positive.max()))
    for row in range(2):
        axes[row, 1].set_yscale('log')
        if math.isfinite(smallest[row]):
            # Down to the smallest value, but no further than 12 decades below the peak.
            axes[row, 1].set_ylim(bottom=0.5 * max(smallest[row], largest[row] * 1e-12))
        for column in range(2):
            ax = axes[row, column]
            for t_c in t_cs:
                ax.axvline(t_c, color='0.3', linestyle='--', linewidth=1.0)
                ax.annotate('$T_c$' if len(t_cs) == 1 else f'$T_c$ = {t_c:g} s',
                            xy=(t_c, 1.0), xycoords=('data', 'axes fraction'),
                            xytext=(3, -12), textcoords='offset points', color='0.3')
    for column in range(2):
        axes[0, column].axhline(tol, color='0.3', linestyle=':', linewidth=1.2,
                                label=f'settle tol {tol:g}')
        axes[0, column].set_ylabel(r'$\|x_1\|$ [-]' + (' (log)' if column else ''))
        axes[1, column].set_ylabel(r'$\|x_2\|$ [rad/s]' + (' (log)' if column else ''))
    axes[0, 1].legend(loc='best', fontsize='small')
    return _finish(figure, axes,
                   f'Fig. {number}: attitude and angular velocity error norms, {scenario}',
                   path)


def _figure_components(runs, key, symbol, unit, what, number, scenario, path) -> Path:
    figure, axes = _new_figure(3, 1, 7.5)
    for (recording, label, colour), series in runs:
        t, values = series[key]
        for i in range(3):
            _line(axes[i, 0], t, values[:, i], color=colour, label=label)
    for i in range(3):
        axes[i, 0].set_ylabel(f'${symbol}_{i + 1}$ {unit}')
    axes[0, 0].legend(loc='best', fontsize='small')
    return _finish(figure, axes, f'Fig. {number}: {what}, {scenario}', path)


def _plot_series(recording: Recording) -> dict:
    series = {}
    for name in ('attitude_mrp', 'command_mrp', 's', 'torque'):
        arrays = recording.arrays(name)
        if arrays is not None:
            series[name] = arrays
    norms = recording.arrays('error_norm')
    if norms is not None:
        series['norms'] = (norms[0], norms[1][:, :2])
    else:
        joined = recording.arrays('norms')         # ||x1||, ||x2|| joined while reading
        if joined is not None:
            series['norms'] = (joined[0], joined[1][:, :2])
    return series


def _read_for_plot(bag_dir, note) -> Recording:
    names = ['attitude_mrp', 'command_mrp', 's', 'torque', 'active_controller', 'error_norm']
    if 'error_norm' in find_topics(bag_dir, ['error_norm']):
        return read_recording(bag_dir, names, note)
    return read_recording(bag_dir, names + ['x1', 'x2'], note, norms=True)


def plot_bags(bags, out, fmt: str = 'png', note=_stderr_note) -> list:
    """
    Draw the paper's four figures per scenario, every bag of that scenario overlaid.

    Upright: ``OUT/upright_fig2_attitude``, ``fig3_errors``, ``fig4_sliding``,
    ``fig5_torque``; tracking: the same as ``fig6``..``fig9``; a bag whose custom_data names
    no scenario goes to ``run_fig2``..``fig5``, another scenario name gets fig2..fig5 under
    its own name. Fig. 3 shows ||x1|| and ||x2|| (from /error_norm, else from /x1 and /x2 at
    the stamps both have) linear on the left and logarithmic on the right, with T_c
    (custom_data, else 4 s) as a dashed vertical line and the settle tolerance (custom_data,
    else 1e-3) dotted on ||x1||.
    A figure whose series a bag lacks leaves that bag out (with a note).

    :param bags: bag folders (or .mcap files).
    :param out: folder for the figures (created if missing).
    :param fmt: one of `FORMATS`.
    :returns: the paths written, in order.
    :raises BagError: when a path is not a bag.
    """
    if fmt not in FORMATS:
        raise ParameterError(f'format must be one of {", ".join(FORMATS)}, not {fmt!r}')
    bags = list(bags)
    if not bags:
        raise BagError('no bag to plot')
    recordings = [_read_for_plot(b, note) for b in bags]
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    groups = {}
    for recording in recordings:
        groups.setdefault(recording.scenario, []).append(recording)
    written = []
    for scenario, members in groups.items():
        written += _plot_scenario(scenario, members, out, fmt, note)
    return written


def _plot_scenario(scenario, members, out: Path, fmt: str, note) -> list:
    first = _FIRST_FIGURE.get(scenario, 2)
    stem = _safe_name(scenario)
    runs = [((r, label, colour), _plot_series(r))
            for r, label, colour in zip(members, _labels(members), _colours(members))]
    t_cs = sorted({r.number('T_c', DEFAULT_T_C) for r in members})
    if any(r.number('T_c') is None for r in members):
        note(f'scenario {scenario}: a bag has no T_c in custom_data; drawing T_c = '
             f'{DEFAULT_T_C} s for it')
    tols = sorted({r.number('settle_tol', DEFAULT_SETTLE_TOL) for r in members})
    tol = tols[0]
    written = []
    specs = (
        ('attitude_mrp', 'attitude', lambda rs, n, p: _figure_attitude(rs, n, scenario, p)),
        ('norms', 'errors', lambda rs, n, p: _figure_errors(rs, n, scenario, p, t_cs, tol)),
        ('s', 'sliding', lambda rs, n, p: _figure_components(
            rs, 's', 's', '', 'sliding variable', n, scenario, p)),
        ('torque', 'torque', lambda rs, n, p: _figure_components(
            rs, 'torque', 'u', '[N m]', 'control torque', n, scenario, p)),
    )
    for offset, (key, what, draw) in enumerate(specs):
        number = first + offset
        present = [run for run in runs if key in run[1]]
        for (recording, _, _), series in runs:
            if key not in series:
                note(f'bag {recording.path} has no series for fig. {number} ({what}); '
                     'left out of it')
        if not present:
            continue
        written.append(draw(present, number, out / f'{stem}_fig{number}_{what}.{fmt}'))
    return written
