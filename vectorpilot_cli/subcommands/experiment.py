"""`vectorpilot experiment`: train Developmental-NN and Conventional-NN for several seeds, or
(`--task flight`) the two flight-task pilots the autopilot ships, one job per seed and method
on Ray (`vectorpilot.fanout`: this machine, or a cluster by --address)."""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
import time
from pathlib import Path

from learn.recipes import FLIGHT_RECIPES
from vectorpilot import fanout
from vectorpilot.command_line import add_physics_threads_argument


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--task", choices=("paper", "flight"), default="paper",
                        help="paper: Developmental-NN and Conventional-NN on --config; flight: per seed the "
                        f"quadcopter on {FLIGHT_RECIPES['quadcopter']} and the tilt-rotor on {FLIGHT_RECIPES['tiltrotor']}, side by side")
    parser.add_argument("--config", help="paper, fast, or a PPO YAML file (--task paper; default fast)")
    parser.add_argument("--steps", type=int, help="steps per stage (default: the configuration's)")
    fanout.add_arguments(parser)
    add_physics_threads_argument(parser)
    parser.add_argument("--no-conventional", action="store_true", help="train only the developmental pipeline")
    parser.add_argument("--out", type=Path, default=Path("runs"), help="folder for the runs (default runs/)")


def run(args: argparse.Namespace) -> int:
    if args.task == "flight":
        return run_flight(args)
    from learn.experiment import run_experiment
    from learn.ppo import load_config

    cfg = load_config(args.config or "fast")
    if args.steps is not None:
        cfg = dataclasses.replace(cfg, total_steps=args.steps)
    with fanout.from_arguments(args) as jobs:
        results = run_experiment(cfg, args.seeds, args.out, jobs, conventional=not args.no_conventional,
                                 physics_threads=args.physics_threads)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "experiment.json").write_text(json.dumps({"task": "paper", "config": args.config or "fast", "settings": dataclasses.asdict(cfg),
                                                          "runs": results}, indent=2))
    for r in results:
        stages = (f"quadcopter {r['quad_seconds']:.0f} s + tilt-rotor {r['tilt_seconds']:.0f} s"
                  if r["method"] == "developmental" else f"tilt-rotor {r['tilt_seconds']:.0f} s")
        print(f"seed {r['seed']} {r['method']:<13} {stages}, {r['steps']:,} steps")
    dev = [r["quad_seconds"] + r["tilt_seconds"] for r in results if r["method"] == "developmental"]
    if dev:
        print(f"developmental pipeline per seed: median {statistics.median(dev):.0f} s (both stages)")
    return 0


def run_flight(args: argparse.Namespace) -> int:
    """Both flight pilots per seed; the pipeline's time is the two side by side."""
    from learn.experiment import flight_recipes, run_flight_experiment
    from vectorpilot.config import ConfigError

    if args.config is not None or args.no_conventional:
        raise ConfigError(f"--task flight trains each vehicle on its bundled flight recipe ({', '.join(sorted(FLIGHT_RECIPES.values()))}), "
                          "from scratch: --config and --no-conventional are for --task paper")
    recipes = flight_recipes(args.steps)
    start = time.perf_counter()
    with fanout.from_arguments(args) as jobs:
        results = run_flight_experiment(recipes, args.seeds, args.out, jobs, physics_threads=args.physics_threads)
    wall = time.perf_counter() - start
    args.out.mkdir(parents=True, exist_ok=True)
    settings = {vehicle: dataclasses.asdict(cfg) for vehicle, cfg in recipes.items()}
    (args.out / "experiment.json").write_text(json.dumps({"task": "flight", "settings": settings, "runs": results,
                                                          "wall_seconds": wall}, indent=2))
    for seed in args.seeds:
        runs = {r["vehicle"]: r for r in results if r["seed"] == seed}
        print(f"seed {seed} flight pilots: " + ", ".join(f"{v} {r['seconds']:.0f} s ({r['steps']:,} steps, {r['recipe']})"
                                                      for v, r in runs.items()))
    print(f"{len(args.seeds)} seed(s) in {wall:.0f} s of wall time, Ray's start and stop included")
    return 0
