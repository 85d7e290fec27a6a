"""`python -m sitl`: the simulator's entry point (today: inspect the compiled vehicle model)."""

import sys

from vectorpilot.cli import main

sys.exit(main(prog_command="model"))
