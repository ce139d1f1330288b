"""
A parameter defined once, beside its dataclass field: default, description, range, read-only.

`described` is `dataclasses.field` with the parameter's description and bounds in the field's
metadata; `fields_of` reads a dataclass's described fields back as `Param`s under a prefix
(`fields_of(PlantParams, 'model.')` gives `model.mass`, ...). The ROS layer turns `Param`s
into declarations; the offline loader fills a params file's gaps with their defaults and
checks its values against them (`type_error`, `range_error`). A default of `STRING` or
`STRINGS` declares a parameter by its type only: it has no value until one is given.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, MISSING
import enum
from typing import List, Optional

_KEY = 'pendulum3d_param'


@dataclass(frozen=True)
class Unset:
    """The default of a parameter declared by its type only (`kind`): no value until given."""

    kind: str


#: A string, a string array declared by type only (the recorder's output, its topics).
STRING = Unset('string')
STRINGS = Unset('string array')


@dataclass(frozen=True)
class Param:
    """One parameter: name, default (its type is the parameter's), description, bounds."""

    name: str
    default: object
    description: str
    low: Optional[float] = None        # closed bounds, which rclpy enforces
    high: Optional[float] = None
    read_only: bool = False


def described(default, description: str, low: Optional[float] = None,
              high: Optional[float] = None, read_only: bool = False, name: str = ''):
    """Return a dataclass field of `default` that is also a parameter (`name`: not the field's)."""
    return field(default=default,
                 metadata={_KEY: (description, low, high, read_only, name)})


def plain(value):
    """Return `value` as a parameter holds it: an enum's text, a matrix row-major, a tuple."""
    if isinstance(value, enum.Enum):
        return value.value
    if isinstance(value, (tuple, list)):
        if all(isinstance(v, str) for v in value) and value:
            return tuple(value)
        if value and isinstance(value[0], (tuple, list)):
            return tuple(float(v) for row in value for v in row)
        return tuple(float(v) for v in value)
    return value


def fields_of(cls, prefix: str = '', read_only: Optional[bool] = None) -> List[Param]:
    """Return the described fields of dataclass `cls` as Params named prefix + field name."""
    params = []
    for f in fields(cls):
        if _KEY not in f.metadata:
            continue
        description, low, high, locked, name = f.metadata[_KEY]
        default = f.default if f.default is not MISSING else f.default_factory()
        params.append(Param(prefix + (name or f.name), plain(default), description, low, high,
                            locked if read_only is None else read_only))
    return params


def kind(default) -> str:
    """Return the parameter type a default gives: bool, integer, double, string, an array."""
    if isinstance(default, Unset):
        return default.kind
    if isinstance(default, bool):
        return 'bool'
    if isinstance(default, int):
        return 'integer'
    if isinstance(default, float):
        return 'double'
    if isinstance(default, str):
        return 'string'
    if default and all(isinstance(v, str) for v in default):
        return 'string array'
    return 'double array'


def _of_kind(value, wanted: str) -> bool:
    # As rcl reads a params file: 1 is an integer, not a double; true is a bool, not an integer.
    if wanted.endswith(' array'):
        item = wanted[:-len(' array')]
        return isinstance(value, list) and all(_of_kind(v, item) for v in value)
    return value is not None and kind(value) == wanted if not isinstance(value, list) else False


def type_error(param: Param, value) -> Optional[str]:
    """Return why `value` is not of `param`'s type (as rcl reads a params file), or None."""
    wanted = kind(param.default)
    if _of_kind(value, wanted):
        return None
    hint = ' (write 1.0, not 1)' if 'double' in wanted else ''
    return f'must be a {wanted}{hint}, got {value!r}'


def range_error(param: Param, value) -> Optional[str]:
    """Return why `value` is outside `param`'s closed range, or None."""
    if param.low is None or isinstance(value, (str, bool, list, tuple)):
        return None
    if param.low <= value <= param.high:
        return None
    return f'must lie in [{param.low:g}, {param.high:g}], got {value!r}'
