"""Typed, validated configuration: YAML mappings into frozen dataclasses.

Every parameter is a dataclass field whose metadata gives its unit, bounds and a
docstring (PX4's parameter declarations are the model). Loading names the file and
the offending field in one line, so a typo in a YAML file never becomes a silent
default.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from pathlib import Path
from typing import Any, TypeVar

import yaml

T = TypeVar("T")


class ConfigError(ValueError):
    """A configuration file or mapping that cannot be used; the message says why."""


def param(default: Any, *, unit: str = "", lo: float | None = None, hi: float | None = None,
          doc: str = "", length: int | None = None, ground: str | None = None, axes: str | None = None,
          scale: float = 1.0) -> Any:
    """Declare a parameter: default, unit, inclusive bounds, fixed length for lists.

    `ground` makes it a ground parameter of that name (PX4's, where PX4 has one), settable
    over MAVLink: a list gets one per axis (`ground` + "_" + each letter of `axes`), and the
    ground value is the field's times `scale` (a field in s shown in ms: 1000)."""
    meta = {"unit": unit, "lo": lo, "hi": hi, "doc": doc, "length": length, "ground": ground, "axes": axes, "scale": scale}
    if isinstance(default, (list, tuple)):
        frozen = tuple(default)
        return dataclasses.field(default_factory=lambda: frozen, metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def _check_number(value: Any, where: str, lo: float | None, hi: float | None) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"{where}: expected a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ConfigError(f"{where}: must be finite, got {value!r}")
    if lo is not None and value < lo:
        raise ConfigError(f"{where}: {value:g} is below the minimum {lo:g}")
    if hi is not None and value > hi:
        raise ConfigError(f"{where}: {value:g} is above the maximum {hi:g}")
    return value


def _convert(value: Any, hint: Any, where: str, meta: dict) -> Any:
    origin = typing.get_origin(hint)
    if dataclasses.is_dataclass(hint):
        return from_mapping(hint, value, where)
    if hint is float:
        return _check_number(value, where, meta.get("lo"), meta.get("hi"))
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where}: expected an integer, got {value!r}")
        _check_number(value, where, meta.get("lo"), meta.get("hi"))
        return value
    if hint is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: expected true or false, got {value!r}")
        return value
    if hint is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected a string, got {value!r}")
        return value
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{where}: expected a list, got {value!r}")
        length = meta.get("length")
        if length is not None and len(value) != length:
            raise ConfigError(f"{where}: expected {length} values, got {len(value)}")
        (inner, *_rest) = typing.get_args(hint)
        return tuple(_convert(v, inner, f"{where}[{i}]", meta) for i, v in enumerate(value))
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        if value is None:
            return None
        return _convert(value, args[0], where, meta)
    if origin is typing.Literal:
        choices = typing.get_args(hint)
        if value not in choices:
            raise ConfigError(f"{where}: {value!r} is not one of {', '.join(map(repr, choices))}")
        return value
    raise ConfigError(f"{where}: unsupported parameter type {hint!r}")


def from_mapping(cls: type[T], mapping: Any, where: str = "") -> T:
    """Build `cls` from a mapping; unknown, mistyped or out-of-range fields raise ConfigError."""
    label = where or cls.__name__
    if mapping is None:
        mapping = {}
    if not isinstance(mapping, dict):
        raise ConfigError(f"{label}: expected a mapping of fields, got {type(mapping).__name__}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(set(mapping) - set(fields))
    if unknown:
        raise ConfigError(f"{label}: unknown field {unknown[0]!r} (known: {', '.join(sorted(fields))})")
    values = {}
    for name, field in fields.items():
        if name in mapping:
            values[name] = _convert(mapping[name], hints[name], f"{label}.{name}", dict(field.metadata))
        elif field.default is dataclasses.MISSING and field.default_factory is dataclasses.MISSING:
            raise ConfigError(f"{label}: missing required field {name!r}")
    try:
        return cls(**values)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{label}: {exc}") from None


def read_yaml(path: str | Path, error: type[ConfigError] = ConfigError):
    """The document in a YAML file; a file that cannot be read or parsed is one line of `error`
    naming the file (and the line where the YAML breaks)."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise error(f"{path}: cannot read ({exc.strerror or exc})") from None
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        at = f" at line {mark.line + 1}" if mark is not None else ""
        raise error(f"{path}: not valid YAML{at}: {getattr(exc, 'problem', exc)}") from None


def load_yaml(cls: type[T], path: str | Path) -> T:
    """Read a YAML file into `cls`; every failure is a one-line ConfigError naming the file."""
    return from_mapping(cls, read_yaml(path), str(path))

