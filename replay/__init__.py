"""Flight-log review: summaries, comparisons, CSV, plots, MAVLink re-streaming and re-simulation.

Reads the MCAP flight logs through `vectorpilot.flight_log` (never the autopilot); re-simulation also uses `sitl`,
so this package is, like `learn`, a place where both sides meet.
"""
