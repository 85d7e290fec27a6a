"""`python -m sitl`: the simulator process (`vectorpilot sitl`), on its own parser."""

import sys

from sitl.cli import main

sys.exit(main())
