"""The committed params files load into nodes as `ros2 param load` loads them."""


from pendulum3d_ros.ros import param_declaration
from pendulum3d_ros.ros.nodes import controller
import pytest
import rclpy
from rclpy.parameter import Parameter, parameter_dict_from_yaml_file
from ros.test_params_files import FILES


def _load_like_ros2_param(node, path) -> dict:
    """Set `path` on `node` as `ros2 param load` does; return {name: (successful, reason)}."""
    results = {}
    for message in parameter_dict_from_yaml_file(str(path), True).values():
        if node.has_parameter(message.name):
            # The parameter service: one parameter at a time (parameter_service.py).
            result = node.set_parameters_atomically([Parameter.from_parameter_msg(message)])
            results[message.name] = (result.successful, result.reason)
    return results


@pytest.mark.parametrize('path', FILES, ids=lambda p: p.name)
def test_ros2_param_load_sets_every_law_parameter(context, path):
    node = rclpy.create_node('controller', context=context, start_parameter_services=False)
    try:
        param_declaration.declare(node, controller.SPECS)
        node.set_parameters([Parameter('gptsmc.delta', value=0.5)])
        results = _load_like_ros2_param(node, path)
        laws = {s.name for s in controller.LAW_SPECS}
        assert laws <= set(results)
        refused = {n: r for n, r in results.items() if n in laws and not r[0]}
        assert not refused, refused
        delta = node.get_parameter('gptsmc.delta')
        assert delta.type_ == Parameter.Type.DOUBLE and delta.value == 1e-6
    finally:
        node.destroy_node()


def test_texts_become_numbers_only_where_the_parameter_is_a_double(context):
    node = rclpy.create_node('typed', context=context, start_parameter_services=False)
    try:
        param_declaration.declare(node, [param_declaration.Spec('gain', 1.0, 'a double'),
                                         param_declaration.Spec('weights', (1.0, 2.0), 'doubles'),
                                         param_declaration.Spec('label', 'x', 'a string')])
        # Without the callback this is the refusal `ros2 param load` printed.
        bare = rclpy.create_node('bare', context=context, start_parameter_services=False)
        bare.declare_parameter('gain', 1.0)
        text = Parameter('gain', Parameter.Type.STRING, '1e-06')
        assert 'Wrong parameter type' in bare.set_parameters([text])[0].reason
        bare.destroy_node()
        assert node.set_parameters([text])[0].successful
        assert node.get_parameter('gain').value == 1e-6
        for value, expected in (('[0.0, 1e-06]', [0.0, 1e-6]), (['1e-05', '2e+20'], [1e-5, 2e20])):
            kind = Parameter.Type.STRING if isinstance(value, str) else Parameter.Type.STRING_ARRAY
            assert node.set_parameters([Parameter('weights', kind, value)])[0].successful
            assert list(node.get_parameter('weights').value) == expected
        for name, value in (('gain', 'fast'), ('gain', 'nan'), ('weights', '[1.0, x]')):
            result = node.set_parameters([Parameter(name, Parameter.Type.STRING, value)])[0]
            assert not result.successful and 'Wrong parameter type' in result.reason, value
        assert node.set_parameters([Parameter('label', value='1e-06')])[0].successful
        assert node.get_parameter('label').value == '1e-06'     # a string stays a string
    finally:
        node.destroy_node()
