"""The accepted mission on disk: written atomically, so an acknowledged mission survives a restart.

The file is replaced with write-to-temporary, fsync, rename and an fsync of the folder:
after a crash the file holds either the old mission or the new one, never half of one.
A file that cannot be read is a `StoreError` that says why; the autopilot reports it and
starts with no mission rather than flying a guess.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

from vectorpilot.mission import MissionItem

FORMAT_VERSION = 1


class StoreError(ValueError):
    """A state file that cannot be read; the message names it and says why."""


def write_atomically(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as handle:
            handle.write(text)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise
    folder = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(folder)
    finally:
        os.close(folder)


def read_json(path: Path) -> dict | None:
    """The file's JSON object, None if there is no file, StoreError if it is not one."""
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        return None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise StoreError(f"{path}: unreadable ({exc})") from None
    if not isinstance(data, dict) or data.get("version") != FORMAT_VERSION:
        raise StoreError(f"{path}: not a version {FORMAT_VERSION} VectorPilot state file")
    return data


class MissionStore:
    """One mission file (`mission.json`) in the autopilot's state folder."""

    def __init__(self, folder: str | Path):
        self.path = Path(folder) / "mission.json"

    def save(self, items: list[MissionItem]) -> None:
        write_atomically(self.path, json.dumps({"version": FORMAT_VERSION, "items": [i.to_dict() for i in items]}))

    def load(self) -> list[MissionItem]:
        data = read_json(self.path)
        if data is None:
            return []
        try:
            return [MissionItem.from_dict(entry) for entry in data["items"]]
        except (KeyError, TypeError) as exc:
            raise StoreError(f"{self.path}: a mission item is malformed ({exc})") from None
