"""Environment for anything that starts a node: loopback DDS, a domain, the ament prefix."""

import os
import sys


def ros_environment(domain_id=None, base=None) -> dict:
    """
    Return a copy of `base` (default os.environ) ready for starting nodes.

    Discovery stays on loopback (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST). The domain is
    `domain_id` if given, else the caller's ROS_DOMAIN_ID, else one derived from the process
    id so parallel runs do not see each other. On the pip path AMENT_PREFIX_PATH is pointed at
    the virtual environment, where the wheels put share/<pkg>/msg/.
    """
    env = dict(os.environ if base is None else base)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    if domain_id is not None:
        env['ROS_DOMAIN_ID'] = str(domain_id)
    elif not env.get('ROS_DOMAIN_ID'):
        env['ROS_DOMAIN_ID'] = str(pick_domain_id())
    if not env.get('AMENT_PREFIX_PATH'):
        env['AMENT_PREFIX_PATH'] = sys.prefix
    return env


def pick_domain_id() -> int:
    """Return a domain id in 1..100 derived from this process id (0 is left to the user)."""
    return 1 + os.getpid() % 100


def apply_to_this_process(domain_id=None) -> None:
    """Make this process's own environment node-ready (see `ros_environment`)."""
    os.environ.update(ros_environment(domain_id))
