"""
The pip path's environment as an ament prefix: what `ros2 run` and `ros2 launch` look up.

`make setup` makes .venv (sys.prefix here) the package's prefix as `colcon build` makes
install/: the marker in the ament index, share/pendulum3d_ros (package.xml, config, launch,
foxglove: links into the checkout) and the executables in lib/pendulum3d_ros. The lookups are
ament_index_python's, which ros2cli uses: `ros2 run` runs
get_package_prefix(package)/lib/package/EXECUTABLE, `ros2 launch` and the launch file read
get_package_share_directory(package).
"""

import filecmp
import importlib.metadata
import os
from pathlib import Path
import subprocess
import sys
import xml.etree.ElementTree as ElementTree

from ament_index_python.packages import (get_package_prefix, get_package_share_directory,
                                         get_packages_with_prefixes)
import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = 'pendulum3d_ros'
PREFIX = Path(sys.prefix)
EXECUTABLES = {'plant', 'controller', 'reference', 'recorder', 'composed', 'viz', 'pendulum3d'}
# What setup.py's data_files install under share/pendulum3d_ros (colcon's layout).
SHARED = {'config': '*.yaml', 'launch': '*.launch.py', 'foxglove': '*.json'}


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
    for folder, pattern in SHARED.items():
        assert sorted(p.name for p in (share / folder).glob(pattern)) == sorted(
            p.name for p in (ROOT / folder).glob(pattern)), folder
    assert (share / 'config' / 'upright.yaml').is_file()
    assert (share / 'launch' / 'pendulum3d.launch.py').is_file()


def test_the_share_folder_is_this_checkouts():
    share = Path(get_package_share_directory(PACKAGE))
    linked = (share / 'package.xml').resolve().parent
    if linked != ROOT:
        # Worktrees sharing one .venv: `make setup` linked it into the checkout it ran in.
        pytest.skip(f'{PREFIX} is the ament prefix of {linked}, not of {ROOT}')
    files = ['package.xml'] + [f'{folder}/{p.name}' for folder, pattern in SHARED.items()
                               for p in (ROOT / folder).glob(pattern)]
    _, mismatch, errors = filecmp.cmpfiles(share, ROOT, files, shallow=False)
    assert not mismatch and not errors, (mismatch, errors)
