"""`vectorpilot experiment`: train Developmental-NN and Conventional-NN for several seeds,
one job per seed and method on Ray (`vectorpilot.fanout`: this machine, or a cluster by --address)."""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
from pathlib import Path

from vectorpilot import fanout


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--config", default="fast", help="paper, fast, or a PPO YAML file")
    parser.add_argument("--steps", type=int, help="steps per stage (default: the configuration's)")
    fanout.add_arguments(parser)
    parser.add_argument("--no-conventional", action="store_true", help="train only the developmental pipeline")
    parser.add_argument("--out", type=Path, default=Path("runs"), help="folder for the runs (default runs/)")


def run(args: argparse.Namespace) -> int:
    from learn.experiment import run_experiment
    from learn.ppo import load_config

    cfg = load_config(args.config)
    if args.steps is not None:
        cfg = dataclasses.replace(cfg, total_steps=args.steps)
    with fanout.from_arguments(args) as jobs:
        results = run_experiment(cfg, args.seeds, args.out, jobs, conventional=not args.no_conventional)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "experiment.json").write_text(json.dumps({"config": args.config, "settings": dataclasses.asdict(cfg),
                                                          "runs": results}, indent=2))
    for r in results:
        stages = (f"quadcopter {r['quad_seconds']:.0f} s + tilt-rotor {r['tilt_seconds']:.0f} s"
                  if r["method"] == "developmental" else f"tilt-rotor {r['tilt_seconds']:.0f} s")
        print(f"seed {r['seed']} {r['method']:<13} {stages}, {r['steps']:,} steps")
    dev = [r["quad_seconds"] + r["tilt_seconds"] for r in results if r["method"] == "developmental"]
    if dev:
        print(f"developmental pipeline per seed: median {statistics.median(dev):.0f} s (both stages)")
    return 0
