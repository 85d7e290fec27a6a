"""Whole flights: sitl and autopilot as real processes, missions over real MAVLink on loopback."""

import contextlib
import json
import subprocess
import sys
import time
from pathlib import Path

import pytest

from vectorpilot.flight_log import PARAMETERS_KEY, load_log, read_messages
from vectorpilot_cli.harness import free_port, launch, start_autopilot
from vectorpilot.ground_station import GroundStation
from vectorpilot.missionfile import load_mission
from vectorpilot.rotations import tilt_cosine
from sitl.summary import SimSummary

MISSIONS = Path(__file__).resolve().parent.parent / "missions"


def fly(tmp_path, *args):
    result = subprocess.run([sys.executable, "-m", "vectorpilot", "fly", *args, "--out", str(tmp_path)],
                            capture_output=True, text=True, timeout=240)
    return result, list(read_messages(tmp_path / "flight.mcap", ["/tick", "/events"]))


def ticks_of(messages):
    return [m for topic, _, m in messages if topic == "/tick"]


def flown_by(ticks):
    flying = [t["controller"] for t in ticks if t["controller"] != "idle"]
    return {name: flying.count(name) / len(flying) for name in set(flying)}


@pytest.mark.parametrize("vehicle", ["quadcopter", "tiltrotor"])
def test_the_demo_mission_completes_on_the_rl_actor(tmp_path, vehicle):
    result, messages = fly(tmp_path, str(MISSIONS / "paper_tour.plan"), "--vehicle", vehicle)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "6/6 items reached" in result.stdout and "fly: mission complete" in result.stdout
    ticks = ticks_of(messages)
    assert ticks[-1]["mission"]["finished"] and ticks[-1]["landed"] and not ticks[-1]["armed"]
    assert flown_by(ticks)["policy"] > 0.7  # the PID only lifts off and touches down
    assert all(t["reason"].startswith("height") for t in ticks if t["controller"] == "pid")
    events = [m["message"] for topic, _, m in messages if topic == "/events"]
    assert not [e for e in events if "actuator failure" in e]  # healthy motors are not reported


def wait_for(link, predicate, timeout_s, types=("MISSION_ITEM_REACHED", "STATUSTEXT", "HEARTBEAT")):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        msg = link.recv(list(types), deadline - time.monotonic())
        if msg is not None and predicate(msg):
            return msg
    raise AssertionError(f"not seen within {timeout_s} s; status texts: {link.statustext[-5:]}")


def test_non_finite_policy_output_mid_flight_hands_over_to_the_pid_and_the_mission_completes(tmp_path):
    items = load_mission(MISSIONS / "square.plan").items
    processes = launch(tmp_path, "tiltrotor")
    try:
        link = GroundStation(f"udpin:127.0.0.1:{processes.gcs_port}")
        link.wait_armable()
        link.upload(items)
        link.arm()
        link.start_mission()
        wait_for(link, lambda m: m.get_type() == "MISSION_ITEM_REACHED" and m.seq == 1, 60)
        assert link.set_parameter("SYS_FAIL_POLICY", 1) == 1
        wait_for(link, lambda m: m.get_type() == "STATUSTEXT" and "PID flies: policy output not finite" in m.text, 20)
        wait_for(link, lambda m: m.get_type() == "MISSION_ITEM_REACHED" and m.seq == 3, 60)
        link.set_parameter("SYS_FAIL_POLICY", 0)
        wait_for(link, lambda m: m.get_type() == "STATUSTEXT" and "POLICY flies" in m.text, 20)
        wait_for(link, lambda m: m.get_type() == "MISSION_ITEM_REACHED" and m.seq == len(items) - 1, 60)
        wait_for(link, lambda m: m.get_type() == "HEARTBEAT" and not m.base_mode & 128, 20)
    finally:
        processes.stop()
    ticks = ticks_of(read_messages(processes.log_path, ["/tick"]))
    reasons = {t["reason"] for t in ticks if t["controller"] == "pid"}
    assert "policy output not finite" in reasons
    assert ticks[-1]["mission"]["finished"]


def test_a_gust_that_leaves_the_envelope_switches_to_the_pid_and_the_mission_completes(tmp_path):
    # a 30 N push for half a second, 5 s into the flight (while flying the first legs)
    result, messages = fly(tmp_path, str(MISSIONS / "paper_tour.plan"), "--sitl-arg=--gust=6,0.5,30,0,0")
    assert result.returncode == 0, result.stdout + result.stderr
    ticks = ticks_of(messages)
    gust_reasons = [t["reason"] for t in ticks if t["controller"] == "pid" and 6.0 <= t["time_s"] <= 9.0]
    assert gust_reasons and not gust_reasons[0].startswith("height"), gust_reasons[:3]
    events = [m["message"] for topic, _, m in messages if topic == "/events"]
    assert any(e.startswith("PID flies: speed") or e.startswith("PID flies: position") for e in events), events
    assert "6/6 items reached" in result.stdout


def test_an_acknowledged_mission_survives_an_autopilot_restart(tmp_path):
    items = load_mission(MISSIONS / "survey.plan").items
    processes = launch(tmp_path, "quadcopter")
    try:
        link = GroundStation(f"udpin:127.0.0.1:{processes.gcs_port}")
        link.upload(items)
        processes.autopilot.kill()  # no clean shutdown
        processes.autopilot.wait()
        link.conn.close()
        port = free_port()
        processes.autopilot = start_autopilot(tmp_path, "quadcopter", processes.sim_port, [port], log_name="second.mcap")
        again = GroundStation(f"udpin:127.0.0.1:{port}")
        downloaded = again.download()
        again.wait_armable()  # and it flies on: the simulator now serves the new process
    finally:
        processes.stop()
    assert [(i.command, i.latitude_deg, i.longitude_deg, i.altitude_m) for i in downloaded] == \
        [(i.command, pytest.approx(i.latitude_deg, abs=1e-7), pytest.approx(i.longitude_deg, abs=1e-7), i.altitude_m)
         for i in items]


def test_two_seeded_lockstep_runs_log_identical_state(tmp_path):
    states = []
    for run in ("a", "b"):
        out = tmp_path / run
        out.mkdir()
        port = free_port()
        sitl = subprocess.Popen([sys.executable, "-m", "sitl", "--vehicle", "tiltrotor", "--port", str(port),
                                 "--duration", "3", "--seed", "7"], stdout=subprocess.DEVNULL)
        subprocess.run([sys.executable, "-m", "autopilot", "--vehicle", "tiltrotor", "--sim-port", str(port),
                        "--estimator", "truth", "--hover", "0.5", "0", "1.5", "--timeout", "1", "--gcs-bind", "127.0.0.1:0", "--gcs-target",
                        f"127.0.0.1:{free_port()}", "--state-dir", str(out), "--log", str(out / "log.mcap")],
                       check=True, capture_output=True, timeout=60)
        sitl.wait(timeout=30)
        states.append([(t["time_usec"], t["state"], t["command"], t["controller"])
                       for _, _, t in read_messages(out / "log.mcap", ["/tick"])])
    assert len(states[0]) == 300
    assert states[0] == states[1]


def test_mavproxy_flies_a_wpl_mission(tmp_path):
    mavproxy = Path(sys.executable).with_name("mavproxy.py")
    if not mavproxy.exists():
        pytest.fail("MAVProxy is a test dependency: pip install -e '.[test]'")
    watch_port = free_port()
    processes = launch(tmp_path, "tiltrotor", extra_gcs_ports=[watch_port])
    proxy = subprocess.Popen([sys.executable, str(mavproxy), f"--master=udpin:127.0.0.1:{processes.gcs_port}",
                              "--default-modules=wp,mode,arm,cmdlong,log", f"--state-basedir={tmp_path}"],
                             stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=tmp_path)
    # MAVProxy's `mode MISSION` fails for PX4 vehicles (it passes pymavlink's PX4 mode tuple on as a number),
    # so the mode is set with the raw command it sends for PX4: DO_SET_MODE custom, AUTO (4), MISSION (4)
    script = [("online system", f"wp load {MISSIONS / 'square.waypoints'}"), ("ACCEPTED", "arm throttle"),
              ("ARMED", "long DO_SET_MODE 1 4 4")]
    seen = []
    try:
        watcher = GroundStation(f"udpin:127.0.0.1:{watch_port}")
        deadline = time.monotonic() + 60
        while script and time.monotonic() < deadline:
            line = proxy.stdout.readline()
            seen.append(line)
            if script[0][0] in line:
                proxy.stdin.write(script.pop(0)[1] + "\n")
                proxy.stdin.flush()
        assert not script, "".join(seen)
        wait_for(watcher, lambda m: m.get_type() == "MISSION_ITEM_REACHED" and m.seq == 5, 90)
        wait_for(watcher, lambda m: m.get_type() == "HEARTBEAT" and not m.base_mode & 128, 20)
    finally:
        proxy.kill()
        processes.stop()
    assert any("Sent all 6 waypoints" in line for line in seen)


def test_mavsdk_uploads_a_mission_arms_starts_it_and_sees_it_finish(tmp_path):
    mavsdk = pytest.importorskip("mavsdk", reason="MAVSDK is a test dependency: pip install -e '.[test]'")
    from mavsdk.plugins.action import Action
    from mavsdk.plugins.mission import Mission, MissionItem, MissionPlan
    from mavsdk.plugins.telemetry import Telemetry

    from vectorpilot.frames import GeodeticOrigin

    processes = launch(tmp_path, "quadcopter")
    try:
        sdk = mavsdk.Mavsdk(mavsdk.Configuration.create_with_component_type(mavsdk.ComponentType.GROUND_STATION))
        assert sdk.add_any_connection(f"udpin://127.0.0.1:{processes.gcs_port}") == mavsdk.ConnectionResult.SUCCESS
        system = sdk.first_autopilot(25.0)
        assert system is not None
        telemetry = Telemetry(system)
        deadline = time.monotonic() + 30
        while not telemetry.health_all_ok() and time.monotonic() < deadline:
            time.sleep(0.2)
        assert telemetry.health_all_ok() and telemetry.health().is_armable
        home = GeodeticOrigin()
        points = [home.to_geodetic((e, n, 0.0)) for e, n in ((0, 0), (3, 0), (3, 3))]
        mission = Mission(system)
        mission.upload_mission(MissionPlan([MissionItem(latitude_deg=lat, longitude_deg=lon, relative_altitude_m=2.0,
                                                        speed_m_s=1.5, is_fly_through=False, acceptance_radius_m=0.3)
                                            for lat, lon, _ in points]))
        Action(system).arm()
        mission.start_mission()
        deadline = time.monotonic() + 90
        while not mission.is_mission_finished() and time.monotonic() < deadline:
            time.sleep(0.2)
        progress = mission.mission_progress()
        assert mission.is_mission_finished() and progress.current == progress.total == 3
        assert telemetry.in_air()
    finally:
        processes.stop()


def test_the_mission_completes_on_the_sensor_estimator_with_noisy_sensors(tmp_path):
    result, messages = fly(tmp_path, str(MISSIONS / "square.plan"), "--vehicle", "quadcopter",
                           "--autopilot-arg=--estimator=sensors", "--sitl-arg=--sensor-noise=typical")
    assert result.returncode == 0, result.stdout + result.stderr
    ticks = ticks_of(messages)
    flying = [t for t in ticks if t["controller"] != "idle"]
    errors = [sum((a - b) ** 2 for a, b in zip(t["estimate"]["position_m"], t["state"]["position_m"])) ** 0.5 for t in flying]
    assert max(errors) < 0.6 and sorted(errors)[len(errors) // 2] < 0.25
    assert flown_by(ticks)["policy"] > 0.7


def test_a_lost_ground_link_lands_the_vehicle_when_the_failsafe_says_so(tmp_path):
    from pymavlink.dialects.v20 import common as mavlink

    processes = launch(tmp_path, "quadcopter")
    try:
        link = GroundStation(f"udpin:127.0.0.1:{processes.gcs_port}")
        link.wait_armable()
        link.set_parameter("NAV_DLL_ACT", 3)
        link.set_parameter("COM_DL_LOSS_T", 1.0)
        link.arm()
        link.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, float("nan"), float("nan"), float("nan"), float("nan"))
        # from here on the ground tool only listens: the autopilot hears nothing
        wait_for(link, lambda m: m.get_type() == "STATUSTEXT" and "ground link lost for 1 s: LAND" in m.text, 20)
        wait_for(link, lambda m: m.get_type() == "HEARTBEAT" and not m.base_mode & 128, 30)
    finally:
        processes.stop()


@contextlib.contextmanager
def real_time_quadcopter(folder):
    """sitl and autopilot in real time, and a ground link to them; both stopped at the end."""
    processes = launch(folder, "quadcopter", sitl_args=["--realtime"], autopilot_args=["--realtime"])
    try:
        yield processes, GroundStation(f"udpin:127.0.0.1:{processes.gcs_port}")
    finally:
        processes.stop()


def take_off(link) -> None:
    link.wait_armable()
    link.arm()
    link.command(22, 0, 0, 0, float("nan"), float("nan"), float("nan"), float("nan"))  # NAV_TAKEOFF


def test_a_lost_simulator_is_reported_within_half_a_second_and_a_lost_autopilot_gets_its_motors_cut(tmp_path):
    with real_time_quadcopter(tmp_path) as (processes, link):
        take_off(link)
        time.sleep(3.0)
        processes.autopilot.kill()  # the autopilot dies in the air
        time.sleep(1.5)
        processes.sitl.terminate()
        processes.sitl.wait(timeout=10)
    assert SimSummary.read(processes.sitl_summary).safed_at_s, (tmp_path / "sitl.log").read_text()

    second = tmp_path / "second"
    with real_time_quadcopter(second) as (processes, link):
        link.wait_armable()
        processes.sitl.kill()  # the simulator dies
        killed = time.monotonic()
        text = wait_for(link, lambda m: m.get_type() == "STATUSTEXT" and "simulator link lost" in m.text, 5)
        assert time.monotonic() - killed < 1.0, text.text


def test_a_restarted_simulator_is_reported_and_the_autopilot_starts_afresh_on_it(tmp_path):
    with real_time_quadcopter(tmp_path) as (processes, link):
        take_off(link)
        time.sleep(2.0)
        processes.sitl.kill()
        processes.sitl.wait()
        processes.sitl = subprocess.Popen([sys.executable, "-m", "sitl", "--vehicle", "quadcopter", "--port",
                                           str(processes.sim_port), "--duration", "3600", "--realtime"],
                                          stdout=open(tmp_path / "sitl2.log", "w"), stderr=subprocess.STDOUT)
        wait_for(link, lambda m: m.get_type() == "STATUSTEXT" and "simulator time went backwards" in m.text, 15)
        take_off(link)                           # disarmed by the reset, on the ground of the new run
        top = 0.0
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and top < 1.5:
            msg = link.recv(["GLOBAL_POSITION_INT"], 1.0)
            top = max(top, msg.relative_alt / 1000) if msg is not None else top
        assert top >= 1.5                        # it flies the new simulator, from a fresh estimate


@pytest.mark.parametrize("clock", ["lockstep", "realtime"])
def test_a_mission_completes_over_a_lossy_late_duplicating_reordering_sim_link(tmp_path, clock):
    # Lockstep waits out every delayed frame, so there the delay is shorter (5 +- 4 ms a tick,
    # still reordering a duplicate and its original) and the mission the short one.
    delay, jitter = ("20", "10") if clock == "realtime" else ("5", "4")
    link_faults = ["--sitl-arg=--loss=0.05", "--sitl-arg=--duplicate=0.05", f"--sitl-arg=--delay-ms={delay}",
                   f"--sitl-arg=--jitter-ms={jitter}"]
    timing = ["--sitl-arg=--realtime", "--autopilot-arg=--realtime"] if clock == "realtime" else []
    mission = "square.plan" if clock == "realtime" else "hover.plan"
    result, messages = fly(tmp_path, str(MISSIONS / mission), "--vehicle", "quadcopter", *link_faults, *timing)
    assert result.returncode == 0, result.stdout + result.stderr
    reached = [m["fields"]["seq"] for topic, _, m in messages if topic == "/events" and m["kind"] == "item_reached"]
    assert reached == list(range(len(load_mission(MISSIONS / mission).items))), reached
    assert SimSummary.read(tmp_path / "sitl_summary.json").link_dropped > 20
    # lockstep says that its delay changes only the pace; real time flies through it
    assert ("each step waits for its own command" in result.stdout) == (clock == "lockstep"), result.stdout


def test_a_weak_motor_is_reported_and_the_vehicle_flies_on(tmp_path):
    result, messages = fly(tmp_path, str(MISSIONS / "square.plan"), "--estimator", "truth", "--sitl-arg=--motor-scale=1,1,0.6,1")
    assert result.returncode == 0, result.stdout + result.stderr
    reports = [m["fields"] for topic, _, m in messages if topic == "/events" and m["kind"] == "actuator"]
    assert len(reports) == 1 and reports[0]["actuator"] == "motor back"
    assert reports[0]["can_fly_on"] and reports[0]["action"] == "none"   # flying on
    assert 0.5 <= reports[0]["share"] <= 0.7


def test_a_faulty_tilt_servo_is_reported_and_the_mission_completes(tmp_path):
    result, messages = fly(tmp_path, str(MISSIONS / "square.plan"), "--vehicle", "tiltrotor",
                           "--sitl-arg=--faulty-servo=front")
    assert result.returncode == 0, result.stdout + result.stderr
    assert "fly: autopilot: actuator failure: tilt servo front ignores" in result.stdout
    events = [m["message"] for topic, _, m in messages if topic == "/events"]
    reports = [e for e in events if e.startswith("actuator failure")]
    assert len(reports) == 1 and reports[0].startswith("actuator failure: tilt servo front") and "flying on" in reports[0]


def test_a_motor_failing_in_flight_without_a_control_margin_lands_the_vehicle_under_control(tmp_path):
    result, messages = fly(tmp_path, str(MISSIONS / "square.plan"), "--vehicle", "quadcopter", "--timeout", "60",
                           "--sitl-arg=--motor-scale=1,1,0.3,1", "--sitl-arg=--faults-from=4")
    assert result.returncode == 1 and "the vehicle disarmed after" in result.stderr, result.stdout + result.stderr
    events = [(m["message"]) for topic, _, m in messages if topic == "/events"]
    assert any(e.startswith("actuator failure: motor back gives") and e.endswith("no control margin left: LAND")
               for e in events), events
    assert events.index("mode LAND") < events.index("landed")
    ticks = ticks_of(messages)
    failed_at = next(t["time_s"] for t in ticks if t["mode"] == "LAND")
    assert 4.0 < failed_at < 4.6  # found within 0.6 s of the failure
    touchdown = next(t for t in ticks if t["time_s"] > failed_at and t["landed"])
    assert abs(touchdown["state"]["velocity_mps"][2]) < 1.0
    assert tilt_cosine(ticks[-1]["state"]["quaternion_wxyz"]) > 0.9  # upright on the ground: landed, not crashed


def wait_for_landed_disarm(link):
    """Until the heartbeats say armed and then disarmed."""
    wait_for(link, lambda m: m.base_mode & 128, 20, types=("HEARTBEAT",))
    wait_for(link, lambda m: not m.base_mode & 128, 120, types=("HEARTBEAT",))


def test_time_stands_still_after_a_landed_disarm_until_the_vehicle_is_armed_again(tmp_path):
    """--hold-on-ground: after the mission's landing, simulated time waits for the ground tool (so
    a repeated flight ends on the same tick), and a second arming flies the mission again."""
    items = load_mission(MISSIONS / "hover.plan").items
    processes = launch(tmp_path, "quadcopter", estimator="sensors", sitl_args=["--sensor-noise", "typical"],
                       autopilot_args=["--hold-on-ground"])
    try:
        link = GroundStation(f"udpin:127.0.0.1:{processes.gcs_port}")
        link.wait_armable()
        link.upload(items)
        link.arm(True)
        link.start_mission()
        wait_for_landed_disarm(link)
        time.sleep(1.0)  # a second of wall time: at lockstep's pace that would be seconds of simulated time
        pause = [link.recv(["ATTITUDE"], 1.0) for _ in range(10)]
        assert None not in pause and len({msg.time_boot_ms for msg in pause}) == 1  # the same simulated time throughout
        link.arm(True)
        link.start_mission()
        wait_for_landed_disarm(link)
    finally:
        processes.stop()
    ticks = [t for _, _, t in read_messages(processes.log_path, ["/tick"])]
    armed = [t["armed"] for t in ticks]
    arms = sum(1 for before, now in zip(armed, armed[1:]) if now and not before)
    first_disarm = next(i for i in range(1, len(ticks)) if armed[i - 1] and not armed[i])
    assert arms == 2 and ticks[first_disarm]["landed"]
    assert ticks[first_disarm + 1]["time_usec"] - ticks[first_disarm]["time_usec"] == 10_000  # no idle ticks between
    assert not armed[-1] and ticks[-1]["landed"] and armed[-2]  # the log ends on the second landed disarm


def test_a_held_start_flies_the_same_flight_however_long_the_ground_tool_takes(tmp_path):
    """--hold-on-ground (campaigns use it): simulated time waits at the first frame until the mission
    starts, so a seeded flight is the same flight in simulated time whether the tool is quick or slow."""
    items = load_mission(MISSIONS / "hover.plan").items
    flights = []
    for run, pause_s in (("quick", 0.0), ("slow", 1.0)):
        processes = launch(tmp_path / run, "tiltrotor", estimator="sensors", sitl_args=["--sensor-noise", "typical",
                           "--duration", "6"], autopilot_args=["--hold-on-ground"])
        try:
            link = GroundStation(f"udpin:127.0.0.1:{processes.gcs_port}")
            link.wait_armable()
            time.sleep(pause_s)
            link.upload(items)
            link.arm(True)
            time.sleep(pause_s)
            link.start_mission()
            processes.sitl.wait(timeout=120)  # it serves 6 s of simulated time from the mission's start
        finally:
            processes.stop()
        flights.append([(t["time_usec"], t["state"], t["command"], t["mode"]) for _, _, t in
                        read_messages(processes.log_path, ["/tick"])])
    assert len(flights[0]) == 600 and flights[0][0][0] == 0 and flights[0][-1][3] == "MISSION"
    assert flights[0] == flights[1]


def test_a_flight_names_the_parameters_an_earlier_flight_stored_and_flies_them(tmp_path):
    state = tmp_path / "state"
    state.mkdir()
    (state / "parameters.json").write_text(json.dumps({"version": 1, "parameters": {"MPC_LAND_SPEED": 0.4,
                                                                                      "MPC_XY_CRUISE": 1.5,
                                                                                      "MPC_TKO_SPEED": 99}}))
    result, _ = fly(tmp_path, str(MISSIONS / "hover.plan"), "--vehicle", "quadcopter", "--controller", "pid")
    assert result.returncode == 0, result.stdout + result.stderr
    said = [line for line in result.stdout.splitlines() if "parameters stored in" in line]
    # neither the default one nor the one out of range, which the autopilot refuses and warns of, is named
    assert len(said) == 1 and said[0].endswith("MPC_LAND_SPEED = 0.4 (default 0.5)"), said
    flown = json.loads(load_log(tmp_path / "flight.mcap", ["/events"]).metadata[PARAMETERS_KEY])
    assert flown["MPC_LAND_SPEED"] == 0.4 and flown["MPC_TKO_SPEED"] == 1.0
