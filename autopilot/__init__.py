"""The autopilot: the flight core (`flight_core`: estimator, navigator, supervisor with the RL
actor and the PID, actuator health, failsafes, battery; pure), its ground side
(`ground_service`, `ground_port`, `command_handlers`, `mission_protocol`, `parameters`,
`telemetry`), the process shell (`process`) and the log writer (`log_writer`).

Never imports `sitl`, `learn`, mujoco or torch; shares only `vectorpilot`'s definitions with
the simulator (docs/architecture.md).
"""
