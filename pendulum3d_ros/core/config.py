"""
Scenarios from ROS params files (``config/*.yaml``), shared by the nodes and the simulator.

A params file has one block per node (``plant``, ``controller``, ``reference``) and a
wildcard block ``/**`` whose values every node receives (the model constants, use_sim_time).
Nested keys flatten with dots, as rcl does: ``gptsmc: {T_c: 4.0}`` is the parameter
``gptsmc.T_c``. The functions ``*_from_values`` turn such flat values into the core's
dataclasses; the nodes call the same functions on their parameters.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
import os
from pathlib import Path
from typing import Dict

from pendulum3d_ros.core import checks
from pendulum3d_ros.core.attitude import euler123_to_mrp
from pendulum3d_ros.core.controllers import ControllerConfig, parse_enum
from pendulum3d_ros.core.exceptions import ConfigError, ParameterError
from pendulum3d_ros.core.plant import Disturbance, Integrator, PlantParams, State
from pendulum3d_ros.core.reference import (ConstantReference, Reference, ReferenceKind,
                                           SinusoidReference)
import yaml

PACKAGE = 'pendulum3d_ros'
SCENARIOS = ('upright', 'tracking')
NODES = ('plant', 'controller', 'reference')

Values = Dict[str, object]


def config_dir() -> Path:
    """Return the folder of the scenario files: the installed share dir, else the source tree."""
    source = Path(__file__).resolve().parents[2] / 'config'
    if source.is_dir():
        return source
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


def read_params_file(path: os.PathLike) -> Dict[str, Values]:
    """Return {node_name: {flat_parameter: value}} with the ``/**`` block merged in."""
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
        nodes[str(node).lstrip('/')] = values
    common = nodes.pop('**', {})
    return {node: {**common, **nodes.get(node, {})} for node in set(nodes) | set(NODES)}


def _get(values: Values, name: str, default=None):
    if name in values:
        return values[name]
    if default is None:
        raise ConfigError(f'parameter {name!r} is missing')
    return default


def plant_from_values(values: Values) -> PlantParams:
    """Return the plant constants from ``model.*`` and ``disturbance.*`` values."""
    inertia = list(_get(values, 'model.inertia'))
    if len(inertia) != 9:
        raise ParameterError(f'model.inertia must have 9 elements (row-major 3x3), '
                             f'got {len(inertia)}')
    disturbance = Disturbance(
        amplitude=_get(values, 'disturbance.amplitude', (0.0, 0.0, 0.0)),
        frequency=_get(values, 'disturbance.frequency', 0.0),
        phase=_get(values, 'disturbance.phase', (0.0, 0.0, 0.0)))
    try:
        return PlantParams(mass=_get(values, 'model.mass'),
                           inertia=(inertia[0:3], inertia[3:6], inertia[6:9]),
                           r_cm=_get(values, 'model.r_cm'), gravity=_get(values, 'model.gravity'),
                           disturbance=disturbance)
    except ParameterError as error:
        raise ParameterError(f'model.{error}') from None


def initial_state_from_values(values: Values) -> State:
    """Return (p0, w0) from ``initial.euler123_deg`` and ``initial.rate`` [rad/s]."""
    angles = checks.finite_vector('initial.euler123_deg', _get(values, 'initial.euler123_deg'))
    rate = checks.finite_vector('initial.rate', _get(values, 'initial.rate', (0.0, 0.0, 0.0)))
    return euler123_to_mrp(tuple(math.radians(a) for a in angles)), rate


def reference_from_values(values: Values) -> Reference:
    """Return the reference generator of ``shape`` (constant | sinusoid)."""
    shape = parse_enum(ReferenceKind, 'shape', _get(values, 'shape'))
    defaults = SinusoidReference()
    # Both shapes' values are checked, so that the unused one cannot hold a bad value.
    sinusoid = SinusoidReference(**{
        name: _get(values, f'sinusoid.{name}', getattr(defaults, name))
        for name in ('amplitude', 'frequency', 'phase', 'offset')})
    constant = ConstantReference(p=_get(values, 'constant.p', (0.0, 0.0, 0.0)))
    return constant if shape is ReferenceKind.CONSTANT else sinusoid


def controller_from_values(values: Values) -> ControllerConfig:
    """Return the controller configuration from ``controller`` and ``<law>.<gain>`` values."""
    relevant = {k: v for k, v in values.items()
                if k == 'controller' or k.split('.')[0] in ('gptsmc', 'gsmc', 'gfntsmc')}
    return ControllerConfig().with_values(relevant)


def time_step(values: Values) -> float:
    return checks.positive('dt', _get(values, 'dt'))


def integrator_from_values(values: Values) -> Integrator:
    return parse_enum(Integrator, 'integrator', _get(values, 'integrator', 'euler'))


@dataclass(frozen=True)
class Scenario:
    """Everything one closed-loop run needs, read from one params file."""

    name: str
    plant: PlantParams
    initial_state: State
    reference: Reference
    controller: ControllerConfig
    dt: float = 1e-3
    duration: float = 20.0         # [s] sim time; 0 runs until stopped (nodes only)
    integrator: Integrator = Integrator.EULER
    values: Dict[str, Values] = field(default_factory=dict, compare=False, repr=False)


def load_scenario(scenario: str = 'upright', **overrides) -> Scenario:
    """
    Return the scenario of a name or params file; `overrides` replace plant-level settings.

    Recognised overrides: controller (name), integrator, dt, duration, and `parameters`, a
    dict of controller parameters such as {'gptsmc.variant': 'printed'}.
    """
    path = scenario_path(scenario)
    values = read_params_file(path)
    plant_values = dict(values['plant'])
    controller_values = dict(values['controller'])
    for key in ('integrator', 'dt', 'duration'):
        if overrides.get(key) is not None:
            plant_values[key] = overrides[key]
    if overrides.get('controller') is not None:
        controller_values['controller'] = overrides['controller']
    controller_values.update(overrides.get('parameters') or {})
    values = {**values, 'plant': plant_values, 'controller': controller_values}
    return Scenario(
        name=path.stem,
        plant=plant_from_values(plant_values),
        initial_state=initial_state_from_values(plant_values),
        reference=reference_from_values(values['reference']),
        controller=controller_from_values(controller_values),
        dt=time_step(plant_values),
        duration=checks.non_negative('duration', _get(plant_values, 'duration')),
        integrator=integrator_from_values(plant_values),
        values=values)
