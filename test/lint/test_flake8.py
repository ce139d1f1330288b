"""flake8 as ament_flake8 configures it (99 columns, google import order, single quotes)."""

from ament_flake8.main import main_with_errors
import pytest


@pytest.mark.flake8
@pytest.mark.linter
def test_flake8():
    rc, errors = main_with_errors(argv=['pendulum3d_ros', 'test', 'launch', 'benchmarks',
                                        'doc/reference_pages.py',
                                        'setup.py'])
    assert rc == 0, f'Found {len(errors)} code style errors / warnings:\n' + '\n'.join(errors)
