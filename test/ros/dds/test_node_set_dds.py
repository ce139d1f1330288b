"""rcl gives each node its override of the node set over the scenario file."""


from pendulum3d_ros.ros.node_set import from_launch_arguments
import pytest
import rclpy
from ros.test_node_set import README_ARGS


@pytest.mark.parametrize('node, name, value', [
    ('controller', 'controller', 'gsmc'),
    ('controller', 'state_queue_depth', 1),
    ('plant', 'mode', 'realtime'),
    ('plant', 'wait_for_recorders', 1),
    ('recorder', 'custom_data', None),
    ('reference', 'dt', 0.002),
])
def test_rcl_gives_each_node_its_override_over_the_scenario_file(
        context, tmp_path, node, name, value):
    nodes = from_launch_arguments({**README_ARGS, 'record': str(tmp_path / 'B'),
                                   'mode': 'realtime', 'dt': '0.002'})
    files = nodes.params_files(nodes.write_overrides(tmp_path))
    arguments = ['--ros-args'] + [a for f in files for a in ('--params-file', f)]
    ros = rclpy.create_node(node, context=context, cli_args=arguments,
                            start_parameter_services=False,
                            automatically_declare_parameters_from_overrides=True)
    try:
        got = ros.get_parameter(name).value
        if name == 'custom_data':
            assert list(got) == nodes.overrides()['recorder']['custom_data']
            assert 'controller=gsmc' in got
        else:
            assert got == value
    finally:
        ros.destroy_node()
