"""Each topic of a flight log as a CSV file, nested fields flattened into columns.

Column names are the fields' paths (`state.position_m.x`): the unit is the field name's
suffix (_m, _mps, _rads, _n, _s, ...), as everywhere in VectorPilot; vectors get .x/.y/.z,
quaternions .w/.x/.y/.z and longer arrays .0, .1, ...
"""

from __future__ import annotations

import csv
from pathlib import Path

from vectorpilot.flight_log import FlightRecord

_AXES = {3: "xyz", 4: ("w", "x", "y", "z")}


def _flatten(value, prefix: str, out: dict) -> None:
    if isinstance(value, dict):
        for key, inner in value.items():
            _flatten(inner, f"{prefix}.{key}" if prefix else key, out)
    elif isinstance(value, list) and value and all(isinstance(v, (int, float)) or v is None for v in value):
        names = _AXES.get(len(value), None)
        if names is not None and prefix.endswith("quaternion_wxyz") is (len(value) == 4):
            labels = names
        else:
            labels = [str(i) for i in range(len(value))]
        for label, inner in zip(labels, value):
            out[f"{prefix}.{label}"] = inner
    elif isinstance(value, list):
        out[prefix] = repr(value)
    else:
        out[prefix] = value


def write_csv(record: FlightRecord, folder: str | Path) -> list[Path]:
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    rows: dict[str, list[dict]] = {}
    for topic, time_ns, message in record.messages:
        row = {"log_time_s": time_ns * 1e-9}
        _flatten(message, "", row)
        rows.setdefault(topic, []).append(row)
    written = []
    for topic, table in rows.items():
        columns = list(dict.fromkeys(key for row in table for key in row))
        path = folder / (topic.strip("/").replace("/", "_") + ".csv")
        with open(path, "w", newline="") as handle:
            writer = csv.DictWriter(handle, fieldnames=columns)
            writer.writeheader()
            writer.writerows(table)
        written.append(path)
    return written
