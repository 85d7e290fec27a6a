"""`vectorpilot train`: PPO on the hover task, with progress, metrics CSV, checkpoints and resume.

`--vehicle tiltrotor --from-quadcopter CHECKPOINT` is the paper's Developmental-NN;
`--vehicle tiltrotor` alone is Conventional-NN.
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from vectorpilot.vehicle import VEHICLES


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--vehicle", choices=VEHICLES, default="quadcopter")
    parser.add_argument("--config", default="fast", help="paper, fast, or a PPO YAML file (default fast)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--steps", type=int, help="environment steps (default: the configuration's)")
    parser.add_argument("--from-quadcopter", metavar="CHECKPOINT", type=Path,
                        help="developmental transfer from a trained quadcopter checkpoint")
    parser.add_argument("--resume", metavar="CHECKPOINT", type=Path, help="continue a run from its checkpoint")
    parser.add_argument("--out", type=Path, help="run folder (default runs/<vehicle>-<config>-seed<N>)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar (log lines instead)")


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from learn.export import export_policy
    from learn.ppo import Agent, load_config, train
    from learn.transfer import developmental_agent
    from vectorpilot.config import ConfigError
    from vectorpilot.vehicle import load_vehicle

    cfg = load_config(args.config)
    if args.steps is not None:
        cfg = dataclasses.replace(cfg, total_steps=args.steps)
    params = load_vehicle(args.vehicle)
    name = Path(args.config).stem
    out = args.out or Path("runs") / f"{args.vehicle}-{name}{'-dev' if args.from_quadcopter else ''}-seed{args.seed}"
    agent, resume = None, None
    if args.from_quadcopter is not None:
        if args.vehicle != "tiltrotor":
            raise ConfigError("--from-quadcopter: developmental transfer trains the tiltrotor")
        quad_ckpt = _load_checkpoint(args.from_quadcopter, "quadcopter")
        quad = Agent(False, cfg)
        quad.load_state_dict(quad_ckpt["agent"], strict=False)
        agent = developmental_agent(quad, cfg, args.seed)
    if args.resume is not None:
        resume = _load_checkpoint(args.resume, args.vehicle)
        if agent is None:
            agent = Agent(params.has_tilt, cfg)
        for frozen in resume.get("frozen", []):
            dict(agent.named_parameters())[frozen].requires_grad_(False)
    bar = None if args.no_progress else tqdm(total=cfg.total_steps, unit="step", unit_scale=True, dynamic_ncols=True)

    def show(row: dict) -> None:
        text = f"reward {row['episode_reward']:.0f} length {row['episode_length']:.0f} {row['steps_per_s']:,.0f} steps/s"
        if bar is not None:
            bar.update(cfg.num_envs * cfg.num_steps)
            bar.set_postfix_str(text)
        elif row["update"] % 10 == 0:
            print(f"step {row['global_step']:>9,}  {text}", flush=True)

    result = train(params, cfg, seed=args.seed, agent=agent, out_dir=out, resume=resume, on_update=show)
    if bar is not None:
        bar.close()
    policy = export_policy(result.agent.actor, out / "policy.npz", cfg.flight.ground)
    print(f"trained {params.kind} for {result.global_step:,} steps in {result.seconds:.0f} s "
          f"({result.global_step / max(result.seconds, 1e-9):,.0f} steps/s)")
    print(f"checkpoint {out / 'checkpoint.pt'}\nmetrics    {result.metrics_csv}\npolicy     {policy}")
    return 0


def _load_checkpoint(path: Path, vehicle: str) -> dict:
    import torch

    from vectorpilot.config import ConfigError

    try:
        checkpoint = torch.load(path, map_location="cpu", weights_only=False)
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such checkpoint") from None
    except Exception as exc:  # torch raises many types for a corrupt file
        raise ConfigError(f"{path}: not a checkpoint ({type(exc).__name__})") from None
    if not isinstance(checkpoint, dict) or "agent" not in checkpoint:
        raise ConfigError(f"{path}: not a VectorPilot checkpoint")
    if checkpoint.get("vehicle") != vehicle:
        raise ConfigError(f"{path}: a {checkpoint.get('vehicle')} checkpoint, expected {vehicle}")
    return checkpoint
