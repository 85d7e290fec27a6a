"""The subcommands of `vectorpilot`, one module each; they may import sitl, autopilot and learn."""
