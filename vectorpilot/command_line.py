"""How every command of the project runs: parse, run, and turn a configuration error into
one line on stderr and exit code 2 (shared by the program and the two process entry points)."""

from __future__ import annotations

import argparse
import sys
from typing import Callable

from vectorpilot.config import ConfigError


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
    parser = argparse.ArgumentParser(prog=prog, description=description)
    add_arguments(parser)
    return run_parsed(prog, run, parser.parse_args(sys.argv[1:] if argv is None else argv))
