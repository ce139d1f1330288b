"""Docstrings as ament_pep257 checks them."""

from ament_pep257.main import main
import pytest


@pytest.mark.linter
@pytest.mark.pep257
def test_pep257():
    rc = main(argv=['pendulum3d_ros', 'test', 'launch', 'benchmarks', 'setup.py',
                    'doc/reference_pages.py'])
    assert rc == 0, 'Found code style errors / warnings'
