"""
The package's one JSON writer: valid JSON always.

JSON has no NaN or infinity (Python's `json` writes the non-standard ``NaN`` and
``Infinity`` unless told not to): every non-finite float, anywhere in the document, is
written as ``null``, as the summaries already write "never" (a run that never settled, a
latency percentile past the histogram's last bin). Every command that writes JSON
(`simulate`, `compare`, `run`, `demo`, `study`, `bag metrics`, `bag play`) writes it here.
"""

from __future__ import annotations

import json
import math
import os


def finite_or_null(value):
    """Return `value` with every NaN or infinite float replaced by None, recursively."""
    if isinstance(value, dict):
        return {key: finite_or_null(v) for key, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [finite_or_null(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def compact(document) -> str:
    """Return `document` as one line of JSON, non-finite numbers as null (logs, reports)."""
    return json.dumps(finite_or_null(document), allow_nan=False)


def dumps(document) -> str:
    """Return `document` as indented JSON text, non-finite numbers as null, with a newline."""
    return json.dumps(finite_or_null(document), indent=2, allow_nan=False) + '\n'


def write(path: os.PathLike, document) -> None:
    """Write `document` to `path` as `dumps` gives it."""
    # Text first: a document json cannot write leaves no half-written file.
    text = dumps(document)
    with open(path, 'w') as stream:
        stream.write(text)
