"""`vectorpilot campaign`: a tiny campaign of real lockstep flights on the embedded Ray and on a
two-node loopback cluster (the same outcomes), the failing case's folder kept and the passing
one's not, one-line errors for bad specs and addresses, and the bundled fault files and specs."""

import csv
import subprocess
import sys

import pytest

from sitl.faults import SimulatorFaults
from vectorpilot.config import ConfigError, load_yaml
from vectorpilot_cli.campaign import BUNDLED_FAULTS, bundled_campaigns, bundled_faults, cases, load_spec

OUTCOME = ("case", "completed", "reached", "failsafes", "problem")


def tiny_spec(folder):
    """The hover mission on the quadcopter, healthy and with its front motor dead from the start."""
    (folder / "dead_motor.yaml").write_text("vehicle:\n  motor_thrust_scale: [0.0, 1.0, 1.0, 1.0]\n")
    spec = folder / "tiny.yaml"
    spec.write_text(f"missions: [hover]\nvehicles: [quadcopter]\nfaults: [none, {folder / 'dead_motor.yaml'}]\n"
                    "timeout_s: 20\n")
    return spec


def campaign(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "vectorpilot", "campaign", *args], capture_output=True, text=True,
                          timeout=300, cwd=cwd)


@pytest.fixture(scope="module")
def embedded(tmp_path_factory):
    folder = tmp_path_factory.mktemp("campaign")
    spec, out = tiny_spec(folder), folder / "out"
    done = campaign(str(spec), "--out", str(out), "--workers", "2")
    return spec, out, done


def rows_of(out):
    return list(csv.DictReader(open(out / "campaign.csv")))


def test_a_tiny_campaign_writes_a_row_per_case_with_its_outcome(embedded):
    _, out, done = embedded
    assert done.returncode == 0, done.stdout + done.stderr
    healthy, dead = rows_of(out)
    assert (healthy["mission"], healthy["vehicle"], healthy["faults"], healthy["wind_n"], healthy["seed"]) == \
        ("hover", "quadcopter", "none", "none", "0")
    assert healthy["completed"] == "True" and healthy["reached"] == "3/3" and healthy["failsafes"] == "0"
    assert healthy["problem"] == "" and healthy["log"] == ""
    assert float(healthy["policy_share"]) > 0.9 and float(healthy["landing_error_m"]) < 0.5
    assert 12.0 <= float(healthy["simulated_s"]) < 20.0 and float(healthy["wall_s"]) > 0
    assert dead["faults"].endswith("dead_motor.yaml")
    assert dead["completed"] == "False" and dead["reached"] == "0/3" and dead["failsafes"] == "1"
    assert "no control margin: disarming" in dead["failsafe_events"]
    assert dead["problem"] == "the vehicle disarmed after 0 of 3 items"
    table = (out / "campaign.md").read_text()
    assert "| 000 | hover | quadcopter | none | none | 0 | yes | 3/3 | 0 |" in table
    assert "2 flights on 2 workers (embedded Ray)" in table
    assert "campaign: 2 cases, 1 completed, 1 failing" in done.stdout
    assert f"campaign: failing: {dead['case']}: the vehicle disarmed after 0 of 3 items" in done.stdout


def test_a_failing_case_keeps_its_folder_and_a_passing_one_does_not(embedded):
    _, out, _ = embedded
    healthy, dead = rows_of(out)
    assert not (out / healthy["case"]).exists()
    kept = out / dead["case"]
    assert dead["log"] == str(kept)
    for name in ("flight.mcap", "autopilot_summary.json", "sitl_summary.json", "sitl.log", "autopilot.log", "fly.txt",
                 "faults.yaml", "mission.plan"):
        assert (kept / name).stat().st_size > 0, name
    assert "motor_thrust_scale: [0.0, 1.0, 1.0, 1.0]" in (kept / "faults.yaml").read_text()


def test_the_campaign_on_a_two_node_cluster_has_the_same_outcomes_and_keeps_every_log_if_asked(embedded, ray_cluster,
                                                                                                 tmp_path):
    spec, local, _ = embedded
    out = tmp_path / "out"
    done = ray_cluster.vectorpilot(["campaign", str(spec), "--out", str(out), "--keep-logs"], timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "on the Ray cluster at" in done.stdout
    rows = rows_of(out)
    assert [[row[k] for k in OUTCOME] for row in rows] == [[row[k] for k in OUTCOME] for row in rows_of(local)]
    for row in rows:
        assert row["log"] == str(out / row["case"]) and (out / row["case"] / "flight.mcap").is_file()


@pytest.mark.parametrize("text, message", [
    ("missions: [hover]\nvehicle: [quadcopter]\n", "unknown key 'vehicle' (known: missions, vehicles,"),
    ("vehicles: [quadcopter]\n", "missing key 'missions'"),
    ("missions: hover\n", "missions: expected a non-empty list, got 'hover'"),
    ("missions: [nowhere]\n", "missions: nowhere: no such file and no bundled mission of that name"),
    ("missions: [hover]\nvehicles: [hexacopter]\n", "vehicles: unknown vehicle 'hexacopter'"),
    ("missions: [hover]\nfaults: [stuck_rudder]\n", "faults: stuck_rudder: no such file and no bundled fault file"),
    ("missions: [hover]\nwind: [[1, 2]]\n", "wind: expected none or [FX, FY, FZ] in N"),
    ("missions: [hover]\nseeds: [-1]\n", "seeds: expected a non-negative integer seed, got -1"),
    ("missions: [hover]\ncontroller: mpc\n", "controller: 'mpc' is not one of policy, pid"),
    ("missions: [hover]\ntimeout_s: 0\n", "timeout_s: expected a positive number of seconds, got 0"),
])
def test_a_bad_spec_is_a_one_line_error_naming_the_key(tmp_path, text, message):
    spec = tmp_path / "bad.yaml"
    spec.write_text(text)
    with pytest.raises(ConfigError) as error:
        load_spec(str(spec))
    assert str(error.value).startswith(f"{spec}: ") and message in str(error.value)
    assert "\n" not in str(error.value)


def test_the_command_exits_2_with_one_line_for_a_bad_spec_and_for_an_unreachable_address(tmp_path):
    (tmp_path / "bad.yaml").write_text("missions: [hover]\nwind: [gale]\n")
    done = campaign("bad.yaml", "--out", str(tmp_path / "out"), cwd=tmp_path)
    assert done.returncode == 2 and done.stdout == ""
    assert done.stderr.strip().splitlines() == [
        "vectorpilot campaign: bad.yaml: wind: expected none or [FX, FY, FZ] in N (each within +-100), got 'gale'"]
    done = campaign("quick", "--out", str(tmp_path / "out"), "--address", "127.0.0.1:9", cwd=tmp_path)
    assert done.returncode == 2 and done.stdout == ""
    assert done.stderr.strip().splitlines() == [
        "vectorpilot campaign: no Ray cluster answers at 127.0.0.1:9 (Connection refused)"]
    assert not (tmp_path / "out" / "campaign.csv").exists()


def test_every_bundled_fault_file_loads_and_injects_a_fault():
    assert bundled_faults() == ["gusts", "lossy_link", "stuck_tilt_servo", "weak_motor"]
    for name in bundled_faults():
        faults = load_yaml(SimulatorFaults, BUNDLED_FAULTS / f"{name}.yaml")
        assert faults != SimulatorFaults(), name
    servo = load_yaml(SimulatorFaults, BUNDLED_FAULTS / "stuck_tilt_servo.yaml").vehicle
    assert servo.faulty_servos == ("front",) and servo.servo_accept_probability == 0.4
    motor = load_yaml(SimulatorFaults, BUNDLED_FAULTS / "weak_motor.yaml").vehicle
    assert motor.motor_thrust_scale == (0.7, 1.0, 1.0, 1.0) and motor.faults_from_s == 5.0
    link = load_yaml(SimulatorFaults, BUNDLED_FAULTS / "lossy_link.yaml").link
    assert (link.loss_probability, link.delay_ms, link.jitter_ms) == (0.05, 10.0, 2.0)


def test_bundled_campaigns_are_found_by_name_and_fly_the_bundled_fault_files():
    assert {"bundled", "quick"} <= set(bundled_campaigns())
    spec = load_spec("bundled")
    assert set(spec.faults) == {"none", *bundled_faults()} and set(spec.vehicles) == {"quadcopter", "tiltrotor"}
    flights = cases(spec)
    assert len(flights) == len(spec.missions) * 2 * len(spec.faults) and len({c.name for c in flights}) == len(flights)
    quick = {(c.mission, c.vehicle, c.faults) for c in cases(load_spec("quick"))}
    assert quick <= {(c.mission, c.vehicle, c.faults) for c in flights}
