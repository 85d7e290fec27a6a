"""The autopilot: the flight core (`flight_core`: estimator, navigator, supervisor with the RL
actor and the PID, actuator health, failsafes, battery; pure), its ground side
(`ground_service`, `ground_port`, `command_handlers`, `mission_protocol`, `parameters`,
`telemetry`, `connect_messages`, `ftp`), the process shell (`process`), the log writer
(`log_writer`: the MCAP file and the live Foxglove view, `live_view`, fed from one place).

Never imports `sitl`, `learn`, mujoco or torch; shares only `vectorpilot`'s definitions with
the simulator (docs/architecture.md).
"""
