"""PPO, the paper's networks, developmental transfer and the numpy runtime actor."""

import copy
import csv
import dataclasses
import pickle
import subprocess
import sys

import numpy as np
import pytest
import torch

from autopilot.control.policy import NumpyActor, PolicyController, PolicyError
from learn.export import export_policy, numpy_actor
from learn.networks import QuadActor, TiltActor
from learn.ppo import load_config, train
from learn.transfer import developmental_agent
from vectorpilot.vehicle import load_vehicle

TINY = dict(total_steps=2 * 8 * 32, num_envs=8, num_steps=32, minibatch_size=64, update_epochs=2)


def tiny_config(**changes):
    return dataclasses.replace(load_config("fast"), **{**TINY, **changes})


def test_paper_configuration_is_table_2():
    cfg = load_config("paper")
    assert (cfg.learning_rate, cfg.gamma, cfg.gae_lambda, cfg.clip_coef, cfg.update_epochs, cfg.minibatch_size,
            cfg.vf_coef, cfg.sigma, cfg.init_sigma, cfg.total_steps, cfg.anneal_lr, cfg.adam_betas) == \
        (5e-5, 0.95, 0.95, 0.2, 10, 32, 0.5, "constant", 1.0, 2_000_000, True, (0.9, 0.999))


def test_training_is_deterministic_for_a_seed(params):
    def weights():
        result = train(params, tiny_config(), seed=3)
        return torch.cat([p.detach().flatten() for p in result.agent.parameters()])
    torch.testing.assert_close(weights(), weights(), rtol=0, atol=0)


def test_a_short_training_raises_the_reward():
    """About 15 s: the quadcopter's mean episode reward rises as it learns to stay up."""
    cfg = dataclasses.replace(load_config("fast"), total_steps=400_000, learning_rate=1e-3,
                              minibatch_size=2048, update_epochs=10)
    history = train(load_vehicle("quadcopter"), cfg, seed=0).history
    first = np.mean([row["episode_reward"] for row in history[:5]])
    last = np.mean([row["episode_reward"] for row in history[-5:]])
    assert last > 1.2 * first, f"episode reward {first:.0f} -> {last:.0f}"


def trained_quad():
    return train(load_vehicle("quadcopter"), tiny_config(), seed=1).agent


def test_developmental_transfer_copies_and_freezes_a1_a2_and_copies_the_critic():
    cfg = tiny_config()
    quad = trained_quad()
    dev = developmental_agent(quad, cfg, 0)
    for layer in ("a1", "a2"):
        for name, p in getattr(dev.actor, layer).named_parameters():
            torch.testing.assert_close(p, getattr(quad.actor, layer).get_parameter(name))
            assert not p.requires_grad
    for layer in ("c2", "out"):
        for name, p in getattr(dev.critic, layer).named_parameters():
            torch.testing.assert_close(p, getattr(quad.critic, layer).get_parameter(name))
            assert p.requires_grad
    assert dev.critic.c1.in_features == 22
    for layer in (dev.actor.t1, dev.actor.m1, dev.actor.out, dev.critic.c1):
        assert layer.weight.abs().max() <= 0.1
        assert layer.weight.requires_grad


def test_frozen_layers_get_no_gradient_and_do_not_change_in_training():
    cfg = tiny_config()
    dev = developmental_agent(trained_quad(), cfg, 0)
    before = {k: v.clone() for k, v in dev.state_dict().items()}
    loss = dev.actor(torch.randn(16, 22)).sum() + dev.critic(torch.randn(16, 22)).sum()
    loss.backward()
    assert dev.actor.a1.weight.grad is None and dev.actor.a2.weight.grad is None
    assert dev.actor.m1.weight.grad is not None
    dev.zero_grad(set_to_none=True)
    trained = train(load_vehicle("tiltrotor"), cfg, seed=2, agent=dev).agent
    after = trained.state_dict()
    for key in ("actor.a1.weight", "actor.a1.bias", "actor.a2.weight", "actor.a2.bias"):
        torch.testing.assert_close(after[key], before[key], rtol=0, atol=0)
    for key in ("actor.m1.weight", "critic.c2.weight", "critic.c1.weight"):
        assert not torch.equal(after[key], before[key]), f"{key} should keep training"


def test_a_tilt_rotor_from_scratch_trains_every_layer():
    before = fresh_tilt_rotor_weights(0)
    agent = train(load_vehicle("tiltrotor"), tiny_config(), seed=0).agent
    assert isinstance(agent.actor, TiltActor) and all(p.requires_grad for p in agent.parameters())
    for key, value in agent.state_dict().items():
        if key.endswith("weight"):
            assert not torch.equal(value, before[key]), f"{key} should train"


def fresh_tilt_rotor_weights(seed: int) -> dict:
    """The agent `train` starts a tilt-rotor from for `seed`, before any step."""
    from learn.ppo import Agent

    torch.manual_seed(seed)
    return Agent(True, tiny_config()).state_dict()


def test_constant_sigma_stays_constant():
    cfg = tiny_config(sigma="constant", init_sigma=1.0)
    agent = train(load_vehicle("quadcopter"), cfg, seed=0).agent
    torch.testing.assert_close(agent.log_std.exp(), torch.ones(4))


@pytest.mark.parametrize("actor_cls", [QuadActor, TiltActor])
def test_numpy_actor_matches_torch_within_1e_5(actor_cls, tmp_path):
    torch.manual_seed(0)
    actor = actor_cls()
    with torch.no_grad():
        for p in actor.parameters():
            p.normal_(0.0, 0.3)
        actor.obs_mean.normal_(0.0, 0.5)
        actor.obs_scale.uniform_(0.5, 2.0)
    path = export_policy(actor, tmp_path / "policy.npz")
    runtime = NumpyActor.load(path)
    obs = np.random.default_rng(0).normal(size=(100, actor.obs_dim))
    with torch.no_grad():
        expected = actor(torch.as_tensor(obs, dtype=torch.float32)).double().numpy()
    got = np.array([runtime(o) for o in obs])
    np.testing.assert_allclose(got, expected, atol=1e-5)
    np.testing.assert_array_equal(got[0], numpy_actor(actor)(obs[0]))


@pytest.mark.parametrize("vehicle", ["quadcopter", "tiltrotor"])
@pytest.mark.parametrize("policy", ["shipped", "paper"])
def test_one_observation_gets_the_doubles_of_the_general_path_and_keeps_them(vehicle, policy):
    """The per-tick path (buffers kept between calls) computes what the general one does, bit for
    bit, on any input; and an action handed out is not overwritten by the next call."""
    from autopilot.control.policy import paper_policy, shipped_policy

    actor = NumpyActor.load(shipped_policy(vehicle) if policy == "shipped" else paper_policy(vehicle))
    rng = np.random.default_rng(7)
    obs = rng.normal(size=(3000, actor.obs_dim)) * rng.choice([1e-3, 1.0, 30.0, 1e4], size=(3000, 1))
    obs[1, 2], obs[2, 0], obs[3] = np.nan, -np.inf, -0.0
    kept = actor(obs[0])
    first = kept.copy()
    for o in obs:
        assert actor(o).tobytes() == actor(o.tolist()).tobytes()   # a list takes the general path
    assert kept.tobytes() == first.tobytes()
    for copied in (pickle.loads(pickle.dumps(actor)), copy.deepcopy(actor)):   # as a worker gets it
        assert all(copied(o).tobytes() == actor(o).tobytes() for o in obs[:100])


def test_policy_controller_rejects_a_policy_for_the_other_vehicle(tmp_path):
    path = export_policy(QuadActor(), tmp_path / "quad.npz")
    with pytest.raises(PolicyError, match="drives 4 actuators, the tiltrotor has 8"):
        PolicyController(load_vehicle("tiltrotor"), NumpyActor.load(path))


@pytest.mark.parametrize("content, message", [(b"not a zip", "not a policy file"), (None, "no such policy file")])
def test_bad_policy_files_are_rejected_with_one_line(tmp_path, content, message):
    path = tmp_path / "policy.npz"
    if content is not None:
        path.write_bytes(content)
    with pytest.raises(PolicyError, match=message) as info:
        NumpyActor.load(path)
    assert "\n" not in str(info.value)


def test_policy_with_non_finite_weights_is_rejected(tmp_path):
    actor = QuadActor()
    with torch.no_grad():
        actor.a1.weight[0, 0] = float("nan")
    with pytest.raises(PolicyError, match="non-finite"):
        NumpyActor.load(export_policy(actor, tmp_path / "nan.npz"))


def test_train_command_writes_checkpoint_metrics_and_policy_then_resumes(tmp_path):
    out = tmp_path / "run"
    base = [sys.executable, "-m", "vectorpilot", "train", "--vehicle", "quadcopter", "--steps", "16384",
            "--seed", "0", "--out", str(out), "--no-progress"]
    first = subprocess.run(base, capture_output=True, text=True, timeout=300)
    assert first.returncode == 0, first.stderr
    assert "steps/s" in first.stdout
    assert (out / "checkpoint.pt").exists() and (out / "policy.npz").exists()
    NumpyActor.load(out / "policy.npz")
    again = subprocess.run(base + ["--resume", str(out / "checkpoint.pt"), "--steps", "32768"], capture_output=True,
                           text=True, timeout=300)
    assert again.returncode == 0, again.stderr
    rows = list(csv.DictReader((out / "metrics.csv").open()))
    assert [int(r["global_step"]) for r in rows] == [8192, 16384, 24576, 32768]


def test_developmental_training_from_the_command_line(tmp_path):
    quad_out, tilt_out = tmp_path / "quad", tmp_path / "tilt"
    common = [sys.executable, "-m", "vectorpilot", "train", "--steps", "8192", "--no-progress"]
    assert subprocess.run(common + ["--vehicle", "quadcopter", "--out", str(quad_out)], capture_output=True,
                          timeout=300).returncode == 0
    tilt = subprocess.run(common + ["--vehicle", "tiltrotor", "--from-quadcopter", str(quad_out / "checkpoint.pt"),
                                    "--out", str(tilt_out)], capture_output=True, text=True, timeout=300)
    assert tilt.returncode == 0, tilt.stderr
    checkpoint = torch.load(tilt_out / "checkpoint.pt", weights_only=False)
    assert set(checkpoint["frozen"]) == {"actor.a1.weight", "actor.a1.bias", "actor.a2.weight", "actor.a2.bias"}
    wrong = subprocess.run(common + ["--vehicle", "tiltrotor", "--from-quadcopter", str(tilt_out / "checkpoint.pt")],
                           capture_output=True, text=True, timeout=300)
    assert wrong.returncode == 2 and "a tiltrotor checkpoint, expected quadcopter" in wrong.stderr
    recipe = tmp_path / "delay_input.yaml"
    recipe.write_text("base: fast\nflight:\n  delay_input: true\n")
    other_layout = subprocess.run(common + ["--vehicle", "tiltrotor", "--config", str(recipe), "--from-quadcopter",
                                            str(quad_out / "checkpoint.pt")], capture_output=True, text=True, timeout=300)
    assert other_layout.returncode == 2 and "the quadcopter observes 18 values" in other_layout.stderr, other_layout.stderr


def test_a_seed_draws_the_same_new_layers_whatever_ran_before_it():
    cfg, quad = tiny_config(), trained_quad()
    first = developmental_agent(quad, cfg, 7)
    torch.rand(1000)  # another job's draws in the same worker
    again = developmental_agent(quad, cfg, 7)
    assert all(torch.equal(x, y) for x, y in zip(first.state_dict().values(), again.state_dict().values()))
    other = developmental_agent(quad, cfg, 8)
    assert not torch.equal(first.actor.t1.weight, other.actor.t1.weight)


def test_one_seed_trains_one_tilt_rotor_whichever_command_trains_it(tmp_path):
    """Developmental-NN through `experiment` and `train --from-quadcopter`; Conventional-NN through
    `experiment` and `train --vehicle tiltrotor`; the experiment's on one physics thread, train's on
    its default."""
    from learn.experiment import conventional_run, developmental_pipeline, run_dirs

    import yaml

    from learn.recipes import CONFIG_DIR

    config = tmp_path / "tiny.yaml"  # the fast configuration, TINY in steps
    config.write_text(yaml.safe_dump({**yaml.safe_load((CONFIG_DIR / "fast.yaml").read_text()), **TINY}))
    torch.rand(1000)  # the experiment's worker has drawn from torch's global generator before
    developmental_pipeline(load_config(str(config)), 5, tmp_path / "experiment", physics_threads=1)
    conventional_run(load_config(str(config)), 5, tmp_path / "experiment", physics_threads=1)
    common = [sys.executable, "-m", "vectorpilot", "train", "--config", str(config), "--seed", "5", "--no-progress"]
    quad_out, tilt_out = tmp_path / "quad", tmp_path / "tilt"
    assert subprocess.run(common + ["--vehicle", "quadcopter", "--out", str(quad_out)], capture_output=True,
                          timeout=300).returncode == 0
    tilt = subprocess.run(common + ["--vehicle", "tiltrotor", "--from-quadcopter", str(quad_out / "checkpoint.pt"),
                                    "--out", str(tilt_out)], capture_output=True, text=True, timeout=300)
    assert tilt.returncode == 0, tilt.stderr
    scratch_out = tmp_path / "scratch"
    scratch = subprocess.run(common + ["--vehicle", "tiltrotor", "--out", str(scratch_out)], capture_output=True,
                             text=True, timeout=300)
    assert scratch.returncode == 0, scratch.stderr
    dirs = run_dirs(tmp_path / "experiment", 5)
    for method, out in (("developmental", tilt_out), ("conventional", scratch_out)):
        through_experiment, through_train = np.load(dirs[method] / "policy.npz"), np.load(out / "policy.npz")
        assert sorted(through_experiment.files) == sorted(through_train.files)
        for name in through_train.files:
            np.testing.assert_array_equal(through_experiment[name], through_train[name], err_msg=f"{method}: {name}")
    developmental, conventional = np.load(dirs["developmental"] / "policy.npz"), np.load(dirs["conventional"] / "policy.npz")
    assert not np.array_equal(developmental["a1.weight"], conventional["a1.weight"])


def test_a_flight_experiment_trains_for_each_vehicle_the_pilot_train_trains_on_its_flight_recipe(tmp_path):
    import json

    steps = ["--steps", "8192"]  # one update of each flight recipe
    experiment = subprocess.run([sys.executable, "-m", "vectorpilot", "experiment", "--task", "flight", "--seeds", "4",
                                 "--workers", "2", "--out", str(tmp_path / "experiment"), *steps],
                                capture_output=True, text=True, timeout=300)
    assert experiment.returncode == 0, experiment.stderr
    assert "seed 4 flight pilots: tiltrotor" in experiment.stdout and "quadcopter" in experiment.stdout
    runs = json.loads((tmp_path / "experiment" / "experiment.json").read_text())["runs"]
    assert sorted((r["vehicle"], r["recipe"], r["steps"]) for r in runs) == \
        [("quadcopter", "flight_gusts", 8192), ("tiltrotor", "flight_tiltrotor_gusts", 8192)]
    for vehicle, recipe in (("quadcopter", "flight_gusts"), ("tiltrotor", "flight_tiltrotor_gusts")):
        out = tmp_path / vehicle
        trained = subprocess.run([sys.executable, "-m", "vectorpilot", "train", "--vehicle", vehicle, "--config", recipe,
                                  "--seed", "4", "--no-progress", "--out", str(out), *steps], capture_output=True,
                                 text=True, timeout=300)
        assert trained.returncode == 0, trained.stderr
        through_train = np.load(out / "policy.npz")
        through_experiment = np.load(tmp_path / "experiment" / f"{vehicle}-{recipe}-seed4" / "policy.npz")
        for name in through_train.files:
            np.testing.assert_array_equal(through_experiment[name], through_train[name], err_msg=f"{vehicle}: {name}")
    evaluate = subprocess.run([sys.executable, "-m", "vectorpilot", "evaluate", "--runs", str(tmp_path / "experiment"),
                               "--out", str(tmp_path / "results")], capture_output=True, text=True, timeout=120)
    assert evaluate.returncode == 2 and "a flight-task experiment" in evaluate.stderr, evaluate.stderr


def test_a_flight_experiment_refuses_a_recipe_of_its_own():
    done = subprocess.run([sys.executable, "-m", "vectorpilot", "experiment", "--task", "flight", "--config", "fast"],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 2 and "--task flight trains each vehicle on its bundled flight recipe" in done.stderr


@pytest.mark.parametrize("vehicle", ["quadcopter", "tiltrotor"])
def test_shipped_policies_load_and_fly_a_thrown_start(vehicle):
    from autopilot.control.policy import shipped_policy
    from learn.task import HoverTask
    from learn.trials import run_trial

    params = load_vehicle(vehicle)
    controller = PolicyController(params, NumpyActor.load(shipped_policy(vehicle)))
    result = run_trial(params, HoverTask(so3_episodes=0, max_steps=600), controller, seed=1)
    assert result.reached and result.final_distance_m < 0.2


def test_observation_normalisation_learns_statistics_and_keeps_frozen_inputs():
    cfg = tiny_config(normalize_obs=True)
    quad = train(load_vehicle("quadcopter"), cfg, seed=0).agent
    assert quad.actor.obs_mean.abs().sum() > 0  # running statistics replaced the fixed scales
    torch.testing.assert_close(quad.actor.obs_mean, quad.critic.obs_mean)
    dev = developmental_agent(quad, cfg, 0)
    before = dev.actor.obs_mean[:18].clone(), dev.actor.obs_scale[:18].clone()
    trained = train(load_vehicle("tiltrotor"), cfg, seed=0, agent=dev).agent
    torch.testing.assert_close(trained.actor.obs_mean[:18], before[0], rtol=0, atol=0)
    torch.testing.assert_close(trained.actor.obs_scale[:18], before[1], rtol=0, atol=0)
    assert trained.actor.obs_mean[18:].abs().sum() > 0  # the tilt inputs' statistics are learned
