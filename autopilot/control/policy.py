"""The learned policy at run time, as a controller: the actor's mean in numpy, or in onnxruntime.

A policy file is chosen by its suffix. An `.npz` (written by `learn.export`, the fast path)
holds the actor's weights as float64 arrays plus `architecture` and `obs_mean`, `obs_scale`
(the policy sees (obs - obs_mean) / obs_scale). The architectures are the paper's
'quadcopter' and 'tiltrotor' networks, and 'mlp': a plain chain of layers `mlp.0` ...
`mlp.N` (the last is the output) with one `activation` between them and the output's
`squash` ('tanh' or 'clip' to [-1, 1]), which is how a Stable-Baselines3 policy arrives
(`learn.sb3_policy`). numpy at batch 1 is several times faster than eager torch, and the
autopilot needs no torch.

A policy file also says what its actor observes (`observation`: 'paper', the default, or
'flight' with `action_history` previous actions and, with `delay_input`, the control delay;
`vectorpilot.observation`) and whether it
trained taking off and landing (`ground`): the supervisor lets a ground-trained policy fly
down to the ground. `thrust_range` 'full' says its actions span each rotor's whole thrust
range (`vectorpilot.action`); without it, the paper's scaling.

An `.onnx` (written by `learn.onnx_export`) is run by onnxruntime. It carries reference
observations and the actions the numpy actor gave for them (metadata `vectorpilot.*`);
loading replays them and refuses a file that disagrees by more than REFERENCE_TOLERANCE,
as PX4's RAPTOR checks its checkpoints.
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np

from autopilot.control.trim import SetpointTrim, TrimSettings
from vectorpilot.action import PAPER_THRUST, THRUST_RANGES, clip_one_action, scale_one_action
from vectorpilot.messages import ActuatorCommand, Setpoint, VehicleState
from vectorpilot.observation import PAPER, ObservationLayout, observe
from vectorpilot.vehicle import VehicleParams

POLICY_DIR = Path(__file__).resolve().parent.parent / "policies"

_LAYERS = {"quadcopter": ("a1", "a2", "out"), "tiltrotor": ("a1", "a2", "t1", "m1", "out")}
ACTIVATIONS = {"tanh": np.tanh, "relu": lambda x: np.maximum(x, 0.0),
               "elu": lambda x: np.where(x > 0.0, x, np.expm1(np.minimum(x, 0.0))),
               "leaky_relu": lambda x: np.where(x > 0.0, x, 0.01 * x)}
SQUASHES = ("tanh", "clip")

REFERENCE_TOLERANCE = 1e-5
META_PREFIX = "vectorpilot."  # the ONNX metadata keys: reference_obs, reference_action, architecture, source,
#                               observation, action_history, delay_input, delay_max, ground


class PolicyError(ValueError):
    """A policy file that cannot be flown; the message says why."""


def mlp_layers(weights: dict[str, np.ndarray]) -> list[str]:
    """The 'mlp' architecture's layer names in order: mlp.0, mlp.1, ... (the last is the output)."""
    count = 0
    while f"mlp.{count}.weight" in weights:
        count += 1
    return [f"mlp.{i}" for i in range(count)]


def layout_of(observation: str, action_history: int, delay_input: bool = False) -> ObservationLayout:
    """The observation layout a policy file names, or a PolicyError."""
    try:
        return ObservationLayout.named(observation, action_history, delay_input)
    except ValueError as exc:
        raise PolicyError(str(exc)) from None


def trained_delay_max(layout: ObservationLayout, delay_max) -> int | None:
    """The most control periods a delay-input policy trained on, as its file records it (None: not
    recorded, as in files written before it was, or no delay input)."""
    if delay_max is None or not layout.delay_input:
        return None
    try:
        periods = int(str(delay_max))
    except ValueError:
        raise PolicyError(f"delay_max {delay_max!r} is not a whole number of periods") from None
    if periods < 0:
        raise PolicyError(f"a policy cannot have trained on {periods} periods of delay")
    return periods


def thrust_range_of(name) -> str:
    """The thrust range a policy file names (`vectorpilot.action.THRUST_RANGES`), or a PolicyError."""
    name = str(name)
    if name not in THRUST_RANGES:
        raise PolicyError(f"unknown thrust range {name!r} (known: {', '.join(THRUST_RANGES)})")
    return name


class NumpyActor:
    """The deterministic actor mean(obs) in float64 numpy."""

    def __init__(self, architecture: str, weights: dict[str, np.ndarray], obs_scale: np.ndarray,
                 obs_mean: np.ndarray | None = None, *, activation: str = "tanh", squash: str = "tanh",
                 layout: ObservationLayout = PAPER, ground: bool = False, delay_max: int | None = None,
                 thrust_range: str = PAPER_THRUST):
        if architecture == "mlp":
            layers = mlp_layers(weights)
            if not layers:
                raise PolicyError("policy architecture 'mlp' has no layer mlp.0")
            if activation not in ACTIVATIONS:
                raise PolicyError(f"unknown activation {activation!r} (known: {', '.join(ACTIVATIONS)})")
            if squash not in SQUASHES:
                raise PolicyError(f"unknown output squash {squash!r} (known: {', '.join(SQUASHES)})")
        elif architecture not in _LAYERS:
            raise PolicyError(f"unknown policy architecture {architecture!r}")
        else:
            layers = _LAYERS[architecture]
        missing = [f"{layer}.{kind}" for layer in layers for kind in ("weight", "bias") if f"{layer}.{kind}" not in weights]
        if missing:
            raise PolicyError(f"policy is missing {missing[0]}")
        for name, array in weights.items():
            if not np.all(np.isfinite(array)):
                raise PolicyError(f"policy weight {name} has non-finite values")
        self.architecture, self.layers = architecture, tuple(layers)
        self.activation, self.squash = activation, squash
        self.layout, self.ground = layout, ground
        self.delay_max = trained_delay_max(layout, delay_max)
        self.thrust_range = thrust_range_of(thrust_range)
        self.inv_scale = 1.0 / np.asarray(obs_scale, dtype=np.float64)
        self.mean = np.zeros_like(self.inv_scale) if obs_mean is None else np.asarray(obs_mean, dtype=np.float64)
        self._w = {k: np.ascontiguousarray(v, dtype=np.float64) for k, v in weights.items()}
        first = self._w[f"{layers[0]}.weight"]
        self.base_dim = first.shape[1]
        self.obs_dim = first.shape[1] + (self._w["t1.weight"].shape[1] if architecture == "tiltrotor" else 0)
        if self.inv_scale.shape != (self.obs_dim,) or self.mean.shape != (self.obs_dim,):
            raise PolicyError(f"obs_scale/obs_mean have {self.inv_scale.size}/{self.mean.size} entries, "
                              f"the network takes {self.obs_dim}")
        if not (np.all(np.isfinite(self.inv_scale)) and np.all(np.isfinite(self.mean))):
            raise PolicyError("obs_scale/obs_mean have non-finite values")
        if architecture == "mlp":
            self._check_chain()
        self.act_dim = self._w[f"{layers[-1]}.weight"].shape[0]
        self._prepare()

    def _prepare(self) -> None:
        """The layers in order and the one-observation buffers, built from the weights."""
        self._layers = tuple((self._w[f"{layer}.weight"], self._w[f"{layer}.bias"]) for layer in self.layers)
        self._buffers = _Buffers(self) if self.architecture in _LAYERS else None

    # A copy (pickled to a worker, deep-copied) builds its own buffers: pickle would copy each view of
    # one buffer into an array of its own, and the layers would then read what no layer wrote.
    def __getstate__(self) -> dict:
        return {k: v for k, v in self.__dict__.items() if k not in ("_layers", "_buffers")}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._prepare()

    def _check_chain(self) -> None:
        width = self.obs_dim
        for layer in self.layers:
            weight, bias = self._w[f"{layer}.weight"], self._w[f"{layer}.bias"]
            if weight.ndim != 2 or weight.shape[1] != width or bias.shape != (weight.shape[0],):
                raise PolicyError(f"policy layer {layer} is {weight.shape} with bias {bias.shape}, "
                                  f"the layer before gives {width}")
            width = weight.shape[0]

    @property
    def weights(self) -> dict[str, np.ndarray]:
        """The layers' float64 weights and biases by name ('a1.weight', 'mlp.0.bias', ...)."""
        return dict(self._w)

    @classmethod
    def load(cls, path: str | Path) -> "NumpyActor":
        """The actor in an `.npz` policy file (`load_actor` picks the runtime by the file)."""
        path = Path(path)
        if path.exists() and not zipfile.is_zipfile(path):
            raise PolicyError(f"{path}: not a policy file (not an .npz archive)")
        try:
            with np.load(path, allow_pickle=False) as data:
                arrays = {k: data[k] for k in data.files}
        except FileNotFoundError:
            raise PolicyError(f"{path}: no such policy file") from None
        except (OSError, ValueError) as exc:
            raise PolicyError(f"{path}: not a policy file ({exc})") from None
        try:
            architecture = str(arrays.pop("architecture"))
            obs_scale = arrays.pop("obs_scale")
        except KeyError as exc:
            raise PolicyError(f"{path}: not a policy file (no {exc.args[0]})") from None
        obs_mean = arrays.pop("obs_mean", None)
        options = {key: str(arrays.pop(key)) for key in ("activation", "squash") if key in arrays}
        try:
            layout = layout_of(str(arrays.pop("observation", "paper")), int(arrays.pop("action_history", 0)),
                               bool(arrays.pop("delay_input", False)))
            ground = bool(arrays.pop("ground", False))
            delay_max = arrays.pop("delay_max", None)
            thrust_range = arrays.pop("thrust_range", PAPER_THRUST)
            return cls(architecture, arrays, obs_scale, obs_mean, layout=layout, ground=ground, delay_max=delay_max,
                       thrust_range=thrust_range, **options)
        except PolicyError as exc:
            raise PolicyError(f"{path}: {exc}") from None

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        b = self._buffers
        if b is not None and type(obs) is np.ndarray and obs.shape == b.x.shape and obs.dtype == np.float64:
            return self._one(obs, b)
        w = self._w
        x = (np.asarray(obs, dtype=np.float64) - self.mean) * self.inv_scale
        if self.architecture == "quadcopter":
            h = np.tanh(w["a1.weight"] @ x + w["a1.bias"])
            h = np.tanh(w["a2.weight"] @ h + w["a2.bias"])
        elif self.architecture == "tiltrotor":
            base = np.tanh(w["a1.weight"] @ x[:self.base_dim] + w["a1.bias"])
            base = np.tanh(w["a2.weight"] @ base + w["a2.bias"])
            tilt = np.tanh(w["t1.weight"] @ x[self.base_dim:] + w["t1.bias"])
            h = np.tanh(w["m1.weight"] @ np.concatenate([base, tilt]) + w["m1.bias"])
        else:
            return self._mlp(x)
        return np.tanh(w["out.weight"] @ h + w["out.bias"])

    def _one(self, obs: np.ndarray, b: "_Buffers") -> np.ndarray:
        """One observation, through buffers kept between calls: the operations of the general path
        in the same order on the same doubles (bit-identical, which a test checks), without
        allocating an array per step or concatenating the tilt-rotor's two branches (M1's input
        is one buffer the two write into). The autopilot calls this at every tick."""
        x, layers = b.x, self._layers
        np.subtract(obs, self.mean, out=x)
        np.multiply(x, self.inv_scale, out=x)
        if self.architecture == "quadcopter":
            (w1, b1), (w2, b2), (wo, bo) = layers
            h1, h2 = b.hidden
            np.tanh(np.add(np.dot(w1, x, out=h1), b1, out=h1), out=h1)
            np.tanh(np.add(np.dot(w2, h1, out=h2), b2, out=h2), out=h2)
            last = h2
        else:
            (w1, b1), (w2, b2), (wt, bt), (wm, bm), (wo, bo) = layers
            h1, joined, base, tilt, h = b.hidden
            np.tanh(np.add(np.dot(w1, b.x_base, out=h1), b1, out=h1), out=h1)
            np.tanh(np.add(np.dot(w2, h1, out=base), b2, out=base), out=base)
            np.tanh(np.add(np.dot(wt, b.x_tilt, out=tilt), bt, out=tilt), out=tilt)
            np.tanh(np.add(np.dot(wm, joined, out=h), bm, out=h), out=h)
            last = h
        out = np.dot(wo, last, out=b.out)
        return np.tanh(np.add(out, bo, out=out))

    def _mlp(self, x: np.ndarray) -> np.ndarray:
        w, act = self._w, ACTIVATIONS[self.activation]
        for layer in self.layers[:-1]:
            x = act(w[f"{layer}.weight"] @ x + w[f"{layer}.bias"])
        out = w[f"{self.layers[-1]}.weight"] @ x + w[f"{self.layers[-1]}.bias"]
        return np.tanh(out) if self.squash == "tanh" else np.clip(out, -1.0, 1.0)


class _Buffers:
    """An actor's working arrays for one observation at a time (`NumpyActor._one`)."""

    def __init__(self, actor: NumpyActor):
        width = [weight.shape[0] for weight, _ in actor._layers]
        self.x = np.empty(actor.obs_dim)
        self.x_base, self.x_tilt = self.x[:actor.base_dim], self.x[actor.base_dim:]
        self.out = np.empty(actor.act_dim)
        if actor.architecture == "quadcopter":
            self.hidden = (np.empty(width[0]), np.empty(width[1]))
        else:   # a1, then a2 and t1 side by side in M1's input, then m1
            joined = np.empty(width[1] + width[2])
            self.hidden = (np.empty(width[0]), joined, joined[:width[1]], joined[width[1]:], np.empty(width[3]))


class OnnxActor:
    """The actor as an ONNX graph in onnxruntime (one thread), proven on its stored reference at load.

    Same interface as NumpyActor: obs_dim, act_dim, architecture, and obs (float64) -> action
    (float64); the graph itself computes in float32.
    """

    def __init__(self, session, architecture: str = "onnx", layout: ObservationLayout = PAPER, ground: bool = False,
                 delay_max: int | None = None, thrust_range: str = PAPER_THRUST):
        inputs, outputs = session.get_inputs(), session.get_outputs()
        if len(inputs) != 1 or len(outputs) != 1:
            raise PolicyError(f"the graph has {len(inputs)} inputs and {len(outputs)} outputs, a policy has one each")
        obs_dim, act_dim = inputs[0].shape[-1], outputs[0].shape[-1]
        if not (isinstance(obs_dim, int) and isinstance(act_dim, int)):
            raise PolicyError("the graph's observation and action widths are not fixed numbers")
        self._session, self._input, self._output = session, inputs[0].name, [outputs[0].name]
        self.obs_dim, self.act_dim, self.architecture = obs_dim, act_dim, architecture
        self.layout, self.ground = layout, ground
        self.delay_max = trained_delay_max(layout, delay_max)
        self.thrust_range = thrust_range_of(thrust_range)
        self.self_test_error: float | None = None  # the largest difference the load's self-test found

    @classmethod
    def load(cls, path: str | Path) -> "OnnxActor":
        path = Path(path)
        if not path.exists():
            raise PolicyError(f"{path}: no such policy file")
        try:
            import onnxruntime
        except ImportError:
            raise PolicyError(f"{path}: an .onnx policy needs onnxruntime, which is not installed") from None
        options = onnxruntime.SessionOptions()
        options.intra_op_num_threads = options.inter_op_num_threads = 1
        options.log_severity_level = 3
        try:
            session = onnxruntime.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
        except Exception as exc:  # onnxruntime raises its own unexported exception classes
            raise PolicyError(f"{path}: not an ONNX model ({str(exc).splitlines()[0] if str(exc) else type(exc).__name__})") from None
        meta = session.get_modelmeta().custom_metadata_map
        try:
            layout = layout_of(meta.get(META_PREFIX + "observation", "paper"), int(meta.get(META_PREFIX + "action_history", "0")),
                               meta.get(META_PREFIX + "delay_input", "false") == "true")
            delay_max = meta.get(META_PREFIX + "delay_max")
            actor = cls(session, meta.get(META_PREFIX + "architecture", "onnx"), layout,
                        meta.get(META_PREFIX + "ground", "false") == "true", delay_max,
                        meta.get(META_PREFIX + "thrust_range", PAPER_THRUST))
            actor.self_test_error = actor.self_test(meta)
        except PolicyError as exc:
            raise PolicyError(f"{path}: {exc}") from None
        return actor

    def self_test(self, meta: dict[str, str]) -> float:
        """Replay the stored reference observations; refuse outputs off by more than REFERENCE_TOLERANCE.

        Returns the largest difference found."""
        try:
            obs = np.asarray(json.loads(meta[META_PREFIX + "reference_obs"]), dtype=np.float64)
            expected = np.asarray(json.loads(meta[META_PREFIX + "reference_action"]), dtype=np.float64)
        except KeyError:
            raise PolicyError("carries no reference observations and actions to check itself against") from None
        except ValueError as exc:
            raise PolicyError(f"its reference observations or actions are not JSON number arrays ({exc})") from None
        if obs.ndim != 2 or obs.shape[1] != self.obs_dim or expected.shape != (obs.shape[0], self.act_dim):
            raise PolicyError(f"its reference is {obs.shape} -> {expected.shape}, the graph maps "
                              f"(n, {self.obs_dim}) -> (n, {self.act_dim})")
        got = np.array([self(o) for o in obs])
        error = float(np.max(np.abs(got - expected))) if np.all(np.isfinite(got)) else float("inf")
        if not error <= REFERENCE_TOLERANCE:
            raise PolicyError(f"fails its self-test: the graph's actions differ from the stored reference by "
                              f"{error:.3g} (tolerance {REFERENCE_TOLERANCE:g})")
        return error

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        x = np.asarray(obs, dtype=np.float32).reshape(1, -1)
        return self._session.run(self._output, {self._input: x})[0][0].astype(np.float64)


def paper_policy(vehicle: str) -> Path:
    """The paper-task policy committed with the autopilot (`autopilot/policies/<vehicle>.npz`):
    the one the paper's experiments and Table 3 report, and the baseline of the flight benchmark."""
    return POLICY_DIR / f"{vehicle}.npz"


def shipped_policy(vehicle: str) -> Path:
    """The policy the autopilot flies by default: the flight-task one where one is committed
    (`autopilot/policies/flight/<vehicle>.npz`), else the paper-task one."""
    flight = POLICY_DIR / "flight" / f"{vehicle}.npz"
    return flight if flight.exists() else paper_policy(vehicle)


class PolicyController:
    """The policy as a controller: the shared observation in, the shared action scaling out.

    A flight-layout policy remembers its last actions; `reset` (the policy taking over)
    fills that memory with the hover action, as training starts every episode. It flies
    with a setpoint trim (`autopilot.control.trim`) against its steady offset; a paper policy
    flies as the paper's evaluation has it, alone."""

    def __init__(self, params: VehicleParams, actor: NumpyActor | OnnxActor, trim: TrimSettings | None = None):
        layout = actor.layout
        if actor.act_dim != params.n_actuators:
            raise PolicyError(f"policy drives {actor.act_dim} actuators, the {params.kind} has {params.n_actuators}")
        if actor.obs_dim != layout.dim(params.has_tilt):
            raise PolicyError(f"policy observes {actor.obs_dim} values, the {params.kind}'s {layout.name} observation "
                              f"has {layout.dim(params.has_tilt)}")
        self.params = params
        self.actor = actor
        self.layout = layout
        self.ground = actor.ground
        self.inject_non_finite = False  # failure injection (the SYS_FAIL_POLICY parameter): output NaN
        self.last_observation = np.zeros(actor.obs_dim)
        self.last_action = np.zeros(actor.act_dim)
        self.history = np.zeros((layout.action_history, actor.act_dim))
        self.delay_periods = 0.0  # the control delay it is told (`tell_delay`), for a delay-input layout
        self.delay_max = actor.delay_max
        self.trim = SetpointTrim(trim) if layout.heading_frame else None

    def tell_delay(self, periods: int) -> int:
        """Tell a delay-input policy the control delay it flies through, by whoever knows the link;
        no more than the most it trained on, where its file records that. Returns what it was told."""
        told = periods if self.delay_max is None else min(periods, self.delay_max)
        self.delay_periods = float(told)
        return told

    def reset(self) -> None:
        self.history[:] = 0.0
        if self.trim is not None:
            self.trim.reset()

    def update(self, state: VehicleState, setpoint: Setpoint, dt: float) -> ActuatorCommand:
        if self.trim is not None:
            setpoint = self.trim.update(state, setpoint, dt)
        self.last_observation = observe(state, setpoint, self.layout, self.history, self.delay_periods)
        action = self.actor(self.last_observation)
        if self.inject_non_finite:
            action = np.full(self.actor.act_dim, np.nan)
        self.last_action = action
        clipped = clip_one_action(action)
        if self.layout.action_history:
            self.history[1:] = self.history[:-1]
            self.history[0] = clipped
        # A non-finite action scales to a non-finite command, which the supervisor hands to the PID
        # (`check_action` would raise instead); the actors give float64 of the vehicle's width.
        thrust, tilt_rate = scale_one_action(clipped, self.params, self.actor.thrust_range)
        return ActuatorCommand(thrust_n=thrust, tilt_rate_rads=tilt_rate)


def load_actor(path: str | Path) -> NumpyActor | OnnxActor:
    """The actor in a policy file, chosen by its suffix: an `.onnx` runs in onnxruntime, anything
    else is an `.npz` run in numpy."""
    return OnnxActor.load(path) if Path(path).suffix.lower() == ".onnx" else NumpyActor.load(path)
