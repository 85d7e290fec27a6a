"""Replaying real flight logs: summary, figures, CSV, re-simulation, comparison, damage, schemas, streaming."""

import json
import socket
import subprocess
import sys
from pathlib import Path

import jsonschema
import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from vectorpilot.config import ConfigError
from vectorpilot import flight_log
from vectorpilot.flight_log import SUMMARY_TOPICS, load_log
from replay.resim import resimulate
from replay.stream import stream
from sitl.summary import SimSummary
from vectorpilot.simlink import new_mavlink
from vectorpilot.simlink_codec import parse_datagram

MISSIONS = Path(__file__).resolve().parent.parent / "missions"


def flown(folder: Path, mission: str, *extra) -> Path:
    result = subprocess.run([sys.executable, "-m", "vectorpilot", "fly", str(MISSIONS / mission), "--vehicle", "quadcopter",
                             "--out", str(folder), *extra], capture_output=True, text=True, timeout=240)
    assert result.returncode == 0, result.stdout + result.stderr
    return folder / "flight.mcap"


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    root = tmp_path_factory.mktemp("replay")
    return {"hover": flown(root / "hover", "hover.plan"),
            "gust": flown(root / "gust", "square.plan", "--sitl-arg=--gust=5,0.4,20,0,0")}


def replay(*args):
    return subprocess.run([sys.executable, "-m", "vectorpilot", "replay", *map(str, args)], capture_output=True,
                          text=True, timeout=120)


def test_the_summary_tells_items_reached_switches_and_their_reasons(logs):
    out = replay(logs["gust"]).stdout
    assert "6/6 items reached, finished" in out
    assert "faults       --seed 0 --sensor-noise typical --gust=5,0.4,20,0,0" in out  # fly's default noise, then the flag
    assert "pid: speed" in out and "policy" in out   # the gust pushes the vehicle out of the policy's envelope
    assert "reached item 5" in out
    assert "tracking     |position - setpoint| mean" in out


def test_plots_and_csv_are_written_with_units_in_the_column_names(logs, tmp_path):
    result = replay(logs["hover"], "--plot", tmp_path / "plots", "--csv", tmp_path / "csv")
    assert result.returncode == 0, result.stderr
    for name in ("trajectory_3d.png", "timeseries.png"):
        assert (tmp_path / "plots" / name).stat().st_size > 20_000
    header = (tmp_path / "csv" / "tick.csv").read_text().splitlines()[0].split(",")
    for column in ("log_time_s", "state.position_m.x", "state.quaternion_wxyz.w", "command.thrust_n.0", "controller"):
        assert column in header
    assert (tmp_path / "csv" / "mavlink_out.csv").exists() and (tmp_path / "csv" / "events.csv").exists()


def test_a_lockstep_flight_re_simulates_exactly_even_with_a_gust(logs):
    for log in logs.values():
        result = resimulate(load_log(log))
        assert result.identical and result.max_position_error_m == 0.0 and result.ticks > 500 and not result.note
    recorded = json.loads(load_log(logs["gust"]).metadata["sitl_faults"])
    assert recorded["gust"] == {"start_s": 5.0, "duration_s": 0.4, "force_n": [20.0, 0.0, 0.0]}


def rewrite(source: Path, target: Path, metadata: dict | None = None, keep_bytes: int | None = None,
            compression: CompressionType = CompressionType.ZSTD, chunk_size: int = 1024 * 768) -> Path:
    """A copy of a log with other metadata (or cut short, or chunked another way)."""
    if keep_bytes is not None:
        target.write_bytes(source.read_bytes()[:keep_bytes])
        return target
    with open(source, "rb") as handle, open(target, "wb") as out:
        reader = make_reader(handle)
        writer = Writer(out, compression=compression, chunk_size=chunk_size)
        writer.start()
        schemas, channels = {}, {}
        for schema, channel, message in reader.iter_messages():
            if schema.id not in schemas:
                schemas[schema.id] = writer.register_schema(schema.name, schema.encoding, schema.data)
            if channel.id not in channels:
                channels[channel.id] = writer.register_channel(channel.topic, channel.message_encoding, schemas[schema.id])
            writer.add_message(channels[channel.id], message.log_time, message.data, message.publish_time)
        writer.add_metadata("flight", metadata or {})
        writer.finish()
    return target


def test_re_simulation_reports_a_flight_that_does_not_reproduce(logs, tmp_path):
    windy = json.dumps({"vehicle": {"wind_mean_n": [1.5, 0.0, 0.0]}})
    metadata = dict(load_log(logs["hover"]).metadata, sitl_faults=windy)
    result = resimulate(load_log(rewrite(logs["hover"], tmp_path / "windy.mcap", metadata)))
    assert not result.identical and result.max_position_error_m > 0.05


def test_a_log_without_the_simulator_record_re_simulates_on_the_default_simulator_with_a_note(logs, tmp_path):
    metadata = {k: v for k, v in load_log(logs["gust"]).metadata.items() if k not in ("sitl_seed", "sitl_faults")}
    result = resimulate(load_log(rewrite(logs["gust"], tmp_path / "older.mcap", metadata)))
    assert "default simulator" in result.note
    assert not result.identical  # the gust it flew through is not in the default simulator


def test_a_bad_simulator_record_is_a_one_line_error_naming_the_key(logs, tmp_path):
    for bad, says in (({"gust": {"duration_s": -1.0}}, "sitl_faults.gust.duration_s"), ({"vehicle": {"gusty": 1}}, "gusty")):
        metadata = dict(load_log(logs["hover"]).metadata, sitl_faults=json.dumps(bad))
        with pytest.raises(ConfigError, match=says):
            resimulate(load_log(rewrite(logs["hover"], tmp_path / "bad.mcap", metadata)))
    metadata = dict(load_log(logs["hover"]).metadata, sitl_faults="{not json")
    with pytest.raises(ConfigError, match="sitl_faults: not valid JSON"):
        resimulate(load_log(rewrite(logs["hover"], tmp_path / "bad.mcap", metadata)))


def test_compare_shows_what_differs_between_two_flights(logs):
    same = replay("--compare", logs["hover"], logs["hover"]).stdout
    assert "differs" not in same
    different = replay("--compare", logs["hover"], logs["gust"]).stdout
    assert "items reached" in different and "<- differs" in different


def test_a_truncated_log_is_read_up_to_its_last_intact_chunk(logs, tmp_path):
    size = logs["gust"].stat().st_size
    cut = rewrite(logs["gust"], tmp_path / "cut.mcap", keep_bytes=size // 2)
    result = replay(cut)
    assert result.returncode == 0
    assert "read up to the last intact chunk" in result.stderr
    ticks = len(load_log(cut).topic("/tick"))
    assert 0.3 * 2401 < ticks < 2401
    (tmp_path / "not.mcap").write_text("hello")
    bad = replay(tmp_path / "not.mcap")
    assert bad.returncode == 2 and bad.stderr.strip() == f"replay: {tmp_path / 'not.mcap'}: not an MCAP file"


@pytest.mark.parametrize("compression", [CompressionType.NONE, CompressionType.LZ4, CompressionType.ZSTD])
def test_a_log_reads_the_same_messages_as_the_mcap_reader_whatever_its_chunks(logs, tmp_path, compression, monkeypatch):
    """`load_log` walks the chunks itself: every topic selection gives the mcap package's own
    messages, in its order, for chunks of any compression and size (through the index: the
    record-by-record path for damaged logs is not taken)."""
    copy = rewrite(logs["gust"], tmp_path / "copy.mcap", compression=compression, chunk_size=20_000)
    ticks = load_log(logs["gust"], {"/tick"}).messages
    total = load_log(logs["gust"]).total
    monkeypatch.setattr(flight_log, "_read_records", lambda *args: pytest.fail("the index was not used"))
    for topics in (None, SUMMARY_TOPICS, {"/mavlink/out"}, {"/none"}):
        with open(copy, "rb") as handle:
            expected = [(channel.topic, message.log_time, json.loads(message.data)) for _, channel, message in
                        make_reader(handle).iter_messages(topics=sorted(topics) if topics else None, log_time_order=False)]
        read = load_log(copy, topics)
        assert read.complete and read.note == ""
        assert read.messages == expected and read.total == total
    assert len(expected) == 0 and len(ticks) > 1000 and load_log(copy, {"/tick"}).messages == ticks


def test_every_channel_matches_its_schema_and_uses_foxglove_names_where_they_apply(logs):
    with open(logs["gust"], "rb") as handle:
        reader = make_reader(handle)
        seen = {}
        for schema, channel, message in reader.iter_messages():
            seen.setdefault(channel.topic, (schema.name, json.loads(schema.data), []))[2].append(json.loads(message.data))
    assert seen["/pose"][0] == "foxglove.PoseInFrame" and seen["/tf"][0] == "foxglove.FrameTransform"
    assert seen["/events"][0] == "foxglove.Log"
    assert {"/tick", "/mission", "/mavlink/in", "/mavlink/out"} <= set(seen)
    for topic, (name, schema, messages) in seen.items():
        jsonschema.Draft202012Validator.check_schema(schema)
        validator = jsonschema.Draft202012Validator(schema)
        for message in messages[:: max(1, len(messages) // 200)]:
            validator.validate(message)


def test_recorded_telemetry_streams_out_as_live_mavlink(logs):
    listener = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    listener.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
    listener.bind(("127.0.0.1", 0))
    listener.settimeout(0.5)
    record = load_log(logs["hover"])
    import threading

    sent = []
    sender = threading.Thread(target=lambda: sent.append(stream(record, listener.getsockname(), speed=20.0)))
    sender.start()
    mav, kinds = new_mavlink(255, 190), {}
    while True:
        try:
            data, _ = listener.recvfrom(65535)
        except socket.timeout:
            if not sender.is_alive():
                break
            continue
        for msg in parse_datagram(mav, data):
            kinds[msg.get_type()] = kinds.get(msg.get_type(), 0) + 1
    sender.join()
    assert sent[0] > 100 and sum(kinds.values()) >= 0.98 * sent[0]  # UDP: a rare drop on a loaded machine
    assert kinds["HEARTBEAT"] > 5 and kinds["ATTITUDE"] > 50 and kinds.get("MISSION_ITEM_REACHED", 0) >= 2


def test_a_killed_autopilot_leaves_a_log_readable_to_within_a_second_of_the_kill(tmp_path):
    import time

    from vectorpilot_cli.harness import launch
    from vectorpilot.ground_station import GroundStation
    from vectorpilot.missionfile import load_mission

    processes = launch(tmp_path, "quadcopter")
    try:
        link = GroundStation(f"udpin:127.0.0.1:{processes.gcs_port}")
        link.wait_armable()
        link.upload(load_mission(MISSIONS / "survey.plan").items)
        link.arm()
        link.start_mission()
        time.sleep(1.5)
        processes.autopilot.kill()  # SIGKILL: no chance to close the log
        processes.autopilot.wait()
        time.sleep(0.5)
        processes.sitl.terminate()
        processes.sitl.wait(timeout=10)
    finally:
        processes.stop()
    served = SimSummary.read(processes.sitl_summary).frames_sent
    record = load_log(processes.log_path)
    assert not record.complete and "did not close it" in record.note or "truncated" in record.note
    last = record.topic("/tick")[-1]["time_s"]
    assert served * 0.01 - last <= 1.0, (served, last)
