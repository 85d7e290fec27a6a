"""`vectorpilot bench flights` end to end: the smallest case flown through both processes, its table and CSV row."""

import csv
import subprocess
import sys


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
    assert 0.2 < float(row["touchdown_speed_mps"]) < 0.45    # the PID's last metre crawls at MPC_LAND_CRWL, 0.3 m/s
    assert float(row["landing_error_m"]) < 0.05
    assert row["heading_error_p95_deg"] == ""                # the hover mission commands no yaw
    table = (out / "flights.md").read_text()
    assert "Command: `vectorpilot bench flights --missions=hover --vehicle=quadcopter --controllers=pid" in table
    assert "| hover | quadcopter | pid | lockstep | truth | 0 | no | yes | 3/3 | 0% |" in table
    assert (out / "hover_quadcopter_pid_lockstep_truth_nodelay_calm" / "flight.mcap").is_file()
