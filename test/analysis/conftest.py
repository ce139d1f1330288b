"""The tuned file of a tiny `study tune`, shared by its offline tests and its DDS tests."""

import json

from pendulum3d_ros.cli.main import main
import pytest

# The paper's gains, in the first population, settle these starts within 3 s: feasible.
TINY = ['study', 'tune', '--controller', 'gptsmc', '--settle-within', '3.0', '--saturation',
        '400', '--n', '3', '--search-n', '2', '--generations', '1', '--popsize', '1',
        '--margin', '0.1', '--duration', '3.5', '--seed', '5', '--workers', '1',
        '--no-progress']


@pytest.fixture(scope='module')
def tuned(tmp_path_factory):
    """Return (the tuned params file, the tune's JSON report) of the TINY specification."""
    folder = tmp_path_factory.mktemp('tune')
    out, report = folder / 'tuned.yaml', folder / 'tuned.json'
    assert main(TINY + ['--fraction', '0.3', '--out', str(out), '--json', str(report)]) == 0
    return out, json.loads(report.read_text())
