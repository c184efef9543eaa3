"""How long a sampled reply takes from its worker's answer to the client: measured, so that
the worker stops that much before its query's budget.

A sampling worker spends its query's budget less the time its answer then needs: pickled
into its pipe, read by the service, the reply built and handed to zenoh, and the zenoh hop
to the client. A fixed allowance (``DEFAULT_MS``) was right on a quiet machine and 1–2 ms
short on a busy one: with it, 10 ms budgets gave sampled replies a p99 of 10.6–12.3 ms at
one client while this machine ran slow (bench/sampler_clients.py, 2026-12-24, the service's
way back then 1.8–2.3 ms at the median, 2.3–4.1 at p99, as the client saw it). So the
service times each answer's way from the worker's last instant to the reply handed to zenoh
(``WayBack.record``) and gives the next query's worker a high percentile of the recent ones
plus the hops it cannot see (``allowance_ms``).
"""

from __future__ import annotations

import threading
from collections import deque

import numpy as np

DEFAULT_MS = 2.0  # before any answer was timed (measured 1.3–2.8 ms on a quiet machine)
HOP_MS = 0.5  # the zenoh hop to the client, which the service does not see (a bare zenoh
# round trip on 127.0.0.1: 0.17–0.3 ms at the median, 0.3–0.5 ms at p99, 1 client)
WINDOW = 64  # answers timed
QUANTILE = 0.9
MIN_MS, MAX_MS = 1.0, 10.0  # the allowance's range: a stalled answer must not eat budgets


class WayBack:
    """Thread-safe window of the service's side of sampled replies' way back (ms)."""

    def __init__(self, window: int = WINDOW):
        self._ms: deque[float] = deque(maxlen=window)
        self._lock = threading.Lock()

    def record(self, ms: float) -> None:
        """One answer's way back, from its worker's last instant to the reply handed to
        zenoh (ms; non-finite or negative values are ignored)."""
        if np.isfinite(ms) and ms >= 0:
            with self._lock:
                self._ms.append(float(ms))

    def allowance_ms(self) -> float:
        """ms a worker keeps back from its query's budget: the QUANTILE of the recent ways
        back plus HOP_MS, within [MIN_MS, MAX_MS]; DEFAULT_MS before any was timed."""
        with self._lock:
            if not self._ms:
                return DEFAULT_MS
            q = float(np.quantile(np.fromiter(self._ms, float), QUANTILE))
        return float(np.clip(q + HOP_MS, MIN_MS, MAX_MS))
