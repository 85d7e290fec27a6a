"""`python -m vectorpilot_cli`: the `vectorpilot` command."""

import sys

from vectorpilot_cli.main import main

sys.exit(main())
