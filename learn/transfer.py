"""Developmental transfer (Sec. 3.5 of the paper): from a trained quadcopter agent to the
tilt-rotor's. The Conventional-NN baseline is no agent of this module: `learn.ppo.train`
with no agent draws a fresh one from the run's seed, as `train --vehicle tiltrotor` does.

- Actor: A1 and A2 copied from the quadcopter actor and frozen; T1, M1 and the output
  layer Xavier-initialised in [-0.1, 0.1].
- Critic: C2 and the output layer copied from the quadcopter critic; C1 re-initialised
  for 22 inputs; the whole critic keeps training.

The new layers are drawn from a generator seeded by the run's seed alone, not from torch's
global one, whose state depends on what ran before in the process: so one seed gives one
tilt-rotor whichever command trains it (`experiment`, or `train --from-quadcopter`), and
whichever worker ran which job first.
"""

from __future__ import annotations

import contextlib

import torch

from learn.networks import Critic, QuadActor, TiltActor, xavier_small
from learn.ppo import Agent, PPOConfig, critic_dim


@contextlib.contextmanager
def _seeded(seed: int):
    """torch's global generator set to `seed` inside, and given back as it was afterwards."""
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        yield


def developmental_agent(quad: Agent, cfg: PPOConfig, seed: int) -> Agent:
    if not isinstance(quad.actor, QuadActor):
        raise ValueError("developmental transfer starts from a quadcopter agent")
    with _seeded(seed):
        layout = quad.actor.layout
        actor = TiltActor(hidden=quad.actor.a1.out_features, layout=layout)
        critic = Critic(critic_dim(True, cfg), hidden=quad.critic.c1.out_features)
        for layer in (actor.t1, actor.m1, actor.out, critic.c1):
            xavier_small(layer)
    with torch.no_grad():
        actor.a1.load_state_dict(quad.actor.a1.state_dict())
        actor.a2.load_state_dict(quad.actor.a2.state_dict())
        for net, source in ((actor, quad.actor), (critic, quad.critic)):
            net.obs_mean[:layout.base_dim] = source.obs_mean
            net.obs_scale[:layout.base_dim] = source.obs_scale
        critic.c2.load_state_dict(quad.critic.c2.state_dict())
        critic.out.load_state_dict(quad.critic.out.state_dict())
    for layer in (actor.a1, actor.a2):
        for p in layer.parameters():
            p.requires_grad_(False)
    return Agent(True, cfg, actor=actor, critic=critic)
