"""
The package's one JSON writer: valid JSON always.

JSON has no NaN or infinity (Python's `json` writes the non-standard ``NaN`` and
``Infinity`` unless told not to): every non-finite float, anywhere in the document, is
written as ``null``, as the summaries already write "never" (a run that never settled, a
latency percentile past the histogram's last bin). Every command that writes JSON
(`simulate`, `compare`, `run`, `demo`, `study`, `bag metrics`, `bag play`) writes it here.

A record (a dataclass) is written as the object of its fields (`document_of`; a field with
``metadata=FLAT`` gives its own fields at the same level, one with ``OMITTED`` is left out
while None) and read back with `record_of`, every field's type checked; `loads` reads JSON
refusing NaN and infinity, as the writer never writes them.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import typing

from pendulum3d_ros.core.exceptions import Pendulum3dError

#: Field metadata: the field's record is written flat, its fields beside the others.
FLAT = {'json': 'flat'}
#: Field metadata: the field is left out of the document while it is None.
OMITTED = {'json': 'omitted'}


class DocumentError(Pendulum3dError, ValueError):
    """A JSON document that is not the record it should be (or not strict JSON)."""


def _refuse(word: str):
    raise ValueError(f'{word} is not JSON')


def loads(text: str):
    """Return the document `text` holds; ValueError on NaN, Infinity or anything not JSON."""
    return json.loads(text, parse_constant=_refuse)


def document_of(record) -> dict:
    """Return the JSON object of dataclass `record` (nested records as objects)."""
    document = {}
    for f in dataclasses.fields(record):
        value = getattr(record, f.name)
        if f.metadata.get('json') == 'omitted' and value is None:
            continue
        if dataclasses.is_dataclass(value):
            value = document_of(value)
            if f.metadata.get('json') == 'flat':
                document.update(value)
                continue
        document[f.name] = value
    return document


def keys_of(cls) -> tuple:
    """Return the keys a `cls` document always has, in order (flat fields' own, no OMITTED)."""
    hints = typing.get_type_hints(cls)
    keys = ()
    for f in dataclasses.fields(cls):
        mode = f.metadata.get('json')
        if mode == 'flat':
            keys += keys_of(hints[f.name])
        elif mode != 'omitted':
            keys += (f.name,)
    return keys


_BASIC = {int: (int,), float: (int, float), bool: (bool,), str: (str,), dict: (dict,),
          list: (list,)}


def record_of(cls, document, where: str):
    """Return the `cls` record `document` holds; DocumentError naming `where` and the field."""
    if not isinstance(document, dict):
        raise DocumentError(f'{where}: not a JSON object')
    hints = typing.get_type_hints(cls)
    values = {}
    for f in dataclasses.fields(cls):
        kind = hints[f.name]
        optional = type(None) in typing.get_args(kind)
        if optional:
            kind = next(k for k in typing.get_args(kind) if k is not type(None))
        if f.metadata.get('json') == 'flat':
            values[f.name] = record_of(kind, document, where)
            continue
        if f.name not in document:
            if optional:
                values[f.name] = None
                continue
            raise DocumentError(f'{where}: no {f.name}')
        value = document[f.name]
        if value is None and optional:
            pass
        elif dataclasses.is_dataclass(kind):
            value = record_of(kind, value, f'{where}.{f.name}')
        elif not isinstance(value, _BASIC[kind]) or (kind in (int, float)
                                                     and isinstance(value, bool)):
            article = 'an' if kind is int else 'a'
            raise DocumentError(f'{where}: {f.name} = {value!r} is not {article} {kind.__name__}')
        values[f.name] = float(value) if kind is float and value is not None else value
    return cls(**values)


def finite_or_null(value):
    """Return `value` with every NaN or infinite float replaced by None, recursively."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return finite_or_null(document_of(value))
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
