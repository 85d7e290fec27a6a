"""`python -m autopilot`: the autopilot's entry point (today: fly the hover task in-process)."""

import sys

from vectorpilot.cli import main

sys.exit(main(prog_command="hover"))
