"""The simulator: MJCF vehicles, actuator models, sensors, faults and (later) the UDP server.

Never imports `autopilot`; shares only `vectorpilot`'s definitions with it.
"""
