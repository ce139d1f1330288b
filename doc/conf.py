"""Sphinx configuration of the pendulum3d_ros docs, as rosdoc2 builds an ament_python package."""

import importlib
from pathlib import Path
import pkgutil
import re
import shutil
import sys


def _repository_root() -> Path:
    """
    Return the repository's root: this file's folder's parent.

    rosdoc2 builds a copy of doc/ beside pages of its own, with a conf.py of its own that
    exec()s this file (so __file__ is that conf.py): the root is then the one of the file it
    reads.
    """
    here = Path(__file__).resolve()
    wrapped = re.search(r'exec\(open\("(.+?)"\)', here.read_text())
    return Path(wrapped.group(1)).resolve().parents[1] if wrapped else here.parents[1]


ROOT = _repository_root()
sys.path.insert(0, str(ROOT))

project = 'pendulum3d_ros'
author = 'pendulum3d_ros maintainers'
copyright = '2026, ' + author      # noqa: A001 (the name Sphinx reads)
release = '0.1.0'

extensions = ['sphinx.ext.autodoc', 'sphinx.ext.napoleon', 'sphinx.ext.mathjax', 'myst_parser']
source_suffix = {'.rst': 'restructuredtext', '.md': 'markdown'}
myst_heading_anchors = 3
exclude_patterns = ['_build']
# Under rosdoc2 (rosdoc2.yaml): its sphinx-apidoc pages (the API pages are api/'s), its listing
# of doc/'s folders (index.rst's toctrees are the site's) and its copies of the README (the
# site's is readme.md) and of the other files at the root.
exclude_patterns += ['modules.rst', 'pendulum3d_ros.rst', 'pendulum3d_ros.*.rst', 'user_docs*',
                     'standards.rst', 'standard_docs', '__readme_include.rst']
html_theme = 'alabaster'
autodoc_member_order = 'bysource'
autodoc_default_options = {'members': True, 'undoc-members': False}
# One docstring style: Google sections (Args:, Returns:) where a docstring has any.
napoleon_google_docstring = True
napoleon_numpy_docstring = False
# A field name such as `s` is an attribute of more than one class; the API pages do not link them.
suppress_warnings = ['ref.python']

# The docstrings are plain text (|x1| is a norm, * a product, equations on lines of their own):
# outside ``literals`` those characters are escaped, and a paragraph with indented lines (an
# equation broken over lines) is shown as written, as a literal block.
_LITERAL = re.compile(r'(``.*?``)')
_SPECIAL = re.compile(r'([|*])|(?<=\w)_(?=\W|$)')


def _escape(line: str) -> str:
    parts = _LITERAL.split(line)
    return ''.join(p if p.startswith('``') else _SPECIAL.sub(lambda m: '\\' + m.group(0), p)
                   for p in parts)


def _plain_docstring(app, what, name, obj, options, lines) -> None:
    out, paragraph = [], []

    def flush():
        if paragraph:
            base = len(paragraph[0]) - len(paragraph[0].lstrip())
            if any(len(line) - len(line.lstrip()) > base for line in paragraph[1:]):
                out.extend(['::', ''] + ['    ' + line for line in paragraph] + [''])
            else:
                out.extend([_escape(line) for line in paragraph] + [''])
            paragraph.clear()

    for line in lines:
        if line.strip():
            paragraph.append(line)
        else:
            flush()
    flush()
    lines[:] = out


def _api_pages(app) -> None:
    """Write one automodule page per module under doc/api/ (generated, not committed)."""
    import pendulum3d_ros
    folder = Path(app.srcdir) / 'api'
    folder.mkdir(exist_ok=True)
    modules = pkgutil.walk_packages(pendulum3d_ros.__path__, 'pendulum3d_ros.')
    names = sorted(m.name for m in modules if not m.name.rsplit('.', 1)[-1].startswith('_'))
    for name in names:
        page = folder / f'{name}.rst'
        text = f'{name}\n{"=" * len(name)}\n\n.. automodule:: {name}\n'
        if hasattr(importlib.import_module(name), '__path__'):
            # A package page shows its docstring; its members are on its modules' pages.
            text += '   :no-members:\n'
        if not page.exists() or page.read_text() != text:
            page.write_text(text)
    index = ('Python API\n==========\n\nOne page per module, from its docstrings.\n\n'
             '.. toctree::\n   :maxdepth: 1\n\n' + ''.join(f'   {n}\n' for n in names))
    if not (folder / 'index.rst').exists() or (folder / 'index.rst').read_text() != index:
        (folder / 'index.rst').write_text(index)


def _repository_beside(app) -> None:
    """
    Under rosdoc2, put the README and results/ beside the copy of doc/, as in the repository.

    The pages' figures (../results/...) and readme.md's ../README.md then resolve there too.
    """
    parent = Path(app.srcdir).parent
    if parent != ROOT:
        shutil.copyfile(ROOT / 'README.md', parent / 'README.md')
        shutil.copytree(ROOT / 'results', parent / 'results', dirs_exist_ok=True)


def _readme_links(app, relative_path, parent_docname, content) -> None:
    """
    Point the README's links and images (GitHub's: doc/PAGE.md, results/figures/...) at the site.

    readme.md (this folder) includes it: doc/ is this site, and results/ is beside it.
    """
    if Path(relative_path).name == 'README.md':
        content[0] = content[0].replace('](doc/', '](').replace('](results/', '](../results/')


def setup(app):
    app.connect('include-read', _readme_links)
    app.connect('builder-inited', _repository_beside)
    app.connect('builder-inited', _api_pages)
    app.connect('autodoc-process-docstring', _plain_docstring)
