"""`vectorpilot sweep`: a tiny grid on Ray Tune writes its table and a best.yaml that train takes;
a trial whose worker process is killed resumes from its checkpoint to the result it would have
had; the same sweep on a two-node loopback cluster gives the same figures; bad specs and an
unreachable address are one-line errors with exit code 2."""

import csv
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import yaml

from learn.ppo import load_config
from learn.sweep import TrialJob, load_spec, setting_config, trial_figures
from vectorpilot_cli.main import main

VECTORPILOT = str(Path(sys.executable).with_name("vectorpilot"))
TINY_BASE = {"total_steps": 8192, "num_envs": 4, "num_steps": 64, "minibatch_size": 128, "update_epochs": 2,
             "sigma": "scheduled", "init_sigma": 0.4, "final_sigma": 0.1, "train_max_steps": 300}
TINY_SPEC = {"base": "tiny_base.yaml", "vehicle": "quadcopter", "search": "grid",
             "space": {"learning_rate": [0.001, 0.0003]}, "seeds": [3], "selection_trials": 3, "checkpoint_every": 2}
RUN_DEPENDENT = ("seconds", "resumed_from_step")   # wall time, and where a trial happened to restart


def write_spec(folder: Path, **changes) -> Path:
    (folder / "tiny_base.yaml").write_text(yaml.safe_dump(TINY_BASE))
    path = folder / f"tiny_{len(list(folder.glob('tiny_*.yaml')))}.yaml"
    path.write_text(yaml.safe_dump({**TINY_SPEC, **changes}))
    return path


def table(out: Path) -> list[dict]:
    return list(csv.DictReader((out / "sweep.csv").open()))


def figures(out: Path) -> list[dict]:
    return [{k: v for k, v in row.items() if k not in RUN_DEPENDENT} for row in table(out)]


def descendants(pid: int) -> list[int]:
    children = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        children.setdefault(int(fields[1]), []).append(int(stat.parent.name))
    found, todo = [], [pid]
    while todo:
        for child in children.get(todo.pop(), []):
            found.append(child)
            todo.append(child)
    return found


def kill_a_trial_worker(sweep: subprocess.Popen, trials: Path, timeout_s: float = 180) -> str:
    """SIGKILL the Ray worker running a trial (its process title ray::ImplicitFunc, its working
    folder named after the trial) once two of that trial's checkpoints are in the sweep's storage
    (the worker writes them there; by the second, Tune has taken the first as the trial's)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and sweep.poll() is None:
        for pid in descendants(sweep.pid):
            try:
                title = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")[0]
                trial = Path(os.readlink(f"/proc/{pid}/cwd")).name
            except OSError:
                continue
            if title.startswith(b"ray::ImplicitFunc") and len(list((trials / trial).glob("checkpoint_*"))) >= 2:
                os.kill(pid, signal.SIGKILL)
                return trial
        time.sleep(0.05)
    raise AssertionError("no trial worker with a checkpoint to kill")


@pytest.fixture(scope="module")
def embedded(tmp_path_factory):
    """The tiny sweep on the embedded Ray, one trial's worker killed after its first checkpoint; each
    trial's physics on one thread (the straight run it is compared with takes the default: two where
    two cores are free)."""
    folder = tmp_path_factory.mktemp("sweep")
    spec, out = write_spec(folder), folder / "embedded"
    sweep = subprocess.Popen([VECTORPILOT, "sweep", str(spec), "--out", str(out), "--workers", "2", "--physics-threads", "1"],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        killed = kill_a_trial_worker(sweep, out / "tune" / "sweep")
        stdout, stderr = sweep.communicate(timeout=300)
    finally:
        if sweep.poll() is None:
            sweep.kill()
            sweep.wait()
    return SimpleNamespace(spec=spec, out=out, killed=killed, returncode=sweep.returncode, stdout=stdout, stderr=stderr)


def test_a_sweep_writes_its_table_and_a_best_yaml_that_train_takes(embedded):
    assert embedded.returncode == 0, embedded.stderr
    rows = table(embedded.out)
    assert [(r["trial"], float(r["learning_rate"]), r["seed"], r["of"], r["steps"]) for r in rows] == \
        [("setting0-seed3", 0.001, "3", "3", "8192"), ("setting1-seed3", 0.0003, "3", "3", "8192")]
    assert "## Settings over seeds" in (embedded.out / "sweep.md").read_text()
    progress = [line for line in embedded.stdout.splitlines() if line.startswith("sweep: ") and "reached" in line]
    assert len(progress) == 2
    assert "Configuration for experiment" not in embedded.stdout + embedded.stderr  # Tune kept quiet
    mean = {r["trial"]: (-int(r["reached"]), float(r["median_final_m"]) if r["median_final_m"] != "nan" else np.inf)
            for r in rows}
    chosen = rows[min(range(len(rows)), key=lambda i: (mean[rows[i]["trial"]], i))]
    spec = load_spec(embedded.spec)
    assert load_config(str(embedded.out / "best.yaml")) == setting_config(spec.base, {"learning_rate": float(chosen["learning_rate"])})
    assert f"best: setting {chosen['setting']} (learning_rate={chosen['learning_rate']})" in embedded.stdout


def test_a_trial_whose_worker_is_killed_resumes_from_its_checkpoint_to_the_result_it_would_have_had(embedded, tmp_path):
    assert embedded.returncode == 0, embedded.stderr
    row = next(r for r in table(embedded.out) if r["trial"] == embedded.killed)
    assert int(row["resumed_from_step"]) > 0
    assert "its worker was lost; resuming from its last checkpoint" in embedded.stdout
    spec = load_spec(embedded.spec)
    job = TrialJob(spec.base, spec.vehicle, spec.selection_trials, spec.checkpoint_every)
    straight, _ = trial_figures(job, {"learning_rate": float(row["learning_rate"])}, 3, None, None, tmp_path / "policy.npz")
    assert {k: str(v) for k, v in straight.items() if k not in RUN_DEPENDENT} == \
        {k: row[k] for k in straight if k not in RUN_DEPENDENT}
    resumed, reference = np.load(embedded.out / "policies" / f"{embedded.killed}.npz"), np.load(tmp_path / "policy.npz")
    for name in reference.files:
        np.testing.assert_array_equal(resumed[name], reference[name], err_msg=name)


def test_the_same_sweep_on_a_two_node_cluster_gives_the_same_figures(embedded, ray_cluster, tmp_path):
    out = tmp_path / "cluster"
    done = ray_cluster.vectorpilot(["sweep", str(embedded.spec), "--out", str(out)], timeout=300)
    assert done.returncode == 0, done.stderr
    assert figures(out) == figures(embedded.out)
    for trial in (r["trial"] for r in table(out)):
        a, b = np.load(out / "policies" / f"{trial}.npz"), np.load(embedded.out / "policies" / f"{trial}.npz")
        for name in a.files:
            np.testing.assert_array_equal(a[name], b[name], err_msg=f"{trial}: {name}")


@pytest.mark.parametrize("changes, message", [
    ({"serach": "grid"}, "unknown key 'serach'"),
    ({"space": {"gamma": [0.9, 1.5]}}, "space.gamma: 1.5 is above the maximum 1"),
    ({"space": {"gama": [0.9]}}, "space: 'gama' is not a PPOConfig field"),
    ({"base": "fastest"}, "base: no recipe 'fastest' (bundled: fast, flight, flight_gusts, flight_tiltrotor, flight_tiltrotor_gusts, flight_tiltrotor_long, paper; or a PPO YAML file)"),
    ({"search": "random", "space": {"learning_rate": {"uniform": [1e-4, 2.0]}}, "samples": 2},
     "space.learning_rate: 2 is above the maximum 1"),
])
def test_a_bad_spec_is_a_one_line_error_with_exit_code_2(tmp_path, capsys, changes, message):
    spec = write_spec(tmp_path, **changes)
    assert main(["sweep", str(spec), "--out", str(tmp_path / "out")]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"vectorpilot sweep: {spec}: ") and message in lines[0], lines


def test_an_unreachable_address_is_a_one_line_error_with_exit_code_2(tmp_path, capsys):
    spec = write_spec(tmp_path)
    assert main(["sweep", str(spec), "--out", str(tmp_path / "out"), "--address", "127.0.0.1:9"]) == 2
    assert capsys.readouterr().err.strip().splitlines() == \
        ["vectorpilot sweep: no Ray cluster answers at 127.0.0.1:9 (Connection refused)"]


def test_a_bundled_spec_is_found_by_name_and_steps_override_its_length():
    spec = load_spec("paper_table2", steps=150_000)
    assert (spec.base_name, spec.vehicle, spec.seeds, spec.base.total_steps) == ("paper", "quadcopter", (0, 1, 2), 150_000)
    assert spec.settings == ({"control_substeps": 1, "sigma": "constant"}, {"control_substeps": 1, "sigma": "learned"},
                             {"control_substeps": 5, "sigma": "constant"}, {"control_substeps": 5, "sigma": "learned"})
    assert load_spec("paper_table2").base.total_steps == 2_000_000


def test_a_random_search_draws_the_same_valid_settings_every_time(tmp_path):
    space = {"learning_rate": {"loguniform": [1e-4, 3e-3]}, "minibatch_size": {"loguniform": [64, 256]},
             "gamma": {"uniform": [0.95, 0.999]}, "sigma": ["learned", "scheduled"]}
    spec = load_spec(write_spec(tmp_path, search="random", samples=6, space=space))
    assert spec.settings == load_spec(write_spec(tmp_path, search="random", samples=6, space=space)).settings
    assert spec.settings != load_spec(write_spec(tmp_path, search="random", samples=6, space=space, sample_seed=1)).settings
    for setting in spec.settings:
        cfg = spec.config(setting)
        assert 1e-4 <= cfg.learning_rate <= 3e-3 and 0.95 <= cfg.gamma <= 0.999 and cfg.sigma in ("learned", "scheduled")
        assert isinstance(cfg.minibatch_size, int) and 64 <= cfg.minibatch_size <= 256
    assert len(spec.trials()) == 6 * len(spec.seeds)
