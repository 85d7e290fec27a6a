"""How every command of the project runs: parse, run, and turn a usage or configuration error
into one line on stderr and exit code 2 (shared by the program and the two process entry points)."""

from __future__ import annotations

import argparse
import sys
from typing import Callable

from vectorpilot.config import ConfigError


class OneLineParser(argparse.ArgumentParser):
    """argparse whose usage errors are one line on stderr (exit code 2), as the program's other
    errors are: the usage is one `--help` away."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: {message} (see {self.prog} --help)\n")


def run_parsed(prog: str, run: Callable[[argparse.Namespace], int | None], args: argparse.Namespace) -> int:
    try:
        return int(run(args) or 0)
    except ConfigError as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


def process_main(prog: str, description: str, add_arguments: Callable[[argparse.ArgumentParser], None],
                 run: Callable[[argparse.Namespace], int | None], argv: list[str] | None = None) -> int:
    """A process's own command line (`python -m sitl`), with no program around it."""
    parser = OneLineParser(prog=prog, description=description)
    add_arguments(parser)
    return run_parsed(prog, run, parser.parse_args(sys.argv[1:] if argv is None else argv))


def add_spin_argument(parser: argparse.ArgumentParser) -> None:
    """`--spin-us`, the same for both processes: how long to poll for the other's answer in lockstep."""
    from vectorpilot.simlink import LOCKSTEP_SPIN_S

    def microseconds(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a number of microseconds") from None
        if not 0.0 <= value <= 10_000.0:
            raise argparse.ArgumentTypeError(f"{text}: expected 0 to 10000 microseconds")
        return value

    parser.add_argument("--spin-us", type=microseconds, default=LOCKSTEP_SPIN_S * 1e6, metavar="US",
                        help=f"lockstep: poll this long for the other process's answer before sleeping (default "
                        f"{LOCKSTEP_SPIN_S * 1e6:g}, which saves a wake-up per tick; 0 where flights outnumber the cores)")


def add_physics_threads_argument(parser: argparse.ArgumentParser) -> None:
    """`--physics-threads`, the same for every command that trains (`learn.ppo.train`)."""

    def threads(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a whole number of threads") from None
        if value < 1:
            raise argparse.ArgumentTypeError(f"need at least 1, got {value}")
        return value

    parser.add_argument("--physics-threads", type=threads, metavar="N",
                        help="threads stepping each training's vehicles (default: 2 where the process may use two "
                        "cores); the same policy at any count, only faster")
