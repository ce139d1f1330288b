"""Shared fixtures: a DDS domain of its own for every test that starts nodes."""

import itertools
import os

from pendulum3d_ros.ros import environment
import pytest

# Every node stays on loopback, in every test (and in this process: the package's profile).
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
environment.apply_to_this_process()
os.environ.setdefault('MPLBACKEND', 'Agg')

# Ten domains per test session, spread by process id so parallel sessions do not meet.
_DOMAINS = itertools.count(10 + (os.getpid() % 20) * 10)


@pytest.fixture
def domain_id():
    """Return a ROS_DOMAIN_ID no other test of this session uses."""
    return next(_DOMAINS)


@pytest.fixture(scope='module')
def module_domain_id():
    """Return a ROS_DOMAIN_ID for the nodes a whole test module shares."""
    return next(_DOMAINS)
