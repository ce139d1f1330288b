"""The node tests' rclpy context: private, on the test's own domain, this process's nodes."""

from pendulum3d_ros.ros import environment
import pytest
import rclpy
from rclpy.context import Context
from rclpy.signals import SignalHandlerOptions


@pytest.fixture
def context(domain_id, monkeypatch):
    """Return a private rclpy context on the test's domain (this process's nodes)."""
    env = environment.ros_environment(domain_id)
    for name in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE', 'AMENT_PREFIX_PATH',
                 'FASTRTPS_DEFAULT_PROFILES_FILE'):
        if name in env:
            monkeypatch.setenv(name, env[name])
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id, signal_handler_options=SignalHandlerOptions.NO)
    yield ctx
    rclpy.try_shutdown(context=ctx)
