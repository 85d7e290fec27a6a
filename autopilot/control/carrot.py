"""The carrot: a setpoint that leads the vehicle toward a far waypoint while staying
within the error envelope the policy was trained on (docs/architecture.md, "Waypoints far from
the goal")."""

from __future__ import annotations

import numpy as np


def carrot(position_m: np.ndarray, target_m: np.ndarray, max_distance_m: float) -> np.ndarray:
    """The point on the way to `target_m` at most `max_distance_m` from `position_m`."""
    offset = np.asarray(target_m, dtype=float) - np.asarray(position_m, dtype=float)
    distance = float(np.linalg.norm(offset))
    if distance <= max_distance_m:
        return np.asarray(target_m, dtype=float).copy()
    return np.asarray(position_m, dtype=float) + offset * (max_distance_m / distance)


def carrots(position_m: np.ndarray, target_m: np.ndarray, max_distance_m) -> np.ndarray:
    """`carrot` for a batch of rows (the training environments' moving goals); `max_distance_m`
    one for all rows or one per row."""
    offset = target_m - position_m
    distance = np.linalg.norm(offset, axis=-1, keepdims=True)
    limit = np.reshape(max_distance_m, (-1, 1))
    return np.where(distance <= limit, target_m, position_m + offset * (limit / np.maximum(distance, 1e-12)))
