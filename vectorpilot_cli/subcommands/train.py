"""`vectorpilot train`: PPO on the hover task, with progress, metrics CSV, checkpoints and resume.

A checkpoint holds the whole training state, so `--resume` continues the stopped run itself
(its configuration, seed and folder) to its total steps, to the policy it would have reached
had it never stopped.

`--vehicle tiltrotor --from-quadcopter CHECKPOINT` is the paper's Developmental-NN;
`--vehicle tiltrotor` alone is Conventional-NN.
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from learn.recipes import bundled_recipes
from vectorpilot.command_line import add_physics_threads_argument
from vectorpilot.vehicle import VEHICLES


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--vehicle", choices=VEHICLES, help="default quadcopter; with --resume: the run's own")
    parser.add_argument("--config", help=f"{bundled_recipes()}, or a PPO YAML file (default fast; with --resume: the run's own)")
    parser.add_argument("--seed", type=int, help="default 0; with --resume: the run's own")
    parser.add_argument("--steps", type=int, help="the run's environment steps (default: the configuration's); "
                        "with --resume, a new total extends or shortens the run, its schedules following the new length")
    parser.add_argument("--from-quadcopter", metavar="CHECKPOINT", type=Path,
                        help="developmental transfer from a trained quadcopter checkpoint")
    parser.add_argument("--resume", metavar="CHECKPOINT", type=Path,
                        help="continue a stopped run from its checkpoint.pt, exactly, to its total steps")
    parser.add_argument("--out", type=Path, help="run folder (default runs/<vehicle>-<config>-seed<N>; "
                        "with --resume: the checkpoint's folder)")
    add_physics_threads_argument(parser)
    parser.add_argument("--no-progress", action="store_true", help="no progress bar (log lines instead)")


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from learn.export import export_trained_policy
    from learn.ppo import Agent, check_resumable, config_of, load_config, train
    from learn.recipes import run_name
    from learn.transfer import developmental_agent
    from vectorpilot.config import ConfigError
    from vectorpilot.vehicle import load_vehicle

    agent, resume = None, None
    if args.resume is not None:
        if args.from_quadcopter is not None:
            raise ConfigError("--resume continues a run; --from-quadcopter starts one: give one of them")
        resume = _load_checkpoint(args.resume, args.vehicle)
        params = load_vehicle(resume["vehicle"])
        cfg = config_of(resume)
        if args.steps is not None:
            cfg = dataclasses.replace(cfg, total_steps=args.steps)
        if args.seed is not None and args.seed != resume["seed"]:
            raise ConfigError(f"{args.resume}: the run trains with seed {resume['seed']}, not {args.seed}")
        try:
            if args.config is not None:
                check_resumable(resume, params, dataclasses.replace(load_config(args.config), total_steps=cfg.total_steps))
            check_resumable(resume, params, cfg)
        except ConfigError as exc:
            raise ConfigError(f"{args.resume}: {exc}") from None
        seed, out = int(resume["seed"]), args.out or args.resume.parent
    else:
        params = load_vehicle(args.vehicle or "quadcopter")
        cfg = load_config(args.config or "fast")
        if args.steps is not None:
            cfg = dataclasses.replace(cfg, total_steps=args.steps)
        seed = 0 if args.seed is None else args.seed
        out = args.out or Path("runs") / run_name(params.kind, args.config or "fast", seed, args.from_quadcopter is not None)
    if args.from_quadcopter is not None:
        if params.kind != "tiltrotor":
            raise ConfigError("--from-quadcopter: developmental transfer trains the tiltrotor")
        quad_ckpt = _load_checkpoint(args.from_quadcopter, "quadcopter")
        observes = quad_ckpt["agent"]["actor.a1.weight"].shape[1]
        if observes != cfg.layout.base_dim:
            raise ConfigError(f"--from-quadcopter: the quadcopter observes {observes} values, this recipe's tilt-rotor "
                              f"passes {cfg.layout.base_dim} to its transferred layers: train the quadcopter with the "
                              "recipe's flight section (action_history, delay_input)")
        quad = Agent(False, cfg)
        quad.load_state_dict(quad_ckpt["agent"], strict=False)
        agent = developmental_agent(quad, cfg, seed)
    bar = None if args.no_progress else tqdm(total=cfg.total_steps, unit="step", unit_scale=True, dynamic_ncols=True)

    def show(row: dict) -> None:
        text = f"reward {row['episode_reward']:.0f} length {row['episode_length']:.0f} {row['steps_per_s']:,.0f} steps/s"
        if bar is not None:
            bar.update(cfg.num_envs * cfg.num_steps)
            bar.set_postfix_str(text)
        elif row["update"] % 10 == 0:
            print(f"step {row['global_step']:>9,}  {text}", flush=True)

    if bar is not None and resume is not None:
        bar.update(min(int(resume["global_step"]), cfg.total_steps))
    result = train(params, cfg, seed=seed, agent=agent, out_dir=out, resume=resume, on_update=show,
                   physics_threads=args.physics_threads)
    if bar is not None:
        bar.close()
    policy = export_trained_policy(result.agent.actor, out / "policy.npz", cfg.flight)
    print(f"trained {params.kind} for {result.global_step:,} steps in {result.seconds:.0f} s "
          f"({result.global_step / max(result.seconds, 1e-9):,.0f} steps/s)")
    print(f"checkpoint {out / 'checkpoint.pt'}\nmetrics    {result.metrics_csv}\npolicy     {policy}")
    return 0


def _load_checkpoint(path: Path, vehicle: str | None) -> dict:
    import torch

    from vectorpilot.config import ConfigError

    try:
        checkpoint = torch.load(path, map_location="cpu", weights_only=False)
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such checkpoint") from None
    except IsADirectoryError:
        raise ConfigError(f"{path}: a folder, not a checkpoint (give its checkpoint.pt)") from None
    except Exception as exc:  # torch raises many types for a corrupt file
        raise ConfigError(f"{path}: not a checkpoint ({type(exc).__name__})") from None
    if not isinstance(checkpoint, dict) or "agent" not in checkpoint:
        raise ConfigError(f"{path}: not a VectorPilot checkpoint")
    if vehicle is not None and checkpoint.get("vehicle") != vehicle:
        raise ConfigError(f"{path}: a {checkpoint.get('vehicle')} checkpoint, expected {vehicle}")
    return checkpoint
