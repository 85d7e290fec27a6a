"""Policy files: the trained actor written as `.npz` for `autopilot.control.policy`."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from torch import nn

from autopilot.control.policy import NumpyActor
from learn.task import FlightConditions
from vectorpilot.action import PAPER_THRUST


def actor_arrays(actor: nn.Module, ground: bool = False, delay_max: int | None = None,
                 thrust_range: str = PAPER_THRUST) -> dict[str, np.ndarray]:
    """The weights, plus what the actor observes, (`ground`) whether it trained on the ground,
    with a delay input the most control periods of delay it trained on (`delay_max`: the
    autopilot tells it no more), and its actions' thrust range where it is not the paper's."""
    arrays = {k: v.detach().cpu().double().numpy() for k, v in actor.state_dict().items()}
    arrays["architecture"] = np.array("tiltrotor" if actor.act_dim == 8 else "quadcopter")
    if actor.layout.heading_frame:
        arrays["observation"] = np.array(actor.layout.name)
        arrays["action_history"] = np.array(actor.layout.action_history)
        if actor.layout.delay_input:
            arrays["delay_input"] = np.array(True)
            if delay_max is not None:
                arrays["delay_max"] = np.array(int(delay_max))
    if ground:
        arrays["ground"] = np.array(True)
    if thrust_range != PAPER_THRUST:
        arrays["thrust_range"] = np.array(thrust_range)
    return arrays


def write_policy(arrays: dict[str, np.ndarray], path: str | Path) -> Path:
    """Write a policy file's arrays to `path` whole or not at all; returns `path`."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp.npz")
    np.savez(tmp, **arrays)
    tmp.replace(path)
    return path


def export_policy(actor: nn.Module, path: str | Path, ground: bool = False, delay_max: int | None = None,
                  thrust_range: str = PAPER_THRUST) -> Path:
    return write_policy(actor_arrays(actor, ground, delay_max, thrust_range), path)


def export_trained_policy(actor: nn.Module, path: str | Path, conditions: FlightConditions) -> Path:
    """The policy file of an actor trained under `conditions` (a recipe's flight section)."""
    return export_policy(actor, path, conditions.ground, conditions.delay_steps_max, conditions.thrust_range)


def numpy_actor(actor: nn.Module) -> NumpyActor:
    arrays = {k: v.detach().cpu().double().numpy() for k, v in actor.state_dict().items()}
    scale, mean = arrays.pop("obs_scale"), arrays.pop("obs_mean")
    return NumpyActor("tiltrotor" if actor.act_dim == 8 else "quadcopter", arrays, scale, mean, layout=actor.layout)
