"""
The pip path's environment as an ament prefix: what `ros2 run` and `ros2 launch` look up.

`make setup` makes .venv (sys.prefix here) the package's prefix as `colcon build
--symlink-install` makes install/: setup.py's data_files (the marker in the ament index,
share/pendulum3d_ros with package.xml, config, launch, foxglove) as real folders holding one link
per file into the checkout, and the executables in lib/pendulum3d_ros. The lookups are
ament_index_python's, which ros2cli uses: `ros2 run` runs
get_package_prefix(package)/lib/package/EXECUTABLE, the launch file reads
get_package_share_directory(package), and `ros2 launch PACKAGE FILE` finds FILE by
ros2launch's get_share_file_path_from_package: an os.walk of the share folder, which follows no
link to a folder, so a folder linked whole is empty to it.
"""

from distutils.core import run_setup
import filecmp
import importlib.metadata
import os
from pathlib import Path
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ElementTree

from ament_index_python.packages import (get_package_prefix, get_package_share_directory,
                                         get_packages_with_prefixes)
from helpers.paths import REPO
import pendulum3d_ros
from pendulum3d_ros.ros.environment import ros_environment
import pytest
import setuptools  # noqa: F401 (before distutils: setuptools' own copy, as colcon runs it)

PACKAGE = 'pendulum3d_ros'
PREFIX = Path(sys.prefix)
EXECUTABLES = {'plant', 'controller', 'reference', 'recorder', 'composed', 'viz', 'pendulum3d'}


def _data_files() -> dict:
    """Return setup.py's data_files as {path in the prefix: source path in the checkout}."""
    cwd = os.getcwd()
    try:
        os.chdir(REPO)
        distribution = run_setup(str(REPO / 'setup.py'), stop_after='init')
    finally:
        os.chdir(cwd)
    return {f'{folder}/{Path(source).name}': REPO / source
            for folder, sources in distribution.data_files for source in sources}


def _walked(top: Path) -> dict:
    """Return {path relative to top: path} of the files os.walk finds, as ros2launch walks."""
    return {(Path(root) / name).relative_to(top).as_posix(): Path(root) / name
            for root, _, files in os.walk(top) for name in files}


@pytest.fixture(autouse=True)
def prefix_path(monkeypatch):
    """Look the package up in this environment's prefix only, as `make` exports it."""
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(PREFIX))


def test_the_ament_index_lists_the_package_in_the_environment():
    assert get_packages_with_prefixes().get(PACKAGE) == str(PREFIX)
    assert Path(get_package_prefix(PACKAGE)) == PREFIX


def test_ros2_run_finds_every_executable():
    folder = Path(get_package_prefix(PACKAGE)) / 'lib' / PACKAGE
    scripts = {e.name for e in importlib.metadata.distribution(PACKAGE).entry_points
               if e.group == 'console_scripts'}
    assert scripts == EXECUTABLES
    found = {p.name for p in folder.iterdir() if p.is_file() and os.access(p, os.X_OK)}
    assert EXECUTABLES <= found, f'missing from {folder}: {sorted(EXECUTABLES - found)}'
    # Run as `ros2 run pendulum3d_ros pendulum3d --help` would: the script's own interpreter.
    done = subprocess.run([str(folder / 'pendulum3d'), '--help'], capture_output=True,
                          text=True, timeout=60)
    assert done.returncode == 0 and 'usage: pendulum3d' in done.stdout, done.stderr


def test_the_share_folder_holds_what_colcon_installs():
    share = Path(get_package_share_directory(PACKAGE))
    assert share == PREFIX / 'share' / PACKAGE
    manifest = ElementTree.parse(share / 'package.xml').getroot()
    assert manifest.findtext('name') == PACKAGE
    assert manifest.findtext('export/build_type') == 'ament_python'
    # The walk follows no link to a folder: what it finds is in real folders, as colcon has it.
    installed = {f'share/{PACKAGE}/{path}': file for path, file in _walked(share).items()}
    marker = f'share/ament_index/resource_index/packages/{PACKAGE}'
    if (PREFIX / marker).is_file():
        installed[marker] = PREFIX / marker
    expected = _data_files()
    assert {f'share/{PACKAGE}/launch/pendulum3d.launch.py',
            f'share/{PACKAGE}/config/upright.yaml', marker} <= set(expected)
    assert sorted(installed) == sorted(expected)
    assert all(file.is_file() for file in installed.values())


def test_ros2_launch_finds_the_launch_file_by_package():
    # ros2launch.api.get_share_file_path_from_package, as `ros2 launch PACKAGE FILE` calls it.
    share = get_package_share_directory(PACKAGE)
    found = [os.path.join(root, name) for root, _, files in os.walk(share)
             for name in files if name == 'pendulum3d.launch.py']
    assert found == [os.path.join(share, 'launch', 'pendulum3d.launch.py')]


def test_the_share_folder_is_this_checkouts():
    share = Path(get_package_share_directory(PACKAGE))
    linked = (share / 'package.xml').resolve().parent
    if linked != REPO:
        # Worktrees sharing one .venv: `make setup` linked it into the checkout it ran in.
        pytest.skip(f'{PREFIX} is the ament prefix of {linked}, not of {REPO}')
    for path, source in _data_files().items():
        assert filecmp.cmp(PREFIX / path, source, shallow=False), path


def test_the_environment_names_its_ros_distro():
    # `ros2 doctor` warns when ROS_DISTRO is unset; a sourced Jazzy setup.bash sets it.
    assert pendulum3d_ros.ROS_DISTRO == 'jazzy'
    assert ros_environment(base={})['ROS_DISTRO'] == 'jazzy'        # every node's process
    assert ros_environment(base={'ROS_DISTRO': 'rolling'})['ROS_DISTRO'] == 'rolling'
    if not (PREFIX / '.ament-prefix').is_file():
        pytest.skip(f'{PREFIX} was not made by `make setup`')
    env = {k: v for k, v in os.environ.items() if k != 'ROS_DISTRO'}
    tried = []
    for shell, script in (('bash', 'activate'), ('fish', 'activate.fish'),
                          ('csh', 'activate.csh')):
        if shutil.which(shell) is None:
            continue
        done = subprocess.run(
            [shell, '-c', f'source {PREFIX / "bin" / script}; printf %s "$ROS_DISTRO"'],
            env=env, capture_output=True, text=True, timeout=60)
        assert (done.returncode, done.stdout) == (0, 'jazzy'), (script, done.stderr)
        tried.append(shell)
    assert 'bash' in tried
