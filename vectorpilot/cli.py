"""`vectorpilot`: one program, one subcommand per job (argparse, the standard library's parser).

Each subcommand's module is imported only when it runs, so `vectorpilot --help` is fast
and a broken optional dependency only breaks the command that needs it.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from vectorpilot.config import ConfigError

# name -> (module under vectorpilot.commands, one-line help)
COMMANDS = {
    "sitl": ("sitl", "the simulator process: one vehicle on the UDP sim link, lockstep by default"),
    "autopilot": ("autopilot", "the autopilot process: flies the vehicle served by `vectorpilot sitl`"),
    "fly": ("fly", "launch sitl and autopilot, upload a mission over MAVLink, fly it, print a summary (= make demo)"),
    "gcs": ("gcs", "a ground tool on pymavlink: upload, download, clear, arm, disarm, mode, start, watch"),
    "replay": ("replay", "a flight log: summary, plots, CSV, live re-streaming, re-simulation, comparison"),
    "model": ("model", "print a vehicle's compiled physical parameters (read back from MuJoCo)"),
    "hover": ("hover", "fly a thrown start to the goal in-process and print a summary (and a plot)"),
    "train": ("train", "train a policy with PPO (quadcopter, then the tilt-rotor from it)"),
    "experiment": ("experiment", "train Developmental-NN and Conventional-NN over seeds, one process per core"),
    "evaluate": ("evaluate", "the paper's experiments (reward curves, fault ablation, thrown starts, waypoints)"),
    "bench": ("bench", "benchmarks: `bench env` steps/s of the environments beside raw mj_step"),
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="vectorpilot", description="VectorPilot: a MAVLink SITL autopilot for "
                                     "thrust-vectoring quadcopters, flown by a developmental-RL policy with PID fallback.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, (module, help_text) in COMMANDS.items():
        command = importlib.import_module(f"vectorpilot.commands.{module}")
        command.add_arguments(sub.add_parser(name, help=help_text, description=help_text))
    return parser


def main(argv: list[str] | None = None, prog_command: str | None = None) -> int:
    """Entry point; `prog_command` runs one subcommand directly (`python -m sitl`)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if prog_command is not None:
        argv = [prog_command, *argv]
    args = build_parser().parse_args(argv)
    module = importlib.import_module(f"vectorpilot.commands.{COMMANDS[args.command][0]}")
    try:
        return int(module.run(args) or 0)
    except ConfigError as exc:
        print(f"vectorpilot {args.command}: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
