"""
Declaring a node's parameters, with descriptors, ranges and read-only flags, from the core's.

The parameters are the core's (`core.node_param_table`, the fields of its dataclasses): `specs`
gives a node's, `declare` declares them all (rclpy enforces the ranges), `values` reads them
back as a flat dict for the core's `*_from_values`. A parameter declared by its type only
(`param.STRING`, `param.STRINGS`: the recorder's output, topics) has no value until given.
`ExplainedRefusals` makes rclpy's own refusals name the parameter and the value too;
`numbers_from_text` lets `ros2 param load` set a small double, and an integer set a double.
"""

import re
from typing import List, Optional, Sequence

from pendulum3d_ros.core.exceptions import BadMessage, ParameterError
from pendulum3d_ros.core.node_param_table import NODE_PARAMS
from pendulum3d_ros.core.param_field import Param as Spec, Unset
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import InvalidParameterValueException, ParameterUninitializedException
from rclpy.parameter import Parameter


def specs(node: str) -> List[Spec]:
    """Return the parameters of `node` (plant, controller, ..., recorder) as the core has them."""
    return list(NODE_PARAMS[node])


def descriptor(spec: Spec) -> ParameterDescriptor:
    text = spec.description
    if spec.low is not None:
        text += f' [{spec.low:g}, {spec.high:g}]'
    d = ParameterDescriptor(description=text, read_only=spec.read_only)
    if spec.low is not None and isinstance(spec.default, float):
        d.floating_point_range = [FloatingPointRange(from_value=float(spec.low),
                                                     to_value=float(spec.high), step=0.0)]
    elif spec.low is not None and isinstance(spec.default, int):
        d.integer_range = [IntegerRange(from_value=int(spec.low), to_value=int(spec.high),
                                        step=1)]
    return d


def value_texts(value) -> tuple:
    """Return the ways a refusal may write `value` (repr, str, %g)."""
    texts = {repr(value), str(value)}
    if isinstance(value, float):
        texts.add(f'{value:g}')
    return tuple(texts)


class ExplainedRefusals:
    """
    Node mixin: a refused parameter's reason names the parameter, the value and the rule.

    rclpy's type and read-only refusals ("Wrong parameter type, expected 'Type.DOUBLE' got
    'Type.STRING'") name neither the parameter nor the value: they are prefixed with both. The
    parameter service sets one parameter at a time, so the refusal is that parameter's.
    """

    def _set_parameters_atomically_common(self, parameter_list, *args, **kwargs):
        result = super()._set_parameters_atomically_common(parameter_list, *args, **kwargs)
        if not result.successful and len(parameter_list) == 1:
            name, value = parameter_list[0].name, parameter_list[0].value
            if name not in result.reason or not any(
                    t in result.reason for t in value_texts(value)):
                result.reason = f'{name} = {value!r} refused: {result.reason}'
        return result


#: How far a state or command may be stamped ahead of a node's sim time (/clock) [ns]: the
#: plant publishes /clock every clock_period steps, and topics arrive in any order.
MAX_LEAD_NS = 1_000_000_000


def check_lead(node, ns: int, what: str) -> None:
    """Refuse (BadMessage 'future') a stamp more than MAX_LEAD_NS after the node's clock."""
    now = node.get_clock().now().nanoseconds
    if ns > now + MAX_LEAD_NS:
        raise BadMessage('future', f'{what} stamped {ns * 1e-9:.3f} s, more than '
                         f'{MAX_LEAD_NS * 1e-9:g} s after the sim time {now * 1e-9:.3f} s')


def declare(node, specs: Sequence[Spec]) -> None:
    """
    Declare every spec on `node` (values from a params file override the defaults).

    A value given at start as ROS users write it is taken as its parameter's type (an integer
    for a double, ``-p plant:duration:=300``); one of another kind is refused naming the node,
    the parameter, the type and the value (ParameterError: one line, exit 2).
    """
    # rclpy 7.1 has no public view of the start-up values (params files, -p) before a
    # declaration checks their type against the default's; they are kept here.
    overrides = getattr(node, '_parameter_overrides', {})
    for s in specs:
        if s.name in overrides:
            overrides[s.name] = _typed_at_start(node, s, overrides[s.name])
    try:
        node.declare_parameters('', [(s.name, _default(s), descriptor(s)) for s in specs])
    except InvalidParameterValueException as error:     # a start-up value out of its range
        raise ParameterError(f'node {node.get_name()}: {error}') from None
    node.add_pre_set_parameters_callback(lambda changed: numbers_from_text(node, changed))


_TYPES = {bool: Parameter.Type.BOOL, int: Parameter.Type.INTEGER,
          float: Parameter.Type.DOUBLE, str: Parameter.Type.STRING}


_UNSET_TYPES = {'string': Parameter.Type.STRING, 'string array': Parameter.Type.STRING_ARRAY}


def _declared_type(spec: Spec):
    if isinstance(spec.default, Unset):
        return _UNSET_TYPES[spec.default.kind]
    if isinstance(spec.default, (tuple, list)):
        strings = spec.default and all(isinstance(v, str) for v in spec.default)
        return Parameter.Type.STRING_ARRAY if strings else Parameter.Type.DOUBLE_ARRAY
    return _TYPES[type(spec.default)]


def _typed_at_start(node, spec: Spec, given: Parameter) -> Parameter:
    """Return the start-up value `given` as `spec`'s type, or raise ParameterError."""
    wanted = _declared_type(spec)
    value = _spelled(wanted, given)
    if value is None:
        value = _widened(wanted, given)
    if value is not None:
        return Parameter(spec.name, wanted, value)
    if given.type_ == wanted:
        return given
    raise ParameterError(f'node {node.get_name()}: parameter {spec.name} must be a '
                         f'{_kind_name(wanted)}, got {given.value!r} '
                         f'({_kind_name(given.type_)})')


def _kind_name(kind) -> str:
    return kind.name.lower().replace('_', ' ')


def _widened(declared, parameter: Parameter):
    """Return an integer (array) as the double (array) `declared` wants, else None."""
    if declared == Parameter.Type.DOUBLE and parameter.type_ == Parameter.Type.INTEGER:
        return float(parameter.value)
    if declared == Parameter.Type.DOUBLE_ARRAY and parameter.type_ == Parameter.Type.INTEGER_ARRAY:
        return [float(v) for v in parameter.value]
    return None


# A decimal number as YAML 1.1 and 1.2 and Python's str() of a float write it.
_NUMBER = re.compile(r'[-+]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][-+]?[0-9]+)?')


def _numbers(texts) -> Optional[List[float]]:
    """Return the floats `texts` spell, or None if one of them is not a number."""
    texts = [t.strip() for t in texts]
    return [float(t) for t in texts] if all(_NUMBER.fullmatch(t) for t in texts) else None


def numbers_from_text(node, changed: List[Parameter]) -> List[Parameter]:
    """
    Pre-set callback: a text that spells a number, for a double (array) parameter, is that number.

    rclpy's params-file reader (`parameter_dict_from_yaml_file`, which `ros2 param load` calls)
    writes each value it read back as text with str() and reads that text as YAML again; str()
    writes a double below 1e-4 or from 1e16 in magnitude with an exponent and no point
    (`1e-06`), which YAML 1.1 reads as a string, so `gptsmc.delta: 1.0e-6` arrives as the string
    '1e-06' however the file spells it (ros2/rclpy#1672). Every other value passes unchanged.
    """
    fixed = []
    for parameter in changed:
        declared = (node.get_parameter(parameter.name).type_
                    if node.has_parameter(parameter.name) else None)
        value = _spelled(declared, parameter)
        if value is None:
            value = _widened(declared, parameter)       # ros2 param set /controller k 1
        fixed.append(parameter if value is None else Parameter(parameter.name, declared, value))
    return fixed


def _spelled(declared, parameter: Parameter):
    """Return the number(s) a text parameter spells for a `declared` double (array), or None."""
    if parameter.type_ == Parameter.Type.STRING and declared == Parameter.Type.DOUBLE:
        numbers = _numbers([parameter.value])
        return None if numbers is None else numbers[0]
    if declared == Parameter.Type.DOUBLE_ARRAY:
        if parameter.type_ == Parameter.Type.STRING_ARRAY:
            return _numbers(parameter.value)
        if parameter.type_ == Parameter.Type.STRING:
            # A list mixing str()'s two forms ([0.0, 1e-06]) arrives as one string.
            return _numbers(parameter.value.strip().removeprefix('[').removesuffix(']')
                            .split(','))
    return None


def _default(spec: Spec):
    """Return what rclpy declares `spec` with: its value, or its type when it has none."""
    value = spec.default
    if isinstance(value, Unset):
        return _declared_type(spec)
    if isinstance(value, (tuple, list)):
        return (list(value) if _declared_type(spec) == Parameter.Type.STRING_ARRAY
                else [float(v) for v in value])
    return value


def values(node, specs: Sequence[Spec]) -> dict:
    """Return {name: value} of the declared specs (None: declared by type, not given)."""
    found = {}
    for s in specs:
        try:
            found[s.name] = node.get_parameter(s.name).value
        except ParameterUninitializedException:
            found[s.name] = None
    return found


def plot_step(ns: int, dt_ns: int, period: int) -> bool:
    """Return True if the step stamped `ns` publishes the plot-only topics."""
    return (ns // dt_ns) % period == 0
