"""The README fits on a few screens, and every command it marks runnable runs."""

import os
from pathlib import Path
import re
import subprocess
import sys

from helpers.paths import REPO
from pendulum3d_ros.plumbing.topic_table import markdown_table
from pendulum3d_ros.ros.environment import ros_environment

README = (REPO / 'README.md').read_text(encoding='utf-8')
# A fenced sh block right after `<!-- runnable -->` (offline) or `<!-- runnable: dds -->`.
BLOCK = re.compile(r'<!-- runnable(: dds)? -->\n```sh\n(.*?)```', re.S)


def blocks(dds: bool):
    """Return the runnable blocks of the README, offline ones or those that start nodes."""
    return [text for kind, text in BLOCK.findall(README) if bool(kind) == dds]


def run_block(text: str, folder: Path, env: dict) -> None:
    # `pendulum3d` is this interpreter running this checkout's command line, as the console
    # script that `make setup` or colcon installs would.
    bin_dir = folder / '.bin'
    bin_dir.mkdir(exist_ok=True)
    shim = bin_dir / 'pendulum3d'
    shim.write_text(f'#!/bin/sh\nexec "{sys.executable}" -m pendulum3d_ros.cli "$@"\n')
    shim.chmod(0o755)
    env = {**env, 'PATH': str(bin_dir) + os.pathsep + env['PATH'],
           'PYTHONPATH': os.pathsep.join(filter(None, (str(REPO), env.get('PYTHONPATH'))))}
    result = subprocess.run(['bash', '-e', '-o', 'pipefail', '-c', text], cwd=folder, env=env,
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, (
        f'{text}\nexit {result.returncode}\n{result.stdout}\n{result.stderr}')


def test_the_readme_is_at_most_300_lines():
    assert len(README.splitlines()) <= 300


def test_the_readme_marks_runnable_blocks_of_both_kinds():
    assert blocks(dds=False) and blocks(dds=True)
    assert README.count('<!-- runnable') == len(BLOCK.findall(README)), (
        'a runnable marker not followed by a ```sh block')


def test_the_readme_shows_the_topic_table():
    assert markdown_table() in README


def test_the_offline_commands_run(tmp_path):
    for text in blocks(dds=False):
        run_block(text, tmp_path, dict(os.environ))
    assert (tmp_path / 'upright.json').is_file()


def test_the_commands_over_dds_run(tmp_path, domain_id):
    for text in blocks(dds=True):
        run_block(text, tmp_path, ros_environment(domain_id))
    assert (tmp_path / 'my_bag' / 'metadata.yaml').is_file()
    assert (tmp_path / 'metrics.json').is_file()
    assert (tmp_path / 'my_window' / 'metadata.yaml').is_file()
