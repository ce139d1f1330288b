"""
What a recording holds for metrics and figures, read from the bag alone.

The series below, keyed by their header stamp (the sim time t_k = k dt of the control step
they belong to), and the run description the recorder wrote into metadata.yaml's
``custom_data`` (its ``custom_data`` parameter, ``key=value`` strings), read back as the
`run_spec.Recorded` that wrote it (`Recording.run`).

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
- T_c: the GPTSMC's default (`run_spec.DEFAULT_T_C`), with a note; settle_tol: RunSpec's;
- scenario, integrator: None (the figures then go to ``run_fig2..5``);
- wall_time_s: the bag's duration from metadata.yaml, i.e. the span of the log (receive)
  times of its messages. With ``use_sim_time`` that is sim time, not the wall time the run
  took; a recording killed before metadata.yaml was written gives the span of its complete
  chunks.

Memory: the figures' series are decimated while they are read (`SeriesBuffer`: every sample
up to `MAX_PLOT_POINTS`, then min and max per bucket), so they do not grow with the bag.
"""

from dataclasses import dataclass
from dataclasses import field
import functools
import math
from pathlib import Path
import sys

import numpy as np
from pendulum3d_ros import bag
from pendulum3d_ros.core.exceptions import BagError, ParameterError
from pendulum3d_ros.core.summary import law_list
from pendulum3d_ros.plumbing.cdr import stamped_vector3
from pendulum3d_ros.plumbing.messages import stamp_to_ns
from pendulum3d_ros.plumbing.run_spec import Recorded
from pendulum3d_ros.plumbing.topic_table import topic

#: Scenario name of bags whose custom_data does not tell it.
UNKNOWN_SCENARIO = 'run'
#: Series longer than this are decimated (min and max per bucket) before plotting.
MAX_PLOT_POINTS = 5000

# Short topic name -> the message type it must have.
TOPIC_TYPES = {name: topic(name).type_name for name in (
    'x1', 'x2', 's', 'attitude_mrp', 'command_mrp', 'error_norm', 'torque', 'active_controller')}


def stderr_note(text: str) -> None:
    """Tell a fallback on stderr (the default ``note`` of the readers)."""
    print(f'pendulum3d bag: note: {text}', file=sys.stderr)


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

    @functools.cached_property
    def run(self) -> Recorded:
        """Return the run custom_data describes; BagError on a value it cannot read."""
        return recorded(self.custom_data, self.path)

    @property
    def controller(self):
        """Return the law of the run: custom_data's, else the first /active_controller."""
        named = self.run.spec.controller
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
    def named_scenario(self):
        """Return custom_data's scenario, None when it names none."""
        return self.run.spec.scenario if 'scenario' in self.run.given else None

    @property
    def scenario(self) -> str:
        """Return custom_data's scenario, else `UNKNOWN_SCENARIO`."""
        return self.named_scenario or UNKNOWN_SCENARIO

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


def recorded(custom_data: dict, path) -> Recorded:
    """
    Return the run a bag's custom_data describes (`NodeSet.custom_data` wrote it).

    A key a bag of an older version lacks takes its field's default. Raises BagError on a
    value it cannot read.
    """
    try:
        return Recorded.of(custom_data)
    except ParameterError as error:
        raise BagError(f'bag {path}: {error}') from None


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


_VECTOR = topic('x1').type_name
_WRENCH = topic('torque').type_name
# Where the wanted three float64 sit after the Header, in float64s: Vector3Stamped's vector,
# WrenchStamped's torque (after its force).
_VECTOR_AFTER_HEADER = {_VECTOR: 0, _WRENCH: 3}


def stamped_vector(type_name: str, data: bytes, schema_text: str = None):
    """
    Return (stamp ns, (x, y, z)) of a Vector3Stamped (vector) or WrenchStamped (torque).

    Read straight from the CDR bytes (`pendulum3d_ros.plumbing.cdr.stamped_vector3`); anything
    else (another encapsulation, a size that does not fit) is decoded by mcap_ros2 from
    ``schema_text`` (the bag's schema; default the installed definition) instead; both give
    the same numbers, 15 times apart in speed.
    """
    peeked = stamped_vector3(data, _VECTOR_AFTER_HEADER[type_name])
    if peeked is not None:
        return peeked
    msg = bag.decode(type_name, data, schema_text)
    return (stamp_to_ns(msg.header.stamp),
            _torque_of(msg) if type_name == _WRENCH else _vector_of(msg))


def schema_text(message):
    """Return the ros2msg schema text a bag stores for ``message``'s type, else None."""
    schema = message.schema
    return schema.text if schema is not None and schema.encoding == 'ros2msg' else None


def metadata(bag_dir: Path, note):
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


def read_recording(bag_dir, names=tuple(TOPIC_TYPES), note=stderr_note,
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
    custom, span = metadata(bag_dir, note)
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
                                           schema_text(message))
            recording.series[name].add(stamp, values)
            if join is not None and name in ('x1', 'x2'):
                join.add(name == 'x2', stamp, values)
    return recording
