"""The simulator: MJCF vehicles, actuator models, sensors and faults (the world, world.py) and
the UDP link that carries it to the autopilot (server.py); `python -m sitl` runs the two.

Never imports `autopilot` or `learn`; shares only `vectorpilot`'s definitions with them.
"""
