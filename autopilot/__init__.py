"""The autopilot: controllers, estimator, mission logic and (later) the fixed-rate loop and MAVLink.

Never imports `sitl`; shares only `vectorpilot`'s definitions with it.
"""
