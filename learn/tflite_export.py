"""A policy file as TFLite, the format PX4's mc_nn_control loads: the numpy actor's weights in
a float32 torch module, converted by Google's litert-torch (the optional extra `tflite`).

The paper's architectures reuse their training networks (`learn.networks`); an 'mlp' (a
Stable-Baselines3 policy) is the chain of `MlpActor`. The model maps obs (1, obs_dim) float32
-> action (1, act_dim) float32, batch 1 as a flight controller calls it. TFLite has no place
for the ONNX file's stored reference, so the export checks the written file in the TFLite
interpreter against the numpy actor on the same reference observations
(`learn.onnx_export.reference_observations`) and keeps nothing that differs by more than
REFERENCE_TOLERANCE.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from torch import nn

from autopilot.control.policy import REFERENCE_TOLERANCE, NumpyActor, PolicyError
from learn.networks import QuadActor, TiltActor
from learn.onnx_export import reference_observations

MISSING_CONVERTER = ("--tflite needs litert-torch, the optional extra 'tflite': "
                     "pip install -e '.[tflite]' (or make install)")
_TORCH_ACTIVATIONS = {"tanh": nn.Tanh, "relu": nn.ReLU, "elu": lambda: nn.ELU(alpha=1.0),
                      "leaky_relu": lambda: nn.LeakyReLU(0.01)}


class MlpActor(nn.Module):
    """The 'mlp' architecture: normalise, layers with one activation between them, tanh or clip."""

    def __init__(self, actor: NumpyActor):
        super().__init__()
        self.register_buffer("obs_mean", torch.zeros(actor.obs_dim))
        self.register_buffer("obs_scale", torch.ones(actor.obs_dim))
        linears = [nn.Linear(*actor.weights[f"{layer}.weight"].shape[::-1]) for layer in actor.layers]
        self.mlp = nn.Sequential(*linears)
        self.activation, self.squash = _TORCH_ACTIVATIONS[actor.activation](), actor.squash

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        x = (obs - self.obs_mean) / self.obs_scale
        for linear in self.mlp[:-1]:
            x = self.activation(linear(x))
        y = self.mlp[-1](x)
        return torch.tanh(y) if self.squash == "tanh" else torch.clamp(y, -1.0, 1.0)


def torch_actor(actor: NumpyActor) -> nn.Module:
    """The actor's forward pass as a float32 torch module holding its weights (eval mode)."""
    w = actor.weights
    if actor.architecture == "quadcopter":
        module = QuadActor(hidden=w["a1.weight"].shape[0], layout=actor.layout)
    elif actor.architecture == "tiltrotor":
        module = TiltActor(hidden=w["a1.weight"].shape[0], tilt_hidden=w["t1.weight"].shape[0], layout=actor.layout)
    else:
        module = MlpActor(actor)
        w = {f"mlp.{i}.{kind}": w[f"{layer}.{kind}"] for i, layer in enumerate(actor.layers) for kind in ("weight", "bias")}
    state = {name: torch.as_tensor(value, dtype=torch.float32) for name, value in w.items()}
    state["obs_mean"] = torch.as_tensor(actor.mean, dtype=torch.float32)
    state["obs_scale"] = torch.as_tensor(1.0 / actor.inv_scale, dtype=torch.float32)
    try:
        module.load_state_dict(state)
    except RuntimeError as exc:
        raise PolicyError(f"the {actor.architecture} weights do not fit its network: {str(exc).splitlines()[-1].strip()}") from None
    return module.eval()


def tflite_error(path: str | Path, actor: NumpyActor, obs: np.ndarray) -> float:
    """The largest difference between the TFLite interpreter's actions for `obs` and the numpy actor's."""
    from ai_edge_litert.interpreter import Interpreter

    interpreter = Interpreter(model_path=str(path), num_threads=1)
    interpreter.allocate_tensors()
    (inp,), (out,) = interpreter.get_input_details(), interpreter.get_output_details()
    if tuple(inp["shape"]) != (1, actor.obs_dim) or tuple(out["shape"]) != (1, actor.act_dim):
        raise PolicyError(f"{path}: the model maps {tuple(inp['shape'])} -> {tuple(out['shape'])}, "
                          f"the policy (1, {actor.obs_dim}) -> (1, {actor.act_dim})")
    error = 0.0
    for o in obs:
        interpreter.set_tensor(inp["index"], np.asarray(o, dtype=np.float32)[None])
        interpreter.invoke()
        error = max(error, float(np.max(np.abs(interpreter.get_tensor(out["index"])[0] - actor(o)))))
    return error


def export_tflite(policy: str | Path, out: str | Path) -> tuple[Path, float]:
    """Write the `.npz` policy `policy` as float32 TFLite at `out`, checked in the interpreter first.

    Returns `out` and the largest difference from the numpy actor on the reference observations;
    over REFERENCE_TOLERANCE the written file is deleted and PolicyError says by how much.
    """
    policy, out = Path(policy), Path(out)
    actor = NumpyActor.load(policy)
    module = torch_actor(actor)
    try:
        import litert_torch
    except ImportError:
        raise PolicyError(MISSING_CONVERTER) from None
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + ".tmp.tflite")
    shown, litert_torch.config.show_progress = litert_torch.config.show_progress, False  # its per-pass log on stdout
    try:
        litert_torch.convert(module, (torch.zeros(1, actor.obs_dim),)).export(str(tmp))
    finally:
        litert_torch.config.show_progress = shown
    try:
        error = tflite_error(tmp, actor, reference_observations(actor))
        if not error <= REFERENCE_TOLERANCE:
            raise PolicyError(f"{out}: the TFLite model's actions differ from the numpy actor's by {error:.3g} "
                              f"(tolerance {REFERENCE_TOLERANCE:g}); nothing written")
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    tmp.replace(out)
    return out, error
