"""
Shared fixtures (DDS domains of their own), and each test's tier set by its folder.

Every test under a `dds/` folder starts nodes over DDS (marker `dds`); every test under
`system/` tries the package as a whole (marker `system`). `make check` leaves both out.
The tiers run longest first (the system tests, the fault campaign leading, then the DDS tests),
so that parallel workers, each taking the next test when free, end together.
"""

import os
from pathlib import Path

from helpers.processes import claim_domains
from pendulum3d_ros.ros import environment
import pytest

# Every node stays on loopback, in every test (and in this process: the package's profile).
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
environment.apply_to_this_process()
os.environ.setdefault('MPLBACKEND', 'Agg')

HERE = Path(__file__).resolve().parent
#: Folder name -> the marker every test below that folder gets.
TIERS = {'dds': pytest.mark.dds, 'system': pytest.mark.system}
#: The order the tiers run in; the fault campaign, the longest test, before all.
FIRST = ('test_faults.py', 'system', 'dds')


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(items):
    """Mark each test with the tier of the folders it is in (before -m selects)."""
    for item in items:
        folders = item.path.resolve().relative_to(HERE).parts[:-1]
        for folder in folders:
            if folder in TIERS:
                item.add_marker(TIERS[folder])
    items.sort(key=_rank)


def _rank(item) -> int:
    """Return where `item` runs: its place in FIRST, else after them (the sort is stable)."""
    parts = item.path.resolve().relative_to(HERE).parts
    return next((i for i, name in enumerate(FIRST) if name in parts), len(FIRST))


@pytest.fixture
def domain_id():
    """Return a ROS_DOMAIN_ID no other test, of this session or another, uses."""
    return claim_domains()


@pytest.fixture(scope='module')
def module_domain_id():
    """Return a ROS_DOMAIN_ID for the nodes a whole test module shares."""
    return claim_domains()
