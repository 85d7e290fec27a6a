"""MAVLink FTP, answered with the protocol's NAK: this autopilot keeps no files to serve.

Ground tools try FTP whether or not AUTOPILOT_VERSION advertises it (MAVProxy asks for
ArduPilot's @PARAM/param.pck at connect, then waits 12 s and prints "FTP: request timed out"
when nobody answers). Every request gets NAK ERR_UnknownCommand at once, which the FTP spec
gives for an opcode the server does not implement, so the tool falls back to the parameter
protocol straight away; AUTOPILOT_VERSION leaves MAV_PROTOCOL_CAPABILITY_FTP unset, so tools
that read the capabilities do not try at all (mavlink-devguide: services/ftp.md).
"""

from __future__ import annotations

import struct

OP_NAK = 129
ERR_UNKNOWN_COMMAND = 7
HEADER = struct.Struct("<HBBBBBBI")   # seq, session, opcode, size, req_opcode, burst_complete, padding, offset
PAYLOAD_LEN = 251


def nak(mav, request):
    """The FILE_TRANSFER_PROTOCOL reply to `request`: NAK ERR_UnknownCommand, in the request's session,
    sequence number one on, naming the opcode refused."""
    seq, session, opcode, *_ = HEADER.unpack(bytes(request.payload[:HEADER.size]))
    body = HEADER.pack((seq + 1) % 0x10000, session, OP_NAK, 1, opcode, 0, 0, 0) + bytes([ERR_UNKNOWN_COMMAND])
    return mav.file_transfer_protocol_encode(0, request.get_srcSystem(), request.get_srcComponent(),
                                             list(body.ljust(PAYLOAD_LEN, b"\0")))
