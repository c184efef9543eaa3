"""Exponential smoothing of object poses: position p ← α·x + (1 − α)·p, rotation
q ← slerp(q, x_q, α), per object.

Added latency: the filter is a first-order low-pass with one sample per frame. Following an
object that moves at constant speed, the smoothed pose lags the measured one by
(1 − α)/α frame intervals (α 0.5: 1 frame, 33 ms at 30 Hz; α 0.3: 2.3 frames, 78 ms), and
after a step it needs log(0.05)/log(1 − α) frames to come within 5 % of the new pose
(α 0.5: 4.3 frames). α = 1 is no smoothing. Noise on a still object is divided by
sqrt(α / (2 − α)) (α 0.5: 0.58×). bench/tracking.py measures the lag.

The state of an object restarts from the new measurement when it was last updated more than
``reset_s`` ago (occluded, out of view): a pose is never blended with an old one, and no
pose is produced for an object that is not seen.
"""

from __future__ import annotations

import math

import numpy as np


def lag_frames(alpha: float) -> float:
    """Steady-state lag (frames) behind a constant-velocity motion."""
    return (1.0 - alpha) / alpha


def slerp(q0: np.ndarray, q1: np.ndarray, t: float) -> np.ndarray:
    """Unit quaternion (x y z w) a fraction ``t`` of the shortest arc from q0 to q1."""
    q0, q1 = np.asarray(q0, dtype=float), np.asarray(q1, dtype=float)
    d = float(q0 @ q1)
    if d < 0:  # q and −q are the same rotation: take the short way round
        q1, d = -q1, -d
    if d > 1 - 1e-9:
        q = q0 + t * (q1 - q0)
    else:
        theta = math.acos(min(d, 1.0))
        q = (math.sin((1 - t) * theta) * q0 + math.sin(t * theta) * q1) / math.sin(theta)
    q = q / np.linalg.norm(q)
    return q if q[3] >= 0 else -q


class PoseSmoother:
    """Per-object exponential smoothing with weight ``alpha`` on the new measurement."""

    def __init__(self, alpha: float, reset_s: float = 0.5):
        self.alpha, self.reset_s = float(alpha), float(reset_s)
        self._state: dict[str, tuple[np.ndarray, np.ndarray, float]] = {}

    def update(self, obj: str, position, quaternion, stamp: float):
        """(position, quaternion, smoothed?) after adding a measurement seen at ``stamp`` (s)."""
        p, q = np.asarray(position, dtype=float), np.asarray(quaternion, dtype=float)
        prev = self._state.get(obj)
        if prev is None or not 0 <= stamp - prev[2] <= self.reset_s:
            self._state[obj] = (p, q, stamp)
            return p, q, False
        a = self.alpha
        p = a * p + (1 - a) * prev[0]
        q = slerp(prev[1], q, a)
        self._state[obj] = (p, q, stamp)
        return p, q, True

    def reset(self, obj: str | None = None) -> None:
        if obj is None:
            self._state.clear()
        else:
            self._state.pop(obj, None)
