"""No dead code: vulture finds no function, method, property or class that nothing uses."""

import subprocess
import sys

from helpers.paths import REPO

# Called by a library by name, not by this code: foxglove-sdk's ServerListener.
CALLED_BY_NAME = ('on_subscribe',)
KINDS = ('unused function', 'unused method', 'unused class', 'unused property')


def test_vulture_finds_no_unused_function_method_class_or_property():
    # Attributes and variables are left out: dataclass fields and ROS message fields are read
    # by name (asdict, the CDR serializer), which vulture cannot see.
    found = subprocess.run(
        [sys.executable, '-m', 'vulture', 'pendulum3d_ros', 'launch', 'benchmarks', 'test',
         'doc/conf.py', '--min-confidence', '60', '--ignore-names', ','.join(CALLED_BY_NAME),
         '--ignore-decorators', '@pytest.fixture,@pytest.hookimpl'],
        cwd=REPO, capture_output=True, text=True, timeout=300)
    assert found.returncode in (0, 3), found.stderr          # 3: vulture found something
    dead = [line for line in found.stdout.splitlines() if any(k in line for k in KINDS)]
    assert dead == []
