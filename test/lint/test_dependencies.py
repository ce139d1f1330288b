"""
package.xml declares every package the code imports at run time, and nothing it does not import.

Every ``.py`` under ``pendulum3d_ros/`` and ``launch/`` is parsed with `ast`; the top-level name
of each import (module level and inside functions; relative imports, ``pendulum3d_ros`` itself
and the standard library left out) must map, through the tables below, to an ``exec_depend``
(or ``depend``) of package.xml or to a pip-only requirement; and each ``exec_depend`` must be
the key of at least one such import.

The pip-only requirements are the packages the rosdep database has no key for; they are
installed with `pip_line()` (versions from requirements.txt), which the README quotes.
"""

import ast
import re
import sys
import xml.etree.ElementTree as ElementTree

from helpers.paths import REPO


SCANNED = ('pendulum3d_ros', 'launch')

# ROS packages: the import name is the package name, and a package name is its own rosdep key.
ROS_PACKAGES = frozenset((
    'ament_index_python', 'builtin_interfaces', 'geometry_msgs', 'launch', 'launch_ros',
    'nav_msgs', 'rcl_interfaces', 'rclpy', 'rosgraph_msgs', 'rosidl_parser', 'std_msgs',
    'trajectory_msgs', 'visualization_msgs', 'diagnostic_msgs'))

# Python packages with a rosdep key, checked in ros/rosdistro rosdep/python.yaml (each has
# debian and ubuntu rules there).
ROSDEP_KEYS = {
    'matplotlib': 'python3-matplotlib',
    'numpy': 'python3-numpy',
    'scipy': 'python3-scipy',
    'yaml': 'python3-yaml',
}

# Python packages rosdep/python.yaml has no key for (mcap, mcap_ros2, zstandard, foxglove-sdk,
# imageio-ffmpeg), or whose key was not checked (dask, distributed, tqdm: the studies): import
# name -> PyPI distribution. The one list of them; pip_line() (and the README) installs them at
# the versions of requirements.txt.
PIP_ONLY = {
    'dask': 'dask',
    'distributed': 'distributed',
    'foxglove': 'foxglove-sdk',
    'imageio_ffmpeg': 'imageio-ffmpeg',
    'mcap': 'mcap',
    'mcap_ros2': 'mcap-ros2-support',
    'tqdm': 'tqdm',
    'zstandard': 'zstandard',
}


def _pins() -> dict:
    pins = {}
    for line in (REPO / 'requirements.txt').read_text(encoding='utf-8').splitlines():
        match = re.match(r'^\s*([A-Za-z0-9_.\-]+)\s*==\s*([^\s#;]+)', line)
        if match:
            pins[match.group(1).lower().replace('_', '-')] = match.group(2)
    return pins


def pip_line() -> str:
    """Return the pip command that installs the pip-only requirements at their pinned versions."""
    pins = _pins()
    missing = sorted(d for d in PIP_ONLY.values() if d.lower() not in pins)
    assert not missing, f'pip-only requirements not pinned in requirements.txt: {missing}'
    return 'pip install ' + ' '.join(
        f'{dist}=={pins[dist.lower()]}' for dist in sorted(PIP_ONLY.values()))


def imports() -> dict:
    """Return {top-level import name: sorted files importing it} over the scanned folders."""
    found = {}
    for folder in SCANNED:
        for path in sorted((REPO / folder).rglob('*.py')):
            tree = ast.parse(path.read_text(encoding='utf-8'), filename=str(path))
            for node in ast.walk(tree):
                if isinstance(node, ast.Import):
                    names = [alias.name for alias in node.names]
                elif isinstance(node, ast.ImportFrom) and node.level == 0:
                    names = [node.module]
                else:
                    continue
                for name in names:
                    top = name.split('.')[0]
                    if top == 'pendulum3d_ros' or top in sys.stdlib_module_names:
                        continue
                    found.setdefault(top, set()).add(str(path.relative_to(REPO)))
    return {name: sorted(files) for name, files in found.items()}


def exec_depends() -> set:
    """Return the keys of package.xml's exec_depend and depend tags."""
    root = ElementTree.parse(REPO / 'package.xml').getroot()
    return {element.text.strip() for tag in ('exec_depend', 'depend')
            for element in root.iter(tag)}


def key_of(import_name: str):
    """Return the package.xml key an import needs, or None (pip-only or unknown)."""
    if import_name in ROS_PACKAGES:
        return import_name
    return ROSDEP_KEYS.get(import_name)


def test_scan_sees_the_known_imports():
    found = imports()
    # Module level, inside a function, and in launch/: the scan must see all three.
    for name in ('rclpy', 'mcap', 'matplotlib', 'launch_ros'):
        assert name in found, f'the scan missed {name}'


def test_every_import_is_declared():
    declared = exec_depends()
    problems = []
    for name, files in sorted(imports().items()):
        if name in PIP_ONLY:
            continue
        key = key_of(name)
        if key is None:
            problems.append(f'{name} (imported by {", ".join(files)}) maps to no rosdep key '
                            f'or pip-only requirement: add it to the tables of this test')
        elif key not in declared:
            problems.append(f'{name} (imported by {", ".join(files)}) needs '
                            f'<exec_depend>{key}</exec_depend> in package.xml')
    assert not problems, '\n'.join(problems)


def test_every_exec_depend_is_imported():
    used = {key_of(name) for name in imports()}
    unused = sorted(exec_depends() - used)
    assert not unused, (f'package.xml declares exec_depend(s) no module under '
                        f'{" or ".join(SCANNED)} imports: {unused}')


def test_pip_only_requirements_are_not_rosdep_keys_in_package_xml():
    root = ElementTree.parse(REPO / 'package.xml').getroot()
    every_key = {element.text.strip() for element in root.iter()
                 if element.tag.endswith('depend') and element.text}
    for name, dist in PIP_ONLY.items():
        for spelling in (name, dist, f'python3-{name}', f'python3-{dist}'):
            assert spelling not in every_key, (
                f'{spelling} is in package.xml, but rosdep has no key for {dist}; it is '
                f'installed by: {pip_line()}')


def test_pip_line_is_pinned():
    line = pip_line()
    assert line.startswith('pip install ')
    assert len(line.split()) == 2 + len(PIP_ONLY)


def test_readme_quotes_the_pip_line():
    readme = (REPO / 'README.md').read_text(encoding='utf-8')
    line = pip_line()
    assert line in readme, f'README.md must quote the pip-only install line: {line}'


# --- setup.py: what `pip install .` brings, and its extras

# Import name -> PyPI distribution of the rosdep-keyed Python packages.
ROSDEP_DISTRIBUTIONS = {'matplotlib': 'matplotlib', 'numpy': 'numpy', 'scipy': 'scipy',
                        'yaml': 'PyYAML'}


def _setup_keywords() -> dict:
    import setuptools  # noqa: F401 (first: distutils is then setuptools' own)
    from distutils.core import run_setup
    return vars(run_setup(str(REPO / 'setup.py'), stop_after='init'))


def test_pip_install_brings_every_imported_distribution():
    keywords = _setup_keywords()
    required = set(keywords['install_requires'])
    extras = keywords['extras_require']
    offered = required | {d for name, ds in extras.items() if name not in ('ros', 'all')
                          for d in ds}
    needed = {ROSDEP_DISTRIBUTIONS[name] for name in imports()
              if name in ROSDEP_DISTRIBUTIONS} | set(PIP_ONLY.values())
    assert offered == needed, (sorted(offered - needed), sorted(needed - offered))
    assert extras['all'] == sorted({d for name, ds in extras.items() if name != 'all'
                                    for d in ds})
    # Each requirement unpinned (the pins are requirements.txt's) and pinned there.
    pins = _pins()
    for requirement in offered | set(extras['ros']):
        assert re.fullmatch(r'[A-Za-z0-9_.\-]+', requirement), requirement
        assert requirement.lower() in pins, f'{requirement} not pinned in requirements.txt'


def test_the_ros_extra_is_the_pinned_jazzy_wheels_the_code_imports():
    # The ament linters are for the tests only; every other ros-jazzy pin is run time.
    wheels = {name for name in _pins() if name.startswith('ros-jazzy-')
              and not name.startswith('ros-jazzy-ament-')}
    assert set(_setup_keywords()['extras_require']['ros']) == wheels


def test_a_missing_optional_module_is_named_with_its_extra():
    from pendulum3d_ros.cli.main import EXTRA_OF, missing_module, ROS_MODULES
    extras = _setup_keywords()['extras_require']
    for name, extra in EXTRA_OF.items():
        assert PIP_ONLY[name] in extras[extra], (name, extra)
        assert f"pip install 'pendulum3d_ros[{extra}]'" in missing_module(
            ModuleNotFoundError(f"No module named '{name}'", name=name))
    assert {name for name in imports() if name in ROS_PACKAGES} <= ROS_MODULES | {
        n for n in ROS_PACKAGES if n.endswith('_msgs')}
    ros = missing_module(ModuleNotFoundError("No module named 'rclpy'", name='rclpy'))
    assert "pip install 'pendulum3d_ros[ros]'" in ros and 'source /opt/ros/jazzy' in ros
    assert missing_module(ModuleNotFoundError("No module named 'nosuch'", name='nosuch')) is None
