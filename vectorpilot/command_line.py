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
