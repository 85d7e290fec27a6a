"""`python -m autopilot`: the autopilot process (`vectorpilot autopilot`)."""

import sys

from vectorpilot.cli import main

sys.exit(main(prog_command="autopilot"))
