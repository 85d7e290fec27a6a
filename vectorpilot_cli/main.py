"""`vectorpilot`: one program, one subcommand per job (argparse, the standard library's parser).

Only the subcommand that runs is imported (its arguments with it), so `vectorpilot --help`
is fast, `vectorpilot sitl` loads nothing of the autopilot, and a broken optional
dependency only breaks the command that needs it. The two processes' own command lines
live in their packages (`sitl.cli`, `autopilot.cli`), so `python -m sitl` and
`python -m autopilot` need nothing of this program.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from vectorpilot.command_line import OneLineParser, run_parsed

# name -> (module with add_arguments(parser) and run(args), one-line help)
COMMANDS = {
    "sitl": ("sitl.cli", "the simulator process: one vehicle on the UDP sim link, lockstep by default"),
    "autopilot": ("autopilot.cli", "the autopilot process: flies the vehicle served by `vectorpilot sitl`"),
    "fly": ("vectorpilot_cli.subcommands.fly", "launch sitl and autopilot, upload a mission over MAVLink, fly it, print a summary (= make demo)"),
    "gcs": ("vectorpilot_cli.subcommands.gcs", "a ground tool on pymavlink: upload, download, clear, arm, disarm, mode, start, watch"),
    "replay": ("vectorpilot_cli.subcommands.replay", "a flight log: summary, plots, CSV, live re-streaming, re-simulation, comparison"),
    "model": ("vectorpilot_cli.subcommands.model", "print a vehicle's compiled physical parameters (read back from MuJoCo)"),
    "hover": ("vectorpilot_cli.subcommands.hover", "fly a thrown start to the goal in-process and print a summary (and a plot)"),
    "train": ("vectorpilot_cli.subcommands.train", "train a policy with PPO (quadcopter, then the tilt-rotor from it)"),
    "experiment": ("vectorpilot_cli.subcommands.experiment", "train Developmental-NN and Conventional-NN over seeds, one process per core"),
    "sweep": ("vectorpilot_cli.subcommands.sweep", "search a training recipe's settings x seeds on Ray Tune; the table and the best recipe as YAML"),
    "campaign": ("vectorpilot_cli.subcommands.campaign", "many SITL flights (mission x vehicle x faults x wind x seed) on Ray; a table of outcomes"),
    "evaluate": ("vectorpilot_cli.subcommands.evaluate", "the paper's experiments (reward curves, fault ablation, thrown starts, waypoints)"),
    "export": ("vectorpilot_cli.subcommands.export", "a policy as ONNX (with its self-test), or a Stable-Baselines3 model as a policy"),
    "bench": ("vectorpilot_cli.subcommands.bench", "benchmarks: `bench env` steps/s of the environments beside raw mj_step"),
}


def build_parser() -> argparse.ArgumentParser:
    """The program's parser: the subcommands by name and help only, their modules left unimported."""
    parser = OneLineParser(prog="vectorpilot", description="VectorPilot: a MAVLink SITL autopilot for "
                           "thrust-vectoring quadcopters, flown by a developmental-RL policy with PID fallback.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, (_, help_text) in COMMANDS.items():
        sub.add_parser(name, help=help_text, description=help_text)
    return parser


def run_command(command: str, argv: list[str]) -> int:
    """Parse `argv` on the subcommand's own parser (so its errors name it) and run it."""
    module_name, help_text = COMMANDS[command]
    module = importlib.import_module(module_name)
    parser = OneLineParser(prog=f"vectorpilot {command}", description=help_text)
    module.add_arguments(parser)
    return run_parsed(parser.prog, module.run, parser.parse_args(argv))


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] not in COMMANDS:
        build_parser().parse_args(argv)  # prints the help, or says what is wrong with the command line
        return 2
    return run_command(argv[0], argv[1:])


if __name__ == "__main__":
    sys.exit(main())
