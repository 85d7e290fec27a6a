"""`python -m sitl`: the simulator process (`vectorpilot sitl`)."""

import sys

from vectorpilot.cli import main

sys.exit(main(prog_command="sitl"))
