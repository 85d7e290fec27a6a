"""Stable-Baselines3 in and out: the registered environments pass SB3's checker and train with
its PPO and SAC unmodified; the trained models convert into the autopilot's policy format with
SB3's deterministic predict to 1e-5, export on to ONNX, and the autopilot process flies one."""

import subprocess
import sys
import warnings

import gymnasium
import numpy as np
import pytest
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.env_checker import check_env
from torch import nn

from autopilot.control.policy import PolicyError, load_actor
from learn.registration import ENV_IDS, register_envs
from learn.onnx_export import export_onnx
from learn.sb3_policy import check_observations, convert_sb3
from test_onnx_policy import fly_policy

register_envs()


@pytest.mark.parametrize("vehicle", ENV_IDS)
def test_sb3_s_env_checker_passes_the_registered_environments_without_a_warning(vehicle):
    env = gymnasium.make(ENV_IDS[vehicle])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env, warn=True)
    assert [str(w.message) for w in caught] == []


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """PPO (defaults: tanh, 64-64) on the tilt-rotor and SAC (ReLU, 64-64) on the quadcopter, a few thousand steps."""
    folder = tmp_path_factory.mktemp("sb3")
    ppo = PPO("MlpPolicy", gymnasium.make(ENV_IDS["tiltrotor"]), n_steps=1024, batch_size=256, n_epochs=2,
              seed=0, device="cpu")
    ppo.learn(3072)
    sac = SAC("MlpPolicy", gymnasium.make(ENV_IDS["quadcopter"]), learning_starts=1000, batch_size=64, seed=0,
              device="cpu", policy_kwargs={"net_arch": [64, 64]})
    sac.learn(2000)
    assert ppo.num_timesteps >= 3072 and sac.num_timesteps == 2000
    ppo.save(folder / "ppo.zip")
    sac.save(folder / "sac.zip")
    return {"ppo": (ppo, folder / "ppo.zip", "tiltrotor"), "sac": (sac, folder / "sac.zip", "quadcopter")}


def _assert_equals_predict(model, policy_path, vehicle):
    actor = load_actor(policy_path)
    obs = np.random.default_rng(11).normal(size=(300, actor.obs_dim)) * 2.0
    expected, _ = model.predict(obs, deterministic=True)
    np.testing.assert_allclose(np.array([actor(o) for o in obs]), expected, atol=1e-5)


@pytest.mark.parametrize("algorithm", ["ppo", "sac"])
def test_a_trained_sb3_model_converts_to_a_policy_equal_to_its_deterministic_predict(trained, algorithm, tmp_path):
    model, path, vehicle = trained[algorithm]
    out = tmp_path / f"{algorithm}.npz"
    done = subprocess.run([sys.executable, "-m", "vectorpilot", "export", "--from-sb3", str(path), "--vehicle", vehicle,
                           "--out", str(out), "--onnx", str(tmp_path / f"{algorithm}.onnx")],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    with np.load(out) as data:
        assert (str(data["architecture"]), str(data["squash"])) == ("mlp", {"ppo": "clip", "sac": "tanh"}[algorithm])
    _assert_equals_predict(model, out, vehicle)
    _assert_equals_predict(model, tmp_path / f"{algorithm}.onnx", vehicle)


def test_a_non_default_net_arch_and_activation_convert_exactly(tmp_path):
    model = PPO("MlpPolicy", gymnasium.make(ENV_IDS["quadcopter"]), device="cpu", seed=1,
                policy_kwargs={"net_arch": {"pi": [48, 32, 16], "vf": [64]}, "activation_fn": nn.ELU})
    model.save(tmp_path / "elu.zip")
    out, error = convert_sb3(tmp_path / "elu.zip", "quadcopter", tmp_path / "elu.npz")
    assert error <= 1e-5
    with np.load(out) as data:
        assert str(data["activation"]) == "elu" and data["mlp.3.weight"].shape == (4, 16)
    _assert_equals_predict(model, out, "quadcopter")
    onnx_path, _ = export_onnx(out, tmp_path / "elu.onnx")
    obs = check_observations(18)
    np.testing.assert_allclose([load_actor(onnx_path)(o) for o in obs], model.predict(obs, deterministic=True)[0],
                               atol=1e-5)


def test_a_model_for_the_other_vehicle_or_with_an_unknown_activation_is_refused_with_one_line(tmp_path):
    quad = PPO("MlpPolicy", gymnasium.make(ENV_IDS["quadcopter"]), device="cpu")
    quad.save(tmp_path / "quad.zip")
    with pytest.raises(PolicyError, match=r"maps \(18,\) -> \(4,\), the tiltrotor policy maps \(22,\) -> \(8,\)"):
        convert_sb3(tmp_path / "quad.zip", "tiltrotor", tmp_path / "x.npz")
    odd = PPO("MlpPolicy", gymnasium.make(ENV_IDS["quadcopter"]), device="cpu", policy_kwargs={"activation_fn": nn.Softsign})
    odd.save(tmp_path / "odd.zip")
    done = subprocess.run([sys.executable, "-m", "vectorpilot", "export", "--from-sb3", str(tmp_path / "odd.zip"),
                           "--vehicle", "quadcopter", "--out", str(tmp_path / "odd.npz")],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and len(done.stderr.strip().splitlines()) == 1
    assert "Softsign" in done.stderr and not (tmp_path / "odd.npz").exists()


def test_the_autopilot_flies_a_converted_sb3_policy(trained, tmp_path):
    _, path, vehicle = trained["ppo"]
    policy, _ = convert_sb3(path, vehicle, tmp_path / "ppo.npz")
    (tmp_path / "flight").mkdir()
    summary, output = fly_policy(policy, tmp_path / "flight", seconds=3.0, vehicle=vehicle)
    assert "policy not loaded" not in output
    assert summary.ticks == 300 and summary.ticks_by_controller["policy"] > 0, summary.describe()
