"""The floors' import contract (.importlinter): kept by the tree, broken by an upward import."""

from pathlib import Path
import shutil
import subprocess
import sys

from helpers.paths import REPO
import pytest

LINT_IMPORTS = Path(sys.executable).with_name('lint-imports')


def lint_imports(tree: Path) -> subprocess.CompletedProcess:
    return subprocess.run([str(LINT_IMPORTS), '--no-cache'], cwd=tree, capture_output=True,
                          text=True, timeout=120, env={'PYTHONPATH': str(tree), 'PATH': ''})


def test_the_tree_keeps_the_contract():
    done = lint_imports(REPO)
    assert done.returncode == 0, done.stdout + done.stderr
    assert 'Contracts: 2 kept, 0 broken.' in done.stdout


@pytest.mark.parametrize('module, line, contract', [
    ('core/plant.py', 'from pendulum3d_ros.bag import reader', 'Floors'),
    ('core/plant.py', 'from pendulum3d_ros.plumbing import cdr', 'Floors'),
    ('plumbing/cdr.py', 'from pendulum3d_ros.bag import reader', 'Floors'),
    ('plumbing/plant_loop.py', 'import rclpy', 'never import rclpy'),
    ('bag/reader.py', 'import rclpy', 'never import rclpy'),
    ('core/attitude.py', 'from geometry_msgs.msg import Vector3', 'never import rclpy'),
])
def test_an_upward_or_ros_import_breaks_it(tmp_path, module, line, contract):
    shutil.copytree(REPO / 'pendulum3d_ros', tmp_path / 'pendulum3d_ros')
    shutil.copy(REPO / '.importlinter', tmp_path)
    target = tmp_path / 'pendulum3d_ros' / module
    target.write_text(target.read_text() + f'\n{line}  # noqa\n')
    done = lint_imports(tmp_path)
    assert done.returncode == 1, done.stdout
    assert f'{contract}' in done.stdout and 'BROKEN' in done.stdout
    assert '1 broken' in done.stdout
