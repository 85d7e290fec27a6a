"""What QGroundControl and MAVProxy ask at connect, answered at once, over real UDP.

The sequence is QGroundControl's (src/Vehicle/InitialConnectStateMachine.cc, StandardModes.cc,
ComponentInformation/RequestMetaDataTypeStateMachine.cc, MissionManager/PlanManager.cc):
AUTOPILOT_VERSION, PROTOCOL_VERSION (QGroundControl 4), the standard modes one by one,
COMPONENT_METADATA then COMPONENT_INFORMATION, the parameters, the mission, fence and rally
lists; then HOME_POSITION and CURRENT_MODE, and MAVProxy's FTP request for parameters. Each
answer must come well inside QGroundControl's command timeout (1.2 s before it retries).
"""

import queue
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import development as mavlink

from autopilot.connect_messages import MSG_ID_PROTOCOL_VERSION, teach_development_dialect
from autopilot.ftp import ERR_UNKNOWN_COMMAND, HEADER, OP_NAK
from autopilot.telemetry import VehicleStatus, sys_status
from vectorpilot.frames import GeodeticOrigin
from vectorpilot.messages import VehicleState
from vectorpilot.modes import FlightMode, mode_label, standard_mode
from vectorpilot_cli.harness import launch

QGC_COMMAND_TIMEOUT_S = 1.2   # QGroundControl's Vehicle: an unanswered command is sent again after this
OP_OPEN_FILE_RO = 4
COMPONENT_METADATA, COMPONENT_INFORMATION = 397, 395   # the MAVLink ids QGroundControl asks for (not in pymavlink 2.4.50)
teach_development_dialect()


class QGroundControlLink:
    """A ground station's end on the port the autopilot sends to (QGroundControl's ids, 255/190)."""

    def __init__(self, port: int):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", port))
        self.mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=mavlink.MAV_COMP_ID_MISSIONPLANNER)
        self.mav.robust_parsing = True
        self.vehicle = None
        self.timings: list[tuple[str, str, float]] = []
        self.landed_states: list[int] = []   # EXTENDED_SYS_STATE's landed state, each change as it came
        first = self.wait(lambda m: m.get_type() == "HEARTBEAT", 30)
        assert first is not None, "no HEARTBEAT from the autopilot"

    def send(self, msg) -> None:
        self.sock.sendto(msg.pack(self.mav), self.vehicle)

    def wait(self, predicate, timeout_s: float):
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            self.sock.settimeout(max(deadline - time.monotonic(), 0.001))
            try:
                data, sender = self.sock.recvfrom(65535)
            except socket.timeout:
                return None
            self.vehicle = self.vehicle or sender
            for msg in self.mav.parse_buffer(data) or []:
                if msg.get_type() == "EXTENDED_SYS_STATE" and self.landed_states[-1:] != [msg.landed_state]:
                    self.landed_states.append(msg.landed_state)
                if msg.get_type() != "BAD_DATA" and predicate(msg):
                    return msg
        return None

    def collect(self, wanted, count: int, timeout_s: float) -> list:
        found = []
        self.wait(lambda m: wanted(m) and found.append(m) is None and len(found) >= count, timeout_s)
        return found

    def request_message(self, msg_id: int, index: int = 0, timeout_s: float = 3.0):
        """MAV_CMD_REQUEST_MESSAGE as QGroundControl's Vehicle::requestMessage sends it: the result,
        the message (None unless ACCEPTED) and the seconds until both had come."""
        start = time.monotonic()
        self.send(self.mav.command_long_encode(1, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0, msg_id, index, 0, 0, 0, 0, 0))
        ack, message = None, None

        def answer(m):
            nonlocal ack, message
            if m.get_type() == "COMMAND_ACK" and m.command == mavlink.MAV_CMD_REQUEST_MESSAGE:
                ack = m
            elif m.get_msgId() == msg_id and (msg_id != mavlink.MAVLINK_MSG_ID_AVAILABLE_MODES or m.mode_index == index):
                message = m
            return ack is not None and (ack.result != mavlink.MAV_RESULT_ACCEPTED or message is not None)
        self.wait(answer, timeout_s)
        assert ack is not None, f"no COMMAND_ACK for REQUEST_MESSAGE({msg_id})"
        elapsed = time.monotonic() - start
        name = {COMPONENT_METADATA: "COMPONENT_METADATA", COMPONENT_INFORMATION: "COMPONENT_INFORMATION"}.get(
            msg_id) or mavlink.mavlink_map[msg_id].msgname
        self.timings.append((f"REQUEST_MESSAGE {name}" + (f" #{index}" if index else ""),
                             mavlink.enums["MAV_RESULT"][ack.result].name, elapsed))
        return ack.result, message, elapsed


@pytest.fixture
def vehicle(tmp_path):
    processes = launch(tmp_path, "quadcopter")
    try:
        yield processes, QGroundControlLink(processes.gcs_port)
    finally:
        processes.stop()


def test_qgroundcontrols_connect_sequence_gets_every_answer_well_inside_its_timeout(vehicle):
    _, qgc = vehicle
    qgc.send(qgc.mav.heartbeat_encode(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0))

    result, version, _ = qgc.request_message(mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    assert result == mavlink.MAV_RESULT_ACCEPTED
    capabilities = version.capabilities
    assert capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2 and capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    for absent in ("FTP", "MISSION_FENCE", "MISSION_RALLY"):   # so QGroundControl neither tries nor waits
        assert not capabilities & getattr(mavlink, f"MAV_PROTOCOL_CAPABILITY_{absent}")

    result, protocol, _ = qgc.request_message(MSG_ID_PROTOCOL_VERSION)
    assert result == mavlink.MAV_RESULT_ACCEPTED and protocol.version == protocol.max_version == 200

    modes = []
    index = 1
    while True:   # StandardModes::requestMode: one index at a time until mode_index reaches number_modes
        result, mode, _ = qgc.request_message(mavlink.MAVLINK_MSG_ID_AVAILABLE_MODES, index)
        assert result == mavlink.MAV_RESULT_ACCEPTED
        modes.append(mode)
        if mode.mode_index >= mode.number_modes:
            break
        index += 1
    assert [(m.custom_mode, m.standard_mode, m.mode_name) for m in modes] == \
        [(f.custom_mode, standard_mode(f), mode_label(f)) for f in FlightMode]

    for metadata in (COMPONENT_METADATA, COMPONENT_INFORMATION):
        assert qgc.request_message(metadata)[0] == mavlink.MAV_RESULT_UNSUPPORTED

    start = time.monotonic()
    qgc.send(qgc.mav.param_request_list_encode(1, 0))
    first = qgc.wait(lambda m: m.get_type() == "PARAM_VALUE", 3)
    assert first is not None
    first_s = time.monotonic() - start
    rest = qgc.collect(lambda m: m.get_type() == "PARAM_VALUE", first.param_count - 1, 10)
    indices = {first.param_index} | {m.param_index for m in rest}
    assert indices == set(range(first.param_count))
    qgc.timings.append(("PARAM_REQUEST_LIST (first value)", "PARAM_VALUE", first_s))
    qgc.timings.append((f"PARAM_REQUEST_LIST (all {first.param_count})", "PARAM_VALUE", time.monotonic() - start))

    for mission_type in (mavlink.MAV_MISSION_TYPE_MISSION, mavlink.MAV_MISSION_TYPE_FENCE, mavlink.MAV_MISSION_TYPE_RALLY):
        start = time.monotonic()
        qgc.send(qgc.mav.mission_request_list_encode(1, 1, mission_type))
        count = qgc.wait(lambda m: m.get_type() == "MISSION_COUNT" and m.mission_type == mission_type, 3)
        assert count is not None and count.count == 0, f"mission type {mission_type}"
        qgc.timings.append((f"MISSION_REQUEST_LIST type {mission_type}", "MISSION_COUNT 0", time.monotonic() - start))
        qgc.send(qgc.mav.mission_ack_encode(1, 1, mavlink.MAV_MISSION_ACCEPTED, mission_type))

    result, home, _ = qgc.request_message(mavlink.MAVLINK_MSG_ID_HOME_POSITION)
    assert result == mavlink.MAV_RESULT_ACCEPTED and home.latitude != 0
    result, mode, _ = qgc.request_message(mavlink.MAVLINK_MSG_ID_CURRENT_MODE)
    assert result == mavlink.MAV_RESULT_ACCEPTED and mode.custom_mode == FlightMode.HOLD.custom_mode

    start = time.monotonic()
    name = b"@PARAM/param.pck?withdefaults=1"
    request = HEADER.pack(7, 93, OP_OPEN_FILE_RO, len(name), 0, 0, 0, 0) + name
    qgc.send(qgc.mav.file_transfer_protocol_encode(0, 1, 1, list(request.ljust(251, b"\0"))))
    reply = qgc.wait(lambda m: m.get_type() == "FILE_TRANSFER_PROTOCOL", 3)
    seq, session, opcode, size, req_opcode, *_ = HEADER.unpack(bytes(reply.payload[:HEADER.size]))
    assert (seq, session, opcode, size, req_opcode) == (8, 93, OP_NAK, 1, OP_OPEN_FILE_RO)
    assert reply.payload[HEADER.size] == ERR_UNKNOWN_COMMAND and reply.target_system == 255
    qgc.timings.append(("FILE_TRANSFER_PROTOCOL OpenFileRO @PARAM/param.pck", "NAK UnknownCommand", time.monotonic() - start))

    print("\n" + "\n".join(f"{what:55s} {answer:22s} {seconds * 1000:7.1f} ms" for what, answer, seconds in qgc.timings))
    slow = [(what, seconds) for what, _, seconds in qgc.timings
            if seconds > QGC_COMMAND_TIMEOUT_S and not what.startswith("PARAM_REQUEST_LIST (all")]
    assert not slow, slow


def landed_states_until(qgc, last: int, timeout_s: float) -> list[int]:
    """EXTENDED_SYS_STATE's landed states so far, once the latest is `last` (or the time is up)."""
    qgc.wait(lambda m: qgc.landed_states[-1:] == [last], timeout_s)
    return qgc.landed_states


def test_the_landed_state_goes_ground_takeoff_air_landing_ground_and_current_mode_follows(vehicle):
    _, qgc = vehicle
    command = lambda cmd, *p: qgc.send(qgc.mav.command_long_encode(1, 1, cmd, 0, *(list(p) + [0.0] * (7 - len(p)))))
    command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, 50_000)
    assert qgc.wait(lambda m: m.get_type() == "SYS_STATUS" and m.onboard_control_sensors_health
                    & mavlink.MAV_SYS_STATUS_PREARM_CHECK, 30) is not None
    ground, takeoff, air, landing = (mavlink.MAV_LANDED_STATE_ON_GROUND, mavlink.MAV_LANDED_STATE_TAKEOFF,
                                     mavlink.MAV_LANDED_STATE_IN_AIR, mavlink.MAV_LANDED_STATE_LANDING)
    assert landed_states_until(qgc, ground, 3) == [ground]
    command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    command(mavlink.MAV_CMD_NAV_TAKEOFF)
    mode = qgc.wait(lambda m: m.get_type() == "CURRENT_MODE" and m.custom_mode == FlightMode.TAKEOFF.custom_mode, 3)
    assert mode.standard_mode == mavlink.MAV_STANDARD_MODE_TAKEOFF and mode.intended_custom_mode == mode.custom_mode
    assert landed_states_until(qgc, air, 30) == [ground, takeoff, air]
    command(mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH)   # climbs to RTL_RETURN_ALT, then descends over home
    mode = qgc.wait(lambda m: m.get_type() == "CURRENT_MODE" and m.custom_mode == FlightMode.RTL.custom_mode, 3)
    assert mode.standard_mode == mavlink.MAV_STANDARD_MODE_SAFE_RECOVERY
    assert landed_states_until(qgc, ground, 60) == [ground, takeoff, air, landing, ground]


def test_mavproxy_connects_without_an_ftp_timeout_or_a_fence_breach_and_sees_the_fence_it_sets(tmp_path):
    mavproxy = Path(sys.executable).with_name("mavproxy.py")
    if not mavproxy.exists():
        pytest.fail("MAVProxy is a test dependency: pip install -e '.[test]'")
    processes = launch(tmp_path, "quadcopter")
    proxy = subprocess.Popen([sys.executable, str(mavproxy), f"--master=udpin:127.0.0.1:{processes.gcs_port}",
                              f"--state-basedir={tmp_path}"],   # MAVProxy's default modules, as a new user runs it
                             stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=tmp_path)
    # MAVProxy asks for @PARAM/param.pck over FTP first and, unanswered, prints its timeout after 12 s
    script = [("online system", None), ("Received", "param set GF_MAX_HOR_DIST 50"), ("fence enabled", None)]
    seen, lines = [], queue.Queue()
    threading.Thread(target=lambda: [lines.put(line) for line in proxy.stdout], daemon=True).start()
    try:
        deadline = time.monotonic() + 10
        while script and time.monotonic() < deadline:
            try:
                line = lines.get(timeout=max(deadline - time.monotonic(), 0.01))
            except queue.Empty:
                break
            seen.append(line)
            if script[0][0] in line:
                reply = script.pop(0)[1]
                if reply:
                    proxy.stdin.write(reply + "\n")
                    proxy.stdin.flush()
    finally:
        proxy.kill()
        proxy.wait()
        processes.stop()
    output = "".join(seen)
    assert not script, output
    assert "FTP: request timed out" not in output and "fence breach" not in output, output
    assert "fence present" in output and any(line.startswith("Received") and "parameters" in line for line in seen)


def test_sys_status_reports_the_geofence_present_and_enabled_when_set_and_unhealthy_only_when_breached():
    state = VehicleState(0.0, np.zeros(3), np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]), np.zeros(3))
    bit = mavlink.MAV_SYS_STATUS_GEOFENCE
    seen = {}
    for enabled, breached in ((False, False), (True, False), (True, True)):
        status = VehicleStatus(state, False, FlightMode.HOLD, True, np.zeros(3), GeodeticOrigin(), 0, 0, 0, True, 0.0,
                               16.0, 0.0, 1.0, fence_enabled=enabled, fence_breached=breached)
        msg = sys_status(mavlink.MAVLink(None), status)
        seen[enabled, breached] = tuple(bool(field & bit) for field in (
            msg.onboard_control_sensors_present, msg.onboard_control_sensors_enabled, msg.onboard_control_sensors_health))
    assert seen == {(False, False): (False, False, True), (True, False): (True, True, True), (True, True): (True, True, False)}
