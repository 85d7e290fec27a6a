"""Lengths of one small vector in Python floats, for the checks a tick makes on 2- and
3-vectors, and a clip for floats and small arrays alike: numpy's cost per call (a few
microseconds here) is most of the time they take."""

from __future__ import annotations

import math

import numpy as np


def norm(vector: np.ndarray) -> float:
    """Euclidean length of one vector (any length)."""
    return math.sqrt(sum(v * v for v in vector.tolist()))


def distance(a: np.ndarray, b: np.ndarray) -> float:
    """Euclidean distance between two points of the same length."""
    return math.sqrt(sum((x - y) * (x - y) for x, y in zip(a.tolist(), b.tolist())))


def max_abs_difference(a: np.ndarray, b: np.ndarray) -> float:
    """The largest difference of any component (the infinity norm of a - b)."""
    return max(abs(x - y) for x, y in zip(a.tolist(), b.tolist()))


def clip(x, lo, hi):
    """np.clip's result (NaN passes through): a float in Python's min and max, an array in
    numpy's minimum and maximum, without np.clip's wrapper."""
    if isinstance(x, float):
        return min(max(x, lo), hi)
    return np.minimum(np.maximum(x, lo), hi)
