"""JSON schemas generated from typed records, so a log's schema cannot drift from what is written.

A record is a `TypedDict` (a plain dict at run time: as fast to build and to serialise as a
literal). Every key is required; `float` becomes a number, `int` an integer, `bool` a
boolean, `str` a string, an `enum.Enum` or `Literal` its values, `X | None` X or null, a
nested record its own object, `list[float]` an array of numbers, and `np.ndarray` an array
of numbers. `Annotated[T, field_meta(...)]` adds a key's doc and unit (its description), a
fixed `length`, and `nullable_items` (null admitted: how NaN is written).
"""

from __future__ import annotations

import enum
import types
import typing

import numpy as np


def field_meta(*, doc: str = "", unit: str = "", length: int | None = None, nullable_items: bool = False) -> dict:
    return {"doc": doc, "unit": unit, "length": length, "nullable_items": nullable_items}


def type_schema(hint, meta: dict | None = None) -> dict:
    """The JSON schema of one annotation."""
    meta = meta or {}
    origin = typing.get_origin(hint)
    if origin is typing.Annotated:
        inner, *extras = typing.get_args(hint)
        own = next((e for e in extras if isinstance(e, dict)), {})
        schema = type_schema(inner, {**meta, **own})
        description = "; ".join(p for p in (own.get("doc", ""), own.get("unit") and f"unit {own['unit']}") if p)
        return {**schema, "description": description} if description else schema
    if origin in (typing.Union, types.UnionType):
        options = [a for a in typing.get_args(hint) if a is not type(None)]
        schemas = [type_schema(a, meta) for a in options]
        if type(None) in typing.get_args(hint):
            schemas.append({"type": "null"})
        return schemas[0] if len(schemas) == 1 else {"oneOf": schemas}
    if origin is typing.Literal:
        return {"enum": list(typing.get_args(hint))}
    if origin is list:
        (inner,) = typing.get_args(hint)
        return {"type": "array", "items": type_schema(inner)}
    if hint is np.ndarray:
        schema = {"type": "array", "items": {"type": ["number", "null"]} if meta.get("nullable_items") else {"type": "number"}}
        if meta.get("length"):
            schema |= {"minItems": meta["length"], "maxItems": meta["length"]}
        return schema
    if isinstance(hint, type) and issubclass(hint, enum.Enum):
        return {"enum": [member.value for member in hint]}
    if typing.is_typeddict(hint):
        return schema_of(hint)
    simple = {float: "number", int: "integer", bool: "boolean", str: "string", dict: "object"}
    if hint in simple:
        return {"type": simple[hint]}
    raise TypeError(f"no JSON schema for {hint!r}")


def schema_of(record: type) -> dict:
    """The JSON schema of the TypedDict `record`, every key required."""
    properties = {name: type_schema(hint) for name, hint in typing.get_type_hints(record, include_extras=True).items()}
    schema = {"type": "object", "required": list(properties), "properties": properties}
    if record.__doc__:
        schema["description"] = " ".join(record.__doc__.split())
    return schema
