"""VectorPilot's shared core: the definitions that sitl, autopilot and learn all import.

Nothing here imports `sitl`, `autopilot` or `learn`; the command-line program lives in
`vectorpilot_cli.main` and imports them lazily, one subcommand at a time.
"""

__version__ = "0.1.0"
