"""
Scenarios from ROS params files (``config/*.yaml``), shared by the nodes and the simulator.

A params file has one block per node (``plant``, ``controller``, ``reference``) and a
wildcard block ``/**`` whose values every node receives (the model constants, use_sim_time).
Nested keys flatten with dots, as rcl does: ``gptsmc: {T_c: 4.0}`` is the parameter
``gptsmc.T_c``. The functions ``*_from_values`` turn such flat values into the core's
dataclasses; the nodes call the same functions on their parameters.

Every parameter's default is the nodes' (`core.node_param_table`, from the core's dataclasses): a
block or key the file leaves out has the value the node would declare. A key no node of the
set has, or a value of another type than its parameter's, is refused naming the file, the
node and the key (``recorder`` and ``monitor`` blocks are their nodes' to check).
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
import difflib
import math
import os
from pathlib import Path
import sys
from typing import Dict, Mapping

from pendulum3d_ros.core import checks
from pendulum3d_ros.core.attitude import euler123_to_mrp
from pendulum3d_ros.core.controllers import ControllerConfig, parse_enum
from pendulum3d_ros.core.exceptions import ConfigError, ParameterError
from pendulum3d_ros.core.node_param_table import BUILT_IN, by_name, defaults, NODE_PARAMS
from pendulum3d_ros.core.param_field import kind, range_error, type_error
from pendulum3d_ros.core.perturbation import Perturbation
from pendulum3d_ros.core.plant import Disturbance, Integrator, PlantParams, State
from pendulum3d_ros.core.reference import (ConstantReference, Reference, ReferenceKind,
                                           SinusoidReference)
import yaml

PACKAGE = 'pendulum3d_ros'
SCENARIOS = ('upright', 'tracking')
NODES = ('plant', 'controller', 'reference')
#: Nodes whose blocks a params file may hold but whose parameters their nodes check.
UNCHECKED_NODES = ('monitor',)

Values = Dict[str, object]


def config_dir() -> Path:
    """
    Return the folder of the scenario files: the source tree's, else the installed share dir.

    Installed by `pip install` (setup.py's data_files, in this environment's prefix) or by
    colcon (found through the ament index).
    """
    source = Path(__file__).resolve().parents[2] / 'config'
    if source.is_dir():
        return source
    installed = Path(sys.prefix) / 'share' / PACKAGE / 'config'
    if installed.is_dir():
        return installed
    try:
        from ament_index_python.packages import get_package_share_directory
        return Path(get_package_share_directory(PACKAGE)) / 'config'
    except (ImportError, LookupError, OSError):
        raise ConfigError(f'cannot find the {PACKAGE} config folder (is the package installed '
                          'and AMENT_PREFIX_PATH set?)') from None


def scenario_path(scenario: str) -> Path:
    """Return the params file of a named scenario, or `scenario` itself if it is a path."""
    if scenario in SCENARIOS:
        return config_dir() / f'{scenario}.yaml'
    path = Path(scenario)
    if not path.is_file():
        raise ConfigError(f'unknown scenario {scenario!r}: name one of {", ".join(SCENARIOS)} '
                          'or give a params file')
    return path


def _flatten(prefix: str, tree, out: Values) -> None:
    if isinstance(tree, dict):
        for key, value in tree.items():
            _flatten(f'{prefix}.{key}' if prefix else str(key), value, out)
    else:
        out[prefix] = tree


def _check_block(path, node: str, values: Values) -> None:
    """Refuse a key `node` (``**``: every node) does not have, or a value of another type."""
    if node in UNCHECKED_NODES:
        return
    if node != '**' and node not in NODE_PARAMS:
        raise ConfigError(f'params file {path}: unknown node {node!r}; known: '
                          f'{", ".join(list(NODE_PARAMS) + list(UNCHECKED_NODES))}')
    if node == '**':
        known = {name: p for n in NODE_PARAMS for name, p in by_name(n).items()}
    else:
        known = by_name(node)
    for key, value in values.items():
        if key not in known:
            near = difflib.get_close_matches(key, known, n=3)
            raise ConfigError(f'params file {path}: node {node!r} has no parameter {key!r}'
                              + (f' (did you mean {", ".join(near)}?)' if near else ''))
        wrong = type_error(known[key], value)
        if wrong:
            raise ConfigError(f'params file {path}: node {node!r}: {key} {wrong}')


def read_params_file(path: os.PathLike) -> Dict[str, Values]:
    """
    Return {node_name: {flat_parameter: value}}: defaults, then ``/**``, then the node's block.

    Raises ConfigError naming the file, node and key of an unknown key or a mistyped value.
    """
    try:
        with open(path) as stream:
            document = yaml.safe_load(stream)
    except OSError as error:
        raise ConfigError(f'cannot read params file {path}: {error.strerror}') from None
    except yaml.YAMLError as error:
        raise ConfigError(f'params file {path} is not valid YAML: {error}') from None
    if not isinstance(document, dict):
        raise ConfigError(f'params file {path} must map node names to ros__parameters')
    nodes: Dict[str, Values] = {}
    for node, block in document.items():
        if not isinstance(block, dict) or 'ros__parameters' not in block:
            raise ConfigError(f'params file {path}: node {node!r} has no ros__parameters')
        values: Values = {}
        _flatten('', block['ros__parameters'], values)
        name = str(node).lstrip('/')
        _check_block(path, name, values)
        nodes[name] = values
    common = nodes.pop('**', {})
    return {node: {**(defaults(node) if node in NODE_PARAMS else {}), **common,
                   **nodes.get(node, {})}
            for node in [*NODES, *sorted(set(nodes) - set(NODES))]}


def check_ranges(path, values: Dict[str, Values]) -> None:
    """Refuse a value outside the closed range its node's parameter declares (rclpy would)."""
    for node, node_values in values.items():
        known = by_name(node) if node in NODE_PARAMS else {}
        for key, value in node_values.items():
            wrong = range_error(known[key], value) if key in known else None
            if wrong:
                raise ParameterError(f'{key} {wrong} (node {node!r}, params file {path})')


def _get(values: Values, name: str):
    if name not in values:
        raise ConfigError(f'parameter {name!r} is missing')
    return values[name]


def _given(cls, prefix: str, values: Values) -> Values:
    """Return {field: value} of the fields of `cls` that `values` holds as prefix + field."""
    return {f.name: values[prefix + f.name] for f in fields(cls) if prefix + f.name in values}


def plant_from_values(values: Values) -> PlantParams:
    """Return the plant from ``model.*`` and ``disturbance.*``; its defaults fill the gaps."""
    model = _given(PlantParams, 'model.', values)
    if 'inertia' in model:
        inertia = list(model['inertia'])
        if len(inertia) != 9:
            raise ParameterError(f'model.inertia must have 9 elements (row-major 3x3), '
                                 f'got {len(inertia)}')
        model['inertia'] = (inertia[0:3], inertia[3:6], inertia[6:9])
    disturbance = Disturbance(**_given(Disturbance, 'disturbance.', values))
    try:
        return PlantParams(**model, disturbance=disturbance)
    except ParameterError as error:
        raise ParameterError(f'model.{error}') from None


def perturbation_from_values(values: Values) -> Perturbation:
    """Return the plant's departures from the paper's setting from ``perturbation.*``."""
    return Perturbation(**_given(Perturbation, 'perturbation.', values))


def initial_state_from_values(values: Values) -> State:
    """Return (p0, w0) from ``initial.euler123_deg`` and ``initial.rate`` [rad/s]."""
    angles = checks.finite_vector('initial.euler123_deg', _get(values, 'initial.euler123_deg'))
    rate = checks.finite_vector('initial.rate', _get(values, 'initial.rate'))
    return euler123_to_mrp(tuple(math.radians(a) for a in angles)), rate


def reference_from_values(values: Values) -> Reference:
    """Return the reference generator of ``shape`` (constant | sinusoid)."""
    shape = parse_enum(ReferenceKind, 'shape', _get(values, 'shape'))
    # Both shapes' values are checked, so that the unused one cannot hold a bad value.
    sinusoid = SinusoidReference(**_given(SinusoidReference, 'sinusoid.', values))
    constant = ConstantReference(**_given(ConstantReference, 'constant.', values))
    return constant if shape is ReferenceKind.CONSTANT else sinusoid


def controller_from_values(values: Values) -> ControllerConfig:
    """Return the controller configuration from ``controller`` and ``<law>.<gain>`` values."""
    relevant = {k: v for k, v in values.items()
                if k == 'controller' or k.split('.')[0] in ('gptsmc', 'gsmc', 'gfntsmc')}
    return ControllerConfig().with_values(relevant)


def time_step(values: Values) -> float:
    return checks.positive('dt', _get(values, 'dt'))


def integrator_from_values(values: Values) -> Integrator:
    return parse_enum(Integrator, 'integrator', _get(values, 'integrator'))


@dataclass(frozen=True)
class Scenario:
    """Everything one closed-loop run needs, read from one params file."""

    name: str
    plant: PlantParams
    initial_state: State
    reference: Reference
    controller: ControllerConfig
    dt: float                      # [s]
    duration: float                # [s] sim time; 0 runs until stopped (nodes only)
    integrator: Integrator
    perturbation: Perturbation = Perturbation()
    values: Dict[str, Values] = field(default_factory=dict, compare=False, repr=False)


#: Parameters the run itself gives the nodes, and the option that says them.
RUN_OPTIONS = {'dt': '--dt', 'duration': '--duration', 'integrator': '--integrator',
               'controller': '--controller', 'mode': '--mode', 'rate': '--rate',
               'settle_tol': '--settle-tol', 'realtime_priority': '--realtime-priority',
               'wait_for_recorders': 'set by the run', 'wait_for_monitors': 'set by the run',
               'wait_for_viewers': 'set by the run'}


#: The nodes whose parameters `--set` reaches: the recorder's are the run's (--record,
#: --compression, --max-bag-size, ...).
SET_NODES = tuple(n for n in NODE_PARAMS if n != 'recorder')


def _coerced(param, value):
    """Return `value` as `param`'s type takes it: an integer or a number's text for a double."""
    wanted = kind(param.default)
    if wanted == 'double' and type(value) is int:
        return float(value)                 # --set model.mass=40 means 40.0
    if wanted == 'double' and isinstance(value, str):
        try:
            return float(value)             # YAML 1.1 reads 1e-6 as a text
        except ValueError:
            return value
    if wanted == 'double array' and isinstance(value, list):
        return [float(v) if type(v) is int else v for v in value]
    return value


def route_assignments(assignments: Mapping[str, object]) -> Dict[str, Values]:
    """
    Return {node: {parameter: value}} of the `--set` assignments, each checked and typed.

    A name is a parameter of the set's nodes (``gptsmc.kappa``, ``model.mass``,
    ``perturbation.saturation``, ``torque_timeout``, ...), given to every node that declares
    it; ``NODE.NAME`` gives it to that node only; ``plant.NAME`` is also the model constant
    ``model.NAME``. Any other name is refused with the close matches (ParameterError), and so
    is a value of another type than the parameter's.
    """
    every = sorted({p.name for n in SET_NODES for p in NODE_PARAMS[n]}
                   | {f'{n}.{p.name}' for n in SET_NODES for p in NODE_PARAMS[n]})
    routed: Dict[str, Values] = {}
    for name, value in assignments.items():
        node, _, rest = name.partition('.')
        key, targets = name, [n for n in SET_NODES if name in by_name(n)]
        if node in SET_NODES and rest:
            own = by_name(node)
            key = rest if rest in own else f'model.{rest}' if node == 'plant' else rest
            targets = [node] if key in own else []
        if key.startswith('model.'):
            # One model: the plant's constants are the controller's and the viz's too (a
            # plant unlike the controller's model is perturbation.*).
            targets = [n for n in SET_NODES if key in by_name(n)]
        recorder = {p.name for p in NODE_PARAMS['recorder']}
        if not targets and (key in recorder or node == 'recorder' and rest in recorder):
            raise ParameterError(f"{name}: the recorder's parameters are the run's (--record, "
                                 '--compression, --max-bag-size, --max-bag-duration)')
        if not targets or key in BUILT_IN:
            near = difflib.get_close_matches(name, every, n=3)
            raise ParameterError(f'{name}: no node of the set has this parameter'
                                 + (f' (did you mean {", ".join(near)}?)' if near else ''))
        if key in RUN_OPTIONS:
            raise ParameterError(f"{name}: {key} is the run's ({RUN_OPTIONS[key]})")
        for target in targets:
            param = by_name(target)[key]
            typed = _coerced(param, value)
            wrong = type_error(param, typed)
            if wrong:
                where = name if key == name else f'{name}: {key}'
                raise ParameterError(f'{where} {wrong}')
            routed.setdefault(target, {})[key] = typed
    return routed


def load_scenario(scenario: str = 'upright', **overrides) -> Scenario:
    """
    Return the scenario of a name or params file; `overrides` replace plant-level settings.

    Recognised overrides: controller (name), integrator, dt, duration, and `parameters`, the
    `--set` assignments {name: value} (`route_assignments`: ``gptsmc.variant``,
    ``model.mass``, ``perturbation.saturation``, ...), applied to the nodes that declare them.
    """
    path = scenario_path(scenario)
    values = read_params_file(path)
    routed = route_assignments(overrides.get('parameters') or {})
    values = {node: {**node_values, **routed.get(node, {})}
              for node, node_values in values.items()}
    plant_values = dict(values['plant'])
    controller_values = dict(values['controller'])
    for key in ('integrator', 'dt', 'duration'):
        if overrides.get(key) is not None:
            plant_values[key] = overrides[key]
    if overrides.get('controller') is not None:
        controller_values['controller'] = overrides['controller']
    values = {**values, 'plant': plant_values, 'controller': controller_values}
    loaded = Scenario(
        name=path.stem,
        plant=plant_from_values(plant_values),
        initial_state=initial_state_from_values(plant_values),
        reference=reference_from_values(values['reference']),
        controller=controller_from_values(controller_values),
        dt=time_step(plant_values),
        duration=checks.non_negative('duration', _get(plant_values, 'duration')),
        integrator=integrator_from_values(plant_values),
        perturbation=perturbation_from_values(plant_values),
        values=values)
    check_ranges(path, values)
    return loaded
