"""`python -m autopilot`: the autopilot process (`vectorpilot autopilot`), on its own parser."""

import sys

from autopilot.cli import main

sys.exit(main())
