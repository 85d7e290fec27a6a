"""Policies as TFLite (for PX4's mc_nn_control): both shipped policies and a Stable-Baselines3
'mlp' convert with litert-torch, the TFLite interpreter gives the numpy actor's actions, and a
file that disagrees, a bad input or a missing converter is refused with one line."""

import re
import subprocess
import sys

import gymnasium
import numpy as np
import pytest
import torch
from ai_edge_litert.interpreter import Interpreter

import learn.tflite_export as tflite_export
from autopilot.control.policy import NumpyActor, PolicyError, shipped_policy
from learn.tflite_export import MISSING_CONVERTER, export_tflite

VEHICLES = ["quadcopter", "tiltrotor"]
# litert-torch 0.10's exporter still uses torch's deprecated LeafSpec check, once per conversion
pytestmark = pytest.mark.filterwarnings("ignore:.*isinstance\\(treespec, LeafSpec\\).*:FutureWarning")


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    folder = tmp_path_factory.mktemp("tflite")
    return {vehicle: export_tflite(shipped_policy(vehicle), folder / f"{vehicle}.tflite") for vehicle in VEHICLES}


def _interpreter_actions(path, obs: np.ndarray) -> np.ndarray:
    interpreter = Interpreter(model_path=str(path))
    interpreter.allocate_tensors()
    (inp,), (out,) = interpreter.get_input_details(), interpreter.get_output_details()
    actions = []
    for o in obs.astype(np.float32):
        interpreter.set_tensor(inp["index"], o[None])
        interpreter.invoke()
        actions.append(interpreter.get_tensor(out["index"])[0].copy())
    return np.array(actions)


@pytest.mark.parametrize("vehicle", VEHICLES)
def test_the_tflite_interpreter_gives_the_numpy_actor_s_actions_within_1e_5(exported, vehicle):
    path, error = exported[vehicle]
    actor = NumpyActor.load(shipped_policy(vehicle))
    assert error <= 1e-5 and path.suffix == ".tflite" and not path.with_name(path.name + ".tmp.tflite").exists()
    obs = np.random.default_rng(7).normal(size=(300, actor.obs_dim)) * 3.0
    got = _interpreter_actions(path, obs)
    assert got.shape == (300, actor.act_dim)
    np.testing.assert_allclose(got, np.array([actor(o) for o in obs]), atol=1e-5)


def test_a_converted_sb3_policy_exports_to_tflite_equal_to_its_predict(tmp_path):
    from stable_baselines3 import PPO
    from torch import nn

    from learn.registration import ENV_IDS
    from learn.sb3_policy import check_observations, convert_sb3

    model = PPO("MlpPolicy", gymnasium.make(ENV_IDS["quadcopter"]), device="cpu", seed=3,
                policy_kwargs={"net_arch": {"pi": [48, 32], "vf": [64]}, "activation_fn": nn.ELU})
    model.save(tmp_path / "elu.zip")
    policy, _ = convert_sb3(tmp_path / "elu.zip", "quadcopter", tmp_path / "elu.npz")
    path, error = export_tflite(policy, tmp_path / "elu.tflite")
    assert error <= 1e-5
    obs = check_observations(18)
    np.testing.assert_allclose(_interpreter_actions(path, obs), model.predict(obs, deterministic=True)[0], atol=1e-5)


def test_an_export_whose_tflite_disagrees_with_the_numpy_actor_is_deleted_with_one_line(tmp_path, monkeypatch):
    real = tflite_export.torch_actor

    def off_by_005(actor):
        module = real(actor)
        with torch.no_grad():
            module.out.bias += 0.05
        return module

    monkeypatch.setattr(tflite_export, "torch_actor", off_by_005)
    out = tmp_path / "off.tflite"
    refusal = r"differ from the numpy actor's by (\S+) \(tolerance 1e-05\); nothing written"
    with pytest.raises(PolicyError, match=refusal) as refused:
        export_tflite(shipped_policy("quadcopter"), out)
    said = float(re.search(refusal, str(refused.value)).group(1))
    assert 0.04 < said <= 0.05      # the bias moves the action before its tanh: by up to 0.05 after it
    assert list(tmp_path.iterdir()) == []


def test_without_litert_torch_the_export_names_the_extra(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "litert_torch", None)
    with pytest.raises(PolicyError) as refused:
        export_tflite(shipped_policy("quadcopter"), tmp_path / "q.tflite")
    assert str(refused.value) == MISSING_CONVERTER and "[tflite]" in MISSING_CONVERTER
    assert not (tmp_path / "q.tflite").exists()


def _export(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "vectorpilot", "export", *args], capture_output=True, text=True,
                          timeout=120)


def test_vectorpilot_export_tflite_writes_a_file_the_interpreter_runs(tmp_path):
    out = tmp_path / "tilt.tflite"
    done = _export(str(shipped_policy("tiltrotor")), "--tflite", str(out))
    assert done.returncode == 0, done.stderr
    assert f"{out}: float32 TFLite of" in done.stdout and "within" in done.stdout
    actor = NumpyActor.load(shipped_policy("tiltrotor"))
    obs = np.random.default_rng(2).normal(size=(20, actor.obs_dim))
    np.testing.assert_allclose(_interpreter_actions(out, obs), np.array([actor(o) for o in obs]), atol=1e-5)


def test_a_tampered_or_missing_policy_is_refused_with_one_line_and_nothing_written(tmp_path):
    with np.load(shipped_policy("quadcopter")) as data:
        arrays = {k: data[k] for k in data.files}
    arrays["a2.weight"] = arrays["a2.weight"].copy()
    arrays["a2.weight"][0, 0] = np.nan
    np.savez(tmp_path / "tampered.npz", **arrays)
    for policy, reason in ((tmp_path / "tampered.npz", "policy weight a2.weight has non-finite values"),
                           (tmp_path / "missing.npz", "no such policy file")):
        done = _export(str(policy), "--tflite", str(tmp_path / "out.tflite"))
        assert done.returncode == 2 and len(done.stderr.strip().splitlines()) == 1, done.stderr
        assert reason in done.stderr and str(policy) in done.stderr
        assert not (tmp_path / "out.tflite").exists()
