"""The autopilot's parameters: real settings of the running objects, readable and settable by name.

Each parameter reads and writes a field of the navigator, the supervisor's envelope or the
PID gains, so a PARAM_SET changes the flight at once. Values are range-checked; a set
value is saved (atomically) in the state folder and applied again after a restart, as
PX4 keeps its parameters.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Callable

from autopilot.mission_store import FORMAT_VERSION, StoreError, read_json, write_atomically

MAX_NAME = 16  # PARAM_VALUE.param_id is char[16]


@dataclasses.dataclass
class Parameter:
    name: str
    get: Callable[[], float]
    set: Callable[[float], None]
    lo: float
    hi: float
    doc: str
    integer: bool = False


class ParameterError(ValueError):
    """A parameter name or value that is refused; the message says why."""


class ParameterTable:
    """Named parameters in a fixed order (PARAM_VALUE's index)."""

    def __init__(self, state_folder: str | Path | None = None):
        self._params: dict[str, Parameter] = {}
        self.path = Path(state_folder) / "parameters.json" if state_folder else None

    def add(self, name: str, get, set, lo: float, hi: float, doc: str, integer: bool = False) -> None:
        if len(name) > MAX_NAME or name in self._params:
            raise ValueError(f"parameter name {name!r} is too long or repeated")
        self._params[name] = Parameter(name, get, set, lo, hi, doc, integer)

    def add_field(self, name: str, owner: Callable[[], object], field: str, lo: float, hi: float, doc: str,
                  index: int | None = None, replace: Callable[[object], None] | None = None) -> None:
        """A parameter bound to `owner().field` (or its `index`-th entry); frozen owners are rebuilt via `replace`."""
        def get() -> float:
            value = getattr(owner(), field)
            return float(value if index is None else value[index])

        def set(value: float) -> None:
            target = owner()
            if index is not None:
                items = list(getattr(target, field))
                items[index] = value
                value = tuple(items)
            if replace is None:
                setattr(target, field, value)
            else:
                replace(dataclasses.replace(target, **{field: value}))
        self.add(name, get, set, lo, hi, doc)

    def __len__(self) -> int:
        return len(self._params)

    def names(self) -> list[str]:
        return list(self._params)

    def index(self, name: str) -> int:
        return self.names().index(name)

    def get(self, name: str) -> Parameter:
        try:
            return self._params[name]
        except KeyError:
            raise ParameterError(f"no parameter {name!r}") from None

    def set(self, name: str, value: float, save: bool = True) -> float:
        param = self.get(name)
        if not math.isfinite(value) or not param.lo <= value <= param.hi:
            raise ParameterError(f"{name} = {value:g} is outside [{param.lo:g}, {param.hi:g}]")
        if param.integer:
            value = float(round(value))
        param.set(value)
        if save and self.path is not None:
            self.save()
        return param.get()

    def save(self) -> None:
        values = {name: p.get() for name, p in self._params.items()}
        write_atomically(self.path, json.dumps({"version": FORMAT_VERSION, "parameters": values}, indent=1))

    def load(self) -> list[str]:
        """Apply saved values; returns one warning per value that could not be applied."""
        if self.path is None:
            return []
        try:
            data = read_json(self.path)
        except StoreError as exc:
            return [f"{exc}; using defaults"]
        warnings = []
        for name, value in (data or {}).get("parameters", {}).items():
            try:
                self.set(name, float(value), save=False)
            except (ParameterError, TypeError, ValueError) as exc:
                warnings.append(f"{self.path}: {exc}; kept the default")
        return warnings
