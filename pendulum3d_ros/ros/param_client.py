"""
`pendulum3d param`: get, set, list and describe the parameters of a running node.

On the pip path there is no ros2cli; this module does what `ros2 param` does, through the
standard parameter services every rclpy node offers (rcl_interfaces/srv/SetParameters,
GetParameters, ListParameters, DescribeParameters).

A value typed on the command line is parsed as YAML into a ParameterValue by the rules of
`ros2 param set` (bool, integer, double, string, arrays of one of those). Unlike `ros2 param`,
which sends `4` as an integer and lets a double parameter refuse it ("Wrong parameter type"),
the value is first matched against the type the node declared (DescribeParameters): an integer
becomes a double for a double parameter, an integer array a double array, an empty list the
declared array type, and any text a string for a string parameter. Everything else is sent as
parsed, and the node's own checks (type, FloatingPointRange, on-set callback) decide.

The service calls live in `ParameterClient`, which other tools and tests call directly; it
uses a private rclpy context, so it works whether or not the caller has initialised rclpy
itself.
"""

import os
import time

from pendulum3d_ros.core.exceptions import Pendulum3dError
from pendulum3d_ros.ros import environment
from pendulum3d_ros.ros.environment import DEFAULT_TIMEOUT
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterDescriptor
from rcl_interfaces.msg import ParameterType
from rcl_interfaces.msg import ParameterValue
from rcl_interfaces.srv import DescribeParameters
from rcl_interfaces.srv import GetParameters
from rcl_interfaces.srv import ListParameters
from rcl_interfaces.srv import SetParameters
import rclpy
from rclpy.context import Context
from rclpy.exceptions import InvalidServiceNameException
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.parameter import parameter_value_to_python
import yaml


# How often the service's appearance is polled (rclpy's wait_for_service sleeps 0.25 s).
_POLL_PERIOD = 0.01

_TYPE_NAMES = {
    ParameterType.PARAMETER_NOT_SET: 'not set',
    ParameterType.PARAMETER_BOOL: 'boolean',
    ParameterType.PARAMETER_INTEGER: 'integer',
    ParameterType.PARAMETER_DOUBLE: 'double',
    ParameterType.PARAMETER_STRING: 'string',
    ParameterType.PARAMETER_BYTE_ARRAY: 'byte array',
    ParameterType.PARAMETER_BOOL_ARRAY: 'boolean array',
    ParameterType.PARAMETER_INTEGER_ARRAY: 'integer array',
    ParameterType.PARAMETER_DOUBLE_ARRAY: 'double array',
    ParameterType.PARAMETER_STRING_ARRAY: 'string array',
}

# The labels `ros2 param get` prints before a value.
GET_LABELS = {
    ParameterType.PARAMETER_BOOL: 'Boolean value is:',
    ParameterType.PARAMETER_INTEGER: 'Integer value is:',
    ParameterType.PARAMETER_DOUBLE: 'Double value is:',
    ParameterType.PARAMETER_STRING: 'String value is:',
    ParameterType.PARAMETER_BYTE_ARRAY: 'Byte values are:',
    ParameterType.PARAMETER_BOOL_ARRAY: 'Boolean values are:',
    ParameterType.PARAMETER_INTEGER_ARRAY: 'Integer values are:',
    ParameterType.PARAMETER_DOUBLE_ARRAY: 'Double values are:',
    ParameterType.PARAMETER_STRING_ARRAY: 'String values are:',
}

ARRAY_FIELDS = {
    ParameterType.PARAMETER_BOOL_ARRAY: 'bool_array_value',
    ParameterType.PARAMETER_INTEGER_ARRAY: 'integer_array_value',
    ParameterType.PARAMETER_DOUBLE_ARRAY: 'double_array_value',
    ParameterType.PARAMETER_STRING_ARRAY: 'string_array_value',
    ParameterType.PARAMETER_BYTE_ARRAY: 'byte_array_value',
}


class ParameterServiceError(Pendulum3dError, RuntimeError):
    """A node's parameter service cannot be reached or called."""


class ParameterServiceTimeout(ParameterServiceError, TimeoutError):
    """A node's parameter service did not appear or answer within the timeout."""


def type_name(parameter_type: int) -> str:
    """Return the name `ros2 param` uses for a ParameterType constant ('double', ...)."""
    return _TYPE_NAMES.get(parameter_type, f'unknown type {parameter_type}')


def parse_parameter_value(text: str) -> ParameterValue:
    """
    Parse a command-line value as YAML into a ParameterValue, as `ros2 param set` does.

    `true` is a bool, `4` an integer, `4.0` or `1e-3` a double, `[1, 2]` an integer array,
    `[a, b]` a string array, anything else (or anything YAML cannot parse) a string. One
    addition: a list of integers and doubles is a double array (ros2 sends it as a string).

    :param text: The value as typed.
    :return: The ParameterValue to send.
    """
    try:
        loaded = yaml.safe_load(text)
    except yaml.YAMLError:
        loaded = text
    value = ParameterValue()
    if isinstance(loaded, bool):
        value.type = ParameterType.PARAMETER_BOOL
        value.bool_value = loaded
    elif isinstance(loaded, int):
        value.type = ParameterType.PARAMETER_INTEGER
        value.integer_value = loaded
    elif isinstance(loaded, float):
        value.type = ParameterType.PARAMETER_DOUBLE
        value.double_value = loaded
    elif isinstance(loaded, list) and all(isinstance(v, bool) for v in loaded):
        value.type = ParameterType.PARAMETER_BOOL_ARRAY
        value.bool_array_value = loaded
    elif isinstance(loaded, list) and all(isinstance(v, int) for v in loaded):
        value.type = ParameterType.PARAMETER_INTEGER_ARRAY
        value.integer_array_value = loaded
    elif isinstance(loaded, list) and all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in loaded):
        value.type = ParameterType.PARAMETER_DOUBLE_ARRAY
        value.double_array_value = [float(v) for v in loaded]
    elif isinstance(loaded, list) and all(isinstance(v, str) for v in loaded):
        value.type = ParameterType.PARAMETER_STRING_ARRAY
        value.string_array_value = loaded
    else:
        value.type = ParameterType.PARAMETER_STRING
        value.string_value = loaded if isinstance(loaded, str) else text
    return value


def to_parameter_value(value) -> ParameterValue:
    """
    Return `value` as a ParameterValue: a ParameterValue as is, a Python value by its type.

    :param value: A ParameterValue, or a bool, int, float, str or list of one of those.
    :return: The ParameterValue.
    :raises ParameterServiceError: if rclpy cannot tell the parameter type of `value`.
    """
    if isinstance(value, ParameterValue):
        return value
    try:
        return Parameter('value', value=value).get_parameter_value()
    except TypeError as error:
        raise ParameterServiceError(
            f'cannot send {value!r} as a parameter value: {error}') from None


def coerce_to_declared(value: ParameterValue, descriptor: ParameterDescriptor,
                       text=None) -> ParameterValue:
    """
    Match a parsed value to the type a node declared, where that loses nothing.

    An integer becomes a double for a double parameter, an integer array a double array, an
    empty array the declared array type, a scalar its text for a string parameter. A
    dynamically typed parameter, or any other mismatch, is left for the node to judge.

    :param value: The value as parsed or given.
    :param descriptor: The node's descriptor of the parameter.
    :param text: The text `value` was parsed from, if any (kept as is for a string).
    :return: The value to send (`value` itself when nothing changes).
    """
    declared, given = descriptor.type, value.type
    if descriptor.dynamic_typing or declared in (given, ParameterType.PARAMETER_NOT_SET):
        return value
    coerced = ParameterValue(type=declared)
    if declared == ParameterType.PARAMETER_DOUBLE and given == ParameterType.PARAMETER_INTEGER:
        coerced.double_value = float(value.integer_value)
    elif (declared == ParameterType.PARAMETER_DOUBLE_ARRAY
          and given == ParameterType.PARAMETER_INTEGER_ARRAY):
        coerced.double_array_value = [float(v) for v in value.integer_array_value]
    elif (declared in ARRAY_FIELDS and given in ARRAY_FIELDS
          and len(getattr(value, ARRAY_FIELDS[given])) == 0):
        pass  # an empty list: the declared array type, empty
    elif declared == ParameterType.PARAMETER_STRING and given not in ARRAY_FIELDS:
        coerced.string_value = str(parameter_value_to_python(value)) if text is None else text
    else:
        return value
    return coerced


def absolute_node_name(node_name: str) -> str:
    """Return the fully qualified node name: `plant` → `/plant`."""
    return node_name if node_name.startswith('/') else '/' + node_name


class ParameterClient:
    """
    Calls the parameter services of one running node, from a private rclpy context.

    Use it as a context manager, or call `close()`. Every call waits at most `timeout` seconds
    for the service to appear and answer, then raises ParameterServiceTimeout.

    :param node_name: The node, `plant` or `/ns/plant`.
    :param timeout: Seconds to wait for each service call.
    :param domain_id: ROS domain; default: ROS_DOMAIN_ID of this process (else 0).
    """

    def __init__(self, node_name: str, timeout: float = DEFAULT_TIMEOUT, domain_id=None):
        self.node_name = absolute_node_name(node_name)
        self.timeout = float(timeout)
        environment.apply_to_this_process()     # loopback DDS, as the nodes have it
        self._context = Context()
        rclpy.init(context=self._context, domain_id=domain_id)
        try:
            self._node = rclpy.create_node(
                f'_pendulum3d_param_{os.getpid()}', context=self._context,
                start_parameter_services=False, enable_rosout=False)
            self._executor = SingleThreadedExecutor(context=self._context)
            self._executor.add_node(self._node)
        except BaseException:
            self._context.try_shutdown()
            raise
        self._clients = {}

    def __enter__(self):
        return self

    def __exit__(self, *exc_info):
        self.close()

    def close(self) -> None:
        """Destroy the node and shut the private context down."""
        if self._context.ok():
            self._executor.shutdown()
            self._node.destroy_node()
            self._context.try_shutdown()

    def _call(self, srv_type, suffix: str, request):
        service = f'{self.node_name}/{suffix}'
        client = self._clients.get(suffix)
        if client is None:
            try:
                client = self._node.create_client(srv_type, service)
            except InvalidServiceNameException as error:
                raise ParameterServiceError(
                    f'invalid node name {self.node_name!r}: {error}') from None
            self._clients[suffix] = client
        deadline = time.monotonic() + self.timeout
        while not client.service_is_ready():
            if time.monotonic() >= deadline:
                raise ParameterServiceTimeout(self._timeout_message(service, 'appear'))
            time.sleep(_POLL_PERIOD)
        future = client.call_async(request)
        self._executor.spin_until_future_complete(
            future, timeout_sec=max(deadline - time.monotonic(), 0.0))
        if not future.done():
            client.remove_pending_request(future)
            raise ParameterServiceTimeout(self._timeout_message(service, 'answer'))
        if future.exception() is not None:
            raise ParameterServiceError(
                f'call of {service} failed: {future.exception()}') from None
        return future.result()

    def _timeout_message(self, service: str, what: str) -> str:
        domain = self._context.get_domain_id()
        return (f'node {self.node_name} did not {what} within {self.timeout:g} s '
                f'(service {service}; ROS_DOMAIN_ID={domain}, {environment.discovery()}): '
                'is the node running?')

    def describe(self, names) -> dict:
        """Return {name: ParameterDescriptor} for the declared ones among `names`."""
        names = list(names)
        response = self._call(
            DescribeParameters, 'describe_parameters', DescribeParameters.Request(names=names))
        # The service answers with an empty list as soon as one name is not declared.
        return {d.name: d for d in response.descriptors if d.name in names}

    def get_values(self, names) -> dict:
        """Return {name: ParameterValue} for `names`; {} if any of them is not declared."""
        names = list(names)
        response = self._call(
            GetParameters, 'get_parameters', GetParameters.Request(names=names))
        return dict(zip(names, response.values)) if len(response.values) == len(names) else {}

    def get(self, names) -> dict:
        """Return {name: Python value} for `names`; {} if any of them is not declared."""
        return {n: parameter_value_to_python(v) for n, v in self.get_values(names).items()}

    def list_names(self, prefixes=(), depth: int = 0) -> list:
        """Return the sorted names of the node's parameters (all, or those under `prefixes`)."""
        request = ListParameters.Request(prefixes=list(prefixes), depth=depth)
        return sorted(self._call(ListParameters, 'list_parameters', request).result.names)

    def set_values(self, values: dict, coerce: bool = True, from_text: bool = False) -> dict:
        """
        Set parameters one by one, as `ros2 param set` does.

        :param values: {name: value}, each value a ParameterValue or a Python value; with
            `from_text`, each value is command-line text, parsed by `parse_parameter_value`.
        :param coerce: Match each value to the declared type first (see `coerce_to_declared`).
        :param from_text: Treat the values as command-line text.
        :return: {name: SetParametersResult} in the order given; `successful` is False and
            `reason` holds the node's words for every value it refused.
        """
        texts = {n: str(v) for n, v in values.items()} if from_text else {}
        parameters = [
            ParameterMsg(name=n, value=parse_parameter_value(texts[n]) if from_text
                         else to_parameter_value(v))
            for n, v in values.items()]
        if coerce:
            descriptors = {}
            for parameter in parameters:  # one by one: one undeclared name empties the answer
                descriptors.update(self.describe([parameter.name]))
            for parameter in parameters:
                if parameter.name in descriptors:
                    parameter.value = coerce_to_declared(
                        parameter.value, descriptors[parameter.name],
                        texts.get(parameter.name))
        response = self._call(
            SetParameters, 'set_parameters', SetParameters.Request(parameters=parameters))
        if len(response.results) != len(parameters):
            raise ParameterServiceError(
                f'{self.node_name} answered {len(response.results)} results '
                f'for {len(parameters)} parameters')
        results = {p.name: r for p, r in zip(parameters, response.results)}
        for name, result in results.items():
            # rclpy's reason for an undeclared name does not name it ('...parameter(s): []').
            if coerce and not result.successful and name not in descriptors:
                if name not in result.reason:
                    result.reason += f' ({name!r} is not declared by {self.node_name})'
        return results
