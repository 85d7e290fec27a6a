"""The connect handshake's messages that pymavlink's common dialect lacks (pymavlink 2.4.50).

AVAILABLE_MODES (435) and CURRENT_MODE (436) come from pymavlink's development dialect, where
they are defined; PROTOCOL_VERSION (300), which QGroundControl 4 asks for to learn that the
link speaks MAVLink 2, is in no dialect pymavlink ships, so it is defined here from the
MAVLink definition (common.xml: 22 bytes, CRC extra 217). Each packs with any MAVLink 2
encoder (`msg.pack(mav)`), so the ground port sends them like the rest.
"""

from __future__ import annotations

import struct

from pymavlink.dialects.v20 import development
from pymavlink.dialects.v20.common import MAVLink_message

AvailableModes = development.MAVLink_available_modes_message
CurrentMode = development.MAVLink_current_mode_message
MSG_ID_AVAILABLE_MODES = development.MAVLINK_MSG_ID_AVAILABLE_MODES
MSG_ID_CURRENT_MODE = development.MAVLINK_MSG_ID_CURRENT_MODE
MSG_ID_PROTOCOL_VERSION = 300


class ProtocolVersion(MAVLink_message):
    """PROTOCOL_VERSION: the MAVLink versions this end speaks, and the git hashes of the
    definitions and library it was built from (zero: pymavlink does not record them)."""

    id = MSG_ID_PROTOCOL_VERSION
    msgname = "PROTOCOL_VERSION"
    fieldnames = ["version", "min_version", "max_version", "spec_version_hash", "library_version_hash"]
    ordered_fieldnames = fieldnames
    fieldtypes = ["uint16_t", "uint16_t", "uint16_t", "uint8_t", "uint8_t"]
    fielddisplays_by_name: dict = {}
    fieldenums_by_name: dict = {}
    fieldunits_by_name: dict = {}
    native_format = bytearray(b"<HHHBB")
    orders = [0, 1, 2, 3, 4]
    lengths = [1, 1, 1, 8, 8]
    array_lengths = [0, 0, 0, 8, 8]
    crc_extra = 217
    unpacker = struct.Struct("<HHH8B8B")
    instance_field = None
    instance_offset = -1

    def __init__(self, version: int, min_version: int, max_version: int, spec_version_hash=(0,) * 8,
                 library_version_hash=(0,) * 8):
        MAVLink_message.__init__(self, ProtocolVersion.id, ProtocolVersion.msgname)
        self._fieldnames = ProtocolVersion.fieldnames
        self._instance_field, self._instance_offset = None, -1
        self.version, self.min_version, self.max_version = version, min_version, max_version
        self.spec_version_hash, self.library_version_hash = list(spec_version_hash), list(library_version_hash)

    def pack(self, mav, force_mavlink1: bool = False) -> bytes:
        payload = self.unpacker.pack(self.version, self.min_version, self.max_version, *self.spec_version_hash,
                                     *self.library_version_hash)
        return self._pack(mav, self.crc_extra, payload, force_mavlink1=force_mavlink1)


def teach_development_dialect() -> None:
    """Let pymavlink's development dialect decode PROTOCOL_VERSION too (for a ground tool's side,
    such as the conformance test): it adds the one message to that dialect's table."""
    development.mavlink_map.setdefault(MSG_ID_PROTOCOL_VERSION, ProtocolVersion)
