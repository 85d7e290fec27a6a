"""The shipped flight-task policies flying whole missions through both processes, as a
real vehicle would: on the sensor estimator over noisy sensors, through a late real-time sim
link, from lift-off to touchdown, facing the headings the mission commands."""

import math
import subprocess
import sys

import pytest

from autopilot.control.policy import NumpyActor, shipped_policy
from autopilot.navigator import NavigatorSettings
from replay.flight_metrics import log_metrics
from vectorpilot.flight_log import load_log
from vectorpilot_cli.flight_bench import DEFAULT_GUST

REAL_TIME_30_MS = ["--sitl-arg=--realtime", "--autopilot-arg=--realtime", "--sitl-arg=--delay-ms=30",
                   "--sitl-arg=--jitter-ms=2"]
GRID_GUST = f"--sitl-arg=--gust={DEFAULT_GUST}"     # the flight grid's `--gusts on`


def fly(tmp_path, mission, *args, vehicle="quadcopter"):
    result = subprocess.run([sys.executable, "-m", "vectorpilot", "fly", mission, "--vehicle", vehicle, *args,
                             "--out", str(tmp_path)], capture_output=True, text=True, timeout=240)
    assert result.returncode == 0, result.stdout + result.stderr
    record = load_log(tmp_path / "flight.mcap", ["/tick", "/events", "/mission"])
    return record, log_metrics(record, NavigatorSettings().ground_height_m, 3.0)


def flying_ticks(record):
    """The ticks a controller flew: all but the idle ones on the ground."""
    return [t for t in record.topic("/tick") if t["controller"] != "idle"]


@pytest.mark.parametrize("vehicle", ["quadcopter", "tiltrotor"])
def test_the_shipped_policy_is_a_ground_trained_heading_tracking_flight_policy(vehicle):
    actor = NumpyActor.load(shipped_policy(vehicle))
    assert actor.layout.heading_frame and actor.layout.action_history > 0 and actor.ground


def test_the_learned_pilot_flies_the_square_through_a_30_ms_link_on_noisy_sensors_lift_off_to_touchdown(tmp_path):
    record, metrics = fly(tmp_path, "square", *REAL_TIME_30_MS)
    assert metrics.completed and metrics.landed
    assert metrics.policy_share >= 0.8, metrics   # 1.0 unless a scheduling hiccup misses a deadline on a shared machine
    flying = flying_ticks(record)
    assert flying[0]["controller"] == "policy"                 # it lifts off
    assert flying[-1]["controller"] == "policy"                # ... and touches down
    assert metrics.touchdown_speed_mps <= 0.5 and metrics.landing_error_m <= 0.3
    assert not [t for t in flying if t["controller"] == "pid" and t["reason"].startswith("height")]


def test_the_learned_pilot_faces_the_headings_the_mission_commands(tmp_path):
    record, metrics = fly(tmp_path, "headings")
    assert metrics.completed and metrics.policy_share == pytest.approx(1.0)
    assert metrics.heading_error_p95_deg < 10.0, metrics


def test_the_learned_tilt_rotor_pilot_flies_the_headings_mission_lift_off_to_touchdown_facing_each_heading(tmp_path):
    record, metrics = fly(tmp_path, "headings", vehicle="tiltrotor")
    assert metrics.completed and metrics.landed
    assert metrics.policy_share == pytest.approx(1.0)     # lift-off and touchdown included
    assert metrics.heading_error_p95_deg < 5.0, metrics
    flying = flying_ticks(record)
    assert flying[0]["controller"] == "policy" and flying[-1]["controller"] == "policy"


def test_the_learned_tilt_rotor_climbs_straight_and_tracks_the_square_close_to_its_path(tmp_path):
    record, metrics = fly(tmp_path, "square", vehicle="tiltrotor")
    assert metrics.completed and metrics.policy_share == pytest.approx(1.0)
    climbing = [t["state"]["position_m"] for t in record.topic("/tick")
                if t["controller"] == "policy" and t["mission"] and t["mission"]["current"] == 0]
    assert climbing and max(math.hypot(p[0], p[1]) for p in climbing) < 0.35   # 0.42-0.53 m before moving goals
    assert metrics.cross_track_p95_m < 0.35, metrics                            # 0.46-0.52 m before
    assert metrics.touchdown_speed_mps is None or metrics.touchdown_speed_mps <= 0.5
    assert metrics.landing_error_m < 0.25


def test_the_learned_quadcopter_rides_out_a_push_on_noisy_sensors_on_the_policy_and_its_path(tmp_path):
    """The flight grid's gust (8 N for 0.5 s) along the square's first leg, which the quadcopter
    shipped before stop 44 handed to the PID on the speed envelope (87% policy): trained on
    pushes, it stays inside the envelope and within the path and landing targets."""
    record, metrics = fly(tmp_path, "square", GRID_GUST)
    assert metrics.completed and metrics.landed
    flying = flying_ticks(record)
    handed_over = [(t["time_s"], t["reason"]) for t in flying if t["controller"] == "pid"]
    assert not handed_over, handed_over[:3]       # lockstep: no deadline can be missed
    assert metrics.cross_track_p95_m < 0.3 and metrics.landing_error_m < 0.2, metrics


def test_the_learned_tilt_rotor_rides_out_a_push_through_a_30_ms_link_on_the_policy(tmp_path):
    """The flight grid's gust (8 N for 0.5 s, 0.54 g), which the tilt-rotor shipped before stop 43
    handed to the PID through this link (26% policy): trained on pushes, it stays in the envelope."""
    record, metrics = fly(tmp_path, "square", *REAL_TIME_30_MS, GRID_GUST, vehicle="tiltrotor")
    assert metrics.completed and metrics.landed
    flying = flying_ticks(record)
    outside = [(t["time_s"], t["reason"]) for t in flying if t["controller"] == "pid" and "deadline" not in t["reason"]]
    assert not outside, outside[:3]               # only a missed deadline on a busy machine may hand over
    assert metrics.cross_track_p95_m < 0.3 and metrics.landing_error_m < 0.2, metrics


def test_the_learned_tilt_rotor_keeps_the_square_within_0_3_m_of_its_path_through_a_push_across_it(tmp_path):
    """On the true state the grid's gust (8 N east for 0.5 s) comes on the square's second leg,
    which runs north: the tilt-rotor shipped from stop 43 to 45 was carried 0.368 m off the path
    there (p95; the PID 0.24 m). The one shipped since keeps within 0.278 m, on the policy."""
    record, metrics = fly(tmp_path, "square", "--estimator", "truth", GRID_GUST, vehicle="tiltrotor")
    assert metrics.completed and metrics.landed
    flying = flying_ticks(record)
    handed_over = [(t["time_s"], t["reason"]) for t in flying if t["controller"] == "pid"]
    assert not handed_over, handed_over[:3]       # lockstep: no deadline can be missed
    start_s, duration_s = map(float, DEFAULT_GUST.split(",")[:2])
    pushed = [t for t in flying if start_s <= t["time_s"] <= start_s + duration_s]
    assert pushed and {t["mission"]["current"] for t in pushed} == {2}, "the push should come on the second leg"
    assert metrics.cross_track_p95_m < 0.3, metrics
