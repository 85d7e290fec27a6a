"""Policies as ONNX: both shipped policies export, onnxruntime gives the numpy actor's actions,
a file whose graph disagrees with its stored reference is refused, and the autopilot process
flies a `.onnx` in lockstep over the sim link."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import onnx
import pytest
from onnx import numpy_helper

from autopilot.control.policy import (META_PREFIX, NumpyActor, OnnxActor, PolicyController, PolicyError, load_actor,
                                      shipped_policy)
from autopilot.summary import AutopilotSummary
from learn.onnx_export import export_onnx
from vectorpilot.vehicle import load_vehicle
from vectorpilot_cli.harness import free_port

VEHICLES = ["quadcopter", "tiltrotor"]


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    folder = tmp_path_factory.mktemp("onnx")
    return {vehicle: export_onnx(shipped_policy(vehicle), folder / f"{vehicle}.onnx")[0] for vehicle in VEHICLES}


@pytest.mark.parametrize("vehicle", VEHICLES)
def test_onnxruntime_gives_the_numpy_actor_s_actions_within_1e_5(exported, vehicle):
    numpy_actor, onnx_actor = NumpyActor.load(shipped_policy(vehicle)), load_actor(exported[vehicle])
    assert isinstance(onnx_actor, OnnxActor) and onnx_actor.self_test_error <= 1e-5
    assert (onnx_actor.obs_dim, onnx_actor.act_dim) == (numpy_actor.obs_dim, numpy_actor.act_dim)
    obs = np.random.default_rng(7).normal(size=(500, numpy_actor.obs_dim)) * 3.0
    got = np.array([onnx_actor(o) for o in obs])
    np.testing.assert_allclose(got, np.array([numpy_actor(o) for o in obs]), atol=1e-5)
    PolicyController(load_vehicle(vehicle), onnx_actor)


def test_the_onnx_file_passes_onnx_s_checker_and_runs_batched(exported):
    model = onnx.load(exported["tiltrotor"])
    onnx.checker.check_model(model, full_check=True)
    assert {p.key for p in model.metadata_props} >= {META_PREFIX + "reference_obs", META_PREFIX + "reference_action"}
    import onnxruntime

    session = onnxruntime.InferenceSession(str(exported["tiltrotor"]), providers=["CPUExecutionProvider"])
    actor = NumpyActor.load(shipped_policy("tiltrotor"))
    obs = np.random.default_rng(1).normal(size=(32, actor.layout.dim(True))).astype(np.float32)
    np.testing.assert_allclose(session.run(None, {"obs": obs})[0], np.array([actor(o) for o in obs]), atol=1e-5)


def _tampered(source: Path, target: Path) -> Path:
    model = onnx.load(source)
    for index, tensor in enumerate(model.graph.initializer):
        if tensor.name == "out.bias":
            values = numpy_helper.to_array(tensor).copy()
            values[0] += 0.05
            model.graph.initializer[index].CopyFrom(numpy_helper.from_array(values, tensor.name))
    onnx.save(model, target)
    return target


def test_a_tampered_onnx_file_is_refused_with_one_line(exported, tmp_path):
    with pytest.raises(PolicyError, match="fails its self-test") as info:
        load_actor(_tampered(exported["quadcopter"], tmp_path / "tampered.onnx"))
    assert "\n" not in str(info.value)


def test_an_onnx_file_without_a_reference_is_refused(exported, tmp_path):
    model = onnx.load(exported["quadcopter"])
    del model.metadata_props[:]
    onnx.save(model, tmp_path / "bare.onnx")
    with pytest.raises(PolicyError, match="no reference"):
        load_actor(tmp_path / "bare.onnx")
    (tmp_path / "junk.onnx").write_bytes(b"not a graph")
    with pytest.raises(PolicyError, match="not an ONNX model"):
        load_actor(tmp_path / "junk.onnx")


def test_the_export_command_writes_an_onnx_that_loads_and_refuses_a_missing_policy(tmp_path):
    out = tmp_path / "quad.onnx"
    done = subprocess.run([sys.executable, "-m", "vectorpilot", "export", str(shipped_policy("quadcopter")),
                           "--onnx", str(out)], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert "self-test passed" in done.stdout
    assert load_actor(out).self_test_error <= 1e-5
    missing = subprocess.run([sys.executable, "-m", "vectorpilot", "export", str(tmp_path / "none.npz"),
                              "--onnx", str(tmp_path / "none.onnx")], capture_output=True, text=True, timeout=60)
    assert missing.returncode == 2 and missing.stderr.strip().endswith("no such policy file")
    assert not (tmp_path / "none.onnx").exists()


def test_loading_an_onnx_policy_imports_neither_torch_nor_mujoco(exported):
    probe = ("import sys; from autopilot.control.policy import load_actor; "
             f"load_actor({str(exported['tiltrotor'])!r}); "
             "print(sorted({m.split('.')[0] for m in sys.modules} & {'torch', 'mujoco', 'learn', 'sitl'}))")
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "[]"


def fly_policy(policy: Path, folder: Path, seconds: float = 2.0, vehicle: str = "tiltrotor"):
    """sitl and the autopilot as processes in lockstep, the autopilot flying `policy` to hover at (0, 0, 1)."""
    port = free_port()
    sitl = subprocess.Popen([sys.executable, "-m", "sitl", "--vehicle", vehicle, "--port", str(port),
                             "--duration", str(seconds), "--summary", str(folder / "sitl.json")],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        pilot = subprocess.run([sys.executable, "-m", "autopilot", "--vehicle", vehicle, "--policy", str(policy),
                                "--estimator", "truth", "--sim-port", str(port), "--hover", "0", "0", "1", "--timeout", "1",
                                "--gcs-bind", "127.0.0.1:0", "--gcs-target", f"127.0.0.1:{free_port()}",
                                "--state-dir", str(folder / "state"), "--summary", str(folder / "autopilot.json")],
                               capture_output=True, text=True, timeout=120)
        assert pilot.returncode == 0, pilot.stderr
        _, sitl_err = sitl.communicate(timeout=30)
    finally:
        sitl.kill()
        sitl.communicate()
    assert sitl.returncode == 0, sitl_err
    return AutopilotSummary.read(folder / "autopilot.json"), pilot.stdout


def test_the_autopilot_flies_an_onnx_policy_in_lockstep_as_it_flies_the_npz(exported, tmp_path):
    (tmp_path / "onnx").mkdir(), (tmp_path / "npz").mkdir()
    onnx_flight, output = fly_policy(exported["tiltrotor"], tmp_path / "onnx", seconds=3.0)
    npz_flight, _ = fly_policy(shipped_policy("tiltrotor"), tmp_path / "npz", seconds=3.0)
    assert "policy not loaded" not in output
    assert onnx_flight.ticks == 300 and onnx_flight.ticks_by_controller["policy"] > 100, onnx_flight.describe()
    assert onnx_flight.ticks_by_controller == npz_flight.ticks_by_controller
    assert onnx_flight.hover_error_m < 0.2, onnx_flight.describe()
    np.testing.assert_allclose(onnx_flight.final_position_m, npz_flight.final_position_m, atol=0.01)


def test_the_autopilot_refuses_a_tampered_onnx_policy_and_the_pid_flies(exported, tmp_path):
    tampered = _tampered(exported["tiltrotor"], tmp_path / "tampered.onnx")
    summary, output = fly_policy(tampered, tmp_path, seconds=1.0)
    refusal = [line for line in output.splitlines() if "policy not loaded" in line]
    assert len(refusal) == 1 and "fails its self-test" in refusal[0], output
    assert summary.ticks_by_controller["policy"] == 0 and summary.ticks_by_controller["pid"] > 0
