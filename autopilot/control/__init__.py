"""Controllers: pure computations `update(state, setpoint, dt) -> ActuatorCommand` with `reset()`."""
