"""Hostile MAVLink for the fuzz test and `vectorpilot bench fuzz`: random bytes, truncated and
bit-flipped frames, and frames with valid CRCs of every message id carrying hostile field
values (NaN, infinities, extremes, random bytes) and random target ids.

Commands a ground tool is entitled to send (arm/disarm, land, modes, mission start ...) are
rewritten to unknown command numbers, and parameter writes to unknown names: a valid order
from a peer is obeyed by design (signing is what keeps strangers out), so the fuzzer tests
what must never matter: malformed and meaningless input.
"""

from __future__ import annotations

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from vectorpilot.simlink import new_mavlink

_OBEYED_COMMANDS = {mavlink.MAV_CMD_COMPONENT_ARM_DISARM, mavlink.MAV_CMD_NAV_TAKEOFF, mavlink.MAV_CMD_NAV_LAND,
                    mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH, mavlink.MAV_CMD_NAV_LOITER_UNLIM, mavlink.MAV_CMD_DO_SET_MODE,
                    mavlink.MAV_CMD_MISSION_START, mavlink.MAV_CMD_DO_SET_MISSION_CURRENT}
_OBEYED_MESSAGES = {"SET_MODE", "PARAM_SET", "MISSION_SET_CURRENT"}
_INT_RANGES = {"int8_t": (-128, 127), "uint8_t": (0, 255), "int16_t": (-32768, 32767), "uint16_t": (0, 65535),
               "int32_t": (-2**31, 2**31 - 1), "uint32_t": (0, 2**32 - 1), "int64_t": (-2**63, 2**63 - 1),
               "uint64_t": (0, 2**64 - 1)}
_FLOATS = (float("nan"), float("inf"), -float("inf"), 0.0, -0.0, 1e38, -1e38, 1e-45)
MESSAGE_CLASSES = sorted(mavlink.mavlink_map.values(), key=lambda c: c.id)


def _value(rng: np.random.Generator, ftype: str):
    if ftype in ("float", "double"):
        return float(rng.choice(_FLOATS)) if rng.random() < 0.5 else float(rng.normal(0, 1e4))
    if ftype == "char":
        return bytes(rng.integers(0, 256, 1, dtype=np.uint8))
    lo, hi = _INT_RANGES[ftype]
    return int(rng.choice([lo, hi, 0])) if rng.random() < 0.3 else int(rng.integers(lo, hi, endpoint=True, dtype=np.uint64
                                                                                     if lo >= 0 else np.int64))


def hostile_message(rng: np.random.Generator):
    cls = MESSAGE_CLASSES[int(rng.integers(len(MESSAGE_CLASSES)))]
    if cls.msgname in _OBEYED_MESSAGES or cls.msgname == "SETUP_SIGNING":
        cls = mavlink.MAVLink_command_long_message
    values = {}
    for name, ftype in zip(cls.fieldnames, cls.fieldtypes):
        length = cls.array_lengths[cls.ordered_fieldnames.index(name)]
        if not length:
            values[name] = _value(rng, ftype)
        elif ftype == "char":
            values[name] = bytes(rng.integers(0, 256, length, dtype=np.uint8))
        elif length:
            values[name] = [_value(rng, ftype) for _ in range(length)]
    if "target_system" in values:
        values["target_system"] = int(rng.choice([0, 1, 1, 2, 255]))
    if "command" in values and values["command"] in _OBEYED_COMMANDS:
        values["command"] = 31000 + values["command"] % 100
    return cls(**values)


class Fuzzer:
    """Hostile datagrams, each of one of four kinds, from a seeded generator."""

    KINDS = ("random bytes", "truncated", "bit-flipped", "valid CRC, hostile fields")

    def __init__(self, seed: int = 0):
        self.rng = np.random.default_rng(seed)
        self.mav = new_mavlink(int(self.rng.integers(1, 255)), 190)
        self.sent = dict.fromkeys(self.KINDS, 0)

    def datagram(self) -> bytes:
        kind = self.KINDS[int(self.rng.integers(4))]
        self.sent[kind] += 1
        if kind == "random bytes":
            return bytes(self.rng.integers(0, 256, int(self.rng.integers(1, 300)), dtype=np.uint8))
        try:
            packet = bytearray(hostile_message(self.rng).pack(self.mav))
        except Exception:  # noqa: BLE001 - a field pymavlink refuses to pack: send random bytes instead
            return bytes(self.rng.integers(0, 256, 64, dtype=np.uint8))
        if kind == "truncated":
            return bytes(packet[: int(self.rng.integers(1, max(2, len(packet))))])
        if kind == "bit-flipped":
            for _ in range(int(self.rng.integers(1, 4))):
                position = int(self.rng.integers(len(packet)))
                packet[position] ^= 1 << int(self.rng.integers(8))
        return bytes(packet)
