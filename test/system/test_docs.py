"""The docs site builds without a warning, with Sphinx and with rosdoc2."""

import importlib.util
import os
from pathlib import Path
import shutil
import subprocess
import sys

from helpers.paths import REPO

DOC = REPO / 'doc'
PACKAGE = 'pendulum3d_ros'


def test_sphinx_builds_the_site_with_warnings_as_errors(tmp_path):
    assert importlib.util.find_spec('sphinx') and importlib.util.find_spec('myst_parser'), (
        'sphinx and myst-parser are not installed in this environment: run make setup '
        '(they are pinned in requirements.txt)')
    build = subprocess.run(
        [sys.executable, '-m', 'sphinx', '-W', '--keep-going', '-q', '-b', 'html', str(DOC),
         str(tmp_path / 'html')], capture_output=True, text=True, timeout=900)
    assert build.returncode == 0, build.stdout + build.stderr
    html = tmp_path / 'html'
    for page in ('index', 'theory', 'reference/parameters', 'reference/cli', 'decisions/index',
                 'api/pendulum3d_ros.core.controllers'):
        assert (html / f'{page}.html').is_file(), page
    # The API pages carry the docstrings: the GPTSMC's equations reach the page.
    assert 'eq. (32)' in (html / 'api/pendulum3d_ros.core.controllers.html').read_text()


def test_rosdoc2_builds_the_site_without_a_warning(tmp_path):
    """`rosdoc2 build --package-path .` (rosdoc2.yaml) on a copy: no warning, one API set."""
    from system.test_colcon_build import COPY_IGNORE
    rosdoc2 = Path(sys.executable).with_name('rosdoc2')
    assert rosdoc2.exists(), f'rosdoc2 is not installed beside {sys.executable}: make setup'
    package = tmp_path / 'pendulum3d_ros'
    shutil.copytree(REPO, package, ignore=COPY_IGNORE)
    out = tmp_path / 'out'
    # sphinx-apidoc, which rosdoc2 runs, is found on PATH.
    env = dict(os.environ, PATH=os.pathsep.join([str(rosdoc2.parent), os.environ['PATH']]))
    build = subprocess.run(
        [str(rosdoc2), 'build', '--package-path', str(package), '--output-directory', str(out),
         '--cross-reference-directory', str(tmp_path / 'xref'), '--doc-build-directory',
         str(tmp_path / 'docs_build'), '--base-url', 'http://localhost'],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=900)
    output = build.stdout + build.stderr
    assert build.returncode == 0, output[-6000:]
    problems = [line for line in output.splitlines()
                if 'WARNING' in line or 'ERROR' in line or 'Unparseable' in line]
    assert not problems, '\n'.join(problems[:40])
    html = out / PACKAGE
    assert (html / 'api' / 'pendulum3d_ros.core.controllers.html').is_file()
    assert not list(html.glob('pendulum3d_ros*.html')), "sphinx-apidoc's pages were built"
    readme = (html / 'readme.html').read_text()
    assert 'src="_images/upright_race.gif"' in readme and 'href="dds.html"' in readme
    assert (html / '_images' / 'upright_race.gif').is_file()
