"""The carrot: a setpoint that leads the vehicle toward a far waypoint while staying
within the error envelope the policy was trained on (docs/architecture.md, "Waypoints far from
the goal")."""

from __future__ import annotations

import numpy as np

from vectorpilot.small_vectors import distance


def carrot(position_m: np.ndarray, target_m: np.ndarray, max_distance_m: float) -> np.ndarray:
    """The point on the way to `target_m` at most `max_distance_m` from `position_m`.

    In Python floats (the navigator moves its carrot twice a tick); `distance` sums the squares
    as np.linalg.norm sums a 3-vector's, so the point is the one numpy gave, to the bit."""
    here, there = np.asarray(position_m, dtype=float), np.asarray(target_m, dtype=float)
    length = distance(there, here)
    if length <= max_distance_m:
        return there.copy()
    scale = max_distance_m / length
    return np.array([p + (t - p) * scale for p, t in zip(here.tolist(), there.tolist())])


def carrots(position_m: np.ndarray, target_m: np.ndarray, max_distance_m) -> np.ndarray:
    """`carrot` for a batch of rows (the training environments' moving goals); `max_distance_m`
    one for all rows or one per row."""
    offset = target_m - position_m
    distance = np.linalg.norm(offset, axis=-1, keepdims=True)
    limit = np.reshape(max_distance_m, (-1, 1))
    return np.where(distance <= limit, target_m, position_m + offset * (limit / np.maximum(distance, 1e-12)))
