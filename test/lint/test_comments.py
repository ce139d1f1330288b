"""
Comments and docstrings explain the code: no issue number, date or measurement in them.

Those belong to the decision records (doc/decisions/). Flagged: an issue or pull request
number, a date (ISO, or with the month's name); a number with a unit of time, memory, rate or
share close to a word that tells a measurement or a story (measured, took, was, fell, the
2-core machine, ...); an approximate one (a tilde); a ratio of speeds ("N times faster"); a
count before and after ("N became M"). The test's own cases show each. Units of the model
(kg, a parameter in s, a rate in kHz) and bounds ("within", "at most") pass.
"""

import ast
import io
from pathlib import Path
import re
import tokenize

from helpers.paths import REPO as ROOT
import pytest

# Every Python file of the tree but what is built or installed (wherever modules move to).
LEFT_OUT = ('build', 'install', 'log')
# Files whose comments are the text after a '#' (the parameter files, the Makefile).
HASH_COMMENTED = ('config/*.yaml', 'Makefile', 'setup.cfg')
HASH_COMMENT = re.compile(r'(?:^|\s)#+:?(.*)$')

_MONTH = r'(?:jan|feb|mar|apr|may|jun|jul|aug|sep|oct|nov|dec)[a-z]*\.?'
_NUMBER = r'(?<![\w.])[+-]?\d[\d_,]*(?:\.\d+)?(?:\s?-\s?\d+(?:\.\d+)?)?'
_UNIT = (r'(?:ns|µs|us|ms|s|sec|seconds?|min|minutes?|h|hours?|%|[KMG]iB|[kKMG]B|[kKMG]B/s'
         r'|k?Hz|steps/s|msg/s|messages/s)(?![\w^/])')
# A verb of a story comes before its number ("the dispatch was N %", "fell N s behind"); the
# setting of a measurement may come on either side ("N s on the quiet 2-core machine").
_STORY = (r'\b(?:measurements?|took|had taken|taking|was|were|became|fell|costs?|made|gave|lost'
          r'|saved|dropped|rose|grew|used to|now takes)\b')
_SETTING = r'\b(?:\d-core|cores? here|soak|under load|in a run of)\b'
NEAR = 50          # characters between such a word and the number
_COUNT = r'(?:\d[\d.,]*|one|two|three|four|five|six|seven|eight|nine|ten|eleven|twelve|half)'
_RATIO_WORD = r'(?:faster|slower|quicker|cheaper|more|less|fewer|longer|shorter|the step)'
PATTERNS = {
    'an issue number': re.compile(r'\b(?:issues?|PR|pull request)\s+#?\d+|(?<![\w&#/])#\d+\b',
                                  re.I),
    'a date': re.compile(rf'\b(?:19|20)\d\d-[01]\d(?:-[0-3]\d)?\b|\b{_MONTH}\s+(?:[0-3]?\d,?\s+)?'
                         rf'(?:19|20)\d\d\b|\b[0-3]?\d\s+{_MONTH}\s+(?:19|20)\d\d\b', re.I),
    'an approximate measurement': re.compile(rf'~\s?{_NUMBER}\s?{_UNIT}'),
    'a before and after': re.compile(rf'\b{_COUNT}\b[^.;]{{0,40}}\b(?:became|went (?:down|up) to'
                                     rf'|dropped to|fell to|rose to)\s+{_COUNT}\b', re.I),
    'a measured number': re.compile(rf'\bmeasured\b[^.;]{{0,12}}?{_NUMBER}\s?{_UNIT}', re.I),
    'a ratio': re.compile(rf'(?:\b\d+(?:\.\d+)?\s?[x×]|[x×]\s?\d+(?:\.\d+)?\b|\b(?:two|three'
                          rf'|four|five|ten|\d+) times)\s+(?:as (?:fast|much|long)|{_RATIO_WORD})',
                          re.I),
}
MEASURE = re.compile(rf'{_NUMBER}\s?{_UNIT}')
ZERO = re.compile(r'[+-]?0(?:\.0*)?\s?\D*$')
STORY = re.compile(_STORY, re.I)
SETTING = re.compile(_SETTING, re.I)


def texts(source: str):
    """Yield (line, text) of the comment blocks and the docstrings of a module's source."""
    block, start, last = [], 0, -1
    for token in tokenize.generate_tokens(io.StringIO(source).readline):
        if token.type == tokenize.COMMENT and not token.line.lstrip().startswith('#'):
            yield token.start[0], token.string.lstrip('#:').strip()        # after code
        elif token.type == tokenize.COMMENT:
            if token.start[0] != last + 1 and block:
                yield start, ' '.join(block)
                block = []
            start = start if block else token.start[0]
            block.append(token.string.lstrip('#:').strip())
            last = token.start[0]
    if block:
        yield start, ' '.join(block)
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            doc = ast.get_docstring(node, clean=False)
            if doc:
                yield getattr(node, 'lineno', 1), ' '.join(doc.split())


def problems(text: str) -> list:
    """Return what `text` holds that a comment must not: [(what, the words)]."""
    found = [(what, m.group(0)) for what, pattern in PATTERNS.items()
             for m in pattern.finditer(text)]
    for sentence in re.split(r'(?<=[.;!?])\s+', text):
        verbs = [m.end() for m in STORY.finditer(sentence)]
        settings = [m.span() for m in SETTING.finditer(sentence)]
        found += [('a measurement', m.group(0).strip()) for m in MEASURE.finditer(sentence)
                  if not ZERO.match(m.group(0).strip()) and (
                      any(0 <= m.start() - end <= NEAR for end in verbs)
                      or any(a - NEAR <= m.end() and m.start() <= b + NEAR for a, b in settings))]
    return found


def hash_comments(source: str):
    """Yield (line, text) of each '#' comment of a file that is not Python."""
    for number, line in enumerate(source.splitlines(), 1):
        comment = HASH_COMMENT.search(line)
        if comment:
            yield number, comment.group(1).strip()


def offenders(paths) -> list:
    """Return 'path:line: what (words)' for each problem in the files `paths`."""
    out = []
    for path in paths:
        source = path.read_text(encoding='utf-8')
        for line, text in texts(source) if path.suffix == '.py' else hash_comments(source):
            out += [f'{_shown(path)}:{line}: {what} ({words!r})'
                    for what, words in problems(text)]
    return out


def _shown(path: Path) -> str:
    return str(path.relative_to(ROOT) if path.is_relative_to(ROOT) else path.name)


def modules() -> list:
    """Return the files scanned: the Python of the tree, the parameter files, the Makefile."""
    python = [p for p in ROOT.rglob('*.py') if not any(
        part.startswith('.') or part in LEFT_OUT or part.endswith('.egg-info')
        for part in p.relative_to(ROOT).parts[:-1])]
    return sorted(python + [p for pattern in HASH_COMMENTED for p in ROOT.glob(pattern)])


def test_no_comment_or_docstring_holds_an_issue_number_a_date_or_a_measurement():
    found = offenders(modules())
    assert not found, 'move these to doc/decisions/:\n' + '\n'.join(found)


def test_a_planted_comment_in_a_file_is_found(tmp_path):
    module = tmp_path / 'planted.py'
    module.write_text('"""A module."""\n\nX = 1  # the take was 61 % of its time\n')
    params = tmp_path / 'planted.yaml'
    params.write_text('dt: 0.001  # see issue 12\n')
    assert offenders([module, params]) == [
        "planted.py:3: a measurement ('61 %')", "planted.yaml:1: an issue number ('issue 12')"]


@pytest.mark.parametrize('text', [
    'The fault campaign (issue 10): each family tried N times.',
    'Flat memory, issue 7 goal 4.',
    'See #12 for the reason.',
    'Measured on 2026-12-24 on the build machine.',
    'As of December 2026 the reader is threaded.',
    'The dispatch was 61 % of its time.',
    'A monitor took 0.5 ms per message and the loop fell behind.',
    'The round trip, measured: 0.21 ms.',
    'A key function made a full table cost ~0.2 ms per message.',
    'Hand-written: 12 times faster than the library.',
    'Batching made the recorder 3x faster.',
    'Stacking the three arrays costs five times as much, 7 % of a recorded run.',
    'So it reads no per-step topic: nine deliveries a step became six.',
    'The steps on time fell to 45 % after nine minutes.',
    'A monitor taking three times the step left the loop behind.',
    '+2.6, +3.5, +8 MiB after lags of 1, 2, 4 s on the quiet 2-core machine.',
])
def test_a_planted_history_is_found(text):
    assert problems(text), text


@pytest.mark.parametrize('text', [
    'Return x1 from eq. (12) and (37).',
    'J = diag(5.3, 9.5, 14.5) kg m^2, m = 30.5 kg about the pivot.',
    'T_c = 4 s, p1 = 0.45, T = 0.8 s (the paper, section 4).',
    "Its peak |u| is the GPTSMC's within 1 %.",
    'The loop runs at most 0.1 s of sim time ahead of it, at 1 kHz.',
    'Every 10 steps; a timer polls every 0.5 s.',
    'Yang and Yang (2011), IEEE Trans. Automatic Control 56(11), 2011.',
    'At most about 4 x capacity samples are held.',
    'msg #: the index of the message, 3 in all.',
    'Return True if one was dropped to bound it.',
    '-1 ns (sec -1, nanosec 999999999) when nothing was taken yet: before t = 0.',
    'The raw ping-pong measured just before, paced at 1 kHz; in ms per step against 1 ms.',
    'Without its report (it was killed) the names the monitor saw, the first from 0 s.',
    'Two recordings of one 5 s run with the viz node, beside more processes than the machine'
    ' has cores: each bag holds one frame per 1/rate of sim time (50 Hz: 250).',
])
def test_a_legitimate_comment_passes(text):
    assert problems(text) == [], problems(text)
