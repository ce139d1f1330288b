"""Shared fixtures: DDS domains of their own for every test that starts nodes."""

import os

from helpers import claim_domains
from pendulum3d_ros.ros import environment
import pytest

# Every node stays on loopback, in every test (and in this process: the package's profile).
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
environment.apply_to_this_process()
os.environ.setdefault('MPLBACKEND', 'Agg')


@pytest.fixture
def domain_id():
    """Return a ROS_DOMAIN_ID no other test, of this session or another, uses."""
    return claim_domains()


@pytest.fixture(scope='module')
def module_domain_id():
    """Return a ROS_DOMAIN_ID for the nodes a whole test module shares."""
    return claim_domains()
