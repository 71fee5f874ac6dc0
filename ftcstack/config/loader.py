"""The generic YAML -> validated dataclass loader behind :mod:`ftcstack.config`.

Every config object is a frozen dataclass whose fields carry their range and unit in
``field(metadata=...)`` (see :func:`spec`). :func:`load_dataclass` walks the dataclass, checks
each value's type and range, and raises :class:`ConfigError` naming the file, the field path and
what was expected. A field type with a classmethod ``from_yaml(value, file, path)`` parses its
own grammar (e.g. :class:`ftcstack.config.ReliabilityBlock`).
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from dataclasses import field
from pathlib import Path
from typing import Any, Literal, get_args, get_origin

import yaml


class ConfigError(ValueError):
    """A config file is malformed. ``str(err)`` is one line: file, field, what was expected."""

    def __init__(self, file: str | Path, field_path: str, message: str) -> None:
        self.file = str(file)
        self.field_path = field_path
        self.message = message
        where = f"field '{field_path}': " if field_path else ""
        super().__init__(f"{self.file}: {where}{message}")


def spec(
    default: Any = dataclasses.MISSING,
    *,
    lo: float | None = None,
    hi: float | None = None,
    lo_open: bool = False,
    unit: str = "",
    doc: str = "",
    length: int | None = None,
    default_factory: Any = dataclasses.MISSING,
) -> Any:
    """A dataclass field with validation metadata: range [lo, hi] (``lo_open``: lo excluded),
    unit, description, and for lists a required length."""
    meta = {"lo": lo, "hi": hi, "lo_open": lo_open, "unit": unit, "doc": doc, "length": length}
    if default_factory is not dataclasses.MISSING:
        return field(default_factory=default_factory, metadata=meta)
    return field(default=default, metadata=meta)




def _type_name(tp: Any) -> str:
    origin = get_origin(tp)
    if origin is Literal:
        return "one of " + ", ".join(repr(a) for a in get_args(tp))
    if origin in (list, tuple):
        args = get_args(tp)
        return f"a list of {_type_name(args[0])}" if args else "a list"
    if tp is float:
        return "a number"
    if tp is int:
        return "an integer"
    if tp is bool:
        return "true or false"
    if tp is str:
        return "a string"
    if dataclasses.is_dataclass(tp):
        return "a mapping"
    return str(tp)


def _range_text(meta: dict) -> str:
    lo, hi = meta.get("lo"), meta.get("hi")
    if lo is not None and hi is not None:
        return f" in {'(' if meta.get('lo_open') else '['}{lo}, {hi}]"
    if lo is not None:
        return f" {'>' if meta.get('lo_open') else '>='} {lo}"
    if hi is not None:
        return f" <= {hi}"
    return ""


def _check_number(value: Any, tp: type, meta: dict, file: str, path: str) -> float | int:
    expected = _type_name(tp) + _range_text(meta)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(file, path, f"expected {expected}, got {value!r}")
    if tp is int and not isinstance(value, int):
        if float(value).is_integer():
            value = int(value)
        else:
            raise ConfigError(file, path, f"expected {expected}, got {value!r}")
    if not math.isfinite(value):
        raise ConfigError(file, path, f"expected {expected} (finite), got {value!r}")
    lo, hi = meta.get("lo"), meta.get("hi")
    if lo is not None and (value < lo or (meta.get("lo_open") and value == lo)):
        raise ConfigError(file, path, f"expected {expected}, got {value!r}")
    if hi is not None and value > hi:
        raise ConfigError(file, path, f"expected {expected}, got {value!r}")
    return float(value) if tp is float else value


def _convert(value: Any, tp: Any, meta: dict, file: str, path: str) -> Any:
    origin = get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in get_args(tp) if a is not type(None)]
        if value is None:
            return None
        return _convert(value, args[0], meta, file, path)
    if isinstance(tp, type) and callable(getattr(tp, "from_yaml", None)):
        return tp.from_yaml(value, file, path)      # a type with its own YAML grammar
    if origin is Literal:
        if value not in get_args(tp):
            raise ConfigError(file, path, f"expected {_type_name(tp)}, got {value!r}")
        return value
    if origin in (list, tuple):
        if not isinstance(value, (list, tuple)):
            raise ConfigError(file, path, f"expected {_type_name(tp)}, got {value!r}")
        length = meta.get("length")
        if length is not None and len(value) != length:
            raise ConfigError(file, path, f"expected a list of {length} items, got {len(value)}")
        (item_tp,) = get_args(tp)[:1] or (Any,)
        item_meta = {k: v for k, v in meta.items() if k != "length"}
        items = [_convert(v, item_tp, item_meta, file, f"{path}[{i}]") for i, v in enumerate(value)]
        return tuple(items)
    if dataclasses.is_dataclass(tp):
        return load_dataclass(tp, value, file, path)
    if tp in (float, int):
        return _check_number(value, tp, meta, file, path)
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(file, path, f"expected true or false, got {value!r}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(file, path, f"expected a string, got {value!r}")
        return value
    if tp is Any:
        return value
    raise TypeError(f"unsupported config type {tp!r} at {path}")


def load_dataclass(cls: type, data: Any, file: str | Path = "<config>", path: str = "") -> Any:
    """Build dataclass ``cls`` from a mapping, validating every field (see module doc).

    Unknown keys are errors (a typo must not be silently ignored)."""
    file = str(file)
    if not isinstance(data, dict):
        raise ConfigError(file, path, f"expected a mapping, got {data!r}")
    hints = typing.get_type_hints(cls)
    known = {f.name for f in dataclasses.fields(cls)}
    for key in data:
        if key not in known:
            sub = f"{path}.{key}" if path else str(key)
            raise ConfigError(file, sub, f"unknown field (known: {', '.join(sorted(known))})")
    kwargs = {}
    for f in dataclasses.fields(cls):
        sub = f"{path}.{f.name}" if path else f.name
        if f.name in data:
            kwargs[f.name] = _convert(data[f.name], hints[f.name], dict(f.metadata), file, sub)
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise ConfigError(file, sub, f"missing (expected {_type_name(hints[f.name])}"
                              f"{_range_text(dict(f.metadata))})")
    obj = cls(**kwargs)
    check = getattr(obj, "_validate", None)
    if check is not None:
        problem = check()
        if problem is not None:
            sub, message = problem
            raise ConfigError(file, f"{path}.{sub}" if path else sub, message)
    return obj


def read_yaml(file: str | Path) -> Any:
    """Read a YAML file; a syntax error becomes a ConfigError with the line number."""
    p = Path(file)
    try:
        text = p.read_text()
    except OSError as err:
        raise ConfigError(p, "", f"cannot read file ({err.strerror})") from None
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        raise ConfigError(p, "", f"malformed YAML{where}: {getattr(err, 'problem', err)}") from None


__all__ = ["ConfigError", "load_dataclass", "read_yaml", "spec"]
