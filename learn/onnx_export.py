"""A policy file as ONNX: the graph built from the numpy actor's weights with onnx's helper API,
so every policy the autopilot flies (the paper's networks, an 'mlp' from Stable-Baselines3)
exports the same way, without torch.

The graph maps obs (batch, obs_dim) float32 -> action (batch, act_dim) float32 at opset
OPSET. The file carries reference observations and the numpy actor's actions for them as
metadata (`autopilot.control.policy.META_PREFIX` keys); `OnnxActor.load` replays them, and
so does the export before it writes the file.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

from autopilot.control.policy import META_PREFIX, NumpyActor, OnnxActor, PolicyError

OPSET = 17  # onnxruntime 1.16 and later run it; so do onnx2tf and onnx-tf on the way to TFLite
REFERENCE_COUNT = 16
_ONNX_ACTIVATIONS = {"tanh": ("Tanh", {}), "relu": ("Relu", {}), "elu": ("Elu", {"alpha": 1.0}),
                     "leaky_relu": ("LeakyRelu", {"alpha": 0.01})}


class _Graph:
    """Nodes and float32 initializers collected in order, each value named once."""

    def __init__(self):
        self.nodes, self.initializers = [], []

    def const(self, name: str, value) -> str:
        self.initializers.append(numpy_helper.from_array(np.asarray(value), name))
        return name

    def node(self, op: str, inputs: list[str], name: str, **attributes) -> str:
        self.nodes.append(helper.make_node(op, inputs, [name], name=name, **attributes))
        return name

    def dense(self, x: str, actor: NumpyActor, layer: str, activation: str | None) -> str:
        """activation(x @ W.T + b) for one layer of the actor."""
        w = actor.weights
        weight = self.const(f"{layer}.weight", w[f"{layer}.weight"].astype(np.float32))
        bias = self.const(f"{layer}.bias", w[f"{layer}.bias"].astype(np.float32))
        y = self.node("Gemm", [x, weight, bias], f"{layer}.gemm", transB=1)
        if activation is None:
            return y
        op, attributes = _ONNX_ACTIVATIONS[activation]
        return self.node(op, [y], f"{layer}.{activation}", **attributes)


def policy_graph(actor: NumpyActor) -> onnx.ModelProto:
    """The actor's forward pass as an ONNX model (no metadata yet)."""
    g = _Graph()
    centred = g.node("Sub", ["obs", g.const("obs_mean", actor.mean.astype(np.float32))], "centred")
    x = g.node("Mul", [centred, g.const("obs_inv_scale", actor.inv_scale.astype(np.float32))], "normalised")
    if actor.architecture == "quadcopter":
        h = g.dense(g.dense(x, actor, "a1", "tanh"), actor, "a2", "tanh")
        y = g.dense(h, actor, "out", "tanh")
    elif actor.architecture == "tiltrotor":
        axis, start, split, end = (g.const(n, np.array([v], np.int64)) for n, v in
                                   (("axis1", 1), ("start", 0), ("split", actor.base_dim), ("end", actor.obs_dim)))
        base_in = g.node("Slice", [x, start, split, axis], "base_obs")
        tilt_in = g.node("Slice", [x, split, end, axis], "tilt_obs")
        base = g.dense(g.dense(base_in, actor, "a1", "tanh"), actor, "a2", "tanh")
        tilt = g.dense(tilt_in, actor, "t1", "tanh")
        joined = g.node("Concat", [base, tilt], "joined", axis=1)
        y = g.dense(g.dense(joined, actor, "m1", "tanh"), actor, "out", "tanh")
    else:
        for layer in actor.layers[:-1]:
            x = g.dense(x, actor, layer, actor.activation)
        y = g.dense(x, actor, actor.layers[-1], None)
        if actor.squash == "tanh":
            y = g.node("Tanh", [y], "squashed")
        else:
            y = g.node("Clip", [y, g.const("low", np.float32(-1.0)), g.const("high", np.float32(1.0))], "clipped")
    g.nodes.append(helper.make_node("Identity", [y], ["action"], name="action"))
    graph = helper.make_graph(
        g.nodes, f"vectorpilot_{actor.architecture}_actor",
        [helper.make_tensor_value_info("obs", TensorProto.FLOAT, ["batch", actor.obs_dim])],
        [helper.make_tensor_value_info("action", TensorProto.FLOAT, ["batch", actor.act_dim])], g.initializers)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", OPSET)], producer_name="vectorpilot")
    model.ir_version = 8  # the IR of opset 17: readable by onnxruntime and converters back to 1.13
    onnx.checker.check_model(model, full_check=True)
    return model


def reference_observations(actor: NumpyActor, count: int = REFERENCE_COUNT, seed: int = 0) -> np.ndarray:
    """Observations around the policy's operating point (the mean, spread by its scale), the first one the mean."""
    rng = np.random.default_rng(seed)
    obs = actor.mean + rng.normal(size=(count, actor.obs_dim)) / actor.inv_scale
    obs[0] = actor.mean
    return obs


def export_onnx(policy: str | Path, out: str | Path) -> tuple[Path, float]:
    """Write the `.npz` policy `policy` as ONNX at `out`, with its self-test.

    The written file is loaded back with OnnxActor (its self-test run) before it replaces `out`;
    returns `out` and the largest difference the self-test found.
    """
    policy, out = Path(policy), Path(out)
    actor = NumpyActor.load(policy)
    model = policy_graph(actor)
    obs = reference_observations(actor)
    action = np.array([actor(o) for o in obs])
    metadata = {"architecture": actor.architecture, "observation": actor.layout.name,
                "action_history": str(actor.layout.action_history),
                "delay_input": "true" if actor.layout.delay_input else "false",
                **({} if actor.delay_max is None else {"delay_max": str(actor.delay_max)}),
                "ground": "true" if actor.ground else "false", "thrust_range": actor.thrust_range,
                "reference_obs": json.dumps(obs.tolist()),
                "reference_action": json.dumps(action.tolist()), "source": policy.name,
                "source_sha256": hashlib.sha256(policy.read_bytes()).hexdigest()}
    helper.set_model_props(model, {META_PREFIX + k: v for k, v in metadata.items()})
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + ".tmp.onnx")
    onnx.save(model, tmp)
    try:
        error = OnnxActor.load(tmp).self_test_error
    except PolicyError:
        tmp.unlink()
        raise
    tmp.replace(out)
    return out, error
