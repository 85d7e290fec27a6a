"""The command-line program, run as a user runs it: real processes, real files."""

import subprocess
import sys
from pathlib import Path

import pytest

VECTORPILOT = [sys.executable, "-m", "vectorpilot"]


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


def test_bench_env_prints_rates_beside_raw_mj_step():
    result = run([*VECTORPILOT, "bench", "env", "--repeats", "1", "--seconds", "0.2", "--vehicle", "tiltrotor"])
    assert result.returncode == 0, result.stderr
    header, row = result.stdout.strip().splitlines()[-2:]
    assert "raw mj_step" in header and "vector/raw" in header
    name, raw, single, vector, ratio, _ = row.split()
    assert name == "tiltrotor"
    assert float(raw.replace(",", "")) > float(vector.replace(",", "")) > 0
    assert ratio.endswith("%")


@pytest.mark.parametrize("text", ["mass_kg: 1.5\nkind: tiltrotor\nwings: 2\n", "kind: [\n"])
def test_bad_vehicle_file_gets_a_one_line_error(tmp_path, text):
    path = Path(tmp_path) / "bad.yaml"
    path.write_text(text)
    result = run([*VECTORPILOT, "model", "--vehicle", str(path)])
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1
    assert str(path) in result.stderr


def test_bench_inference_prints_numpy_beside_torch():
    result = run([*VECTORPILOT, "bench", "inference", "--vehicle", "quadcopter"])
    assert result.returncode == 0, result.stderr
    rows = [line.split() for line in result.stdout.splitlines()[2:]]
    assert [r[:2] for r in rows] == [["quadcopter", "numpy"], ["quadcopter", "torch"]]
    assert all(float(r[2]) > 0 for r in rows)
