"""`vectorpilot fly` (= `make demo`) flies as a real vehicle would unless asked otherwise: the
autopilot on its sensor estimator, the simulator's sensors noisy; `--estimator truth` is the
paper's assumption. Read back from the autopilot's JSON summary and the log's metadata."""

import argparse
import json
import subprocess
import sys

from autopilot.summary import AutopilotSummary
from sitl.sensors import TYPICAL
from vectorpilot.flight_log import load_log
from vectorpilot_cli.harness import AUTOPILOT_SUMMARY


def fly(out, *args):
    result = subprocess.run([sys.executable, "-m", "vectorpilot", "fly", "hover", "--vehicle", "quadcopter",
                             "--out", str(out), *args], capture_output=True, text=True, timeout=240)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "3/3 items reached" in result.stdout and "fly: mission complete" in result.stdout
    log = load_log(out / "flight.mcap")
    return result.stdout, AutopilotSummary.read(out / AUTOPILOT_SUMMARY), log


def simulated_noise(log) -> dict:
    return json.loads(log.metadata["sitl_faults"])["sensors"]


def test_a_default_flight_is_flown_on_the_sensor_estimator_with_typical_sensor_noise(tmp_path):
    output, summary, log = fly(tmp_path)
    assert summary.estimator == log.metadata["estimator"] == "sensors"
    assert simulated_noise(log) == TYPICAL
    assert all(tick["estimate"] != "state" for tick in log.topic("/tick"))  # the estimate is the filter's
    assert "estimator sensors (typical sensor noise)" in output


def test_the_truth_is_flown_when_asked_and_then_without_sensor_noise(tmp_path):
    output, summary, log = fly(tmp_path, "--estimator", "truth")
    assert summary.estimator == log.metadata["estimator"] == "truth"
    assert not any(simulated_noise(log).values())
    assert all(tick["estimate"] == "state" for tick in log.topic("/tick"))
    assert "estimator truth (no sensor noise)" in output


def test_the_autopilot_process_flies_on_its_sensor_estimator_by_default():
    from autopilot.cli import add_arguments

    parser = argparse.ArgumentParser()
    add_arguments(parser)
    assert parser.parse_args([]).estimator == "sensors"


def test_a_lockstep_flight_with_the_same_seed_is_the_same_flight_however_long_the_ground_side_took(tmp_path):
    # The second flight's ground side is slowed by a busy machine or not: simulated time waits
    # for the mission to start and again after the landed disarm (while `fly` stops the
    # processes), so both logs hold the same ticks, to the bit, up to the same last one.
    flights = [fly(tmp_path / name, "--seed", "3")[2] for name in ("first", "second")]
    ticks = [[(t["time_usec"], t["state"]["position_m"], t["command"]["thrust_n"]) for t in log.topic("/tick")]
             for log in flights]
    assert len(ticks[0]) > 500 and ticks[0] == ticks[1]
