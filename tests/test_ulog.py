"""A real flight written as a PX4 ULog by `vectorpilot replay --ulog`, read back with pyulog and
checked against the MCAP log it came from; and the file's layout checked byte by byte."""

import math
import struct
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from pyulog import ULog

from autopilot.flight_core import FlightCore
from autopilot.parameters import flight_parameters
from vectorpilot.flight_log import load_log
from vectorpilot.frames import GeodeticOrigin, enu_to_ned, flu_to_frd, quat_enu_flu_to_ned_frd
from vectorpilot.vehicle import load_vehicle

MISSIONS = Path(__file__).resolve().parent.parent / "missions"
CHANGED = ("BAT_LOW_THR", 0.21)


def fly_with_a_ground_station(folder: Path) -> Path:
    """The hover mission, with a ground station that reads every parameter before take-off and
    changes one in the air, as QGroundControl or MAVProxy would: PARAM_VALUEs in the log."""
    from vectorpilot.ground_station import GroundStation
    from vectorpilot.missionfile import load_mission
    from vectorpilot_cli.harness import launch

    from autopilot.control.policy import paper_policy

    # the paper task's policy, which leaves lift-off and touchdown to the PID: the log has both controllers
    processes = launch(folder, "quadcopter", policy=str(paper_policy("quadcopter")))
    try:
        link = GroundStation(f"udpin:127.0.0.1:{processes.gcs_port}")
        link.wait_armable()
        link.mav.param_request_list_send(*link.target)
        names, count = set(), None
        while count is None or len(names) < count:
            msg = link.recv(["PARAM_VALUE"], 5.0)
            assert msg is not None, f"parameter list stopped after {len(names)} of {count}"
            names.add(msg.param_id)
            count = msg.param_count
        link.upload(load_mission(MISSIONS / "hover.plan").items)
        link.arm()
        link.start_mission()
        deadline, changed, armed = time.monotonic() + 60, False, True
        while armed and time.monotonic() < deadline:
            msg = link.recv(["MISSION_ITEM_REACHED", "HEARTBEAT"], 0.5)
            if msg is not None and msg.get_type() == "MISSION_ITEM_REACHED" and not changed:
                link.set_parameter(*CHANGED)
                changed = True
            if msg is not None and msg.get_type() == "HEARTBEAT":
                armed = bool(msg.base_mode & 128)
        assert changed and not armed, "the hover did not end landed and disarmed within 60 s"
    finally:
        processes.stop()
    return processes.log_path


def replay(*args):
    return subprocess.run([sys.executable, "-m", "vectorpilot", "replay", *map(str, args)], capture_output=True,
                          text=True, timeout=120)


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    root = tmp_path_factory.mktemp("ulog")
    log = fly_with_a_ground_station(root / "hover")
    result = replay(log, "--ulog", root / "hover.ulg")
    assert result.returncode == 0, result.stdout + result.stderr
    return {"mcap": load_log(log), "path": root / "hover.ulg", "ulog": ULog(str(root / "hover.ulg")),
            "stdout": result.stdout}


def dataset(ulog: ULog, name: str, instance: int = 0) -> dict:
    return ulog.get_dataset(name, instance).data


def ticks_of(record) -> dict:
    ticks = record.topic("/tick")
    return {"t": np.array([t["time_usec"] for t in ticks]), "ticks": ticks}


def test_the_ulog_opens_in_pyulog_with_the_flight_positions_attitude_and_times(flight):
    ulog, mcap = flight["ulog"], flight["mcap"]
    assert not ulog.file_corruption
    ticks = ticks_of(mcap)
    local, attitude = dataset(ulog, "vehicle_local_position"), dataset(ulog, "vehicle_attitude")
    assert np.array_equal(local["timestamp"], ticks["t"]) and np.array_equal(attitude["timestamp"], ticks["t"])
    assert ulog.start_timestamp == ticks["t"][0] and ulog.last_timestamp >= ticks["t"][-1]
    enu = np.array([t["state"]["position_m"] for t in ticks["ticks"]])
    ned = np.stack([local["x"], local["y"], local["z"]], axis=-1)
    assert np.allclose(ned, enu_to_ned(enu), atol=1e-5)
    assert np.allclose(ned[:, 0], enu[:, 1], atol=1e-5) and np.allclose(ned[:, 2], -enu[:, 2], atol=1e-5)
    assert ned[:, 2].min() < -1.5  # the hover went up: negative down
    velocity = np.array([t["state"]["velocity_mps"] for t in ticks["ticks"]])
    assert np.allclose(np.stack([local["vx"], local["vy"], local["vz"]], axis=-1), enu_to_ned(velocity), atol=1e-5)
    q = np.stack([attitude[f"q[{i}]"] for i in range(4)], axis=-1)
    expected = quat_enu_flu_to_ned_frd(np.array([t["state"]["quaternion_wxyz"] for t in ticks["ticks"]]))
    assert np.allclose(q, expected, atol=1e-6)
    rates = dataset(ulog, "vehicle_angular_velocity")
    omega = flu_to_frd(np.array([t["state"]["angular_velocity_rads"] for t in ticks["ticks"]]))
    assert np.allclose(np.stack([rates[f"xyz[{i}]"] for i in range(3)], axis=-1), omega, atol=1e-6)
    origin = GeodeticOrigin(**mcap.topic("/mission")[0]["home"])
    middle = len(enu) // 2
    lat, lon, alt = origin.to_geodetic(enu[middle])
    position = dataset(ulog, "vehicle_global_position")
    assert position["lat"][middle] == pytest.approx(lat, abs=1e-9) and position["lon"][middle] == pytest.approx(lon, abs=1e-9)
    assert position["alt"][middle] == pytest.approx(alt, abs=1e-3)


def test_setpoints_and_actuator_outputs_are_the_commanded_ones(flight):
    ulog, ticks = flight["ulog"], ticks_of(flight["mcap"])["ticks"]
    setpoint = dataset(ulog, "vehicle_local_position_setpoint")
    flying = [i for i, t in enumerate(ticks) if t["setpoint"] is not None]
    assert len(flying) > 500
    for i in flying[:: 50]:
        north, east, down = enu_to_ned(np.array(ticks[i]["setpoint"]["position_m"]))
        assert (setpoint["x"][i], setpoint["y"][i], setpoint["z"][i]) == pytest.approx((north, east, down), abs=1e-5)
        assert setpoint["yaw"][i] == pytest.approx(math.remainder(math.pi / 2 - ticks[i]["setpoint"]["yaw_rad"], 2 * math.pi),
                                                   abs=1e-5)
        assert math.isnan(setpoint["vx"][i])  # not controlled: NaN, PX4's rule
    outputs = dataset(ulog, "actuator_outputs")
    assert set(outputs["noutputs"]) == {4}
    thrust = np.array([t["command"]["thrust_n"] for t in ticks], dtype=float)
    assert np.allclose(np.stack([outputs[f"output[{i}]"] for i in range(4)], axis=-1), thrust, atol=1e-5, equal_nan=True)
    assert thrust.max() > 2.0 and not outputs["output[4]"].any()


def test_the_controller_topic_holds_each_switch_and_its_reason(flight):
    ulog, ticks = flight["ulog"], ticks_of(flight["mcap"])["ticks"]
    chosen = dataset(ulog, "vectorpilot_controller")
    reasons = np.stack([chosen[f"reason[{i}]"] for i in range(128)], axis=-1).astype(np.uint8)
    written = {int(t): (("idle", "pid", "policy")[c], bytes(r).rstrip(b"\0").decode())
               for t, c, r in zip(chosen["timestamp"], chosen["controller"], reasons)}
    switches = [t for i, t in enumerate(ticks) if i == 0 or (t["controller"], t["reason"]) !=
                (ticks[i - 1]["controller"], ticks[i - 1]["reason"])]
    assert {"idle", "pid", "policy"} <= {t["controller"] for t in switches}
    for tick in switches:
        assert written[tick["time_usec"]] == (tick["controller"], tick["reason"])
    assert any("no ground in training" in reason for _, reason in written.values())
    status = dataset(ulog, "vehicle_status")
    armed_at = {int(t): s for t, s in zip(status["timestamp"], status["arming_state"])}
    first_armed = next(t["time_usec"] for t in ticks if t["armed"])
    assert armed_at[first_armed] == 2 and status["arming_state"][0] == 1
    assert 3 in set(status["nav_state"])  # AUTO_MISSION
    assert status["armed_time"][list(status["timestamp"]).index(first_armed)] == first_armed


def test_battery_status_is_the_logged_battery_in_px4_units(flight):
    sent = [(time_ns // 1000, m["fields"]) for topic, time_ns, m in flight["mcap"].messages
            if topic == "/mavlink/out" and m["type"] == "BATTERY_STATUS"]
    battery = dataset(flight["ulog"], "battery_status")
    assert len(sent) > 5 and list(battery["timestamp"]) == [t for t, _ in sent]
    for i, (_, fields) in enumerate(sent):
        cells = [v for v in fields["voltages"] if v != 65535]
        assert battery["voltage_v"][i] == pytest.approx(sum(cells) / 1000, abs=1e-4)
        assert battery["current_a"][i] == pytest.approx(fields["current_battery"] / 100, abs=1e-4)
        assert battery["remaining"][i] == pytest.approx(fields["battery_remaining"] / 100, abs=1e-6)
        assert battery["cell_count"][i] == len(cells)
    assert battery["current_a"].max() > 1.0  # it flew: current drawn


def test_parameters_are_the_values_sent_and_the_change_in_flight(flight):
    ulog, mcap = flight["ulog"], flight["mcap"]
    values = [(time_ns // 1000, m["fields"]) for topic, time_ns, m in mcap.messages
              if topic == "/mavlink/out" and m["type"] == "PARAM_VALUE"]
    first = {}
    for _, fields in values:
        first.setdefault(fields["param_id"], fields["param_value"])
    assert len(first) == values[0][1]["param_count"] > 20
    assert ulog.initial_parameters.keys() == first.keys()
    for name, value in first.items():
        assert ulog.initial_parameters[name] == pytest.approx(value, rel=1e-6)
    name, value = CHANGED
    assert ulog.initial_parameters[name] != pytest.approx(value)
    changes = [(t, n, v) for t, n, v in ulog.changed_parameters if n == name]
    acknowledged = next(t for t, f in values if f["param_id"] == name and f["param_value"] == pytest.approx(value))
    assert len(changes) == 1 and changes[0][2] == pytest.approx(value)
    assert abs(changes[0][0] - acknowledged) <= 10_000  # stamped at the tick the change was acknowledged
    assert "parameters" in flight["stdout"] and "0 parameters" not in flight["stdout"]


def test_events_are_logged_messages_and_the_metadata_info(flight):
    ulog, mcap = flight["ulog"], flight["mcap"]
    events = [(time_ns // 1000, m) for topic, time_ns, m in mcap.messages if topic == "/events"]
    logged = [(m.timestamp, m.log_level - ord("0"), m.message) for m in ulog.logged_messages]
    assert logged == [(t, e["severity"], e["message"]) for t, e in events]
    assert any("PID flies" in text and level == 4 for _, level, text in logged)
    assert ulog.msg_info_dict["sys_name"] == "VectorPilot"
    assert ulog.msg_info_dict["vectorpilot_log_vehicle"] == "quadcopter"
    assert ulog.msg_info_dict["vectorpilot_log_sitl_seed"] == mcap.metadata["sitl_seed"]


def test_the_file_follows_the_ulog_layout_message_by_message(flight):
    """What Flight Review's and PlotJuggler's parsers rely on: magic and version, flag bits first
    with nothing a reader must understand, definitions before subscriptions, every data message
    of a subscribed id and its format's exact size, timestamp first and never going back."""
    data = flight["path"].read_bytes()
    assert data[:8] == b"ULog\x01\x12\x35\x01"
    offset, kinds, formats, sizes, subscribed, last = 16, [], {}, {}, {}, {}
    scalar = {"int8_t": 1, "uint8_t": 1, "bool": 1, "char": 1, "int16_t": 2, "uint16_t": 2, "int32_t": 4,
              "uint32_t": 4, "float": 4, "int64_t": 8, "uint64_t": 8, "double": 8}
    while offset < len(data):
        size, kind = struct.unpack_from("<HB", data, offset)
        payload = data[offset + 3:offset + 3 + size]
        assert len(payload) == size, f"message cut at {offset}"
        kind = chr(kind)
        kinds.append(kind)
        if kind == "B":
            assert offset == 16 and size == 40 and payload[8:16] == bytes(8)
        elif kind == "F":
            name, fields = payload.decode().split(":")
            fields = [f.split(" ") for f in fields.split(";") if f]
            assert fields[0] == ["uint64_t", "timestamp"]
            formats[name] = sum(scalar[t.split("[")[0]] * (int(t.split("[")[1][:-1]) if "[" in t else 1) for t, _ in fields)
        elif kind == "A":
            multi_id, msg_id = struct.unpack_from("<BH", payload)
            subscribed[msg_id] = payload[3:].decode()
            sizes[msg_id] = formats[subscribed[msg_id]]
        elif kind == "D":
            (msg_id,) = struct.unpack_from("<H", payload)
            assert msg_id in subscribed and size - 2 == sizes[msg_id]
            (stamp,) = struct.unpack_from("<Q", payload, 2)
            assert stamp >= last.get(msg_id, 0)
            last[msg_id] = stamp
        offset += 3 + size
    assert kinds[0] == "B"
    data_section = kinds.index("A")  # definitions end at the first subscription
    assert "L" not in kinds[:data_section] and "D" not in kinds[:data_section]
    assert "F" not in kinds[data_section:] and "I" not in kinds[data_section:]
    assert set(kinds) <= set("BFIPADL") and {"vehicle_local_position", "vehicle_global_position", "vehicle_attitude",
                                             "vehicle_status", "actuator_outputs", "battery_status",
                                             "vehicle_local_position_setpoint", "vectorpilot_controller"} <= set(subscribed.values())


def test_a_sensor_estimate_flight_carries_groundtruth_the_tilt_servos_and_the_starting_parameters(tmp_path):
    result = subprocess.run([sys.executable, "-m", "vectorpilot", "fly", str(MISSIONS / "hover.plan"), "--vehicle",
                             "tiltrotor", "--autopilot-arg=--estimator=sensors", "--out", str(tmp_path)],
                            capture_output=True, text=True, timeout=240)
    assert result.returncode == 0, result.stdout + result.stderr
    written = replay(tmp_path / "flight.mcap", "--ulog", tmp_path / "tilt.ulg")
    assert written.returncode == 0, written.stderr
    ulog, ticks = ULog(str(tmp_path / "tilt.ulg")), load_log(tmp_path / "flight.mcap").topic("/tick")
    # no ground tool asked for the parameters in this flight: the ULog has those the log recorded at the start
    assert "no PARAM_VALUE" not in written.stdout
    declared = len(flight_parameters(FlightCore(load_vehicle("tiltrotor"), controller="pid")))
    assert len(ulog.initial_parameters) == declared and ulog.initial_parameters["MIS_TAKEOFF_ALT"] == pytest.approx(2.0)
    estimate = np.array([t["state"]["position_m"] if t["estimate"] == "state" else t["estimate"]["position_m"]
                         for t in ticks])
    truth = np.array([t["state"]["position_m"] for t in ticks])
    local, ground = dataset(ulog, "vehicle_local_position"), dataset(ulog, "vehicle_local_position_groundtruth")
    assert np.allclose(np.stack([local[k] for k in "xyz"], -1), enu_to_ned(estimate), atol=1e-5)
    assert np.allclose(np.stack([ground[k] for k in "xyz"], -1), enu_to_ned(truth), atol=1e-5)
    assert not np.allclose(estimate, truth)
    servos = dataset(ulog, "actuator_outputs", 1)
    tilt = np.array([t["command"]["tilt_rate_rads"] for t in ticks], dtype=float)
    assert set(servos["noutputs"]) == {tilt.shape[1]}
    assert np.allclose(np.stack([servos[f"output[{i}]"] for i in range(tilt.shape[1])], -1), tilt, atol=1e-5, equal_nan=True)


def test_an_unwritable_ulog_path_is_a_one_line_error(flight, tmp_path):
    result = replay(flight["mcap"].path, "--ulog", tmp_path / "missing" / "out.ulg")
    assert result.returncode == 2
    assert result.stderr.strip() == f"replay --ulog: {tmp_path / 'missing' / 'out.ulg'}: No such file or directory"
