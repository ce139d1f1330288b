"""
No dead code: vulture finds no function, method, property, class or module constant unused.

Twice: over the code alone (a definition only a test calls is dead code, the test with it),
then with the tests (a test helper nothing calls is dead too).
"""

import re
import subprocess
import sys

from helpers.paths import REPO as ROOT
import pytest

TESTS = 'test'


def _code() -> tuple:
    """Return the tree's Python outside the tests: its folders and top-level files."""
    tops = {p.relative_to(ROOT).parts[0] for p in ROOT.glob('*/**/*.py')} | {
        p.name for p in ROOT.glob('*.py')}
    tops = {t for t in tops if not t.startswith('.') and not t.endswith('.egg-info')
            and t not in ('build', 'install', 'log', TESTS, 'doc')}
    return tuple(sorted(tops)) + tuple(str(p.relative_to(ROOT)) for p in sorted(
        (ROOT / 'doc').glob('*.py')))


CODE = _code()
# Called by name from outside this code, with who calls them.
CALLED_BY_NAME = {
    'on_subscribe': "foxglove-sdk's ServerListener",
    'generate_launch_description': '`ros2 launch`, in a launch file',
    # Eq. (37) as each law is built to produce it: the ground truth test_controllers holds
    # the closed loop's numerical s' to; it reads the law's own gains and terms.
    'designed_s_rate': 'test_controllers, as the specification of the laws',
}
KINDS = ('unused function', 'unused method', 'unused class', 'unused property')


def unused(paths, ignore=CALLED_BY_NAME) -> list:
    """Return vulture's unused functions, methods, classes and properties in `paths`."""
    # Attributes and variables are left out: dataclass fields and ROS message fields are read
    # by name (asdict, the CDR serializer), which vulture cannot see.
    found = subprocess.run(
        [sys.executable, '-m', 'vulture', *paths, '--min-confidence', '60',
         '--ignore-names', ','.join(ignore),
         '--ignore-decorators', '@pytest.fixture,@pytest.hookimpl'],
        cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert found.returncode in (0, 3), found.stderr          # 3: vulture found something
    return [line for line in found.stdout.splitlines()
            if any(k in line for k in KINDS) or _module_constant(line)]


def _module_constant(line: str) -> bool:
    """Tell whether vulture's `line` is an unused constant of a module (not a class's)."""
    found = re.match(r"(.+?):(\d+): unused variable '([A-Z][A-Z0-9_]*)'", line)
    if not found:
        return False
    path, number, name = found.groups()
    source = (ROOT / path).read_text(encoding='utf-8').splitlines()[int(number) - 1]
    return source.startswith(name)


@pytest.mark.parametrize('paths', [CODE, CODE + (TESTS,)], ids=['code', 'code and tests'])
def test_vulture_finds_no_unused_function_method_class_or_property(paths):
    assert unused(paths) == []


def test_a_function_only_a_test_calls_is_found(tmp_path):
    (tmp_path / 'code.py').write_text('def live():\n    pass\n\n\ndef dead():\n    pass\n\n\n'
                                      'DEAD = 1\nlive()\n')
    (tmp_path / 'test_code.py').write_text('from code import dead, DEAD\n\ndead(DEAD)\n')
    assert [line.split(': ', 1)[1] for line in unused([str(tmp_path / 'code.py')])] == [
        "unused function 'dead' (60% confidence)", "unused variable 'DEAD' (60% confidence)"]
    assert unused([str(tmp_path)]) == []
