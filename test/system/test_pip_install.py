"""
`pip install` of the repository into a fresh virtual environment, as from a git URL.

A copy of the repository (as test_colcon_build copies it) is installed with the environment's
own pip into a new venv (no system site-packages, nothing of this one's), at the tested
versions (`-c constraints.txt`); pip takes the wheels from its cache or its index. First the
package alone: `pendulum3d simulate` works, and `pendulum3d run`, which needs rclpy, says so in
one line and how to get it. Then with the `ros` extra (the Jazzy wheels): `pendulum3d run`
closes the loop over DDS. Nothing of this checkout's environment leaks in: PYTHONPATH,
AMENT_PREFIX_PATH and VIRTUAL_ENV are dropped, and the commands run outside the checkout.
Neither starts a node but the last; the installs take about a minute each on a warm cache.
"""

import json
import os
from pathlib import Path
import shutil
import subprocess
import sys

from helpers.paths import REPO
from pendulum3d_ros.ros.environment import ros_environment
import pytest
from system.test_colcon_build import COPY_IGNORE

INSTALL_TIMEOUT = 600


def _clean_environment() -> dict:
    return {name: value for name, value in os.environ.items()
            if name not in ('PYTHONPATH', 'AMENT_PREFIX_PATH', 'VIRTUAL_ENV', 'PYTHONHOME',
                            '_ROS_WHEELS_BOOTSTRAP_COMPLETE', 'LD_LIBRARY_PATH')
            and not name.startswith('COLCON_')}


def _pip_install(venv: Path, requirement: str) -> None:
    done = subprocess.run(
        [str(venv / 'bin' / 'python'), '-m', 'pip', 'install', '--quiet',
         '--disable-pip-version-check', '-c', str(REPO / 'constraints.txt'), requirement],
        env=_clean_environment(), capture_output=True, text=True, timeout=INSTALL_TIMEOUT)
    assert done.returncode == 0, f'pip install {requirement}:\n{done.stdout}\n{done.stderr}'


@pytest.fixture(scope='module')
def venv(tmp_path_factory):
    """Return a fresh venv holding `pip install REPO` (the package and what it requires)."""
    root = tmp_path_factory.mktemp('pip_install')
    shutil.copytree(REPO, root / 'src', ignore=COPY_IGNORE)
    subprocess.run([sys.executable, '-m', 'venv', str(root / 'venv')], check=True,
                   env=_clean_environment(), timeout=120)
    _pip_install(root / 'venv', str(root / 'src'))
    return root / 'venv'


def _pendulum3d(venv: Path, *argv, cwd: Path, env=None):
    return subprocess.run([str(venv / 'bin' / 'pendulum3d'), *map(str, argv)], cwd=cwd,
                          env=env or _clean_environment(), capture_output=True, text=True,
                          timeout=300)


def test_the_package_alone_simulates(venv, tmp_path):
    done = _pendulum3d(venv, 'simulate', '--scenario', 'tracking', '--duration', '0.05',
                       '--json', 'out.json', cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert json.loads((tmp_path / 'out.json').read_text())['steps'] == 50
    # None of the ROS wheels came with it.
    listed = subprocess.run([str(venv / 'bin' / 'python'), '-m', 'pip', 'list'],
                            capture_output=True, text=True, env=_clean_environment())
    assert 'ros-jazzy-rclpy' not in listed.stdout and 'PyYAML' in listed.stdout


def test_without_rclpy_run_says_what_is_missing_in_one_line(venv, tmp_path):
    done = _pendulum3d(venv, 'run', '--duration', '0.1', cwd=tmp_path)
    assert done.returncode == 2, done.stderr
    assert 'Traceback' not in done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('pendulum3d: error: this command needs ROS'), (
        done.stderr)
    assert "pip install 'pendulum3d_ros[ros]'" in lines[0]


def test_with_the_ros_extra_run_closes_the_loop(venv, tmp_path, domain_id):
    _pip_install(venv, f'{venv.parent / "src"}[ros]')
    env = ros_environment(domain_id, base=_clean_environment())
    env.pop('AMENT_PREFIX_PATH')            # the venv's own, as a user's shell has it
    env.pop('FASTRTPS_DEFAULT_PROFILES_FILE')   # this checkout's profile: the venv has one
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    done = _pendulum3d(venv, 'run', '--duration', '0.1', '--json', 'run.json', cwd=tmp_path,
                       env=env)
    assert done.returncode == 0, done.stderr
    summary = json.loads((tmp_path / 'run.json').read_text())
    assert summary['steps'] == 100
