"""JSON schemas generated from typed records, so a log's schema cannot drift from what is written.

A dataclass becomes an object whose every field is required; `float` a number, `int` an
integer, `bool` a boolean, `str` a string, an `enum.Enum` or `Literal` its values, `X | None`
X or null, a nested dataclass its own object, and an `np.ndarray` field an array of numbers
(`length` in the field's metadata fixes its size, `nullable_items` admits null, which is how
NaN is written). The field's `doc` and `unit` metadata become its description.
"""

from __future__ import annotations

import dataclasses
import enum
import types
import typing

import numpy as np


def field_meta(*, doc: str = "", unit: str = "", length: int | None = None, nullable_items: bool = False) -> dict:
    return {"doc": doc, "unit": unit, "length": length, "nullable_items": nullable_items}


def type_schema(hint, meta: dict) -> dict:
    origin = typing.get_origin(hint)
    if origin in (typing.Union, types.UnionType):
        options = [a for a in typing.get_args(hint) if a is not type(None)]
        schemas = [type_schema(a, meta) for a in options]
        if type(None) in typing.get_args(hint):
            schemas.append({"type": "null"})
        return schemas[0] if len(schemas) == 1 else {"oneOf": schemas}
    if origin is typing.Literal:
        return {"enum": list(typing.get_args(hint))}
    if origin in (list, tuple) or hint in (list, tuple):
        (inner, *_) = typing.get_args(hint) or (float,)
        return {"type": "array", "items": type_schema(inner, {})}
    if hint is np.ndarray:
        number = {"type": ["number", "null"]} if meta.get("nullable_items") else {"type": "number"}
        schema = {"type": "array", "items": number}
        if meta.get("length"):
            schema |= {"minItems": meta["length"], "maxItems": meta["length"]}
        return schema
    if isinstance(hint, type) and issubclass(hint, enum.Enum):
        return {"enum": [member.value for member in hint]}
    if dataclasses.is_dataclass(hint):
        return schema_of(hint)
    simple = {float: "number", int: "integer", bool: "boolean", str: "string", dict: "object"}
    if hint in simple:
        return {"type": simple[hint]}
    raise TypeError(f"no JSON schema for {hint!r}")


def schema_of(cls: type) -> dict:
    """The JSON schema of the dataclass `cls`, every field required."""
    hints = typing.get_type_hints(cls)
    properties = {}
    for field in dataclasses.fields(cls):
        meta = dict(field.metadata)
        schema = type_schema(hints[field.name], meta)
        description = "; ".join(part for part in (meta.get("doc", ""), meta.get("unit", "") and f"unit {meta['unit']}") if part)
        if description:
            schema = {**schema, "description": description}
        properties[field.name] = schema
    schema = {"type": "object", "required": list(properties), "properties": properties}
    if cls.__doc__:
        schema["description"] = " ".join(cls.__doc__.split())
    return schema
