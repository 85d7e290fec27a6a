"""The live view: a lockstep flight served over the Foxglove WebSocket protocol, subscribed to by
the official client (@foxglove/ws-protocol under node, tests/foxglove_client/subscribe.mjs,
installed by `make install`), checked against the flight's own MCAP log."""

import json
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

import jsonschema
import pytest

from autopilot.live_view import LiveView
from autopilot.log_writer import FlightLog
from test_entry_points import AUTOPILOT_MAY_NOT_IMPORT, imported, read_report, runner
from vectorpilot.events import Event, EventKind, Severity
from vectorpilot.flight_log import SCHEMAS, TOPICS, load_log
from vectorpilot_cli.harness import free_port

CLIENT = Path(__file__).resolve().parent / "foxglove_client"
SECONDS = 4.0


def free_tcp_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_client(port: int, *arguments: str) -> subprocess.Popen:
    """The official client, subscribing to ws://127.0.0.1:PORT; it says "subscribed" on stderr once it has."""
    node = shutil.which("node")
    if node is None or not (CLIENT / "node_modules" / "@foxglove" / "ws-protocol").is_dir():
        pytest.fail(f"the Foxglove client needs node and its npm packages: `npm ci --prefix {CLIENT}` (make install) "
                    f"- node {'found' if node else 'not found'}")
    return subprocess.Popen([node, str(CLIENT / "subscribe.mjs"), "--url", f"ws://127.0.0.1:{port}", *arguments],
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def wait_subscribed(client: subprocess.Popen, timeout_s: float = 30.0) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        line = client.stderr.readline()
        if line.strip() == "subscribed":
            return
        if not line and client.poll() is not None:
            break
    client.kill()
    out, err = client.communicate()
    pytest.fail(f"the Foxglove client did not subscribe: {out} {err}")


def client_report(client: subprocess.Popen, timeout_s: float = 60.0, resume: bool = False) -> dict:
    """What the client received, once it has finished (`resume`: a stalled client reads again first)."""
    out, err = client.communicate("resume\n" if resume else None, timeout=timeout_s)
    assert client.returncode == 0, err
    return json.loads(out)


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    """A lockstep hover with --foxglove and --log, the client subscribed before the first frame; the
    autopilot run through the entry-point test's reporting runner, which records what it imported."""
    folder = tmp_path_factory.mktemp("foxglove")
    sim_port, live_port = free_port(), free_tcp_port()
    pilot = subprocess.Popen(runner(folder / "imports.json", "autopilot", [
        "--sim-port", str(sim_port), "--estimator", "truth", "--hover", "0", "0", "2", "--timeout", "1", "--gcs-bind", "127.0.0.1:0",
        "--gcs-target", f"127.0.0.1:{free_port()}", "--state-dir", str(folder / "state"), "--log", str(folder / "flight.mcap"),
        "--foxglove", str(live_port)]), cwd=folder, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    client = start_client(live_port, "--topics", "/tick,/pose,/events", "--connect-timeout", "60")
    try:
        wait_subscribed(client)
        sitl = subprocess.run([sys.executable, "-m", "sitl", "--port", str(sim_port), "--duration", str(SECONDS)],
                              capture_output=True, text=True, timeout=120)
        output, _ = pilot.communicate(timeout=60)
        report = client_report(client)
    finally:
        pilot.kill()
        client.kill()
    assert sitl.returncode == 0, sitl.stdout + sitl.stderr
    assert pilot.returncode == 0, output
    return {"client": report, "log": load_log(folder / "flight.mcap"), "imports": read_report(folder / "imports.json"),
            "output": output}


def test_the_official_client_receives_every_tick_and_pose_of_a_flight_live_as_the_log_has_them(flight):
    report, log = flight["client"], flight["log"]
    assert report["ended"] == "server closed" and report["server"]["name"] == "vectorpilot autopilot"
    ticks, poses = report["topics"]["/tick"], report["topics"]["/pose"]
    logged_ticks, logged_poses = log.topic("/tick"), log.topic("/pose")
    assert len(logged_ticks) == SECONDS * 100 and len(logged_poses) == SECONDS * 25
    # subscribed before the first frame, on loopback, well inside the backlog: nothing lost
    assert (ticks["count"], poses["count"], report["tick_gaps"]) == (len(logged_ticks), len(logged_poses), 0)
    assert ticks["first"] == logged_ticks[0] and ticks["last"] == logged_ticks[-1]
    assert poses["first"] == logged_poses[0] and poses["last"] == logged_poses[-1]
    last = ticks["last"]
    assert last["time_s"] == pytest.approx(SECONDS - 0.01) and len(last["state"]["position_m"]) == 3
    assert last["controller"] in ("policy", "pid") and last["state"]["position_m"][2] == pytest.approx(2.0, abs=0.2)
    pose = poses["last"]
    assert pose["frame_id"] == "world" and set(pose["pose"]) == {"position", "orientation"}
    assert pose["pose"]["position"]["z"] == pytest.approx(2.0, abs=0.2)
    assert report["topics"]["/events"]["count"] == len(log.topic("/events")) > 0


def test_the_live_channels_are_the_log_s_with_the_same_json_schemas(flight):
    report = flight["client"]
    channels = report["channels"]
    assert set(channels) == set(TOPICS)
    for topic, schema_name in TOPICS.items():
        assert channels[topic]["schemaName"] == schema_name
        assert (channels[topic]["encoding"], channels[topic]["schemaEncoding"]) == ("json", "jsonschema")
        assert channels[topic]["schema"] == SCHEMAS[schema_name]
    for topic in ("/tick", "/pose", "/events"):
        validator = jsonschema.Draft202012Validator(SCHEMAS[TOPICS[topic]])
        for message in (report["topics"][topic]["first"], report["topics"][topic]["last"]):
            validator.validate(message)


def test_the_autopilot_serving_foxglove_imports_neither_physics_nor_learning(flight):
    code, modules = flight["imports"]
    assert code == 0
    assert "foxglove" in modules  # the live view ran in the process the report describes
    assert imported(modules, AUTOPILOT_MAY_NOT_IMPORT) == []


@pytest.fixture
def served():
    """A log with no file, served live on a free port."""
    log = FlightLog(None, {})
    live = LiveView(log.context, 0)
    yield log, live
    live.close()
    log.close()


def wait_for_server(live: LiveView, topic: str, timeout_s: float = 10.0) -> None:
    """Until the server has taken the client's subscription (it comes a moment after the client asked)."""
    deadline = time.monotonic() + timeout_s
    while live.subscribers[topic] == 0:
        assert time.monotonic() < deadline, f"no client subscribed to {topic}"
        time.sleep(0.01)


def hold(text: str) -> Event:
    return Event(EventKind.MODE, text, Severity.INFO)


def test_with_no_client_subscribed_nothing_is_encoded_or_sent(served, flight):
    log, live = served
    record = flight["log"].topic("/tick")[-1]
    assert not log.wants_ticks()  # the tick record need not even be built
    for n in range(50):
        log.tick(record)
        log.event(hold(f"event {n}"))
    assert sum(log.logged.values()) == 0
    client = start_client(live.port, "--topics", "/events", "--idle", "1")
    wait_subscribed(client)
    wait_for_server(live, "/events")
    assert not log.wants_ticks()
    for n in range(50):
        log.tick(record)
        log.event(hold(f"event {n}"))
    assert log.logged == {"/events": 50}
    report = client_report(client)["topics"]["/events"]
    assert report["count"] == 50 and report["last"]["message"] == "event 49"


def test_a_client_that_stops_reading_loses_its_oldest_messages_counted_and_never_holds_up_a_tick(served, flight):
    log, live = served
    record = dict(flight["log"].topic("/tick")[-1])
    stalled = start_client(live.port, "--topics", "/tick", "--stall-after", "10", "--idle", "1")
    wait_subscribed(stalled)
    wait_for_server(live, "/tick")
    sent = 20_000  # about 28 MB of ticks: more than the socket buffers and the server's backlog hold
    for n in range(sent):
        record["time_s"] = n * 0.01
        log.tick(record)  # returns although the client reads nothing: 20,000 blocking sends would never end
    assert log.logged["/tick"] == sent
    report = client_report(stalled, resume=True)
    received = report["topics"]["/tick"]["count"]
    assert 10 < received < sent and report["tick_gaps"] == sent - received  # lost, and counted by what arrived
    assert report["topics"]["/tick"]["last"]["time_s"] == (sent - 1) * 0.01  # the oldest went, the newest came
    vanished = start_client(live.port, "--topics", "/tick")
    wait_subscribed(vanished)
    wait_for_server(live, "/tick")
    vanished.kill()
    vanished.wait()
    for n in range(sent, sent + 1000):
        record["time_s"] = n * 0.01
        log.tick(record)  # to a client that is gone before the server has noticed: no error, no wait
    deadline = time.monotonic() + 10
    while live.subscribers["/tick"] and time.monotonic() < deadline:
        time.sleep(0.01)
    after = log.logged["/tick"]
    log.tick(record)
    assert live.subscribers["/tick"] == 0 and log.logged["/tick"] == after  # nobody left: nothing encoded


def test_a_port_already_in_use_is_a_one_line_error(tmp_path):
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        result = subprocess.run([sys.executable, "-m", "autopilot", "--foxglove", str(port), "--sim-port", str(free_port()),
                                 "--gcs-bind", "127.0.0.1:0", "--state-dir", str(tmp_path)],
                                capture_output=True, text=True, timeout=60)
    assert result.returncode == 2 and result.stdout == ""
    assert result.stderr.startswith(f"autopilot: --foxglove {port}: cannot serve on 127.0.0.1:{port}")
    assert len(result.stderr.splitlines()) == 1
