"""A flight log as a PX4 ULog file, with PX4's topic and field names and units, for PX4's tools.

PX4 Flight Review, PlotJuggler and pyulog read what PX4's logger writes: uORB topics in NED
and FRD, metres, radians, microsecond timestamps. Every control tick (/tick) becomes one
sample of each full-rate topic (vehicle_local_position, vehicle_global_position,
vehicle_attitude, vehicle_angular_velocity, vehicle_local_position_setpoint, sensor_combined,
vehicle_air_data, vehicle_magnetometer, actuator_outputs); vehicle_status,
vehicle_land_detected and our own vectorpilot_controller (which controller flies and why) are
written at every change and once a second between; battery_status at each logged
BATTERY_STATUS. When the autopilot flew on its sensor estimate, the simulator's truth goes to
PX4's *_groundtruth topics. Parameters: those the log recorded at the start (or, in an older
log, the first PARAM_VALUE the autopilot sent of each), then the changes the PARAM_VALUEs show; the log's events become logged messages at their severity; the
log's metadata becomes info messages (vectorpilot_log_vehicle, ...).

actuator_outputs carries the commanded thrust per rotor in newtons (instance 0, rotors in the
vehicle's order: front, left, back, right) and, on the tilt-rotor, the commanded tilt rate per
servo in rad/s (instance 1): the natural output units PX4's message asks for.
"""

from __future__ import annotations

import dataclasses
import gc
import json
import math
from importlib import metadata as package_metadata
from pathlib import Path

import numpy as np

from vectorpilot.environment import pressure_altitude_m
from vectorpilot.flight_log import PARAMETERS_KEY, FlightRecord
from vectorpilot.frames import GeodeticOrigin, enu_to_ned, euler_ned_frd, flu_to_frd, quat_enu_flu_to_ned_frd
from vectorpilot.modes import FlightMode
from vectorpilot.rotations import euler_to_quat
from replay.ulog_format import (Topic, add_logged_message, file_header, info_message, interleave, logging_message, merge,
                                parameter_message)

TOPICS = {"/tick", "/mission", "/mavlink/out", "/events"}   # what the ULog is made from
CONTROLLERS = ("idle", "pid", "policy")   # vectorpilot_controller.controller: the index
REASON_CHARS = 128
# PX4's vehicle_status.nav_state for each of our modes (PX4's NAVIGATION_STATE_*)
NAV_STATE = {FlightMode.POSCTL: 2, FlightMode.MISSION: 3, FlightMode.HOLD: 4, FlightMode.RTL: 5,
             FlightMode.TAKEOFF: 17, FlightMode.LAND: 18}
ARMING_STATE_DISARMED, ARMING_STATE_ARMED = 1, 2
VEHICLE_TYPE_ROTARY_WING = 1
MAV_TYPE_QUADROTOR = 2
OUTPUTS = 16   # actuator_outputs.output[16]

_T = ("uint64_t", "timestamp")
_TS = ("uint64_t", "timestamp_sample")
LOCAL_POSITION = Topic("vehicle_local_position", (
    _T, _TS, ("bool", "xy_valid"), ("bool", "z_valid"), ("bool", "v_xy_valid"), ("bool", "v_z_valid"),
    ("float", "x"), ("float", "y"), ("float", "z"), ("float", "vx"), ("float", "vy"), ("float", "vz"),
    ("float", "heading"), ("bool", "xy_global"), ("bool", "z_global"), ("uint64_t", "ref_timestamp"),
    ("double", "ref_lat"), ("double", "ref_lon"), ("float", "ref_alt")))
GLOBAL_POSITION = Topic("vehicle_global_position", (
    _T, _TS, ("double", "lat"), ("double", "lon"), ("float", "alt"), ("bool", "lat_lon_valid"), ("bool", "alt_valid")))
ATTITUDE = Topic("vehicle_attitude", (_T, _TS, ("float[4]", "q"), ("float[4]", "delta_q_reset"),
                                      ("uint8_t", "quat_reset_counter")))
ANGULAR_VELOCITY = Topic("vehicle_angular_velocity", (_T, _TS, ("float[3]", "xyz")))
SETPOINT = Topic("vehicle_local_position_setpoint", (
    _T, ("float", "x"), ("float", "y"), ("float", "z"), ("float", "yaw"), ("float", "yawspeed"), ("float", "vx"),
    ("float", "vy"), ("float", "vz"), ("float[3]", "acceleration"), ("float[3]", "jerk"), ("float[3]", "thrust")))
SENSOR_COMBINED = Topic("sensor_combined", (_T, ("float[3]", "gyro_rad"), ("float[3]", "accelerometer_m_s2")))
AIR_DATA = Topic("vehicle_air_data", (_T, _TS, ("float", "baro_alt_meter"), ("float", "baro_pressure_pa")))
MAGNETOMETER = Topic("vehicle_magnetometer", (_T, _TS, ("float[3]", "magnetometer_ga")))
ACTUATOR_OUTPUTS = Topic("actuator_outputs", (_T, ("uint32_t", "noutputs"), (f"float[{OUTPUTS}]", "output")))
STATUS = Topic("vehicle_status", (
    _T, ("uint64_t", "armed_time"), ("uint64_t", "takeoff_time"), ("uint8_t", "arming_state"),
    ("uint64_t", "nav_state_timestamp"), ("uint8_t", "nav_state"), ("uint8_t", "vehicle_type"), ("bool", "is_vtol"),
    ("uint8_t", "system_type")))
LAND_DETECTED = Topic("vehicle_land_detected", (_T, ("bool", "landed")))
CONTROLLER = Topic("vectorpilot_controller", (_T, ("uint8_t", "controller"), (f"char[{REASON_CHARS}]", "reason")))
BATTERY = Topic("battery_status", (
    _T, ("bool", "connected"), ("float", "voltage_v"), ("float", "current_a"), ("float", "discharged_mah"),
    ("float", "remaining"), ("float", "temperature"), ("uint8_t", "cell_count"), ("uint8_t", "id"),
    ("float[14]", "voltage_cell_v"), ("uint8_t", "warning")))


def _groundtruth(topic: Topic) -> Topic:
    return dataclasses.replace(topic, name=topic.name + "_groundtruth")


@dataclasses.dataclass
class ULogResult:
    """What was written: the file, its size, samples per topic, and what the log could not give."""

    path: Path
    bytes: int
    samples: dict[str, int]
    parameters: int
    messages: int
    notes: list[str]


class ULogError(ValueError):
    """A flight log that cannot become a ULog; the message says why in one line."""


def write_ulog(record: FlightRecord, path: str | Path) -> ULogResult:
    """Write `record` (read with at least `TOPICS`) as a ULog file at `path`."""
    collecting = gc.isenabled()
    gc.disable()  # the record's millions of dicts would be rescanned by every collection the arrays trigger
    try:
        return _write(record, Path(path))
    finally:
        if collecting:
            gc.enable()


def _write(record: FlightRecord, path: Path) -> ULogResult:
    ticks = record.topic("/tick")
    if not ticks:
        raise ULogError(f"{record.path}: no /tick messages, nothing to write as a ULog")
    notes: list[str] = []
    missions = record.topic("/mission")
    if missions:
        origin = GeodeticOrigin(**missions[0]["home"])
    else:
        origin = GeodeticOrigin()
        notes.append("the log has no /mission (the local frame's origin): vehicle_global_position uses PX4's default home")
    outgoing = [(time_ns // 1000, m) for topic, time_ns, m in record.messages if topic == "/mavlink/out"]
    samples = _Tick(ticks)
    dense = _full_rate_topics(samples, origin)
    sparse = _status_topics(samples, _system_type(outgoing)) + _battery(outgoing)
    start_us = int(samples.time_us[0])
    initial, changes = _parameters(record, outgoing, start_us, notes)
    events = [(time_ns // 1000, m) for topic, time_ns, m in record.messages if topic == "/events"]

    topics = [(topic, instance) for topic, instance, _rows in dense + sparse]
    ids = {key: i for i, key in enumerate(dict.fromkeys(topics))}
    definitions = [file_header(start_us)]
    definitions += [topic.format_message() for topic in dict.fromkeys(topic for topic, _ in topics)]
    definitions += [info_message(key, value) for key, value in _info(record).items()]
    definitions += [parameter_message(name, value) for name, value in initial.items()]
    definitions += [add_logged_message(msg_id, instance, topic) for (topic, instance), msg_id in ids.items()]

    for topic, instance, rows in dense + sparse:
        rows["_msg_id"] = ids[(topic, instance)]
    late = [(int(row["timestamp"]), 0, row.tobytes()) for _topic, _instance, rows in sparse for row in rows]
    late += [(t, 1, parameter_message(name, value)) for t, name, value in changes]
    late += [(t, 2, logging_message(int(m.get("severity", 6)), t, m.get("message", ""))) for t, m in events]
    with open(path, "wb") as handle:
        handle.write(b"".join(definitions))
        merge(handle, samples.time_us, interleave([rows for _, _, rows in dense]), late)
    counts: dict[str, int] = {}
    for topic, instance, rows in dense + sparse:
        name = topic.name if instance == 0 else f"{topic.name}[{instance}]"
        counts[name] = len(rows)
    if not any(topic is BATTERY for topic, _, _ in sparse):
        notes.append("no BATTERY_STATUS on /mavlink/out: the ULog has no battery_status")
    return ULogResult(path, path.stat().st_size, counts, len(initial), len(events), notes)


class _Tick:
    """The /tick records as arrays in the internal frames (world ENU, body FLU)."""

    def __init__(self, ticks: list[dict]):
        n = len(ticks)
        self.time_us = np.fromiter((t["time_usec"] for t in ticks), np.int64, n)
        state = [t["state"] for t in ticks]
        self.flew_on_estimate = any(t["estimate"] != "state" for t in ticks)
        estimate = [s if t["estimate"] == "state" else t["estimate"] for t, s in zip(ticks, state)]
        widths = {"position_m": 3, "velocity_mps": 3, "quaternion_wxyz": 4, "angular_velocity_rads": 3}
        self.state = {key: _vectors([s[key] for s in state], width) for key, width in widths.items()}
        self.estimate = {key: _vectors([e[key] for e in estimate], width) for key, width in widths.items()}
        sensors = [t["sensors"] for t in ticks]
        self.sensors = {key: _vectors([s[key] for s in sensors], 3)
                        for key in ("specific_force_mps2", "angular_rate_rads", "magnetic_field_gauss")}
        self.sensors["pressure_hpa"] = np.fromiter((s["pressure_hpa"] for s in sensors), np.float64, n)
        nan = (math.nan, math.nan, math.nan)
        self.setpoint = _vectors([t["setpoint"]["position_m"] if t["setpoint"] else nan for t in ticks], 3)
        self.setpoint_yaw = np.array([t["setpoint"]["yaw_rad"] if t["setpoint"] else math.nan for t in ticks])
        self.thrust = _padded([t["command"]["thrust_n"] for t in ticks])
        self.tilt_rate = _padded([t["command"]["tilt_rate_rads"] for t in ticks])
        self.controller = [t["controller"] for t in ticks]
        self.reason = [t["reason"] for t in ticks]
        self.armed = [t["armed"] for t in ticks]
        self.mode = [t["mode"] for t in ticks]
        self.landed = [t["landed"] for t in ticks]


def _vectors(rows: list[list], width: int) -> np.ndarray:
    """Equal-length lists -> an (n, width) array (a null, NaN in the log, becomes NaN)."""
    values = np.array(rows, dtype=np.float64)
    if values.shape != (len(rows), width):
        raise ULogError(f"expected {width} values per tick, got an array of shape {values.shape}")
    return values


def _padded(rows: list[list]) -> tuple[np.ndarray, np.ndarray]:
    """Per-tick lists of outputs -> (count per tick, values padded with 0 to actuator_outputs' 16)."""
    counts = np.fromiter((len(r) for r in rows), np.uint32, len(rows))
    if counts.max(initial=0) > OUTPUTS:
        raise ULogError(f"{int(counts.max())} actuator outputs in a tick: actuator_outputs holds {OUTPUTS}")
    values = np.zeros((len(rows), OUTPUTS))
    for width in np.unique(counts):
        if width:
            chosen = np.flatnonzero(counts == width)
            values[chosen, :width] = _vectors([rows[i] for i in chosen], int(width))
    return counts, values


def _full_rate_topics(s: _Tick, origin: GeodeticOrigin) -> list[tuple[Topic, int, np.ndarray]]:
    """One sample per tick of each estimated quantity, command and sensor, in NED/FRD."""
    n, t = len(s.time_us), s.time_us
    out = []
    sources = [(LOCAL_POSITION, GLOBAL_POSITION, ATTITUDE, ANGULAR_VELOCITY, s.estimate)]
    if s.flew_on_estimate:
        sources.append(tuple(_groundtruth(topic) for topic in (LOCAL_POSITION, GLOBAL_POSITION, ATTITUDE,
                                                                ANGULAR_VELOCITY)) + (s.state,))
    for local_topic, global_topic, attitude_topic, rate_topic, source in sources:
        local = local_topic.rows(0, n)
        position, velocity = enu_to_ned(source["position_m"]), enu_to_ned(source["velocity_mps"])
        local["timestamp"] = local["timestamp_sample"] = t
        for flag in ("xy_valid", "z_valid", "v_xy_valid", "v_z_valid", "xy_global", "z_global"):
            local[flag] = 1
        local["x"], local["y"], local["z"] = position.T
        local["vx"], local["vy"], local["vz"] = velocity.T
        local["heading"] = euler_ned_frd(source["quaternion_wxyz"])[:, 2]
        local["ref_timestamp"] = t[0]
        local["ref_lat"], local["ref_lon"], local["ref_alt"] = origin.latitude_deg, origin.longitude_deg, origin.altitude_m
        geodetic = np.array([origin.to_geodetic(p) for p in source["position_m"]])
        global_ = global_topic.rows(0, n)
        global_["timestamp"] = global_["timestamp_sample"] = t
        global_["lat"], global_["lon"], global_["alt"] = geodetic.T
        global_["lat_lon_valid"] = global_["alt_valid"] = 1
        attitude = attitude_topic.rows(0, n)
        attitude["timestamp"] = attitude["timestamp_sample"] = t
        attitude["q"] = quat_enu_flu_to_ned_frd(source["quaternion_wxyz"])
        rates = rate_topic.rows(0, n)
        rates["timestamp"] = rates["timestamp_sample"] = t
        rates["xyz"] = flu_to_frd(source["angular_velocity_rads"])
        out += [(local_topic, 0, local), (global_topic, 0, global_), (attitude_topic, 0, attitude), (rate_topic, 0, rates)]

    setpoint = SETPOINT.rows(0, n)
    setpoint["timestamp"] = t
    setpoint["x"], setpoint["y"], setpoint["z"] = enu_to_ned(s.setpoint).T
    yaw_quat = euler_to_quat(np.stack([np.zeros(n), np.zeros(n), s.setpoint_yaw], axis=-1))
    setpoint["yaw"] = np.where(np.isnan(s.setpoint_yaw), np.nan, euler_ned_frd(np.nan_to_num(yaw_quat))[:, 2])
    for field in ("yawspeed", "vx", "vy", "vz", "acceleration", "jerk", "thrust"):  # NaN: not controlled (PX4's rule)
        setpoint[field] = np.nan
    sensors = SENSOR_COMBINED.rows(0, n)
    sensors["timestamp"] = t
    sensors["gyro_rad"] = flu_to_frd(s.sensors["angular_rate_rads"])
    sensors["accelerometer_m_s2"] = flu_to_frd(s.sensors["specific_force_mps2"])
    air = AIR_DATA.rows(0, n)
    air["timestamp"] = air["timestamp_sample"] = t
    air["baro_pressure_pa"] = s.sensors["pressure_hpa"] * 100.0
    air["baro_alt_meter"] = pressure_altitude_m(s.sensors["pressure_hpa"])
    magnetometer = MAGNETOMETER.rows(0, n)
    magnetometer["timestamp"] = magnetometer["timestamp_sample"] = t
    magnetometer["magnetometer_ga"] = flu_to_frd(s.sensors["magnetic_field_gauss"])
    out += [(SETPOINT, 0, setpoint), (SENSOR_COMBINED, 0, sensors), (AIR_DATA, 0, air), (MAGNETOMETER, 0, magnetometer)]
    for instance, (counts, values) in enumerate((s.thrust, s.tilt_rate)):
        if counts.any():
            outputs = ACTUATOR_OUTPUTS.rows(0, n)
            outputs["timestamp"], outputs["noutputs"], outputs["output"] = t, counts, values
            out.append((ACTUATOR_OUTPUTS, instance, outputs))
    return out


def _status_topics(s: _Tick, system_type: int) -> list[tuple[Topic, int, np.ndarray]]:
    """vehicle_status, vehicle_land_detected and vectorpilot_controller: at every change of what
    each holds, and once a second between changes."""
    t = s.time_us.tolist()
    armed_time = takeoff_time = mode_time = 0
    status, previous = [], None
    for i, (now, armed, mode, landed) in enumerate(zip(t, s.armed, s.mode, s.landed)):
        if previous is None or armed != previous[0]:
            armed_time, takeoff_time = (now if armed else 0), 0
        if armed and not landed and not takeoff_time:
            takeoff_time = now
        if previous is None or mode != previous[1]:
            mode_time = now
        status.append((armed_time, takeoff_time, mode_time))
        previous = (armed, mode)
    try:
        nav = [NAV_STATE[FlightMode[mode]] for mode in s.mode]
        controller = [CONTROLLERS.index(c) for c in s.controller]
    except (KeyError, ValueError) as exc:
        raise ULogError(f"a tick names a mode or controller this version does not know: {exc}") from None

    pick = _changes_and_seconds(t, list(zip(s.armed, s.mode)))
    rows = STATUS.rows(0, len(pick))
    rows["timestamp"] = [t[i] for i in pick]
    rows["armed_time"], rows["takeoff_time"], rows["nav_state_timestamp"] = np.array([status[i] for i in pick]).T
    rows["arming_state"] = [ARMING_STATE_ARMED if s.armed[i] else ARMING_STATE_DISARMED for i in pick]
    rows["nav_state"] = [nav[i] for i in pick]
    rows["vehicle_type"], rows["is_vtol"], rows["system_type"] = VEHICLE_TYPE_ROTARY_WING, 0, system_type

    pick_land = _changes_and_seconds(t, s.landed)
    land = LAND_DETECTED.rows(0, len(pick_land))
    land["timestamp"] = [t[i] for i in pick_land]
    land["landed"] = [s.landed[i] for i in pick_land]

    pick_controller = _changes_and_seconds(t, list(zip(s.controller, s.reason)))
    chosen = CONTROLLER.rows(0, len(pick_controller))
    chosen["timestamp"] = [t[i] for i in pick_controller]
    chosen["controller"] = [controller[i] for i in pick_controller]
    chosen["reason"] = [_fixed_text(s.reason[i], REASON_CHARS) for i in pick_controller]
    return [(STATUS, 0, rows), (LAND_DETECTED, 0, land), (CONTROLLER, 0, chosen)]


def _changes_and_seconds(times_us: list[int], values: list) -> list[int]:
    """Indices of the first tick, of each tick whose value differs from the one before, and of
    the first tick of each new second."""
    picked, last_value, last_second = [], object(), None
    for i, (now, value) in enumerate(zip(times_us, values)):
        second = now // 1_000_000
        if value != last_value or second != last_second:
            picked.append(i)
        last_value, last_second = value, second
    return picked


def _fixed_text(text: str, size: int) -> bytes:
    """A string for a char[size] field; a longer one ends in "..." (the full text is in the logged messages)."""
    data = text.encode()
    if len(data) <= size:
        return data
    return data[:size - 3].decode(errors="ignore").encode() + b"..."


def _battery(outgoing: list[tuple[int, dict]]) -> list[tuple[Topic, int, np.ndarray]]:
    """battery_status from each BATTERY_STATUS sent (MAVLink's mV, cA, % and mAh in PX4's V, A, 0-1 and mAh)."""
    sent = [(t, m["fields"]) for t, m in outgoing if m["type"] == "BATTERY_STATUS"]
    if not sent:
        return []
    rows = BATTERY.rows(0, len(sent))
    for row, (t, f) in zip(rows, sent):
        cells = [v / 1000.0 for v in f["voltages"] if v != 65535]
        row["timestamp"], row["connected"], row["id"] = t, 1, f["id"]
        row["voltage_v"] = sum(cells)
        row["cell_count"] = len(cells)
        row["voltage_cell_v"][:len(cells)] = cells[:14]
        row["current_a"] = -1.0 if f["current_battery"] == -1 else f["current_battery"] / 100.0
        row["discharged_mah"] = float(f["current_consumed"])            # -1: unknown, as in PX4
        row["remaining"] = -1.0 if f["battery_remaining"] == -1 else f["battery_remaining"] / 100.0
        row["temperature"] = math.nan if f["temperature"] == 32767 else f["temperature"] / 100.0
        row["warning"] = max(0, int(f.get("charge_state", 0)) - 1)      # MAV_BATTERY_CHARGE_STATE -> PX4's warning
    return [(BATTERY, 0, rows)]


def _system_type(outgoing: list[tuple[int, dict]]) -> int:
    """MAV_TYPE from the autopilot's HEARTBEAT (both vehicles fly four rotors: a quadrotor otherwise)."""
    for _t, m in outgoing:
        if m["type"] == "HEARTBEAT":
            return int(m["fields"]["type"])
    return MAV_TYPE_QUADROTOR


def _parameters(record: FlightRecord, outgoing: list[tuple[int, dict]], start_us: int, notes: list[str]):
    """Initial parameter values (those the log recorded at the start, else the first PARAM_VALUE of
    each) and later changes (time, name, value)."""
    initial: dict[str, float] = {}
    if PARAMETERS_KEY in record.metadata:
        initial = {name: float(value) for name, value in json.loads(record.metadata[PARAMETERS_KEY]).items()}
    changes: list[tuple[int, str, float]] = []
    current: dict[str, float] = dict(initial)
    for t, m in outgoing:
        if m["type"] != "PARAM_VALUE":
            continue
        name, value = m["fields"]["param_id"], float(m["fields"]["param_value"])
        if name not in current:
            initial[name] = value
        elif current[name] != value:
            changes.append((max(t, start_us), name, value))
        current[name] = value
    if not initial:
        notes.append("no PARAM_VALUE on /mavlink/out (no ground tool asked for the parameters): the ULog has none")
    return initial, changes


def _info(record: FlightRecord) -> dict[str, str]:
    """PX4's info keys where we have their content, and the log's metadata as vectorpilot_log_<key>."""
    try:
        version = package_metadata.version("vectorpilot")
    except package_metadata.PackageNotFoundError:
        version = "unknown"
    info = {"sys_name": "VectorPilot", "ver_hw": "VECTORPILOT_SITL",
                                  "ver_sw": f"vectorpilot {version} (ULog written by `vectorpilot replay --ulog`)"}
    for key, value in sorted(record.metadata.items()):
        if key != PARAMETERS_KEY:   # those are the ULog's parameters
            info[f"vectorpilot_log_{key}"] = value
    return info
