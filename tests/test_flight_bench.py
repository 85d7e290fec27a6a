"""`vectorpilot bench flights` end to end: the smallest case flown through both processes, its table and CSV row."""

import csv
import subprocess
import sys

from autopilot.navigator import NavigatorSettings

CRAWL = NavigatorSettings().land_crawl_speed_mps   # MPC_LAND_CRWL's default


def test_the_flight_benchmark_flies_the_hover_mission_and_writes_its_row(tmp_path):
    out = tmp_path / "bench"
    result = subprocess.run([sys.executable, "-m", "vectorpilot", "bench", "flights", "--missions", "hover",
                             "--vehicle", "quadcopter", "--controllers", "pid", "--clock", "lockstep",
                             "--estimators", "truth", "--out", str(out)], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stdout + result.stderr
    rows = list(csv.DictReader(open(out / "flights.csv")))
    assert len(rows) == 1
    row = rows[0]
    assert (row["mission"], row["vehicle"], row["controller"], row["clock"], row["estimator"]) == \
        ("hover", "quadcopter", "pid", "lockstep", "truth")
    assert row["completed"] == "True" and row["reached"] == "3/3" and row["problem"] == ""
    assert float(row["policy_share"]) == 0.0
    assert float(row["cross_track_p95_m"]) < 0.1             # straight up, hold, straight down
    assert 0.1 < float(row["touchdown_speed_mps"]) < CRAWL + 0.15   # the PID's last metre crawls at MPC_LAND_CRWL
    assert float(row["landing_error_m"]) < 0.05
    assert row["heading_error_p95_deg"] == ""                # the hover mission commands no yaw
    table = (out / "flights.md").read_text()
    assert "Command: `vectorpilot bench flights --missions=hover --vehicle=quadcopter --controllers=pid" in table
    assert "| hover | quadcopter | pid | lockstep | truth | 0 | no | yes | 3/3 | 0% |" in table
    assert (out / "hover_quadcopter_pid_lockstep_truth_nodelay_calm" / "flight.mcap").is_file()


def test_each_benchmark_flight_flies_the_parameters_it_is_given_and_none_an_earlier_flight_left(tmp_path):
    import json

    from vectorpilot.flight_log import PARAMETERS_KEY, load_log

    out = tmp_path / "bench"
    state = out / "hover_quadcopter_pid_lockstep_truth_nodelay_calm" / "state"
    state.mkdir(parents=True)
    (state / "parameters.json").write_text(json.dumps({"version": 1, "parameters": {"MPC_LAND_CRWL": 0.1}}))
    result = subprocess.run([sys.executable, "-m", "vectorpilot", "bench", "flights", "--missions", "hover",
                             "--vehicle", "quadcopter", "--controllers", "pid", "--clock", "lockstep",
                             "--estimators", "truth", "--param", "MPC_LAND_SPEED=0.4", "--out", str(out)],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stdout + result.stderr
    record = load_log(state.parent / "flight.mcap", ["/events"])
    flown = json.loads(record.metadata[PARAMETERS_KEY])
    assert flown["MPC_LAND_SPEED"] == 0.4 and flown["MPC_LAND_CRWL"] == CRAWL   # the given one; the stale one's default
    said = [e["fields"] for e in record.topic("/events") if e["kind"] == "parameter"]
    assert said == [{"name": "MPC_LAND_SPEED", "value": 0.4}], said              # the autopilot says so
    assert not (state / "parameters.json").exists()                            # not saved
    row = next(csv.DictReader(open(out / "flights.csv")))
    assert row["parameters"] == "MPC_LAND_SPEED=0.4" and row["completed"] == "True"
    assert "--param=MPC_LAND_SPEED=0.4" in (out / "flights.md").read_text()


def test_a_benchmark_parameter_no_flight_would_take_is_refused_before_the_first_flight(tmp_path):
    for bad, said in (("NO_SUCH_PARAM=1", "no parameter 'NO_SUCH_PARAM'"), ("MPC_LAND_SPEED=99", "outside"),
                      ("MPC_LAND_SPEED", "expected NAME=VALUE")):
        result = subprocess.run([sys.executable, "-m", "vectorpilot", "bench", "flights", "--missions", "hover",
                                 "--vehicle", "quadcopter", "--controllers", "pid", "--clock", "lockstep",
                                 "--param", bad, "--out", str(tmp_path / "bench")], capture_output=True, text=True,
                                timeout=60)
        assert result.returncode == 2 and said in result.stderr, result.stderr
        assert len(result.stderr.strip().splitlines()) == 1
        assert not (tmp_path / "bench").exists()
