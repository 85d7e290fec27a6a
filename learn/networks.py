"""Actor and critic networks of Fig. 2 of the paper, tanh everywhere.

| network           | layers (widths)                                                     |
|-------------------|---------------------------------------------------------------------|
| quadcopter actor  | 18 -> A1 (64) -> A2 (64) -> 4, tanh output = Gaussian mean           |
| tilt-rotor actor  | base 18 -> A1 (64) -> A2 (64); tilt errors 4 -> T1 (32);              |
|                   | [A2, T1] -> M1 (64) -> 8, tanh output                               |
| critic            | 18 or 22 -> C1 (64) -> C2 (64) -> 1                                  |

The widths are the paper's layout; the flight layout (`vectorpilot.observation`) widens
the base and tilt inputs by the action history and keeps the same split, so the
developmental transfer works the same on it.

Inputs are normalised inside the network by buffers (fixed scales from
`observation_scale`, or running statistics), so a policy's normalisation travels with
its weights.
Networks trained from scratch start from CleanRL's orthogonal initialisation; the layers
that developmental transfer adds start Xavier-uniform in [-0.1, 0.1] (the paper).
"""

from __future__ import annotations

import math

import numpy as np
import torch
from torch import nn

from vectorpilot.observation import E_OMEGA, E_P, E_V, PAPER, ROTATION, ObservationLayout

HIDDEN = 64
TILT_HIDDEN = 32


def observation_scale(dim: int) -> np.ndarray:
    """Typical magnitude of each observation entry: metres, 2 m/s, 1, 5 rad/s; tilts (rad)
    and previous actions 1."""
    scale = np.ones(dim)
    scale[E_P] = 1.0
    scale[E_V] = 2.0
    scale[ROTATION] = 1.0
    scale[E_OMEGA] = 5.0
    return scale


def xavier_small(layer: nn.Linear) -> nn.Linear:
    """Xavier-uniform weights clipped to [-0.1, 0.1] and zero biases (Sec. 3.5 of the paper)."""
    nn.init.xavier_uniform_(layer.weight)
    with torch.no_grad():
        layer.weight.clamp_(-0.1, 0.1)
    nn.init.zeros_(layer.bias)
    return layer


def orthogonal(layer: nn.Linear, gain: float = math.sqrt(2)) -> nn.Linear:
    """CleanRL's initialisation for networks trained from scratch."""
    nn.init.orthogonal_(layer.weight, gain)
    nn.init.zeros_(layer.bias)
    return layer


class _Scaled(nn.Module):
    """Inputs enter as (obs - obs_mean) / obs_scale: fixed scales, or running statistics
    when PPO normalises observations; either way they are buffers saved with the weights."""

    def __init__(self, dim: int):
        super().__init__()
        self.register_buffer("obs_mean", torch.zeros(dim))
        self.register_buffer("obs_scale", torch.as_tensor(observation_scale(dim), dtype=torch.float32))

    def normalise(self, obs: torch.Tensor) -> torch.Tensor:
        return (obs - self.obs_mean) / self.obs_scale


class QuadActor(_Scaled):
    """base -> A1 -> A2 -> 4: the quadcopter policy's mean action."""

    act_dim = 4

    def __init__(self, hidden: int = HIDDEN, layout: ObservationLayout = PAPER):
        super().__init__(layout.base_dim)
        self.layout, self.obs_dim = layout, layout.base_dim
        self.a1 = orthogonal(nn.Linear(layout.base_dim, hidden))
        self.a2 = orthogonal(nn.Linear(hidden, hidden))
        self.out = orthogonal(nn.Linear(hidden, 4), 0.01)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        x = self.normalise(obs)
        return torch.tanh(self.out(torch.tanh(self.a2(torch.tanh(self.a1(x))))))


class TiltActor(_Scaled):
    """A1, A2 on the base observation, T1 on the tilt part, M1 joining them -> 8."""

    act_dim = 8

    def __init__(self, hidden: int = HIDDEN, tilt_hidden: int = TILT_HIDDEN, layout: ObservationLayout = PAPER):
        super().__init__(layout.dim(True))
        self.layout, self.obs_dim, self.base_dim = layout, layout.dim(True), layout.base_dim
        self.a1 = orthogonal(nn.Linear(layout.base_dim, hidden))
        self.a2 = orthogonal(nn.Linear(hidden, hidden))
        self.t1 = orthogonal(nn.Linear(layout.tilt_dim, tilt_hidden))
        self.m1 = orthogonal(nn.Linear(hidden + tilt_hidden, hidden))
        self.out = orthogonal(nn.Linear(hidden, 8), 0.01)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        x = self.normalise(obs)
        base = torch.tanh(self.a2(torch.tanh(self.a1(x[..., :self.base_dim]))))
        tilt = torch.tanh(self.t1(x[..., self.base_dim:]))
        return torch.tanh(self.out(torch.tanh(self.m1(torch.cat([base, tilt], dim=-1)))))


class Critic(_Scaled):
    """obs -> C1 -> C2 -> 1: the state value."""

    def __init__(self, obs_dim: int, hidden: int = HIDDEN):
        super().__init__(obs_dim)
        self.obs_dim = obs_dim
        self.c1 = orthogonal(nn.Linear(obs_dim, hidden))
        self.c2 = orthogonal(nn.Linear(hidden, hidden))
        self.out = nn.Linear(hidden, 1)
        nn.init.normal_(self.out.weight, std=1.0 / math.sqrt(hidden))
        nn.init.zeros_(self.out.bias)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        x = self.normalise(obs)
        return self.out(torch.tanh(self.c2(torch.tanh(self.c1(x))))).squeeze(-1)


def make_actor(has_tilt: bool, hidden: int = HIDDEN, layout: ObservationLayout = PAPER) -> nn.Module:
    return TiltActor(hidden=hidden, layout=layout) if has_tilt else QuadActor(hidden=hidden, layout=layout)
