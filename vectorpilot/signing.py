"""MAVLink 2 message signing: the key file and the signing state of a pymavlink encoder.

A key file holds the 32-byte secret, raw or as 64 hexadecimal characters, and must be
readable by its owner only (like an ssh key); anything else is a `SigningError` saying why.
With a key, outgoing packets are signed (timestamps in 10 us since 2015-01-01, as the spec
has it) and incoming ones are checked by pymavlink: a bad signature or a replayed (not
newer) timestamp is rejected. Unsigned messages are accepted only when they change
nothing (`READ_ONLY`): a ground tool without the key can watch, not command.
"""

from __future__ import annotations

import os
import stat
import time
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink

SIGNING_EPOCH = 1420070400  # 2015-01-01T00:00:00Z
READ_ONLY = {mavlink.MAVLINK_MSG_ID_HEARTBEAT, mavlink.MAVLINK_MSG_ID_PARAM_REQUEST_LIST,
             mavlink.MAVLINK_MSG_ID_PARAM_REQUEST_READ, mavlink.MAVLINK_MSG_ID_MISSION_REQUEST_LIST,
             mavlink.MAVLINK_MSG_ID_MISSION_REQUEST_INT, mavlink.MAVLINK_MSG_ID_MISSION_REQUEST,
             mavlink.MAVLINK_MSG_ID_MISSION_ACK, mavlink.MAVLINK_MSG_ID_RADIO_STATUS}


class SigningError(ValueError):
    """A signing key that cannot be used; the message says why."""


def load_key(path: str | Path) -> bytes:
    path = Path(path)
    try:
        info = path.stat()
        data = path.read_bytes()
    except OSError as exc:
        raise SigningError(f"{path}: {exc.strerror or exc}") from None
    if info.st_mode & (stat.S_IRWXG | stat.S_IRWXO):
        raise SigningError(f"{path}: the signing key is readable by others (mode {stat.S_IMODE(info.st_mode):o}); "
                           f"chmod 600 {path}")
    text = data.strip()
    if len(text) == 64:
        try:
            return bytes.fromhex(text.decode())
        except (UnicodeDecodeError, ValueError):
            pass
    if len(data) == 32:
        return data
    raise SigningError(f"{path}: a signing key is 32 bytes, or 64 hexadecimal characters (found {len(data)} bytes)")


def write_key(path: str | Path) -> bytes:
    """A new random key in a file only its owner can read."""
    key = os.urandom(32)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w") as handle:
        handle.write(key.hex() + "\n")
    return key


def now_timestamp() -> int:
    return int((time.time() - SIGNING_EPOCH) * 100_000)


def enable(mav, key: bytes, allow_unsigned=None) -> None:
    """Sign what `mav` sends and check what it parses; `allow_unsigned(msg_id)` admits unsigned ones."""
    mav.signing.secret_key = key
    mav.signing.sign_outgoing = True
    mav.signing.link_id = 0
    mav.signing.timestamp = now_timestamp()
    mav.signing.allow_unsigned_callback = (lambda _mav, msg_id: allow_unsigned(msg_id)) if allow_unsigned else None
