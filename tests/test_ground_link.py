"""The autopilot's ground link with a real process: protocol answers, hostile input, the gcs tool."""

import itertools
import math
import socket
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mavlink

from autopilot.summary import AutopilotSummary
from autopilot.telemetry import STREAMS
from autopilot.telemetry_schedule import TelemetrySchedule
from vectorpilot_cli.harness import launch
from vectorpilot.ground_station import GroundError, GroundStation
from vectorpilot.mission import NAV_WAYPOINT, MissionItem
from vectorpilot.missionfile import load_mission

MISSIONS = Path(__file__).resolve().parent.parent / "missions"


@pytest.fixture(scope="module")
def vehicle(tmp_path_factory):
    processes = launch(tmp_path_factory.mktemp("ground"), "quadcopter")
    link = GroundStation(f"udpin:127.0.0.1:{processes.gcs_port}")
    link.wait_armable()
    yield processes, link
    processes.stop()


def ack_of(link, command, *params):
    link.mav.command_long_send(*link.target, command, 0, *(list(params) + [0.0] * (7 - len(params))))
    deadline = time.monotonic() + 3
    while time.monotonic() < deadline:
        ack = link.recv(["COMMAND_ACK"], 1.0)
        if ack is not None and ack.command == command:
            return ack.result
    raise AssertionError(f"no COMMAND_ACK for {command}")


def test_heartbeat_says_px4_with_custom_modes_and_the_version_has_honest_capabilities(vehicle):
    _, link = vehicle
    beat = link.recv(["HEARTBEAT"], 3)
    assert beat.autopilot == mavlink.MAV_AUTOPILOT_PX4 and beat.type == mavlink.MAV_TYPE_QUADROTOR
    assert beat.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    link.mav.command_long_send(*link.target, mavlink.MAV_CMD_REQUEST_MESSAGE, 0,
                               mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0)
    version = link.recv(["AUTOPILOT_VERSION"], 3)  # sent before its COMMAND_ACK
    assert version.capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    assert not version.capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE


def test_a_ground_tool_counts_no_lost_packets_on_a_clean_link(vehicle):
    _, link = vehicle
    conn = link.conn   # pymavlink's counters, which MAVProxy's `link` reports: a gap in the sequence numbers is loss
    assert link.recv(None, 1.0) is not None   # the last packet counted is one of the autopilot's own
    counted, lost, unreadable = conn.mav_count, conn.mav_loss, 0
    msg = None
    while conn.mav_count - counted < 150 or msg.get_type().startswith("UNKNOWN"):
        msg = conn.recv_match(blocking=True, timeout=1.0)
        assert msg is not None
        unreadable += msg.get_type().startswith("UNKNOWN")
    # CURRENT_MODE is not in this receiver's dialect: pymavlink cannot say whose it is, and sees
    # its sequence number as a gap in the autopilot's. Nothing else may leave one.
    assert conn.mav_loss - lost == unreadable


def test_unknown_and_malformed_commands_get_an_answer_and_the_link_stays_up(vehicle):
    processes, link = vehicle
    assert ack_of(link, 31999) == mavlink.MAV_RESULT_UNSUPPORTED
    assert ack_of(link, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, math.nan) == mavlink.MAV_RESULT_DENIED
    assert ack_of(link, mavlink.MAV_CMD_DO_SET_MODE, 1, 7, 0) == mavlink.MAV_RESULT_DENIED  # STABILIZED: not flown here
    assert ack_of(link, mavlink.MAV_CMD_REQUEST_MESSAGE, 9999) == mavlink.MAV_RESULT_UNSUPPORTED
    hostile = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    for junk in (b"\xfd" * 300, b"", bytes(range(256)), b"\xfd\x09\x00\x00\x00\xff\xbe\x4c\x00" + b"\x00" * 5):
        hostile.sendto(junk, next(iter(link.conn.clients)))  # the autopilot's ground-link address
    assert ack_of(link, mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_HOME_POSITION) == mavlink.MAV_RESULT_ACCEPTED
    assert processes.autopilot.poll() is None


def test_parameters_are_listed_set_in_range_and_refused_out_of_range(vehicle):
    _, link = vehicle
    link.mav.param_request_list_send(*link.target)
    names = set()
    deadline = time.monotonic() + 5
    count = None
    while time.monotonic() < deadline and (count is None or len(names) < count):
        value = link.recv(["PARAM_VALUE"], 1.0)
        if value is not None:
            names.add(value.param_id)
            count = value.param_count
    assert {"MPC_XY_CRUISE", "SUP_ENV_POS", "PID_RATE_P_R", "SYS_FAIL_POLICY"} <= names and len(names) == count
    assert link.set_parameter("MPC_XY_CRUISE", 2.0) == pytest.approx(2.0)
    assert link.set_parameter("MPC_XY_CRUISE", 500.0) == pytest.approx(2.0)  # refused: the value stays
    text = link.recv(["STATUSTEXT"], 2.0)
    assert text is not None and "outside" in text.text


def test_message_intervals_change_the_stream_rate(vehicle):
    _, link = vehicle
    def rate(seconds=1.0):
        beats, attitudes = 0, 0
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            msg = link.recv(["ATTITUDE", "SYSTEM_TIME"], 0.2)
            if msg is not None and msg.get_type() == "ATTITUDE":
                attitudes += 1
            elif msg is not None:
                beats += 1
        return attitudes / max(beats, 1)  # per simulated second: SYSTEM_TIME goes at 1 Hz of simulated time
    assert ack_of(link, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_ATTITUDE, 20000) == mavlink.MAV_RESULT_ACCEPTED
    fast = rate()
    assert ack_of(link, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_ATTITUDE, 200000) == mavlink.MAV_RESULT_ACCEPTED
    slow = rate()
    assert fast == pytest.approx(50, rel=0.2) and slow == pytest.approx(5, rel=0.3)
    ack_of(link, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_ATTITUDE, 0)


def test_telemetry_streams_keep_their_exact_rates_and_the_fast_ones_go_out_on_ticks_of_their_own():
    schedule, sent, per_tick = TelemetrySchedule(), Counter(), Counter()
    for tick in range(60_000):  # ten simulated minutes at 100 Hz, on the frames' whole-microsecond clock
        due = schedule.due(tick * 10_000 * 1e-6)
        sent.update(due)
        per_tick[len(due)] += 1
    assert sent == {msg_id: round(600 / interval) for msg_id, (_, interval) in STREAMS.items()}
    assert max(per_tick) <= 2   # the four 10 Hz streams never share a tick


def test_a_bad_mission_is_refused_with_its_code_and_the_old_one_kept(vehicle):
    _, link = vehicle
    good = load_mission(MISSIONS / "hover.plan").items
    link.upload(good)
    bad = [good[0], MissionItem(NAV_WAYPOINT, 6, 0, 0.3, 0, 0, good[0].latitude_deg, good[0].longitude_deg, 900.0)]
    with pytest.raises(GroundError, match="INVALID_PARAM7"):
        link.upload(bad)
    assert [i.command for i in link.download()] == [i.command for i in good]
    link.set_parameter("GF_MAX_VER_DIST", 1.5)  # the geofence is checked at upload too
    with pytest.raises(GroundError, match="INVALID_PARAM7.*above home is not in \\[0, 1.5\\]"):
        link.upload(good)
    link.set_parameter("GF_MAX_VER_DIST", 0.0)


def test_an_interrupted_upload_is_cancelled_on_the_vehicle_and_the_old_mission_kept(vehicle, monkeypatch):
    _, link = vehicle
    old = load_mission(MISSIONS / "hover.plan").items
    link.upload(old)
    new = load_mission(MISSIONS / "square.plan").items
    send = link.mav.send

    def interrupted_at_item_1(msg, *args, **kwargs):
        if msg.get_type() == "MISSION_ITEM_INT" and msg.seq == 1:
            raise KeyboardInterrupt   # Ctrl-C in the middle of `vectorpilot gcs upload`
        return send(msg, *args, **kwargs)

    monkeypatch.setattr(link.mav, "send", interrupted_at_item_1)
    with pytest.raises(KeyboardInterrupt):
        link.upload(new)
    monkeypatch.undo()
    deadline = time.monotonic() + 3   # well inside the vehicle's own 0.5 s x 5 retries
    while time.monotonic() < deadline and not any("cancelled by the ground tool" in t for t in link.statustext):
        link.recv(["STATUSTEXT"], 0.2)
    assert any("cancelled by the ground tool" in t for t in link.statustext)
    assert [i.command for i in link.download()] == [i.command for i in old]


def test_takeoff_needs_arming_disarming_in_the_air_is_refused_and_land_disarms(vehicle):
    _, link = vehicle
    link.set_parameter("MIS_TAKEOFF_ALT", 2.0)
    with pytest.raises(GroundError, match="DENIED.*not armed"):
        link.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, math.nan)
    link.arm()
    link.arm(False)  # on the ground: accepted
    link.arm()
    link.arm()       # again: idempotent
    link.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, math.nan)
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline:
        state = link.recv(["EXTENDED_SYS_STATE"], 1.0)
        if state is not None and state.landed_state == mavlink.MAV_LANDED_STATE_IN_AIR:
            break
    else:
        raise AssertionError("never in the air")
    with pytest.raises(GroundError, match="DENIED"):
        link.arm(False)
    link.set_mode("LAND")
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        beat = link.recv(["HEARTBEAT"], 1.0)
        if beat is not None and not beat.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED:
            break
    else:
        raise AssertionError("did not land and disarm")


def test_the_gcs_tool_uploads_downloads_and_refuses_a_bad_file(vehicle, tmp_path):
    processes, link = vehicle
    link.conn.close()  # the tool takes the port
    connect = f"udpin:127.0.0.1:{processes.gcs_port}"
    tool = [sys.executable, "-m", "vectorpilot", "gcs"]
    up = subprocess.run([*tool, "upload", str(MISSIONS / "square.waypoints"), "--connect", connect],
                        capture_output=True, text=True, timeout=60)
    assert up.returncode == 0 and "uploaded 6 items" in up.stdout, up.stderr
    down = subprocess.run([*tool, "download", str(tmp_path / "back.plan"), "--connect", connect],
                          capture_output=True, text=True, timeout=60)
    assert down.returncode == 0, down.stderr
    assert [i.command for i in load_mission(tmp_path / "back.plan").items] == \
        [i.command for i in load_mission(MISSIONS / "square.waypoints").items]
    (tmp_path / "bad.waypoints").write_text("QGC WPL 110\n0\t1\t6\t22\t0\t0\t0\t0\t47.39\t8.54\t2.0\n")
    bad = subprocess.run([*tool, "upload", str(tmp_path / "bad.waypoints"), "--connect", connect],
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode == 1 and "bad.waypoints:2: 11 columns" in bad.stderr


def test_hostile_datagrams_do_not_disturb_a_hovering_autopilot(tmp_path):
    from vectorpilot_cli.subcommands.bench import fuzz_flight

    quiet = fuzz_flight(0, realtime=False, seconds=40.0, folder=tmp_path / "quiet", seed=5)
    result = fuzz_flight(20_000, realtime=False, seconds=40.0, folder=tmp_path / "fuzzed", seed=5)
    assert result["returncode"] == 0, result["pilot"]
    assert result["ticks"] == 4000                      # every frame answered: the loop never stalled
    assert result["final_position"] == quiet["final_position"]  # lockstep: the flight is bit for bit the unfuzzed one
    assert result["malformed"] > 5_000 and result["received"] > 1_000, result["pilot"]
    assert sum(result["fired"].values()) == 20_000


def flood_in_bursts(port: int, stop, burst: int = 500, every_s: float = 0.05) -> None:
    """A ground station gone wild: bursts of valid parameter requests to the autopilot it hears on `port`."""
    from vectorpilot.simlink import new_mavlink

    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", port))
    sock.settimeout(10.0)
    autopilot = sock.recvfrom(65535)[1]
    mav = new_mavlink(201, 190)
    packet = mav.param_request_read_encode(1, 1, b"MPC_XY_CRUISE", -1).pack(mav)
    while not stop.is_set():
        for _ in range(burst):
            sock.sendto(packet, autopilot)
        stop.wait(every_s)
    sock.close()


def test_a_flooding_ground_station_is_shed_and_the_others_are_still_served(tmp_path):
    import threading

    from vectorpilot_cli.harness import free_port

    flood_port, stop = free_port(), threading.Event()
    processes = launch(tmp_path, "quadcopter", sitl_args=["--realtime"], autopilot_args=["--realtime"],
                       extra_gcs_ports=[flood_port])
    flooder = threading.Thread(target=flood_in_bursts, args=(flood_port, stop), daemon=True)
    try:
        link = GroundStation(f"udpin:127.0.0.1:{processes.gcs_port}")
        flooder.start()
        link.wait_armable()
        link.upload(load_mission(MISSIONS / "hover.plan").items)
        assert link.set_parameter("MPC_XY_CRUISE", 2.5) == pytest.approx(2.5)
        link.arm()
        link.start_mission()
        deadline, positions, top = time.monotonic() + 10, 0, 0.0
        while time.monotonic() < deadline and top < 1.5:
            msg = link.recv(["GLOBAL_POSITION_INT"], 1.0)
            if msg is not None:
                positions += 1
                top = max(top, msg.relative_alt / 1000)
        assert top >= 1.5 and positions >= 5   # it took off under the flood, and telemetry kept coming
    finally:
        stop.set()
        flooder.join(5)
        processes.stop()
    assert AutopilotSummary.read(processes.autopilot_summary).ground.shed > 1000


def test_with_a_signing_key_only_signed_messages_command_and_replays_are_refused(tmp_path):
    from vectorpilot import signing
    from vectorpilot_cli.harness import free_port

    key_file = tmp_path / "key"
    key = signing.write_key(key_file)
    watcher_port = free_port()
    processes = launch(tmp_path, "quadcopter", autopilot_args=[f"--signing-key={key_file}"], extra_gcs_ports=[watcher_port])
    try:
        signed = GroundStation(f"udpin:127.0.0.1:{processes.gcs_port}", signing_key=key)
        stranger = GroundStation(f"udpin:127.0.0.1:{watcher_port}")  # can watch ...
        signed.upload(load_mission(MISSIONS / "hover.plan").items)
        assert signed.set_parameter("MPC_XY_CRUISE", 2.0) == pytest.approx(2.0)
        assert len(stranger.download()) == 3                        # ... and read ...
        with pytest.raises(GroundError):
            stranger.set_parameter("MPC_XY_CRUISE", 4.0)            # ... but not command
        with pytest.raises(GroundError):
            stranger.arm()
        # a signed packet captured off the air and sent again later is refused (its timestamp is not newer)
        recorder = new_signed_encoder(key)
        captured = recorder.param_set_encode(1, 1, b"MPC_XY_CRUISE", 1.0, mavlink.MAV_PARAM_TYPE_REAL32).pack(recorder)
        raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        address = next(iter(signed.conn.clients))
        raw.sendto(captured, address)
        time.sleep(0.3)
        assert signed.set_parameter("MPC_XY_CRUISE", 3.0) == pytest.approx(3.0)
        raw.sendto(captured, address)  # the replay
        time.sleep(0.3)
        signed.mav.param_request_read_send(1, 1, b"MPC_XY_CRUISE", -1)
        value = signed.recv(["PARAM_VALUE"], 2.0)
        assert value.param_value == pytest.approx(3.0)
    finally:
        processes.stop()
    assert AutopilotSummary.read(processes.autopilot_summary).ground.rejected_unsigned >= 3


def new_signed_encoder(key):
    from vectorpilot import signing
    from vectorpilot.simlink import new_mavlink

    mav = new_mavlink(250, 190)
    signing.enable(mav, key)
    return mav


def test_a_signing_key_readable_by_others_is_refused(tmp_path):
    from vectorpilot import signing

    key_file = tmp_path / "key"
    signing.write_key(key_file)
    key_file.chmod(0o644)
    result = subprocess.run([sys.executable, "-m", "autopilot", "--signing-key", str(key_file), "--gcs-bind", "127.0.0.1:0"],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    assert "readable by others" in result.stderr and "chmod 600" in result.stderr


def test_one_sender_flooding_the_socket_does_not_delay_another():
    from autopilot.ground_port import PEER_QUEUE, GroundPort
    from vectorpilot.simlink import new_mavlink

    link = GroundPort(1, 1, bind=("127.0.0.1", 0), targets=[])
    flood, tool = socket.socket(socket.AF_INET, socket.SOCK_DGRAM), socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    flood_mav, tool_mav = new_mavlink(201, 190), new_mavlink(255, 190)
    for _ in range(200):
        flood.sendto(flood_mav.param_request_read_encode(1, 1, b"MPC_XY_CRUISE", -1).pack(flood_mav), link.address)
    tool.sendto(tool_mav.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(tool_mav), link.address)
    time.sleep(0.05)
    served = list(itertools.islice(link.receive(time.monotonic()), 3))
    assert "COMMAND_LONG" in [msg.get_type() for msg, _ in served]  # the tool is served second, not 201st
    assert link.shed == 200 - PEER_QUEUE and link.queued == PEER_QUEUE + 1 - 3
    assert list(link.receive(time.monotonic(), until=time.monotonic())) == []  # no time left: nothing served
    assert link.queued == PEER_QUEUE + 1 - 3
    link.close()


def udp_addresses_of(pid: int) -> list[str]:
    """The local addresses of a process's UDP sockets, from /proc (Linux)."""
    import os

    inodes = set()
    for fd in os.listdir(f"/proc/{pid}/fd"):
        try:
            target = os.readlink(f"/proc/{pid}/fd/{fd}")
        except FileNotFoundError:   # closed since the listing (a starting process opens and closes files)
            continue
        if target.startswith("socket:["):
            inodes.add(target[8:-1])
    addresses = []
    for line in Path("/proc/net/udp").read_text().splitlines()[1:]:
        fields = line.split()
        if fields[9] in inodes:
            host = bytes.fromhex(fields[1].split(":")[0])[::-1]
            addresses.append(socket.inet_ntoa(host))
    return addresses


@pytest.mark.skipif(not Path("/proc/net/udp").exists(), reason="reads the sockets from /proc (Linux)")
def test_every_socket_of_sitl_and_autopilot_binds_to_loopback_by_default(tmp_path):
    from vectorpilot_cli.harness import free_port

    sim_port, gcs_port = free_port(), free_port()
    sitl = subprocess.Popen([sys.executable, "-m", "sitl", "--port", str(sim_port), "--duration", "30"],
                            stdout=subprocess.DEVNULL)
    pilot = subprocess.Popen([sys.executable, "-m", "autopilot", "--sim-port", str(sim_port), "--gcs-bind",
                              f"127.0.0.1:{gcs_port}", "--state-dir", str(tmp_path)], stdout=subprocess.DEVNULL)
    try:
        deadline, found = time.monotonic() + 20, {}
        while time.monotonic() < deadline and not (len(found.get("sitl", [])) >= 1 and len(found.get("autopilot", [])) >= 2):
            found = {"sitl": udp_addresses_of(sitl.pid), "autopilot": udp_addresses_of(pilot.pid)}
            time.sleep(0.2)
    finally:
        pilot.terminate()
        sitl.terminate()
        pilot.wait(10)
        sitl.wait(10)
    assert len(found["sitl"]) >= 1 and len(found["autopilot"]) >= 2, found  # the sim link, and the ground link
    assert set(found["sitl"]) | set(found["autopilot"]) == {"127.0.0.1"}, found
