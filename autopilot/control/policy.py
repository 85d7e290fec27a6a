"""The learned policy at run time: the actor's mean in numpy (no torch), as a controller.

A policy file is an `.npz` written by `learn.export`: the actor's weights as float64
arrays plus `architecture` ('quadcopter' or 'tiltrotor'), `obs_mean` and `obs_scale`
(the policy sees (obs - obs_mean) / obs_scale). numpy at
batch 1 is several times faster than eager torch, and the autopilot needs no torch.
"""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np

from vectorpilot.action import command_from_action
from vectorpilot.messages import ActuatorCommand, Setpoint, VehicleState
from vectorpilot.observation import BASE_DIM, observe
from vectorpilot.vehicle import VehicleParams

POLICY_DIR = Path(__file__).resolve().parent.parent / "policies"

_LAYERS = {"quadcopter": ("a1", "a2", "out"), "tiltrotor": ("a1", "a2", "t1", "m1", "out")}


class PolicyError(ValueError):
    """A policy file that cannot be flown; the message says why."""


class NumpyActor:
    """The deterministic actor mean(obs) in float64 numpy."""

    def __init__(self, architecture: str, weights: dict[str, np.ndarray], obs_scale: np.ndarray,
                 obs_mean: np.ndarray | None = None):
        if architecture not in _LAYERS:
            raise PolicyError(f"unknown policy architecture {architecture!r}")
        missing = [f"{layer}.{kind}" for layer in _LAYERS[architecture] for kind in ("weight", "bias")
                   if f"{layer}.{kind}" not in weights]
        if missing:
            raise PolicyError(f"policy is missing {missing[0]}")
        for name, array in weights.items():
            if not np.all(np.isfinite(array)):
                raise PolicyError(f"policy weight {name} has non-finite values")
        self.architecture = architecture
        self.inv_scale = 1.0 / np.asarray(obs_scale, dtype=np.float64)
        self.mean = np.zeros_like(self.inv_scale) if obs_mean is None else np.asarray(obs_mean, dtype=np.float64)
        self._w = {k: np.ascontiguousarray(v, dtype=np.float64) for k, v in weights.items()}
        self.obs_dim = self._w["a1.weight"].shape[1] + (self._w["t1.weight"].shape[1] if "t1.weight" in self._w else 0)
        if self.inv_scale.shape != (self.obs_dim,) or self.mean.shape != (self.obs_dim,):
            raise PolicyError(f"obs_scale/obs_mean have {self.inv_scale.size}/{self.mean.size} entries, "
                              f"the network takes {self.obs_dim}")
        if not (np.all(np.isfinite(self.inv_scale)) and np.all(np.isfinite(self.mean))):
            raise PolicyError("obs_scale/obs_mean have non-finite values")
        self.act_dim = self._w["out.weight"].shape[0]

    @classmethod
    def load(cls, path: str | Path) -> "NumpyActor":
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
        try:
            return cls(architecture, arrays, obs_scale, obs_mean)
        except PolicyError as exc:
            raise PolicyError(f"{path}: {exc}") from None

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        w = self._w
        x = (np.asarray(obs, dtype=np.float64) - self.mean) * self.inv_scale
        if self.architecture == "quadcopter":
            h = np.tanh(w["a1.weight"] @ x + w["a1.bias"])
            h = np.tanh(w["a2.weight"] @ h + w["a2.bias"])
        else:
            base = np.tanh(w["a1.weight"] @ x[:BASE_DIM] + w["a1.bias"])
            base = np.tanh(w["a2.weight"] @ base + w["a2.bias"])
            tilt = np.tanh(w["t1.weight"] @ x[BASE_DIM:] + w["t1.bias"])
            h = np.tanh(w["m1.weight"] @ np.concatenate([base, tilt]) + w["m1.bias"])
        return np.tanh(w["out.weight"] @ h + w["out.bias"])


def shipped_policy(vehicle: str) -> Path:
    """The trained policy committed with the autopilot (`autopilot/policies/<vehicle>.npz`)."""
    return POLICY_DIR / f"{vehicle}.npz"


class PolicyController:
    """The policy as a controller: the shared observation in, the shared action scaling out."""

    def __init__(self, params: VehicleParams, actor: NumpyActor):
        if actor.act_dim != params.n_actuators:
            raise PolicyError(f"policy drives {actor.act_dim} actuators, the {params.kind} has {params.n_actuators}")
        self.params = params
        self.actor = actor
        self.inject_non_finite = False  # failure injection (the SYS_FAIL_POLICY parameter): output NaN
        self.last_observation = np.zeros(actor.obs_dim)
        self.last_action = np.zeros(actor.act_dim)

    def reset(self) -> None:
        """The policy is memoryless."""

    def update(self, state: VehicleState, setpoint: Setpoint, dt: float) -> ActuatorCommand:
        self.last_observation = observe(state, setpoint)
        self.last_action = self.actor(self.last_observation)
        if self.inject_non_finite:
            self.last_action = np.full(self.actor.act_dim, np.nan)
            return ActuatorCommand(thrust_n=np.full(4, np.nan), tilt_rate_rads=np.full(self.params.n_actuators - 4, np.nan))
        return command_from_action(self.last_action, self.params)
