"""Flight-log review: summaries, comparisons, CSV, plots, MAVLink re-streaming and re-simulation.

Reads the autopilot's MCAP logs (`autopilot.flight_log`); re-simulation also uses `sitl`,
so this package is, like `learn`, a place where both sides meet.
"""
