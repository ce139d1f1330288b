"""What every subcommand's help shares: the ``exit codes:`` epilog and bounded integer options."""

import argparse
import textwrap

#: The codes every subcommand shares (`cli.main` maps a package error to 2, argparse a bad
#: option to 2, an interruption before anything ran to 130).
BAD_INPUT = ('2', 'bad input or a failure, named on stderr (a bad option, a missing file, a '
                  'value out of range)')
INTERRUPTED = ('130', 'Ctrl-C before anything ran')
#: Every subcommand's last code (`cli.main.CLOSED_PIPE`), so `exit_codes_epilog` adds it.
READER_GONE = ('141', 'the reader of its output has gone (`| head`): ended quietly, as `cat`')


def exit_codes(*codes) -> str:
    """Return the ``exit codes:`` block of a subcommand's help (as written: exit_codes_epilog)."""
    return 'exit codes:\n' + '\n'.join(
        textwrap.fill(text, 79, initial_indent=f'  {code:<4}', subsequent_indent=' ' * 6)
        for code, text in codes)


class ExitCodesFormatter(argparse.HelpFormatter):
    """Fill the description as argparse does; keep the ``exit codes:`` block as written."""

    def _fill_text(self, text, width, indent):
        if text.startswith('exit codes:'):
            return ''.join(indent + line for line in text.splitlines(keepends=True))
        return super()._fill_text(text, width, indent)


def exit_codes_epilog(*codes) -> dict:
    """Return add_parser keywords for a subcommand whose help ends with its exit codes."""
    return {'formatter_class': ExitCodesFormatter, 'epilog': exit_codes(*codes, READER_GONE)}


def bounded_int(low: int, high: int, what: str):
    """Return an argparse type: an integer in [low, high], refused naming the range and `what`."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f'{text!r} is not a whole number ({what})') from None
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f'{value} is outside [{low}, {high}] ({what})')
        return value
    parse.__name__ = what
    return parse


def non_negative(kind, what: str):
    """Return an argparse type: a finite `kind` (int, float) >= 0, refused naming `what`."""
    def parse(text: str):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f'{text!r} is not a number') from None
        if not value >= 0 or value == float('inf'):
            raise argparse.ArgumentTypeError(f'{text} is negative or infinite ({what})')
        return value
    parse.__name__ = what
    return parse


def spec_type(param):
    """Return an argparse type for RunSpec field `param`: its kind, within its range."""
    from pendulum3d_ros.core.exceptions import ParameterError
    from pendulum3d_ros.plumbing.run_spec import from_text

    def parse(text: str):
        try:
            value = from_text(param.name, text, 'option')
        except ParameterError as error:
            raise argparse.ArgumentTypeError(str(error).replace(':=', ' ')) from None
        if param.low is not None and value is not None and not (
                param.low <= value <= param.high):
            raise argparse.ArgumentTypeError(f'{text} is outside [{param.low:g}, '
                                             f'{param.high:g}] ({param.name})')
        return value
    parse.__name__ = param.name
    return parse


def option_help(name: str) -> str:
    """Return the help of RunSpec field `name`."""
    from pendulum3d_ros.plumbing.run_spec import spec_params
    return {p.name: p.description for p in spec_params()}[name]


def spec_option(parser, name: str, flag: str = '', **extra):
    """
    Add the option of RunSpec field `name` (``--name-with-dashes``) from its one declaration.

    Its type, range, default, choices and help are the field's; `extra` are argparse's
    keywords for what differs (metavar, an action).
    """
    from pendulum3d_ros.plumbing.run_spec import CHOICES, spec_params, to_text
    param = {p.name: p for p in spec_params()}[name]
    default = param.default if param.default != () else []
    help_text = param.description.replace('%', '%%')
    if param.default not in (None, (), False, True) and 'default' not in help_text:
        help_text += f' (default {to_text(param.default)})'
    keywords = {'dest': name, 'default': default, 'help': help_text}
    if name in CHOICES:
        keywords['choices'] = CHOICES[name]
    elif not isinstance(param.default, (bool, tuple)) and 'action' not in extra:
        keywords['type'] = spec_type(param)
    keywords.update(extra)
    return parser.add_argument(flag or '--' + name.replace('_', '-'), **keywords)
