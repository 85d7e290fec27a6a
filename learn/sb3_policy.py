"""A Stable-Baselines3 model as the autopilot's policy: its deterministic actor written as an
'mlp' `.npz` (`autopilot.control.policy`), equal to SB3's `predict(obs, deterministic=True)`.

PPO and A2C (ActorCriticPolicy): the policy branch of the MLP extractor, then `action_net`;
predict clips the mean to the action space. SAC: `latent_pi`, then `mu`, squashed by tanh.
Only the flattening features extractor and the activations the numpy actor runs are taken;
anything else is refused with a one-line error rather than converted approximately.
Observations are used as the environment gives them (no VecNormalize statistics).
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np
from torch import nn

from autopilot.control.policy import REFERENCE_TOLERANCE, NumpyActor, PolicyError
from learn.export import write_policy
from learn.networks import observation_scale
from vectorpilot.observation import observation_dim
from vectorpilot.vehicle import load_vehicle

ALGORITHMS = ("ppo", "a2c", "sac")


def _activation(module: nn.Module) -> str:
    if isinstance(module, nn.Tanh):
        return "tanh"
    if isinstance(module, nn.ReLU):
        return "relu"
    if isinstance(module, nn.ELU) and module.alpha == 1.0:
        return "elu"
    if isinstance(module, nn.LeakyReLU) and module.negative_slope == 0.01:
        return "leaky_relu"
    raise PolicyError(f"activation {module} has no counterpart in the autopilot's numpy actor")


def _chain(modules: list[nn.Module]) -> tuple[list[nn.Linear], str]:
    """The linear layers of Linear, activation, Linear, activation, ..., Linear and their one activation."""
    linears, activations = [], set()
    for index, module in enumerate(modules):
        if (index % 2 == 0) != isinstance(module, nn.Linear):
            raise PolicyError(f"the actor is not Linear and activation in turn (found {type(module).__name__})")
        if isinstance(module, nn.Linear):
            linears.append(module)
        else:
            activations.add(_activation(module))
    if len(modules) % 2 == 0:
        raise PolicyError("the actor ends in an activation, not in its output layer")
    if len(activations) > 1:
        raise PolicyError(f"the actor mixes activations {sorted(activations)}; the numpy actor runs one")
    return linears, activations.pop() if activations else "tanh"


def algorithm_of(path: str | Path) -> str:
    """'ppo', 'a2c' or 'sac', from the policy class recorded in an SB3 model file."""
    try:
        with zipfile.ZipFile(path) as archive:
            data = json.loads(archive.read("data"))
        module = data["policy_class"]["__module__"]
    except FileNotFoundError:
        raise PolicyError(f"{path}: no such model file") from None
    except (zipfile.BadZipFile, KeyError, ValueError, TypeError) as exc:
        raise PolicyError(f"{path}: not a Stable-Baselines3 model file ({exc})") from None
    name = module.split(".")[1] if module.startswith("stable_baselines3.") else module
    if module == "stable_baselines3.common.policies":  # PPO and A2C share ActorCriticPolicy; PPO's clip range tells
        name = "ppo" if "clip_range" in data else "a2c"
    if name not in ALGORITHMS:
        raise PolicyError(f"{path}: a {module} policy; converted are {', '.join(a.upper() for a in ALGORITHMS)}")
    return name


def load_model(path: str | Path):
    """The SB3 model in `path` on the CPU."""
    import stable_baselines3

    algorithm = getattr(stable_baselines3, algorithm_of(path).upper())
    return algorithm.load(str(path), device="cpu")


def sb3_arrays(model) -> dict[str, np.ndarray]:
    """The model's deterministic actor as the arrays of an 'mlp' policy file."""
    from stable_baselines3.common.policies import ActorCriticPolicy
    from stable_baselines3.common.torch_layers import FlattenExtractor
    from stable_baselines3.sac.policies import SACPolicy

    policy = model.policy
    if isinstance(policy, ActorCriticPolicy):
        extractor, modules = policy.pi_features_extractor, [*policy.mlp_extractor.policy_net, policy.action_net]
    elif isinstance(policy, SACPolicy):
        if policy.actor.use_sde:
            raise PolicyError("SAC with gSDE clips its mean before the tanh; convert a SAC trained without use_sde")
        extractor, modules = policy.actor.features_extractor, [*policy.actor.latent_pi, policy.actor.mu]
    else:
        raise PolicyError(f"a {type(policy).__name__}; converted are PPO, A2C (ActorCriticPolicy) and SAC")
    if not isinstance(extractor, FlattenExtractor):
        raise PolicyError(f"features extractor {type(extractor).__name__}: only the flattening one converts")
    space = model.action_space
    if not (np.all(space.low == -1.0) and np.all(space.high == 1.0)):
        raise PolicyError("the action space is not [-1, 1] per actuator, as the autopilot's actions are")
    linears, activation = _chain(modules)
    arrays = {}
    for index, layer in enumerate(linears):
        arrays[f"mlp.{index}.weight"] = layer.weight.detach().cpu().double().numpy()
        arrays[f"mlp.{index}.bias"] = layer.bias.detach().cpu().double().numpy()
    dim = int(np.prod(model.observation_space.shape))
    arrays.update(architecture=np.array("mlp"), activation=np.array(activation),
                  squash=np.array("tanh" if policy.squash_output else "clip"),
                  obs_mean=np.zeros(dim), obs_scale=np.ones(dim))
    return arrays


def check_observations(dim: int, count: int = 64, seed: int = 0) -> np.ndarray:
    """Observations spread as the policy meets them (each entry by its typical magnitude)."""
    return np.random.default_rng(seed).normal(size=(count, dim)) * observation_scale(dim)


def convert_sb3(model_path: str | Path, vehicle: str, out: str | Path) -> tuple[Path, float]:
    """Write the SB3 model at `model_path` as an `.npz` policy for `vehicle`.

    The written file is read back and its actions compared with the model's
    `predict(obs, deterministic=True)`; a difference over REFERENCE_TOLERANCE is refused.
    Returns `out` and the largest difference found.
    """
    model = load_model(model_path)
    params = load_vehicle(vehicle)
    expected = (observation_dim(params.has_tilt),), (params.n_actuators,)
    got = model.observation_space.shape, model.action_space.shape
    if got != expected:
        raise PolicyError(f"{model_path}: the model maps {got[0]} -> {got[1]}, the {vehicle} policy maps "
                          f"{expected[0]} -> {expected[1]}")
    try:
        arrays = sb3_arrays(model)
    except PolicyError as exc:
        raise PolicyError(f"{model_path}: {exc}") from None
    out = write_policy(arrays, out)
    actor, obs = NumpyActor.load(out), check_observations(expected[0][0])
    error = float(np.max(np.abs(np.array([actor(o) for o in obs]) - model.predict(obs, deterministic=True)[0])))
    if not error <= REFERENCE_TOLERANCE:
        out.unlink()
        raise PolicyError(f"{model_path}: the converted policy differs from the model's predict by {error:.3g} "
                          f"(tolerance {REFERENCE_TOLERANCE:g}); nothing written")
    return out, error

