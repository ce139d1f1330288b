"""
The batch engine's cross-checks (core/test_batch.py) hold under every CPU dispatch of numpy.

Each setting re-runs them in a subprocess with NPY_DISABLE_CPU_FEATURES: numpy's default
dispatch, each feature it dispatches to on this CPU disabled in turn, and all of them disabled.
"""

import os
import pickle
import re
import subprocess
import sys

from core import test_batch as cross_checks
from helpers.paths import REPO
import pytest

BATCH_TESTS = REPO / 'test' / 'core' / 'test_batch.py'


def dispatched_cpu_features():
    """Return the CPU features numpy dispatches to here: found, and not in its baseline."""
    # What numpy.show_runtime() lists as 'found' (numpy 2: numpy._core).
    from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__
    return [feature for feature in __cpu_dispatch__ if __cpu_features__.get(feature)]


def cross_check_count() -> int:
    """Return how many tests of core/test_batch.py the names in its CROSS_CHECKS select."""
    count = 0
    for name, test in vars(cross_checks).items():
        if name.startswith('test_') and any(mark in name for mark in cross_checks.CROSS_CHECKS):
            cases = 1
            for mark in getattr(test, 'pytestmark', []):
                if mark.name == 'parametrize':
                    cases *= len(mark.args[1])
            count += cases
    return count


def dispatch_settings():
    """
    Return [(id, NPY_DISABLE_CPU_FEATURES)]: default, each dispatched feature off, all off.

    Read from numpy at run time; settings that disable the same features are listed once.
    """
    features = dispatched_cpu_features()
    settings = [('default', ())] + [(f'without-{f}', (f,)) for f in features] + [
        ('baseline-only', tuple(features))]
    unique = {}
    for name, disabled in settings:
        unique.setdefault(frozenset(disabled), (name, ' '.join(disabled)))
    return list(unique.values())


@pytest.mark.timeout(900)
@pytest.mark.parametrize('disabled', [d for _, d in dispatch_settings()],
                         ids=[name for name, _ in dispatch_settings()])
def test_the_cross_checks_hold_under_every_cpu_dispatch(tmp_path, disabled):
    """
    Re-run the batch engine's cross-checks in a subprocess with numpy dispatching less.

    Where numpy dispatches no feature beyond its baseline there is only the default setting,
    and it still runs.
    """
    references = tmp_path / 'references.pickle'
    with open(references, 'wb') as stream:
        pickle.dump(cross_checks.scalar_references, stream)
    env = dict(os.environ, NPY_DISABLE_CPU_FEATURES=disabled,
               **{cross_checks.REFERENCES_ENV: str(references)})
    env.pop('NPY_ENABLE_CPU_FEATURES', None)       # numpy refuses both at once
    features = dispatched_cpu_features()
    still_on = subprocess.run(
        [sys.executable, '-c', 'import sys\n'
         'from numpy._core._multiarray_umath import __cpu_features__ as on\n'
         'print(" ".join(f for f in sys.argv[1:] if on[f]))', *features],
        env=env, capture_output=True, text=True, check=True).stdout.split()
    assert still_on == [f for f in features if f not in disabled.split()], (
        f'NPY_DISABLE_CPU_FEATURES="{disabled}" left {still_on} on')
    done = subprocess.run([sys.executable, '-m', 'pytest', '-q', '-p', 'no:cacheprovider',
                           '-k', ' or '.join(cross_checks.CROSS_CHECKS), str(BATCH_TESTS)],
                          cwd=REPO, env=env,
                          capture_output=True, text=True, timeout=850)
    output = done.stdout[-6000:] + done.stderr[-3000:]
    assert done.returncode == 0, f'NPY_DISABLE_CPU_FEATURES="{disabled}":\n{output}'
    passed = re.search(r'(\d+) passed', done.stdout)
    assert passed and int(passed.group(1)) == cross_check_count(), output
    assert 'skipped' not in done.stdout, output
