"""`vectorpilot sweep SPEC`: a training recipe's settings x seeds on Ray Tune (`learn.sweep`),
each trial checkpointed and resumed if its worker dies; the table, every trial's policy and
the best setting as a PPO YAML in `--out`.

Locally it runs on an embedded Ray of `--workers` CPUs (one trial each); with `--address`
on a running cluster, whose nodes must all see `--out` (a shared folder).
"""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

from vectorpilot import fanout
from vectorpilot.command_line import add_physics_threads_argument


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("spec", metavar="SPEC", help="a bundled sweep by name (paper_table2) or a sweep YAML file")
    parser.add_argument("--out", type=Path, help="results folder (default runs/sweep-<spec name>)")
    parser.add_argument("--steps", type=int, help="environment steps per trial, overriding the spec's `steps`")
    add_physics_threads_argument(parser)
    fanout.add_arguments(parser)


def run(args: argparse.Namespace) -> int:
    from learn.sweep import describe, load_spec, run_sweep, summary_table, trials_table

    spec = load_spec(args.spec, steps=args.steps)
    out = (args.out or Path("runs") / f"sweep-{spec.name}").resolve()
    trials = len(spec.settings) * len(spec.seeds)
    print(f"sweep: {spec.name}: {len(spec.settings)} settings x {len(spec.seeds)} seeds = {trials} trials of "
          f"{spec.base.total_steps:,} steps ({spec.base_name}, {spec.vehicle}); results in {out}", flush=True)
    command = "vectorpilot sweep " + " ".join(shlex.quote(a) for a in sys.argv[2:]) if sys.argv[1:2] == ["sweep"] else ""
    with fanout.from_arguments(args) as where:
        result = run_sweep(spec, out, where, command=command, log=lambda line: print(line, flush=True),
                           physics_threads=args.physics_threads)
    print(trials_table(spec, result.rows))
    print()
    print(summary_table(spec, result.summary))
    best = result.best
    print(f"best: setting {best['setting']} ({describe(spec.settings[best['setting']])}): "
          f"{best['reached_mean']:.1f} of {best['of']} starts reached on average; {out / 'best.yaml'}")
    if result.failed:
        print(f"sweep: unfinished trials: {', '.join(result.failed)}", file=sys.stderr)
        return 1
    return 0
