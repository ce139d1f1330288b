"""
One closed-loop run over DDS as one frozen record: `RunSpec`, every option declared once.

Each field is a `param.described` field (type, default, range, help): `pendulum3d run`'s
options (cli/run.py), the launch file's arguments (ros/node_set.py), the overrides the nodes
read and the bag's custom_data are derived from `spec_params()` and read back with
`from_texts`. Every rule between the options is checked once, in `__post_init__`: a rate only
in lockstep, the compressions a bag has; `check_new_recording` that no bag is overwritten.
A `None` field takes the value its help names (the scenario file's, the mode's), resolved at
construction where the run decides it (mode, rate, composition).
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
import difflib
import enum
import math
import os
from typing import Dict, FrozenSet, List, Mapping, Optional, Tuple

from pendulum3d_ros.core.controllers import ControllerKind, GptsmcGains
from pendulum3d_ros.core.exceptions import ParameterError
from pendulum3d_ros.core.node_param_table import (COMPRESSIONS, Mode, PlantLoop, Recording, Run,
                                                  Scheduling, Summary, Timing)
from pendulum3d_ros.core.param_field import described, fields_of, Param
from pendulum3d_ros.core.plant import Integrator
from pendulum3d_ros.plumbing.plant_loop import check_timing
import yaml

#: The real-time factor of a run with a live server and neither mode nor rate given: a person
#: watching it sees the offline result at the pace of the wall clock.
LIVE_RATE = 1.0
#: The live server's port when the command line names none.
FOXGLOVE_PORT = 8765

#: Each field's choices (the texts a launch argument or custom_data may hold).
CHOICES = {'mode': tuple(m.value for m in Mode), 'compression': COMPRESSIONS,
           'controller': tuple(k.value for k in ControllerKind),
           'integrator': tuple(i.value for i in Integrator)}

Assignments = Tuple[Tuple[str, object], ...]


def _param_of(cls, name: str) -> Param:
    return {p.name: p for p in fields_of(cls)}[name]


_SETTLE_TOL = _param_of(Summary, 'settle_tol')
#: [s] The T_c a bag records none of: the GPTSMC's default (the paper's).
DEFAULT_T_C = _param_of(GptsmcGains, 'T_c').default
_PRIORITY = _param_of(Scheduling, 'realtime_priority')
# The bounds of the nodes' parameters the run sets: the plant's rate, duration and dt.
_RATE, _DURATION, _DT = (_param_of(PlantLoop, 'rate'), _param_of(Run, 'duration'),
                         _param_of(Timing, 'dt'))
_SPLIT_SIZE = _param_of(Recording, 'max_bag_size')
_SPLIT_TIME = _param_of(Recording, 'max_bag_duration')


@dataclass(frozen=True)
class RunSpec:
    """What one run is: the scenario and its overrides, timing, recording, view, processes."""

    scenario: str = described('upright', 'upright | tracking, or a params file of the same '
                              'layout')
    controller: Optional[str] = described(None, 'gptsmc | gsmc | gfntsmc (default: the '
                                          "scenario file's)")
    mode: Optional[Mode] = described(None, 'lockstep (default): the plant waits for every '
                                     'torque, the offline result; realtime: steps on the wall '
                                     'clock with the newest torque (late and missing ones '
                                     'counted; degrades under load)')
    rate: Optional[float] = described(None, 'paced lockstep: sim time runs at most R x wall '
                                      'time (the real-time factor; the result stays the '
                                      'offline one). Default: as fast as possible; with a live '
                                      f'server {LIVE_RATE:g} unless the mode is given',
                                      _RATE.low, _RATE.high)
    duration: Optional[float] = described(None, 'sim time [s], 0: until Ctrl-C (default: the '
                                          "scenario file's)", _DURATION.low, _DURATION.high)
    integrator: Optional[str] = described(None, "euler | rk4 (default: the scenario file's)")
    dt: Optional[float] = described(None, "step [s] (default: the scenario file's)", _DT.low,
                                    _DT.high)
    record: Optional[str] = described(None, 'a new bag folder to record every topic to '
                                      '(default: no recording)')
    compression: str = described(_param_of(Recording, 'compression').default, 'chunk '
                                 'compression of the recording: ' + ' | '.join(COMPRESSIONS))
    max_bag_size: int = described(_SPLIT_SIZE.default, 'split the recording into files of this '
                                  'many bytes, as ros2 bag record --max-bag-size (0: one file)',
                                  _SPLIT_SIZE.low, _SPLIT_SIZE.high)
    max_bag_duration: float = described(_SPLIT_TIME.default, 'split the recording every this '
                                        'many seconds of log time, as ros2 bag record '
                                        '--max-bag-duration (0: one file)', _SPLIT_TIME.low,
                                        _SPLIT_TIME.high)
    viz: bool = described(True, 'start the viz node (markers and transform for a 3D view)')
    composed: Optional[bool] = described(None, 'controller, reference and plant as three nodes '
                                         'in one process (default: in real time; lockstep '
                                         'runs them as three processes)')
    foxglove_port: Optional[int] = described(None, 'serve the topics live to Foxglove on this '
                                             'port of 127.0.0.1 (0: a free one; default: no '
                                             'live server)', 0, 65535)
    wait_for_viewer: Optional[float] = described(None, 'with a live server: start the run once '
                                                 'a WebSocket client has subscribed, or after S '
                                                 'seconds without one (no S: no limit)',
                                                 0.0, math.inf)
    settle_tol: float = described(_SETTLE_TOL.default, _SETTLE_TOL.description,
                                  _SETTLE_TOL.low, _SETTLE_TOL.high)
    domain: Optional[int] = described(None, 'ROS_DOMAIN_ID (default: $ROS_DOMAIN_ID, else 0, '
                                      'as ros2 does)', 0, 232)
    logs: Optional[str] = described(None, 'folder of the node logs (default: a temp folder)')
    realtime_priority: int = described(_PRIORITY.default, 'run plant and controller under '
                                       'SCHED_FIFO at this priority, on one CPU (0: normal '
                                       'scheduling)', _PRIORITY.low, _PRIORITY.high)
    parameters: Assignments = described((), "NAME=VALUE: a parameter of the nodes (a law's "
                                        'gain, model.*, perturbation.*, ...), repeatable')

    def __post_init__(self):
        mode = self.mode
        if isinstance(mode, str):
            mode = _enum(Mode, 'mode', mode)
        if mode is not None and self.rate is not None:
            check_timing(mode, self.rate)
        rate = self.rate
        if rate is None:
            live = self.foxglove_port is not None and mode is None
            rate = LIVE_RATE if live else 0.0
        mode = mode or Mode.LOCKSTEP
        composed = self.composed if self.composed is not None else mode is Mode.REALTIME
        set_ = object.__setattr__
        set_(self, 'mode', mode)
        set_(self, 'rate', float(rate))
        set_(self, 'composed', bool(composed))
        set_(self, 'parameters', tuple((str(n), v) for n, v in dict(self.parameters).items()))
        for p in spec_params():
            value = getattr(self, p.name)
            if p.low is not None and value is not None:
                if isinstance(value, bool) or not isinstance(value, (int, float)) or not (
                        p.low <= value <= p.high and math.isfinite(value) or value == p.high):
                    raise ParameterError(f'{p.name} must lie in [{p.low:g}, {p.high:g}], got '
                                         f'{value!r}')
        for name, choices in CHOICES.items():
            value = getattr(self, name)
            value = value.value if isinstance(value, enum.Enum) else value
            if value is not None and value not in choices:
                raise ParameterError(f'{name} {value!r} is none of {" | ".join(choices)}')
        if self.wait_for_viewer is not None and self.foxglove_port is None:
            raise ParameterError('wait_for_viewer needs the live server (foxglove_port, '
                                 '--foxglove)')
        if self.record is not None:
            # The nodes may run in another folder than the one that describes them.
            set_(self, 'record', os.path.abspath(self.record))

    def check_new_recording(self) -> None:
        """Refuse (ParameterError) a recording folder that exists: a bag is never overwritten."""
        if self.record is not None and os.path.exists(self.record):
            raise ParameterError(f'recording {self.record} already exists: refusing to '
                                 'overwrite it')

    @property
    def lockstep(self) -> bool:
        """Return True if the plant waits for every torque."""
        return self.mode is Mode.LOCKSTEP

    def assignments(self) -> Dict[str, object]:
        """Return the `--set` assignments as {name: value}."""
        return dict(self.parameters)

    def texts(self) -> Dict[str, str]:
        """Return every field as the text `from_texts` reads back (None: empty)."""
        return {p.name: to_text(getattr(self, p.name)) for p in spec_params()}


def spec_params() -> List[Param]:
    """Return the fields of RunSpec as Params: name, default, help, range."""
    return fields_of(RunSpec)


def field_types() -> Dict[str, object]:
    """Return {field: the type its texts are read as}: str, int, float, bool or Mode."""
    kinds = {}
    for f in fields(RunSpec):
        hint = str(f.type)
        kinds[f.name] = (Mode if 'Mode' in hint else bool if 'bool' in hint
                         else int if 'int' in hint else float if 'float' in hint
                         else tuple if 'Assignments' in hint else str)
    return kinds


def to_text(value) -> str:
    """Return a field's value as text: empty for None, true | false, repr of a float."""
    if value is None:
        return ''
    if isinstance(value, tuple):
        return ' '.join(f'{name}={to_text(v) if not isinstance(v, str) else v}'
                        for name, v in value)
    if isinstance(value, enum.Enum):
        return value.value
    if isinstance(value, bool):
        return 'true' if value else 'false'
    return repr(value) if isinstance(value, float) else str(value)


def _enum(cls, name: str, text: str):
    try:
        return cls(text)
    except ValueError:
        raise ParameterError(f'{name} {text!r} is none of '
                             f'{" | ".join(m.value for m in cls)}') from None


def from_text(name: str, text: str, where: str = 'run option'):
    """Return the value of field `name` that `text` spells (empty: None)."""
    kind = field_types()[name]
    text = text.strip()
    if not text:
        return None
    if kind is bool:
        word = text.lower()
        if word not in ('true', 'false', '1', '0'):
            raise ParameterError(f'{where} {name}:={text!r} is none of true | false')
        return word in ('true', '1')
    if kind is Mode:
        return _enum(Mode, name, text)
    if kind is tuple:
        return parse_assignments(text.split())
    if kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            raise ParameterError(f'{where} {name}:={text!r} is not '
                                 f'{"an integer" if kind is int else "a number"}') from None
    return text


def from_texts(texts: Mapping[str, str], where: str = 'run option', **values) -> RunSpec:
    """Return the spec `texts` (field: text, as `RunSpec.texts`) and `values` describe."""
    names = {p.name for p in spec_params()}
    for name in texts:
        if name not in names:
            near = difflib.get_close_matches(name, names, n=3)
            raise ParameterError(f'unknown {where} {name!r}'
                                 + (f' (did you mean {", ".join(near)}?)' if near else ''))
    read = {name: from_text(name, text, where) for name, text in texts.items()}
    # An empty text is the field's default, as its help says.
    given = {name: value for name, value in read.items()
             if value is not None or name not in _REQUIRED}
    return RunSpec(**{**given, **values})


#: Fields whose empty text is not None but the default (they have no None).
_REQUIRED = {p.name for p in fields_of(RunSpec) if p.default is not None}


def parse_assignments(items) -> Assignments:
    """Return the (name, value) pairs of NAME=VALUE strings (values read as YAML)."""
    values = {}
    for item in items:
        name, sep, text = item.partition('=')
        if not sep or not name:
            raise ParameterError(f'--set expects NAME=VALUE, got {item!r}')
        values[name] = yaml.safe_load(text)
    return tuple(values.items())


#: The fields the bag's custom_data holds (with T_c), what `bag metrics` reads back.
RECORDED = ('scenario', 'controller', 'integrator', 'dt', 'duration', 'mode', 'rate',
            'settle_tol', 'composed', 'realtime_priority', 'parameters')


@dataclass(frozen=True)
class Recorded:
    """
    A run as its bag's custom_data describes it (``key=value`` texts both ways).

    The spec's `RECORDED` fields, the law's T_c and, when a tool wrote it, the run report's
    wall time. A key the bag lacks (a bag of an older version, another tool's) takes its
    field's default; `given` names those it held.
    """

    spec: RunSpec
    T_c: Optional[float] = None              # [s] None: not recorded (`t_c` is the default)
    wall_time_s: Optional[float] = None      # [s] None: not recorded
    given: FrozenSet[str] = frozenset()

    def custom_data(self) -> Dict[str, str]:
        """Return the texts the recorder writes into the bag (`of` reads them back)."""
        texts = self.spec.texts()
        data = {name: texts[name] for name in RECORDED}
        for name in ('T_c', 'wall_time_s'):
            if getattr(self, name) is not None:
                data[name] = to_text(getattr(self, name))
        return data

    @classmethod
    def of(cls, custom_data: Mapping[str, object], where: str = 'custom_data') -> 'Recorded':
        """Return what `custom_data` records (other keys left out); ParameterError if unread."""
        texts = {str(k): '' if v is None else str(v) for k, v in custom_data.items()}
        spec = from_texts({k: texts[k] for k in RECORDED if k in texts}, where)
        numbers = {name: _number(where, name, texts.get(name, ''))
                   for name in ('T_c', 'wall_time_s')}
        return cls(spec, **numbers, given=frozenset(k for k, v in texts.items() if v.strip()))

    @property
    def t_c(self) -> float:
        """Return T_c [s]: the recorded one, else `DEFAULT_T_C`."""
        return DEFAULT_T_C if self.T_c is None else self.T_c


def _number(where: str, name: str, text: str) -> Optional[float]:
    if not text.strip():
        return None
    try:
        value = float(text)
    except ValueError:
        raise ParameterError(f'{where} {name}={text!r} is not a number') from None
    if not math.isfinite(value):
        raise ParameterError(f'{where} {name}={text!r} is not finite')
    return value


def with_scenario(spec: RunSpec, scenario) -> RunSpec:
    """Return `spec` with the scenario's resolved controller, integrator, dt and duration."""
    return replace(spec, controller=scenario.controller.kind.value,
                   integrator=scenario.integrator.value, dt=scenario.dt,
                   duration=scenario.duration, record=None)
