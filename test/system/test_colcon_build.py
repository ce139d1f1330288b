"""
`colcon build` of this package in a fresh workspace, then the installed package at work.

The repository root is the package. A copy of it (without .venv, .git and build output) goes to
`<tmp>/src/pendulum3d_ros`; colcon builds it with its logs, build and install folders under
<tmp> and with HOME and COLCON_HOME pointed at <tmp>, so the user's own colcon settings and
home play no part. The installed environment is then made as `install/setup.sh` would make
it, but without a shell: the package's `share/pendulum3d_ros/package.dsv` hooks are applied
(PYTHONPATH, AMENT_PREFIX_PATH prepended).
"""

import json
import os
from pathlib import Path
import shutil
import subprocess
import sys

from helpers.paths import REPO
from pendulum3d_ros.bag.layout import LAYOUT_NAME, layout_text
from pendulum3d_ros.core.config import load_scenario
from pendulum3d_ros.core.simulation import simulate
import pytest

PACKAGE = 'pendulum3d_ros'
EXECUTABLES = ('plant', 'controller', 'reference', 'recorder', 'composed', 'viz', 'pendulum3d')
COPY_IGNORE = shutil.ignore_patterns(
    '.venv', '.git', 'build', 'install', 'log', 'runs', '*.egg-info', '__pycache__',
    '.pytest_cache', '.mypy_cache')
QUIET = ('console_start_end-', 'console_stderr-', 'status-', 'summary-',
         'desktop_notification-', 'terminal_title-')
BUILD_TIMEOUT = 300


def _colcon() -> str:
    # colcon is pinned in requirements.txt: it must be beside this interpreter, or on PATH.
    beside = Path(sys.executable).with_name('colcon')
    found = str(beside) if beside.exists() else shutil.which('colcon')
    assert found, f'colcon is not installed beside {sys.executable} nor on PATH'
    return found


def _build_environment(workspace: Path) -> dict:
    env = dict(os.environ)
    for name in list(env):
        if name.startswith('COLCON_') or name == 'PYTHONPATH':
            del env[name]
    env['HOME'] = str(workspace / 'home')
    env['COLCON_HOME'] = str(workspace / 'colcon_home')
    env['PATH'] = os.pathsep.join([str(Path(sys.executable).parent), env.get('PATH', '')])
    env['AMENT_PREFIX_PATH'] = env.get('AMENT_PREFIX_PATH') or sys.prefix
    return env


def _apply_dsv(prefix: Path, dsv: Path, env: dict) -> None:
    # The colcon hook format: `source;<relative .dsv>` or `prepend-non-duplicate;VAR;<rel>`.
    for line in dsv.read_text().splitlines():
        kind, _, rest = line.partition(';')
        if kind == 'source' and rest.endswith('.dsv'):
            _apply_dsv(prefix, prefix / rest, env)
        elif kind in ('prepend-non-duplicate', 'prepend-non-duplicate-if-exists'):
            name, _, relative = rest.partition(';')
            value = str(prefix / relative) if relative else str(prefix)
            present = [p for p in env.get(name, '').split(os.pathsep) if p and p != value]
            env[name] = os.pathsep.join([value] + present)


@pytest.fixture(scope='module')
def workspace(tmp_path_factory):
    """Build a copy of the repository with colcon; return the workspace path."""
    colcon = _colcon()
    root = tmp_path_factory.mktemp('colcon_ws')
    shutil.copytree(REPO, root / 'src' / PACKAGE, ignore=COPY_IGNORE)
    (root / 'home').mkdir()
    command = [
        colcon, '--log-base', str(root / 'log'), 'build', '--base-paths', str(root / 'src'),
        '--build-base', str(root / 'build'), '--install-base', str(root / 'install'),
        '--event-handlers', *QUIET]
    done = subprocess.run(
        command, cwd=root, env=_build_environment(root), capture_output=True, text=True,
        timeout=BUILD_TIMEOUT)
    if done.returncode != 0:
        logs = sorted((root / 'log').glob('latest_build/*/stdout_stderr.log'))
        tail = '\n'.join(log.read_text()[-3000:] for log in logs)
        pytest.fail(f'colcon build failed ({done.returncode}):\n{done.stdout}\n{done.stderr}\n'
                    f'{tail}')
    return root


@pytest.fixture(scope='module')
def prefix(workspace):
    """Return the package's install prefix."""
    return workspace / 'install' / PACKAGE


@pytest.fixture(scope='module')
def installed_environment(prefix):
    """Return os.environ with the package's hooks applied (what setup.sh would do)."""
    env = dict(os.environ)
    env.pop('PYTHONPATH', None)
    env['AMENT_PREFIX_PATH'] = env.get('AMENT_PREFIX_PATH') or sys.prefix
    _apply_dsv(prefix, prefix / 'share' / PACKAGE / 'package.dsv', env)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env.pop('FASTRTPS_DEFAULT_PROFILES_FILE', None)   # the source tree's: the install has one
    return env


def test_executables_are_installed_where_ros2_run_looks(prefix):
    for name in EXECUTABLES:
        path = prefix / 'lib' / PACKAGE / name
        assert path.is_file(), f'{path} missing'
        assert os.access(path, os.X_OK), f'{path} is not executable'
        # setup.cfg's install_scripts sends them to lib/<package>, not bin/.
        assert not (prefix / 'bin' / name).exists()


def test_ament_index_marker_and_share_files(prefix):
    share = prefix / 'share' / PACKAGE
    assert (prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / PACKAGE).is_file()
    assert (share / 'package.xml').read_text() == (REPO / 'package.xml').read_text()
    source_configs = sorted(p.name for p in (REPO / 'config').glob('*.yaml'))
    assert source_configs, 'the repository has no config/*.yaml'
    assert sorted(p.name for p in (share / 'config').glob('*.yaml')) == source_configs
    for name in source_configs:
        assert (share / 'config' / name).read_text() == (REPO / 'config' / name).read_text()
    source_launch = sorted(p.name for p in (REPO / 'launch').glob('*.launch.py'))
    assert sorted(p.name for p in (share / 'launch').glob('*.launch.py')) == source_launch
    # The Foxglove layout (the recorder writes the same text next to every bag).
    assert (share / 'foxglove' / LAYOUT_NAME).read_text() == layout_text()


def test_hooks_put_the_installed_package_first(prefix, installed_environment):
    site = Path(installed_environment['PYTHONPATH'].split(os.pathsep)[0])
    assert site.is_relative_to(prefix) and (site / PACKAGE / '__init__.py').is_file()
    assert (site / PACKAGE / 'ros' / 'loopback_profile.xml').is_file()    # package_data
    assert installed_environment['AMENT_PREFIX_PATH'].split(os.pathsep)[0] == str(prefix)


def test_installed_package_and_share_directory_are_found(prefix, installed_environment):
    probe = (
        'import pendulum3d_ros\n'
        'from ament_index_python.packages import get_package_share_directory\n'
        'print(pendulum3d_ros.__file__)\n'
        f'print(get_package_share_directory({PACKAGE!r}))\n')
    done = subprocess.run(
        [sys.executable, '-c', probe], cwd=prefix, env=installed_environment,
        capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    module_file, share = done.stdout.split()
    assert Path(module_file).is_relative_to(prefix), 'imported a pendulum3d_ros from elsewhere'
    assert Path(share) == prefix / 'share' / PACKAGE


def test_installed_pendulum3d_help_runs(prefix, installed_environment):
    done = subprocess.run(
        [str(prefix / 'lib' / PACKAGE / 'pendulum3d'), '--help'], cwd=prefix,
        env=installed_environment, capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert 'usage: pendulum3d' in done.stdout
    assert 'param' in done.stdout


def test_installed_nodes_close_the_loop(prefix, installed_environment, domain_id, tmp_path):
    """`pendulum3d run` of the install starts install/lib/pendulum3d_ros/{plant,...}."""
    env = dict(installed_environment, ROS_DOMAIN_ID=str(domain_id))
    out = tmp_path / 'summary.json'
    done = subprocess.run(
        [str(prefix / 'lib' / PACKAGE / 'pendulum3d'), 'run', '--scenario', 'upright',
         '--duration', '0.3', '--json', str(out), '--logs', str(tmp_path / 'logs')],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    for node in ('plant', 'controller', 'reference'):
        first = (tmp_path / 'logs' / f'{node}.log').read_text().splitlines()[0]
        assert first.startswith(f'$ {prefix / "lib" / PACKAGE / node} --ros-args'), first
    summary = json.loads(out.read_text())
    offline = simulate(load_scenario('upright', duration=0.3)).summary
    assert summary['steps'] == offline['steps'] == 300
    for key in ('final_attitude_error', 'max_sliding_norm', 'peak_torque_norm'):
        assert summary[key] == offline[key], key
