"""The generated reference pages say what the code says; every link of the docs resolves."""

import argparse
import importlib.util
import re

from helpers.paths import REPO
import pytest

DOC = REPO / 'doc'


def _reference_pages():
    """Load doc/reference_pages.py, the generator of doc/reference/ (a script, not a module)."""
    spec = importlib.util.spec_from_file_location('reference_pages', DOC / 'reference_pages.py')
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


reference = _reference_pages()


@pytest.mark.parametrize('name', sorted(reference.PAGES))
def test_each_reference_page_is_what_the_code_generates(name):
    committed = (DOC / 'reference' / name).read_text(encoding='utf-8')
    assert committed == reference.PAGES[name](), (
        f'doc/reference/{name} differs from the code: run '
        'python doc/reference_pages.py --write doc/reference')


def test_the_check_command_finds_a_stale_page(tmp_path):
    assert reference.main(['--write', str(tmp_path)]) == 0
    assert reference.main(['--check', str(tmp_path)]) == 0
    page = tmp_path / 'parameters.md'
    page.write_text(page.read_text().replace('| `dt` | double | 0.001 |', '| `dt` | double | 2 |'))
    assert reference.main(['--check', str(tmp_path)]) == 1


def test_parameter_tables_hold_every_declared_parameter_with_its_flags():
    from pendulum3d_ros.ros.nodes import controller, plant
    page = reference.parameters_page()
    for spec in plant.SPECS + controller.SPECS:
        assert f'| `{spec.name}` |' in page, spec.name
    rows = reference.parameter_table('plant').splitlines()
    dt = next(r for r in rows if r.startswith('| `dt` |'))
    # Changes at run time: no (read-only while the set runs), as for every plant parameter.
    assert dt.split(' | ')[1:5] == ['double', '0.001', '[1e-06, 1]', 'no'], dt
    duration = next(r for r in rows if r.startswith('| `duration` |'))
    assert duration.split(' | ')[4] == 'no', duration
    kappa = next(r for r in reference.parameter_table('controller').splitlines()
                 if r.startswith('| `gptsmc.kappa` |'))
    assert kappa.split(' | ')[4] == 'yes', kappa
    recorder = reference.parameter_table('recorder')
    assert '| `output` | string | (unset) |' in recorder
    assert '| `max_bag_size` | integer | 0 |' in recorder


def _leaves():
    for name, parser in reference.commands().items():
        if not any(isinstance(a, argparse._SubParsersAction) for a in parser._actions):
            yield name, parser


def test_every_option_of_every_command_is_described():
    missing = [f'{name} {action.option_strings or action.dest}'
               for name, parser in reference.commands().items()
               for action in parser._actions
               if not isinstance(action, argparse._SubParsersAction)
               and (not action.help or action.help == argparse.SUPPRESS)]
    assert not missing, 'options without help: ' + ', '.join(missing)


def test_every_command_lists_its_exit_codes():
    for name, parser in _leaves():
        epilog = parser.epilog or ''
        assert epilog.startswith('exit codes:'), name
        codes = re.findall(r'^  (\d+) ', epilog, flags=re.M)
        assert '0' in codes and '2' in codes, (name, codes)
        assert 'exit codes:\n  0' in reference.help_text(parser), name


def test_no_help_lists_a_long_run_of_choices():
    for name, parser in reference.commands().items():
        for action in parser._actions:
            assert action.choices is None or len(action.choices) <= 10, (name, action.dest)


@pytest.mark.parametrize('argv, expected', [
    (['run', '--realtime-priority', '100'], '100 is outside [0, 99] (realtime_priority)'),
    (['study', 'montecarlo', '--n', '0'], '0 is outside [1, '),
    (['study', 'montecarlo', '--n', 'many'], "'many' is not a whole number"),
])
def test_a_bad_number_is_refused_naming_the_value_and_the_range(argv, expected, capsys):
    from pendulum3d_ros.cli.main import main
    with pytest.raises(SystemExit) as stop:
        main(argv)
    assert stop.value.code == 2
    assert expected in capsys.readouterr().err


def test_every_markdown_link_of_the_docs_and_readme_resolves():
    pages = [REPO / 'README.md'] + sorted(DOC.rglob('*.md'))
    broken = []
    for page in pages:
        for target in re.findall(r'\]\(([^)#\s]+)(?:#[^)]*)?\)', page.read_text(encoding='utf-8')):
            if '://' not in target and not (page.parent / target).exists():
                broken.append(f'{page.relative_to(REPO)} -> {target}')
    assert not broken, broken
