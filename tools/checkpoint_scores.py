"""Whether a run's later checkpoints fly more hover starts than its last: trains a recipe with
a policy file kept at every checkpoint from a given step on, then scores each on the hover
selection starts and on the report starts (`learn.evaluate`), printing the starts each loses.
If the selection starts pick a checkpoint that the report starts also rate higher, choosing
among checkpoints would be worth building into training (results/flight_task.md, "Choosing
among a run's checkpoints").

    python tools/checkpoint_scores.py --config C --seed N --out DIR [--vehicle tiltrotor] [--steps S] [--from-step K]
    python tools/checkpoint_scores.py --out DIR --no-train      # score the policy files already in DIR

The run itself is the one `vectorpilot train` makes for the same recipe and seed: its last
policy file is the same bits as that command's `policy.npz`.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import re
from pathlib import Path

import torch

from autopilot.control import make_controller
from learn.evaluate import REPORT_SEEDS, SELECTION_SEEDS, hover_score
from learn.export import export_trained_policy
from learn.ppo import Agent, load_config, train
from vectorpilot.vehicle import load_vehicle


def train_keeping_policies(vehicle: str, config: str, seed: int, steps: int | None, from_step: int, out: Path) -> None:
    """Train, writing `policy_<step>.npz` at every checkpoint from `from_step` on and at the end."""
    params = load_vehicle(vehicle)
    cfg = load_config(config)
    cfg = cfg if steps is None else dataclasses.replace(cfg, total_steps=steps)
    out.mkdir(parents=True, exist_ok=True)

    def keep(state: dict) -> None:
        if state["global_step"] < from_step:
            return
        with torch.random.fork_rng(devices=[]):   # a fresh agent's initialisation must not move the run's generator
            agent = Agent(params.has_tilt, cfg)
        agent.load_state_dict(state["agent"])
        export_trained_policy(agent.actor, out / f"policy_{state['global_step']}.npz", cfg.flight)

    result = train(params, cfg, seed=seed, out_dir=out, on_checkpoint=keep)
    export_trained_policy(result.agent.actor, out / f"policy_{result.global_step}.npz", cfg.flight)
    print(f"trained {params.kind} for {result.global_step:,} steps in {result.seconds:.0f} s", flush=True)


def score_policies(vehicle: str, out: Path, trials: int) -> None:
    params = load_vehicle(vehicle)
    paths = sorted(out.glob("policy_*.npz"), key=lambda p: int(re.search(r"policy_(\d+)", p.name).group(1)))
    if not paths:
        raise SystemExit(f"checkpoint_scores: no policy_<step>.npz in {out}")
    print("| policy | selection reached | report reached | report starts lost |\n|---|---|---|---|")
    for path in paths:
        factory = functools.partial(make_controller, params, "policy", str(path))
        selection = hover_score(params, factory, SELECTION_SEEDS[:trials])
        report = hover_score(params, factory, REPORT_SEEDS[:trials])
        print(f"| {path.name} | {selection['reached']} / {selection['of']} | {report['reached']} / {report['of']} | "
              f"{', '.join(map(str, report['lost'])) or 'none'} |", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--vehicle", default="tiltrotor", choices=["quadcopter", "tiltrotor"])
    parser.add_argument("--config", help="recipe (bundled name or PPO YAML); needed unless --no-train")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--steps", type=int, help="the run's steps (default: the recipe's)")
    parser.add_argument("--from-step", type=int, default=7_000_000, help="keep the checkpoints' policies from this step on")
    parser.add_argument("--trials", type=int, default=200, help="starts of each set (at most 200)")
    parser.add_argument("--out", type=Path, required=True, help="run folder (the policy files go here)")
    parser.add_argument("--no-train", action="store_true", help="only score the policy files already in --out")
    args = parser.parse_args()
    if not 1 <= args.trials <= min(len(SELECTION_SEEDS), len(REPORT_SEEDS)):
        parser.error("--trials: 1 to 200")
    if not args.no_train:
        if args.config is None:
            parser.error("--config: the recipe to train (or --no-train)")
        train_keeping_policies(args.vehicle, args.config, args.seed, args.steps, args.from_step, args.out)
    score_policies(args.vehicle, args.out, args.trials)


if __name__ == "__main__":
    main()
