"""PPO with a diagonal Gaussian policy, in one readable file (CleanRL's ppo_continuous_action
is the model). Symbols follow the paper and PPO: gamma, gae_lambda, clip_coef, vf_coef.

The policy's mean is the actor's tanh output; its standard deviation is state-independent,
either constant (the paper: sigma^2 = 1) or a learned log-std per action. Rollouts come
from `learn.envs.HoverVecEnv`; truncated episodes bootstrap from the critic's value of
their final observation.
"""

from __future__ import annotations

import copy
import csv
import dataclasses
import math
import os
import pickle
import time
from pathlib import Path
from typing import Callable, Literal

import numpy as np
import torch
from torch import nn

from learn.envs import HoverVecEnv, privileged_dim
from learn.networks import Critic, make_actor
from learn.recipes import bundled_recipes, find_recipe
from learn.task import FlightConditions, HoverTask
from vectorpilot.config import ConfigError, from_mapping, param, read_yaml
from vectorpilot.vehicle import VehicleParams


@dataclasses.dataclass(frozen=True)
class PPOConfig:
    """PPO settings; `paper.yaml` is Table 2, `fast.yaml` what trains fastest here."""

    total_steps: int = param(2_000_000, lo=1, hi=10**10, doc="environment steps (all environments together)")
    num_envs: int = param(64, lo=1, hi=4096, doc="vehicles stepped together")
    num_steps: int = param(128, lo=1, hi=100_000, doc="steps per environment per rollout")
    learning_rate: float = param(3e-4, lo=0.0, hi=1.0, doc="Adam step size at the start")
    anneal_lr: bool = param(True, doc="decay the learning rate linearly to 0 (the paper's schedule)")
    adam_betas: tuple[float, ...] = param((0.9, 0.999), lo=0.0, hi=1.0, length=2, doc="Adam (beta1, beta2)")
    gamma: float = param(0.99, lo=0.0, hi=1.0, doc="discount factor")
    gae_lambda: float = param(0.95, lo=0.0, hi=1.0, doc="GAE parameter")
    update_epochs: int = param(10, lo=1, hi=1000, doc="passes over each rollout")
    minibatch_size: int = param(4096, lo=1, hi=10**7, doc="samples per gradient step")
    clip_coef: float = param(0.2, lo=0.0, hi=10.0, doc="PPO ratio clip")
    vf_coef: float = param(0.5, lo=0.0, hi=100.0, doc="value-loss weight")
    ent_coef: float = param(0.0, lo=0.0, hi=10.0, doc="entropy bonus weight")
    max_grad_norm: float = param(0.5, lo=0.0, hi=1e6, doc="gradient-norm clip (0 = off)")
    sigma: Literal["constant", "learned", "scheduled"] = param("learned", doc="state-independent std: fixed, a learned log-std, or decayed from init_sigma to final_sigma")
    init_sigma: float = param(0.5, lo=1e-3, hi=10.0, doc="std at the start (constant: for the whole run)")
    final_sigma: float = param(0.05, lo=1e-3, hi=10.0, doc="scheduled: std at the end, reached log-linearly")
    normalize_obs: bool = param(False, doc="normalise observations by running mean and std (kept with the weights)")
    reward_scale: float = param(0.1, lo=1e-6, hi=1e6, doc="rewards are multiplied by this before learning")
    control_substeps: int = param(1, lo=1, hi=100, doc="physics steps per action (1 = 100 Hz)")
    so3_episodes: int = param(500, lo=0, hi=10**9, doc="episodes with SO(3) starts, counted over all environments")
    goal_bonus: float = param(0.0, lo=0.0, hi=1e6, doc="HoverTask.goal_bonus during training (0 = the paper's reward)")
    goal_bonus_radius_m: float = param(0.0866, unit="m", lo=0.0, hi=1.0, doc="HoverTask.goal_bonus_radius_m during training (released code: 0.0866)")
    train_bound_m: float = param(1.5, unit="m", lo=1.1, hi=3.0, doc="HoverTask.bound_half_width_m during training (1.5 = the paper's 3 m cube)")
    train_max_steps: int = param(1500, lo=10, hi=10**6, doc="HoverTask.max_steps during training: shorter episodes reset "
                                 "more often, so more of the data is recovery from a start (truncation is bootstrapped)")
    train_start_half_width_m: float = param(1.0, unit="m", lo=0.0, hi=2.9, doc="HoverTask.start_half_width_m during training (1.0 = the paper's 2 m cube)")
    train_attitude_max_rad: float = param(math.pi / 3, unit="rad", lo=0.0, hi=math.pi, doc="HoverTask.start_attitude_max_rad during training (pi/3 = the paper's starts)")
    hidden: int = param(64, lo=4, hi=4096, doc="width of A1, A2, C1, C2 and M1")
    checkpoint_every: int = param(50, lo=1, hi=10**6, doc="updates between checkpoints")
    alpha_yaw: float = param(0.0, lo=0.0, hi=1e6, doc="HoverTask.alpha_yaw during training (the flight task's heading reward)")
    precision_bonus: float = param(0.0, lo=0.0, hi=1e6, doc="HoverTask.precision_bonus during training")
    precision_scale_m: float = param(0.05, unit="m", lo=1e-3, hi=10.0, doc="HoverTask.precision_scale_m during training")
    alpha_p_axes: float = param(0.0, lo=0.0, hi=1e6, doc="HoverTask.alpha_p_axes during training (0: the position "
                                "error's Euclidean norm alone, the paper's)")
    heading_level_power: float = param(0.0, lo=0.0, hi=64.0, doc="HoverTask.heading_level_power during training (0: the "
                                       "heading term whatever the tilt)")
    alpha_attitude: float = param(0.1, lo=0.0, hi=1e6, doc="HoverTask.alpha_phi and alpha_theta during training (0.1: the "
                                   "paper's weight of |roll| and of |pitch|)")
    alpha_servo_tilt: float = param(0.5, lo=0.0, hi=1e6, doc="HoverTask.alpha_tilt during training (0.5: the paper's weight "
                                     "of the servo tilts, Eq. 4)")
    flight: FlightConditions = param(FlightConditions(), doc="the flight task's conditions (none: the paper's hover task)")
    privileged_critic: bool = param(False, doc="the critic sees the true state, the actions still on their way to the "
                                    "rotors, the delay, the disturbance and the dynamics (flight task; the policy still sees what it flies on)")

    def __post_init__(self) -> None:
        if self.privileged_critic and not self.flight.enabled:
            raise ConfigError("privileged_critic needs flight conditions: without them the critic sees what the policy sees")
        if self.privileged_critic and self.normalize_obs:
            raise ConfigError("privileged_critic and normalize_obs do not go together (the statistics are the policy's input)")

    @property
    def layout(self):
        """The observation layout the policy trains on (the flight layout when any condition is set)."""
        return self.flight.layout


def critic_dim(has_tilt: bool, cfg: PPOConfig) -> int:
    """The critic's input width: the policy's observation, or the privileged critic's."""
    dim = cfg.layout.dim(has_tilt)
    return dim + privileged_dim(cfg.flight, 8 if has_tilt else 4) if cfg.privileged_critic else dim


def load_config(name_or_path: str, _seen: tuple[Path, ...] = ()) -> PPOConfig:
    """A PPO recipe. `base: NAME` in it starts from that recipe and changes only the keys it
    writes, inside a `flight:` section too, so a variant states just its differences."""
    path = find_recipe(name_or_path) or Path(name_or_path)
    raw = read_yaml(path)
    if not (isinstance(raw, dict) and "base" in raw):
        return from_mapping(PPOConfig, raw, str(path))
    changes = {k: v for k, v in raw.items() if k != "base"}
    base_path = find_recipe(str(raw["base"]), path.parent)
    if base_path is None:
        raise ConfigError(f"{path}: base: no recipe {raw['base']!r} (bundled: {bundled_recipes()}; or a PPO YAML file)")
    if base_path.resolve() in _seen + (path.resolve(),):
        raise ConfigError(f"{path}: base: {raw['base']!r} leads back to a recipe already on the way")
    base = dataclasses.asdict(load_config(str(base_path), _seen + (path.resolve(),)))
    for key, value in changes.items():
        base[key] = {**base[key], **value} if isinstance(value, dict) and isinstance(base.get(key), dict) else value
    return from_mapping(PPOConfig, base, str(path))


class RunningStats:
    """Mean and variance of every observation seen (Chan's parallel update)."""

    def __init__(self, dim: int):
        self.count, self.mean, self.m2 = 0, np.zeros(dim), np.zeros(dim)

    def update(self, batch: np.ndarray) -> None:
        n = len(batch)
        mean, m2 = batch.mean(axis=0), ((batch - batch.mean(axis=0)) ** 2).sum(axis=0)
        delta, total = mean - self.mean, self.count + n
        self.mean = self.mean + delta * n / total
        self.m2 = self.m2 + m2 + delta ** 2 * self.count * n / total
        self.count = total

    def apply(self, net: nn.Module, keep_first: int) -> None:
        std = np.sqrt(self.m2 / max(self.count, 1) + 1e-8)
        with torch.no_grad():
            net.obs_mean[keep_first:] = torch.as_tensor(self.mean[keep_first:], dtype=torch.float32)
            net.obs_scale[keep_first:] = torch.as_tensor(np.maximum(std[keep_first:], 1e-3), dtype=torch.float32)


class Agent(nn.Module):
    """Actor, critic and the policy's state-independent log-std."""

    def __init__(self, has_tilt: bool, cfg: PPOConfig, actor: nn.Module | None = None, critic: nn.Module | None = None):
        super().__init__()
        self.actor = actor if actor is not None else make_actor(has_tilt, cfg.hidden, cfg.layout)
        self.critic = critic if critic is not None else Critic(critic_dim(has_tilt, cfg), cfg.hidden)
        log_std = torch.full((self.actor.act_dim,), math.log(cfg.init_sigma))
        if cfg.sigma == "learned":
            self.log_std = nn.Parameter(log_std)
        else:
            self.register_buffer("log_std", log_std)

    def distribution(self, obs: torch.Tensor) -> torch.distributions.Normal:
        mean = self.actor(obs)
        # No argument checks: they took a tenth of a rollout step's inference (318 -> 288 us for 64
        # tilt-rotors), on a mean that is the actor's tanh and a std that is an exp; the same values.
        return torch.distributions.Normal(mean, self.log_std.exp().expand_as(mean), validate_args=False)


@dataclasses.dataclass
class TrainResult:
    agent: Agent
    global_step: int
    seconds: float                 # the whole run's training time, earlier segments of a resumed run included
    metrics_csv: Path | None
    history: list[dict]            # this call's rows
    checkpoint: dict               # the final training state (what `checkpoint.pt` holds)


def training_task(cfg: PPOConfig) -> HoverTask:
    """The hover task as `cfg` trains on it (raises ConfigError for settings that do not fit together)."""
    return HoverTask(control_substeps=cfg.control_substeps, so3_episodes=math.ceil(cfg.so3_episodes / cfg.num_envs),
                     goal_bonus=cfg.goal_bonus, goal_bonus_radius_m=cfg.goal_bonus_radius_m, bound_half_width_m=cfg.train_bound_m,
                     start_attitude_max_rad=cfg.train_attitude_max_rad, start_half_width_m=cfg.train_start_half_width_m,
                     max_steps=cfg.train_max_steps, alpha_yaw=cfg.alpha_yaw, precision_bonus=cfg.precision_bonus,
                     precision_scale_m=cfg.precision_scale_m, alpha_p_axes=cfg.alpha_p_axes,
                     heading_level_power=cfg.heading_level_power, alpha_phi=cfg.alpha_attitude, alpha_theta=cfg.alpha_attitude,
                     alpha_tilt=cfg.alpha_servo_tilt)


def save_checkpoint(path: Path, state: dict) -> None:
    """Write a training state whole or not at all."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    torch.save(state, tmp)
    tmp.replace(path)


def load_checkpoint(path: str | Path) -> dict:
    return torch.load(path, map_location="cpu", weights_only=False)


def resumable(state: dict) -> bool:
    """Whether a checkpoint holds the whole training state (older ones hold only the weights)."""
    return "envs" in state


def config_of(state: dict) -> PPOConfig:
    """The configuration a checkpoint's run trains with."""
    return from_mapping(PPOConfig, state["config"], "checkpoint config")


def check_resumable(state: dict, params: VehicleParams, cfg: PPOConfig) -> None:
    """A run continues only with the vehicle and settings it trained with (its length may change)."""
    if not resumable(state):
        raise ConfigError("the checkpoint holds only the weights (written before exact resume): it cannot be resumed")
    if state["vehicle"] != params.kind:
        raise ConfigError(f"a {state['vehicle']} checkpoint, expected {params.kind}")
    saved, given = config_of(state), cfg
    for field in dataclasses.fields(PPOConfig):
        if field.name not in ("total_steps", "checkpoint_every") and getattr(saved, field.name) != getattr(given, field.name):
            raise ConfigError(f"the checkpoint's run trains with {field.name} = {getattr(saved, field.name)!r}, "
                              f"not {getattr(given, field.name)!r}")


METRICS_FIELDS = ["update", "global_step", "seconds", "steps_per_s", "episode_reward", "episode_length", "learning_rate",
                  "policy_loss", "value_loss", "approx_kl", "clip_fraction", "sigma_mean"]
RECENT_EPISODES = 200   # the episode reward and length of a row are means over this many latest episodes


def default_physics_threads() -> int:
    """Two threads for a run's physics where the process may use two cores.

    The rest of a run (the networks, the environment's Python) is one thread, so the second
    one steps physics while the other core would idle: when a run is alone, and when the
    shorter of two runs side by side has finished (`vectorpilot experiment`). More threads
    would speed up only the physics, a fifth to a third of a run."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    return min(2, cores)


def train(params: VehicleParams, cfg: PPOConfig, *, seed: int = 0, agent: Agent | None = None,
          out_dir: Path | None = None, resume: dict | None = None,
          on_update: Callable[[dict], None] | None = None,
          on_checkpoint: Callable[[dict], None] | None = None, physics_threads: int | None = None) -> TrainResult:
    """Train `agent` (a fresh one if None) for `cfg.total_steps` on the hover task.

    Every `cfg.checkpoint_every` updates the whole training state goes to `on_checkpoint` (and
    to `out_dir/checkpoint.pt`): `resume` with it, in any process, continues the run exactly,
    to the policy the run would have reached had it never stopped. The learning-rate and sigma
    schedules count from the run's first update, not from the resume point. `physics_threads`
    (default `default_physics_threads()`) changes the speed, never the result."""
    torch.set_num_threads(1)
    if resume is not None:
        check_resumable(resume, params, cfg)
    else:
        torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    threads = default_physics_threads() if physics_threads is None else physics_threads
    envs = HoverVecEnv(cfg.num_envs, params, task=training_task(cfg), conditions=cfg.flight, physics_threads=threads) \
        if resume is None else pickle.loads(resume["envs"])
    envs.vehicles.use_threads(threads)   # a resumed run steps on this process's threads, not the checkpoint's
    envs.privileged_critic = cfg.privileged_critic
    agent = agent if agent is not None else Agent(params.has_tilt, cfg)
    if resume is not None:
        agent.load_state_dict(resume["agent"])
        parameters = dict(agent.named_parameters())
        for frozen in resume["frozen"]:
            parameters[frozen].requires_grad_(False)
    trainable = [p for p in agent.parameters() if p.requires_grad]
    optimizer = torch.optim.Adam(trainable, lr=cfg.learning_rate, betas=tuple(cfg.adam_betas), eps=1e-5)
    n, t_len, dim, act_dim = cfg.num_envs, cfg.num_steps, envs.single_observation_space.shape[0], params.n_actuators
    batch = n * t_len
    num_updates = max(1, cfg.total_steps // batch)
    obs_buf = torch.zeros((t_len, n, dim))
    critic_obs_buf = torch.zeros((t_len, n, agent.critic.obs_dim)) if cfg.privileged_critic else obs_buf  # else the same buffer

    def critic_input(policy_obs: torch.Tensor) -> torch.Tensor:
        """What the critic values: the policy's observation, or the privileged one of the same step."""
        if not cfg.privileged_critic:
            return policy_obs
        return torch.as_tensor(envs.critic_observation(), dtype=torch.float32)
    act_buf = torch.zeros((t_len, n, act_dim))
    logp_buf = torch.zeros((t_len, n))
    rew_buf = torch.zeros((t_len, n))
    done_buf = torch.zeros((t_len, n))
    val_buf = torch.zeros((t_len, n))
    stats = RunningStats(dim)
    if resume is None:
        first_update, global_step, seconds_before = 0, 0, 0.0
        obs_np, _ = envs.reset(seed=seed)
        next_obs = torch.as_tensor(obs_np, dtype=torch.float32)
        next_done = torch.zeros(n)
        episode_return = np.zeros(n)
        episode_length = np.zeros(n, dtype=np.int64)
        finished_returns: list[float] = []
        finished_lengths: list[int] = []
    else:
        optimizer.load_state_dict(resume["optimizer"])
        first_update, global_step, seconds_before = int(resume["update"]), int(resume["global_step"]), float(resume["seconds"])
        rng.bit_generator.state = resume["rng"]
        torch.set_rng_state(resume["torch_rng"])
        next_obs, next_done = resume["next_obs"].clone(), resume["next_done"].clone()
        episode_return, episode_length = resume["episode_return"].copy(), resume["episode_length"].copy()
        finished_returns, finished_lengths = list(resume["finished_returns"]), list(resume["finished_lengths"])
        stats.count, stats.mean, stats.m2 = resume["stats"]["count"], resume["stats"]["mean"].copy(), resume["stats"]["m2"].copy()
    history: list[dict] = []
    writer = None
    metrics_csv = None
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
        metrics_csv = out_dir / "metrics.csv"
        handle = _metrics_file(metrics_csv, first_update if resume is not None else None)
        writer = csv.DictWriter(handle, fieldnames=METRICS_FIELDS)
    # Transferred, frozen layers keep the input normalisation they were trained with.
    frozen_dims = agent.actor.layout.base_dim if not agent.actor.a1.weight.requires_grad else 0
    start = time.perf_counter()

    def state(update: int) -> dict:
        return {"agent": copy.deepcopy(agent.state_dict()), "optimizer": copy.deepcopy(optimizer.state_dict()), "config": dataclasses.asdict(cfg),
                "vehicle": params.kind, "global_step": global_step, "seed": seed,
                "frozen": [name for name, p in agent.named_parameters() if not p.requires_grad],
                "update": update, "seconds": seconds_before + time.perf_counter() - start,
                "rng": rng.bit_generator.state, "torch_rng": torch.get_rng_state(), "envs": pickle.dumps(envs),
                "next_obs": next_obs.clone(), "next_done": next_done.clone(),
                "episode_return": episode_return.copy(), "episode_length": episode_length.copy(),
                "finished_returns": finished_returns[-RECENT_EPISODES:], "finished_lengths": finished_lengths[-RECENT_EPISODES:],
                "stats": {"count": stats.count, "mean": stats.mean.copy(), "m2": stats.m2.copy()}}

    for update in range(first_update, num_updates):
        frac = 1.0 - update / num_updates
        lr = cfg.learning_rate * frac if cfg.anneal_lr else cfg.learning_rate
        for group in optimizer.param_groups:
            group["lr"] = lr
        if cfg.sigma == "scheduled":
            progress = update / max(num_updates - 1, 1)
            agent.log_std.fill_(math.log(cfg.init_sigma) + progress * math.log(cfg.final_sigma / cfg.init_sigma))
        for step in range(t_len):
            obs_buf[step] = next_obs
            if cfg.privileged_critic:
                critic_obs_buf[step] = critic_input(next_obs)
            done_buf[step] = next_done
            with torch.no_grad():
                dist = agent.distribution(next_obs)
                action = dist.sample()
                logp_buf[step] = dist.log_prob(action).sum(-1)
                val_buf[step] = agent.critic(critic_obs_buf[step])
            act_buf[step] = action
            obs_np, reward, terminated, truncated, info = envs.step(action.numpy().astype(np.float64))
            reward = reward * cfg.reward_scale
            if truncated.any():
                # Bootstrap time-limit endings: the episode did not fail, it was cut.
                final = torch.as_tensor(info["final_critic_obs" if cfg.privileged_critic else "final_obs"][truncated],
                                        dtype=torch.float32)
                with torch.no_grad():
                    reward[truncated] += cfg.gamma * agent.critic(final).numpy()
            rew_buf[step] = torch.as_tensor(reward, dtype=torch.float32)
            done = terminated | truncated
            episode_return += reward / cfg.reward_scale
            episode_length += 1
            for i in np.flatnonzero(done):
                finished_returns.append(float(episode_return[i]))
                finished_lengths.append(int(episode_length[i]))
            del finished_returns[:-RECENT_EPISODES], finished_lengths[:-RECENT_EPISODES]
            episode_return[done] = 0.0
            episode_length[done] = 0
            next_obs = torch.as_tensor(obs_np, dtype=torch.float32)
            next_done = torch.as_tensor(done, dtype=torch.float32)
        global_step += batch
        with torch.no_grad():
            next_value = agent.critic(critic_input(next_obs))
            advantages = torch.zeros_like(rew_buf)
            last = torch.zeros(n)
            for step in reversed(range(t_len)):
                if step == t_len - 1:
                    nonterminal, value_next = 1.0 - next_done, next_value
                else:
                    nonterminal, value_next = 1.0 - done_buf[step + 1], val_buf[step + 1]
                delta = rew_buf[step] + cfg.gamma * value_next * nonterminal - val_buf[step]
                last = delta + cfg.gamma * cfg.gae_lambda * nonterminal * last
                advantages[step] = last
            returns = advantages + val_buf
        b_obs, b_act = obs_buf.reshape(batch, dim), act_buf.reshape(batch, act_dim)
        b_critic_obs = critic_obs_buf.reshape(batch, -1)
        if cfg.normalize_obs:
            stats.update(b_obs.double().numpy())
        b_logp, b_adv, b_ret = logp_buf.reshape(batch), advantages.reshape(batch), returns.reshape(batch)
        losses = {"policy_loss": 0.0, "value_loss": 0.0, "approx_kl": 0.0, "clip_fraction": 0.0}
        count = 0
        mb = min(cfg.minibatch_size, batch)
        for _epoch in range(cfg.update_epochs):
            order = torch.as_tensor(rng.permutation(batch))
            for begin in range(0, batch - mb + 1, mb):
                idx = order[begin:begin + mb]
                dist = agent.distribution(b_obs[idx])
                logp = dist.log_prob(b_act[idx]).sum(-1)
                log_ratio = logp - b_logp[idx]
                ratio = log_ratio.exp()
                adv = b_adv[idx]
                adv = (adv - adv.mean()) / (adv.std() + 1e-8)
                policy_loss = torch.max(-adv * ratio, -adv * ratio.clamp(1 - cfg.clip_coef, 1 + cfg.clip_coef)).mean()
                value_loss = 0.5 * ((agent.critic(b_critic_obs[idx]) - b_ret[idx]) ** 2).mean()
                entropy = dist.entropy().sum(-1).mean()
                loss = policy_loss + cfg.vf_coef * value_loss - cfg.ent_coef * entropy
                optimizer.zero_grad()
                loss.backward()
                if cfg.max_grad_norm > 0:
                    nn.utils.clip_grad_norm_(trainable, cfg.max_grad_norm)
                optimizer.step()
                with torch.no_grad():
                    losses["policy_loss"] += float(policy_loss)
                    losses["value_loss"] += float(value_loss)
                    losses["approx_kl"] += float(((ratio - 1) - log_ratio).mean())
                    losses["clip_fraction"] += float(((ratio - 1).abs() > cfg.clip_coef).float().mean())
                count += 1
        if cfg.normalize_obs:
            # New statistics apply from the next rollout, so each update's log-probabilities stay consistent.
            stats.apply(agent.actor, frozen_dims)
            stats.apply(agent.critic, 0)
        seconds = seconds_before + time.perf_counter() - start
        recent_r, recent_l = finished_returns, finished_lengths
        row = {"update": update + 1, "global_step": global_step, "seconds": round(seconds, 2),
               "steps_per_s": round(global_step / max(seconds, 1e-9), 1),
               "episode_reward": round(float(np.mean(recent_r)), 3) if recent_r else float("nan"),
               "episode_length": round(float(np.mean(recent_l)), 1) if recent_l else float("nan"),
               "learning_rate": lr, **{k: round(v / max(count, 1), 6) for k, v in losses.items()},
               "sigma_mean": round(float(agent.log_std.detach().exp().mean()), 4)}
        history.append(row)
        if writer is not None:
            writer.writerow(row)
            handle.flush()
        if on_update is not None:
            on_update(row)
        if (update + 1) % cfg.checkpoint_every == 0 and update + 1 < num_updates:
            checkpoint = state(update + 1)
            if out_dir is not None:
                save_checkpoint(out_dir / "checkpoint.pt", checkpoint)
            if on_checkpoint is not None:
                on_checkpoint(checkpoint)
    final = state(max(num_updates, first_update))
    if writer is not None:
        save_checkpoint(out_dir / "checkpoint.pt", final)
        handle.close()
    return TrainResult(agent=agent, global_step=global_step, seconds=final["seconds"], metrics_csv=metrics_csv,
                       history=history, checkpoint=final)


def _metrics_file(path: Path, resumed_at: int | None):
    """The metrics CSV open for appending rows: a new one, or (resuming after update
    `resumed_at`) the run's own without the rows written after that checkpoint."""
    rows = []
    if resumed_at is not None and path.exists():
        with path.open(newline="") as f:
            rows = [r for r in csv.DictReader(f) if int(r["update"]) <= resumed_at]
    handle = path.open("w", newline="")
    writer = csv.DictWriter(handle, fieldnames=METRICS_FIELDS)
    writer.writeheader()
    writer.writerows(rows)
    return handle
