"""Controllers: pure computations `update(state, setpoint, dt) -> ActuatorCommand` with `reset()`."""

from __future__ import annotations

from pathlib import Path

from vectorpilot.vehicle import VehicleParams

CONTROLLERS = ("pid", "policy")


def make_controller(params: VehicleParams, kind: str, policy: str | Path | None = None, trim=None):
    """The cascaded PID, or a policy (the shipped one for the vehicle unless `policy` names a file;
    `trim`: a flight-task policy's `TrimSettings`, the defaults unless given)."""
    from autopilot.control.pid import CascadedPID
    from autopilot.control.policy import PolicyController, load_actor, shipped_policy

    if kind == "pid":
        return CascadedPID(params)
    if kind == "policy":
        return PolicyController(params, load_actor(policy or shipped_policy(params.kind)), trim)
    raise ValueError(f"unknown controller {kind!r} (known: {', '.join(CONTROLLERS)})")
