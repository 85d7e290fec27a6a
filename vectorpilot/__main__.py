import sys

from vectorpilot.cli import main

sys.exit(main())
