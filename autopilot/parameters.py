"""The autopilot's parameters: real settings of the running objects, readable and settable by name.

Each parameter is declared beside the setting it sets (`vectorpilot.config.param(...,
ground="NAME")`: name, unit, range and doc in one place) and reads and writes that field of
the running object, so a PARAM_SET changes the flight at once. Values are range-checked; a set
value is saved (atomically) in the state folder and applied again after a restart, as
PX4 keeps its parameters.
"""

from __future__ import annotations

import dataclasses
import json
import math
import typing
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

    def _add_field(self, name: str, owner: Callable[[], object], field: str, lo: float, hi: float, doc: str,
                   index: int | None, replace: Callable[[object], None] | None, scale: float, cast: type,
                   integer: bool) -> None:
        """A parameter bound to `owner().field` (or its `index`-th entry), shown times `scale`."""
        def get() -> float:
            value = getattr(owner(), field)
            return float(value if index is None else value[index]) * scale

        def set(value: float) -> None:
            value = cast(value / scale) if scale != 1.0 else cast(value)
            target = owner()
            if index is not None:
                items = list(getattr(target, field))
                items[index] = value
                value = tuple(items)
            if replace is None:
                setattr(target, field, value)
            else:
                replace(dataclasses.replace(target, **{field: value}))
        self.add(name, get, set, lo, hi, doc, integer)

    def add_settings(self, owner: Callable[[], object], replace: Callable[[object], None] | None = None) -> None:
        """Every field of the dataclass `owner()` declared with a ground name, in field order; a
        nested dataclass's own declared fields too. Frozen owners are rebuilt via `replace`."""
        settings = owner()
        hints = typing.get_type_hints(type(settings))
        for field in dataclasses.fields(settings):
            meta = field.metadata
            if dataclasses.is_dataclass(hints[field.name]):
                self.add_settings(lambda name=field.name: getattr(owner(), name))
                continue
            if not meta.get("ground"):
                continue
            integer = hints[field.name] in (int, bool)
            scale, unit = meta.get("scale", 1.0), meta.get("unit", "")
            doc = meta.get("doc", "") + (f", {unit}" if unit and scale == 1.0 else "")
            lo, hi = meta.get("lo"), meta.get("hi")
            lo, hi = (0.0, 1.0) if hints[field.name] is bool else (lo * scale, hi * scale)
            cast = bool if hints[field.name] is bool else int if integer else float
            for index, axis in enumerate(meta["axes"]) if meta.get("axes") else [(None, None)]:
                name = meta["ground"] if axis is None else f"{meta['ground']}_{axis}"
                self._add_field(name, owner, field.name, lo, hi, doc + (f" ({axis})" if axis else ""), index, replace,
                                scale, cast, integer)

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

    def checked(self, name: str, value: float) -> float:
        """The value `set` would give `name` (rounded if an integer), without setting it."""
        param = self.get(name)
        if not math.isfinite(value) or not param.lo <= value <= param.hi:
            raise ParameterError(f"{name} = {value:g} is outside [{param.lo:g}, {param.hi:g}]")
        return float(round(value)) if param.integer else value

    def set(self, name: str, value: float, save: bool = True) -> float:
        param = self.get(name)
        param.set(self.checked(name, value))
        if save and self.path is not None:
            self.save()
        return param.get()

    def save(self) -> None:
        values = {name: p.get() for name, p in self._params.items()}
        write_atomically(self.path, json.dumps({"version": FORMAT_VERSION, "parameters": values}, indent=1))

    def stored(self) -> tuple[dict[str, float], list[str]]:
        """The saved values this table takes, read without applying them, and one warning per
        value it refuses (or for a file it cannot read)."""
        if self.path is None:
            return {}, []
        try:
            data = read_json(self.path)
        except StoreError as exc:
            return {}, [f"{exc}; using defaults"]
        values, warnings = {}, []
        for name, value in (data or {}).get("parameters", {}).items():
            try:
                values[name] = self.checked(name, float(value))
            except (ParameterError, TypeError, ValueError) as exc:
                warnings.append(f"{self.path}: {exc}; kept the default")
        return values, warnings

    def load(self) -> list[str]:
        """Apply saved values; returns one warning per value that could not be applied."""
        values, warnings = self.stored()
        for name, value in values.items():
            self.set(name, value, save=False)
        return warnings


def stored_changes(table: ParameterTable) -> list[tuple[str, float, float]]:
    """(name, stored value, value now) for each stored value that `load` would change (`load`
    warns of those it refuses): what a run is about to fly that differs from its defaults."""
    values, _ = table.stored()
    now = {name: table.get(name).get() for name in values}
    return [(name, value, now[name]) for name, value in values.items() if value != now[name]]


def default_parameters(vehicle: str, state_folder: str | Path | None = None) -> ParameterTable:
    """A vehicle's ground parameters at their defaults, as an autopilot starts before it loads
    what `state_folder` stores."""
    from autopilot.flight_core import FlightCore
    from vectorpilot.vehicle import load_vehicle

    return flight_parameters(FlightCore(load_vehicle(vehicle), controller="pid"), state_folder)


def flight_parameters(core, state_folder: str | Path | None = None) -> ParameterTable:
    """The ground parameters of a flight core (`autopilot.flight_core.FlightCore`), from the
    declarations of its settings, and the failure injection."""
    table = ParameterTable(state_folder)
    table.add_settings(lambda: core.navigator.settings)
    table.add_settings(lambda: core.supervisor.envelope)
    table.add_settings(lambda: core.supervisor.settings)
    table.add_settings(lambda: core.trim)
    table.add_settings(lambda: core.link_delay.settings)

    def inject(value: float) -> None:
        try:
            core.inject_policy_failure(bool(value))
        except ValueError as exc:
            raise ParameterError(str(exc)) from None
    table.add("SYS_FAIL_POLICY", lambda: float(bool(core.policy and core.policy.inject_non_finite)), inject, 0, 1,
              "failure injection: 1 = the policy outputs NaN", integer=True)
    table.add_settings(lambda: core.pid.gains, replace=lambda gains: setattr(core.pid, "gains", gains))
    table.add_settings(lambda: core.failsafe.settings)
    table.add_settings(lambda: core.battery.settings)
    return table
