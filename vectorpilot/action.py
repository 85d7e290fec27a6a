"""The one action scaling (equations 5 and 6 of the paper), shared by training and the autopilot.

A policy action a in [-1, 1]^n maps to physical commands:
  thrust F_i = F_h + a_j (F_max - F_min) / 2, F_h = m g / 4, clipped to [F_min, F_max]
  tilt rate  = a_j (rate_max - rate_min) / 2 = a_j rate_max (symmetric servo range)

The paper's thrust scaling reaches only F_h + (F_max - F_min) / 2 (11.2 N of the 15 N rotor),
where the PID may command all of it. The `full` thrust range (a policy file's `thrust_range`)
keeps a = 0 at hover and maps a in [-1, 0] onto [F_min, F_h] and [0, 1] onto [F_h, F_max].
"""

from __future__ import annotations

import numpy as np

from vectorpilot.small_vectors import clip
from vectorpilot.vehicle import VehicleParams


PAPER_THRUST, FULL_THRUST = "paper", "full"   # a policy file's `thrust_range` names
THRUST_RANGES = (PAPER_THRUST, FULL_THRUST)


class ActionError(ValueError):
    """An action of the wrong shape, or with non-finite entries."""


def check_action(action, n_actuators: int) -> np.ndarray:
    """Return `action` as float64 of shape (..., n_actuators) or raise ActionError saying why."""
    a = np.asarray(action, dtype=np.float64)
    if a.ndim == 0 or a.shape[-1] != n_actuators:
        raise ActionError(f"action must have {n_actuators} entries per vehicle, got shape {a.shape}")
    if not np.isfinite(a).all():
        raise ActionError(f"action has non-finite entries: {a}")
    return a


def scale_action(action: np.ndarray, params: VehicleParams, thrust_range: str = PAPER_THRUST) -> tuple[np.ndarray, np.ndarray]:
    """(..., 4|8) actions -> thrusts (..., 4) N and tilt rates (..., 4|0) rad/s.

    Actions outside [-1, 1] are clipped first: the policy's Gaussian samples may exceed it.
    """
    a = clip(action, -1.0, 1.0)
    if thrust_range == FULL_THRUST:
        rotor = a[..., :4]
        span = np.where(rotor > 0.0, params.thrust_max_n - params.hover_thrust_n, params.hover_thrust_n - params.thrust_min_n)
        thrust = np.maximum(params.hover_thrust_n + rotor * span, params.thrust_min_n)
    else:
        half_range = (params.thrust_max_n - params.thrust_min_n) / 2.0
        thrust = clip(params.hover_thrust_n + a[..., :4] * half_range, params.thrust_min_n, params.thrust_max_n)
    tilt_rate = a[..., 4:8] * params.tilt_rate_max_rads
    return thrust, tilt_rate


def clip_one_action(action: np.ndarray) -> list[float]:
    """One vehicle's action clipped to [-1, 1] as Python floats (NaN passes through, as in np.clip)."""
    return [clip(x, -1.0, 1.0) for x in action.tolist()]


def scale_one_action(clipped: list[float], params: VehicleParams,
                     thrust_range: str = PAPER_THRUST) -> tuple[np.ndarray, np.ndarray]:
    """`scale_action` of one vehicle's action already clipped (`clip_one_action`), in Python
    floats: the same doubles, operation for operation, without numpy's cost per call on
    4-vectors (the autopilot scales one action every tick)."""
    hover, low, high = params.hover_thrust_n, params.thrust_min_n, params.thrust_max_n
    if thrust_range == FULL_THRUST:
        above, below = high - hover, hover - low
        thrust = [max(hover + a * (above if a > 0.0 else below), low) for a in clipped[:4]]
    else:
        half_range = (high - low) / 2.0
        thrust = [clip(hover + a * half_range, low, high) for a in clipped[:4]]
    rate_max = params.tilt_rate_max_rads
    return np.array(thrust), np.array([a * rate_max for a in clipped[4:8]])
