"""Exact resume: a pickled environment steps on as the original does, and a training run killed
after an update and resumed from its checkpoint in a new process ends with the policy of the
run that never stopped."""

import csv
import dataclasses
import pickle
import subprocess
import sys

import numpy as np
import pytest
import torch
import yaml

from learn.envs import HoverVecEnv
from learn.export import export_policy
from learn.ppo import load_config, train, training_task
from learn.recipes import CONFIG_DIR
from vectorpilot.vehicle import load_vehicle
from vectorpilot_cli.main import main

# The flight recipe (delay pipeline, sensing noise, ground contacts, randomised dynamics) made tiny.
TINY_FLIGHT = dict(total_steps=4 * 32 * 6, num_envs=4, num_steps=32, minibatch_size=64, update_epochs=2,
                   checkpoint_every=2, normalize_obs=True)


@pytest.mark.parametrize("vehicle, replay", [("quadcopter", 0.0), ("tiltrotor", 0.0), ("tiltrotor", 0.5)])
def test_a_pickled_flight_environment_steps_on_exactly_as_the_original(vehicle, replay):
    cfg = load_config("flight")
    params = load_vehicle(vehicle)
    task = dataclasses.replace(training_task(cfg), so3_episodes=0) if replay else training_task(cfg)
    env = HoverVecEnv(4, params, task=task, conditions=dataclasses.replace(cfg.flight, failed_start_replay=replay))
    env.reset(seed=11)
    actions = np.random.default_rng(0)
    for _ in range(50):
        env.step(actions.uniform(-1, 1, (4, params.n_actuators)))
    blob = pickle.dumps(env)
    assert len(blob) < 200_000, f"{len(blob):,} bytes"
    copy = pickle.loads(blob)
    for step in range(1500):
        action = actions.uniform(-1, 1, (4, params.n_actuators))
        original, copied = env.step(action), copy.step(action)
        for a, b in zip(original[:4], copied[:4]):
            np.testing.assert_array_equal(a, b, err_msg=f"step {step}")
    assert env.core.episodes.min() > 12  # many resets: ground starts, delays and biases drawn again
    if replay:
        assert len(copy.core.failed_starts) > 12 and len(env.core.failed_starts) == len(copy.core.failed_starts)
    np.testing.assert_array_equal(env.vehicles.qpos, copy.vehicles.qpos)
    assert [m.body_mass.tolist() for m in env.vehicles.models] == [m.body_mass.tolist() for m in copy.vehicles.models]


def _metrics(path):
    rows = list(csv.DictReader(path.open()))
    return [{k: v for k, v in r.items() if k not in ("seconds", "steps_per_s")} for r in rows]


def test_a_run_killed_after_an_update_and_resumed_in_a_new_process_ends_with_the_uninterrupted_policy(tmp_path):
    config = tmp_path / "tiny_flight.yaml"
    config.write_text(yaml.safe_dump({**yaml.safe_load((CONFIG_DIR / "flight.yaml").read_text()), **TINY_FLIGHT}))
    whole = train(load_vehicle("quadcopter"), load_config(str(config)), seed=4, out_dir=tmp_path / "whole")
    export_policy(whole.agent.actor, tmp_path / "whole" / "policy.npz", ground=True)
    # The same run, killed outright after its 5th update (its last checkpoint: after the 4th).
    stopped = tmp_path / "stopped"
    killer = ("import os, signal, sys\n"
              "from pathlib import Path\n"
              "from learn.ppo import load_config, train\n"
              "from vectorpilot.vehicle import load_vehicle\n"
              "def stop(row):\n"
              "    if row['update'] == 5:\n"
              "        os.kill(os.getpid(), signal.SIGKILL)\n"
              f"train(load_vehicle('quadcopter'), load_config(sys.argv[1]), seed=4, out_dir=Path(sys.argv[2]), on_update=stop)\n")
    killed = subprocess.run([sys.executable, "-c", killer, str(config), str(stopped)], capture_output=True, timeout=120)
    assert killed.returncode == -9
    assert [r["update"] for r in _metrics(stopped / "metrics.csv")] == ["1", "2", "3", "4", "5"]
    resumed = subprocess.run([sys.executable, "-m", "vectorpilot", "train", "--no-progress",
                              "--resume", str(stopped / "checkpoint.pt")], capture_output=True, text=True, timeout=120)
    assert resumed.returncode == 0, resumed.stderr
    assert f"policy     {stopped / 'policy.npz'}" in resumed.stdout
    a, b = np.load(tmp_path / "whole" / "policy.npz"), np.load(stopped / "policy.npz")
    assert sorted(a.files) == sorted(b.files)
    for name in a.files:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)
    # The metrics continue the run: the 5th update's row of the killed process replaced, not doubled.
    assert _metrics(stopped / "metrics.csv") == _metrics(tmp_path / "whole" / "metrics.csv")
    assert len(_metrics(stopped / "metrics.csv")) == 6


def test_resume_refuses_other_settings_than_the_run_trains_with(tmp_path, capsys):
    cfg = dataclasses.replace(load_config("fast"), total_steps=8 * 16 * 2, num_envs=8, num_steps=16,
                              minibatch_size=64, update_epochs=1)
    train(load_vehicle("quadcopter"), cfg, seed=0, out_dir=tmp_path)
    checkpoint = str(tmp_path / "checkpoint.pt")
    assert main(["train", "--resume", checkpoint, "--config", "paper"]) == 2
    assert capsys.readouterr().err.strip().splitlines() == [f"vectorpilot train: {checkpoint}: the checkpoint's run "
                                                            "trains with num_envs = 8, not 1"]


def test_a_run_on_two_physics_threads_trains_the_policy_of_one_and_resumes_on_either(tmp_path):
    config = tmp_path / "tiny_flight.yaml"
    config.write_text(yaml.safe_dump({**yaml.safe_load((CONFIG_DIR / "flight.yaml").read_text()), **TINY_FLIGHT}))
    cfg, tilt = load_config(str(config)), load_vehicle("tiltrotor")
    checkpoints = []
    one = train(tilt, cfg, seed=3, physics_threads=1, on_checkpoint=checkpoints.append)
    two = train(tilt, cfg, seed=3, physics_threads=2)
    assert pickle.loads(one.checkpoint["envs"]).vehicles.threads == 1
    assert pickle.loads(two.checkpoint["envs"]).vehicles.threads == 2
    resumed = train(tilt, cfg, seed=3, resume=checkpoints[0], physics_threads=2)   # stopped on one, resumed on two
    for other in (two, resumed):
        ours, theirs = one.agent.state_dict(), other.agent.state_dict()
        for name in ours:
            assert torch.equal(ours[name], theirs[name]), name


@pytest.mark.parametrize("command", ["train", "experiment", "sweep"])
@pytest.mark.parametrize("value, reason", [("0", "need at least 1, got 0"), ("two", "'two' is not a whole number of threads")])
def test_a_training_command_refuses_anything_but_a_positive_number_of_physics_threads(capsys, command, value, reason):
    with pytest.raises(SystemExit) as stopped:
        main([command, "--physics-threads", value])
    assert stopped.value.code == 2
    assert capsys.readouterr().err.strip() == (f"vectorpilot {command}: argument --physics-threads: {reason} "
                                               f"(see vectorpilot {command} --help)")
