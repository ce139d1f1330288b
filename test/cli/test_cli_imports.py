"""
What each `pendulum3d` command imports: the ROS-free ones never load rclpy.

Each command runs in a fresh interpreter through a wrapper that calls the CLI's `main` and
then reports, as the last line of stderr, which of the heavy modules ended up in
``sys.modules``. Start times are measured by benchmarks/speed/cli_start.py, not here.
"""

import json
from pathlib import Path
import subprocess
import sys

from helpers.bags import write_decaying_run
import pytest

HEAVY = ('rclpy', 'matplotlib', 'numpy', 'mcap', 'pendulum3d_ros.analysis.study')
WRAPPER = """
import json, sys
{preamble}
from pendulum3d_ros.cli.main import main
try:
    code = main(sys.argv[1:])
except SystemExit as done:
    code = done.code
print(json.dumps({{'code': code, 'loaded': [m for m in {heavy!r} if m in sys.modules]}}),
      file=sys.stderr)
"""


def loaded_by(argv, preamble='', cwd=None) -> set:
    """Run `pendulum3d ARGV` in a new interpreter; return the heavy modules it loaded."""
    done = subprocess.run(
        [sys.executable, '-c', WRAPPER.format(preamble=preamble, heavy=HEAVY), *map(str, argv)],
        capture_output=True, text=True, timeout=300, cwd=cwd)
    report = json.loads(done.stderr.strip().splitlines()[-1])
    assert report['code'] == 0, done.stdout + done.stderr
    return set(report['loaded'])


@pytest.fixture(scope='module')
def run_bag(tmp_path_factory) -> Path:
    """Return a bag of 20 control steps: /x1, /s (Vector3Stamped) and /torque."""
    return write_decaying_run(tmp_path_factory.mktemp('cli') / 'run', 20, 0.5, '0.01')


@pytest.mark.parametrize('argv, allowed', [
    (['simulate', '--help'], set()),
    (['compare', '--help'], set()),
    (['study', 'montecarlo', '--help'], set()),
    (['study', 'sweep', '--help'], set()),
    (['study', 'compare', '--help'], set()),
    (['run', '--help'], set()),
    (['param', 'get', '--help'], set()),
    (['bag', '--help'], {'mcap'}),
    (['bag', 'plot', '--help'], {'mcap'}),
    (['bag', 'play', '--help'], {'mcap'}),
    (['--help'], {'mcap'}),
])
def test_help_imports_no_implementation(argv, allowed):
    assert loaded_by(argv) <= allowed


def test_simulate_runs_without_ros_nor_the_bag_floor(tmp_path):
    loaded = loaded_by(['simulate', '--duration', '0.02', '--json', tmp_path / 's.json'])
    assert loaded == set()
    assert json.loads((tmp_path / 's.json').read_text())['steps'] == 20


def test_study_runs_without_ros(tmp_path):
    loaded = loaded_by(['study', 'montecarlo', '--n', '2', '--duration', '0.02',
                        '--workers', '1', '--no-progress', '--json', tmp_path / 'mc.json'])
    assert 'rclpy' not in loaded and 'pendulum3d_ros.analysis.study' in loaded
    assert json.loads((tmp_path / 'mc.json').read_text())


@pytest.mark.parametrize('command', ['info', 'metrics'])
def test_bag_info_and_metrics_run_without_ros(run_bag, command):
    assert 'rclpy' not in loaded_by(['bag', command, run_bag])


def test_the_wrapper_sees_rclpy_when_it_is_loaded(run_bag):
    # The control: the same wrapper, with the node floor's wire module loaded first.
    loaded = loaded_by(['bag', 'info', run_bag],
                       preamble='import pendulum3d_ros.ros.cdr_templates')
    assert 'rclpy' in loaded
