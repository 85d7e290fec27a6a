"""The command-line program, run as a user runs it: real processes, real files."""

import re
import subprocess
import sys
from pathlib import Path

import pytest

from learn.recipes import CONFIG_DIR, FLIGHT_RECIPES
from vectorpilot_cli.main import COMMANDS

VECTORPILOT = [sys.executable, "-m", "vectorpilot"]
# the `vectorpilot` script pip installed beside this Python, and the module form scripts may use
PROGRAMS = {"script": [str(Path(sys.executable).with_name("vectorpilot"))], "module": VECTORPILOT}


def run(args, timeout=120):
    return subprocess.run(args, capture_output=True, text=True, timeout=timeout)


def test_hover_flies_a_thrown_start_to_the_goal_and_writes_a_plot(tmp_path):
    plot = tmp_path / "flight.png"
    result = run([*VECTORPILOT, "hover", "--vehicle", "tiltrotor", "--seed", "1", "--plot", str(plot)])
    assert result.returncode == 0, result.stderr
    assert "reached            within 0.2 m" in result.stdout
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_hover_exit_code_reports_a_failed_flight():
    result = run([*VECTORPILOT, "hover", "--vehicle", "quadcopter", "--seconds", "0.05"])
    assert result.returncode == 1
    assert "reached            no" in result.stdout


def test_model_prints_the_compiled_vehicle():
    result = run([*VECTORPILOT, "model", "--vehicle", "tiltrotor"])
    assert result.returncode == 0, result.stderr
    assert "total mass           1.5000 kg" in result.stdout
    assert "tilt range           -1.0472 to +1.0472 rad" in result.stdout


def test_hover_flies_the_shipped_policy():
    result = run([*VECTORPILOT, "hover", "--vehicle", "quadcopter", "--controller", "policy", "--seconds", "4"])
    assert result.returncode == 0, result.stderr
    assert "quadcopter (policy quadcopter.npz" in result.stdout


def test_a_hover_score_through_the_flight_conditions_says_the_delay_and_the_p95_error():
    result = run([*VECTORPILOT, "hover", "--vehicle", "quadcopter", "--controller", "pid", "--trials", "2",
                  "--workers", "1", "--delay-ms", "10"])
    assert result.returncode == 0, result.stderr
    assert "through a 10 ms link (1 period) on sensor noise" in result.stdout
    assert "reached 0.2 m in 2/2 training starts" in result.stdout
    assert re.search(r"final distance median [\d.]+ mm, p95 [\d.]+ mm", result.stdout), result.stdout


def test_a_hover_score_lists_the_starts_it_lost_and_whether_the_pid_keeps_them(tmp_path):
    from learn.export import export_policy
    from learn.networks import QuadActor

    untrained = export_policy(QuadActor(), tmp_path / "untrained.npz")
    result = run([*VECTORPILOT, "hover", "--vehicle", "quadcopter", "--controller", "policy", "--policy", str(untrained),
                  "--trials", "2", "--workers", "1", "--lost"])
    assert result.returncode == 0, result.stderr
    assert "reached 0.2 m in 0/2 training starts" in result.stdout
    assert "left the cube 2; no final distance (every start left the cube)" in result.stdout, result.stdout
    lost = [line for line in result.stdout.splitlines() if line.startswith("  start ")]
    assert [line.split(":")[0].split()[-1] for line in lost] == ["0", "1"], result.stdout
    assert all("m from the goal" in line and "deg from level" in line and line.endswith("the PID reaches it")
               for line in lost), lost


def test_bench_env_prints_rates_beside_raw_mj_step():
    result = run([*VECTORPILOT, "bench", "env", "--repeats", "1", "--seconds", "0.2", "--vehicle", "tiltrotor"])
    assert result.returncode == 0, result.stderr
    header, row = result.stdout.strip().splitlines()[-2:]
    assert "raw mj_step" in header and "vector/raw" in header
    name, raw, single, vector, ratio, _ = row.split()
    assert name == "tiltrotor"
    raw_rate, vector_rate = (float(value.replace(",", "")) for value in (raw, vector))
    assert raw_rate > 0 and vector_rate > 0
    assert ratio.endswith("%")
    assert float(ratio.rstrip("%")) == pytest.approx(100 * vector_rate / raw_rate, abs=1)


def test_bench_lockstep_prints_the_rate_beside_the_ping_pong_around_it():
    result = run([*VECTORPILOT, "bench", "lockstep", "--repeats", "1", "--seconds", "2", "--vehicle", "quadcopter"])
    assert result.returncode == 0, result.stderr
    header, row = result.stdout.strip().splitlines()[-2:]
    assert "ping-pong/s" in header and "ticks/ping-pong" in header
    name, ticks, real_time, pong, ratio = row.split()
    assert name == "quadcopter" and real_time.endswith("x")
    ticks_rate, pong_rate = (float(value.replace(",", "")) for value in (ticks, pong))
    assert ticks_rate > 0 and pong_rate > 0
    assert float(ratio.rstrip("%")) == pytest.approx(100 * ticks_rate / pong_rate, abs=1)


@pytest.mark.parametrize("text", ["mass_kg: 1.5\nkind: tiltrotor\nwings: 2\n", "kind: [\n"])
def test_bad_vehicle_file_gets_a_one_line_error(tmp_path, text):
    path = Path(tmp_path) / "bad.yaml"
    path.write_text(text)
    result = run([*VECTORPILOT, "model", "--vehicle", str(path)])
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1
    assert str(path) in result.stderr


def test_bench_inference_prints_numpy_beside_onnxruntime_and_torch():
    result = run([*VECTORPILOT, "bench", "inference", "--vehicle", "quadcopter", "--repeats", "1"])
    assert result.returncode == 0, result.stderr
    rows = [line.split() for line in result.stdout.splitlines()[2:]]
    assert [r[:2] for r in rows] == [["quadcopter", "numpy"], ["quadcopter", "onnxruntime"], ["quadcopter", "torch"]]
    assert all(float(r[2]) > 0 for r in rows)


@pytest.mark.parametrize("program", PROGRAMS)
@pytest.mark.parametrize("command", COMMANDS)
def test_every_subcommand_prints_its_help(program, command):
    result = run([*PROGRAMS[program], command, "--help"])
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith(f"usage: vectorpilot {command} ")


def test_train_help_names_every_bundled_recipe_and_experiment_help_the_flight_recipes():
    train = " ".join(run([*VECTORPILOT, "train", "--help"]).stdout.split())
    assert all(f"{recipe.stem}," in train for recipe in sorted(CONFIG_DIR.glob("*.yaml")))
    experiment = " ".join(run([*VECTORPILOT, "experiment", "--help"]).stdout.split())
    assert all(f"on {recipe} " in experiment or f"on {recipe}," in experiment for recipe in FLIGHT_RECIPES.values())


@pytest.mark.parametrize("package", ["sitl", "autopilot"])
def test_each_process_prints_its_help_on_its_own_parser(package):
    result = run([sys.executable, "-m", package, "--help"])
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith(f"usage: {package} ")


def one_line_error(result) -> str:
    assert result.returncode == 2
    assert result.stdout == ""
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    return lines[0]


@pytest.mark.parametrize("argv, reason", [([], "required: COMMAND"), (["--nosuch"], "required: COMMAND"),
                                          (["nosuch"], "invalid choice: 'nosuch'")])
def test_a_missing_or_unknown_subcommand_is_one_line_and_exit_code_2(argv, reason):
    line = one_line_error(run([*VECTORPILOT, *argv]))
    assert line.startswith("vectorpilot: ") and line.endswith("(see vectorpilot --help)")
    assert reason in line


@pytest.mark.parametrize("command", COMMANDS)
def test_a_bad_option_is_one_line_naming_the_subcommand_and_exit_code_2(command):
    line = one_line_error(run([*VECTORPILOT, command, "--no-such-option"]))
    assert line.startswith(f"vectorpilot {command}: ") and line.endswith(f"(see vectorpilot {command} --help)")


def test_a_bad_option_is_named_in_the_error():
    line = one_line_error(run([*VECTORPILOT, "fly", "--no-such-option"]))
    assert line == "vectorpilot fly: unrecognized arguments: --no-such-option (see vectorpilot fly --help)"


def test_fly_refuses_an_unknown_mission_naming_the_bundled_ones(tmp_path):
    line = one_line_error(run([*VECTORPILOT, "fly", "nowhere", "--out", str(tmp_path / "out")]))
    assert line == "fly: nowhere: no such file and no bundled mission of that name " \
                   "(bundled: headings, hover, paper_tour, square, survey)"
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("command", [["fly", "square"], ["bench", "flights", "--controllers", "policy"]])
def test_a_flight_asked_to_fly_a_missing_or_other_vehicles_policy_is_refused_before_it_starts(tmp_path, command):
    from autopilot.control.policy import shipped_policy

    missing = tmp_path / "policy.npz"
    error = one_line_error(run([*VECTORPILOT, *command, "--vehicle", "tiltrotor", "--policy", str(missing),
                                "--out", str(tmp_path / "out")]))
    assert str(missing) in error and "no such policy file" in error
    error = one_line_error(run([*VECTORPILOT, *command, "--vehicle", "tiltrotor", "--policy",
                                str(shipped_policy("quadcopter")), "--out", str(tmp_path / "out")]))
    assert "policy drives 4 actuators, the tiltrotor has 8" in error
    assert not (tmp_path / "out").exists()
