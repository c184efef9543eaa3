"""How much of a sampling query's budget its worker keeps back: measured, from how late the
service's recent sampled replies left.

A sampling worker samples until its query's budget less an allowance, and its reply then
still takes time: the sampler's last step may overrun its deadline (a check stops between
its steps, about 1 ms at most), the answer is pickled into the worker's pipe, read by the
service, the reply built and handed to zenoh, and zenoh carries it to the client. A fixed
allowance of 2 ms (``DEFAULT_MS``) was right on a quiet machine and short on a busy one:
10 ms budgets gave sampled replies a p99 of 10.6–12.3 ms at one client while this machine
ran slow (bench/sampler_clients.py, 2026-12-24).

So the service times every sampled reply from the query's arrival to the reply handed to
zenoh, less the moment its worker was to stop (``WayBack.record``: the reply's overshoot,
all of it that the service can see), and gives the next query's worker a high quantile of
the recent overshoots plus the hops it cannot see (``allowance_ms``).
"""

from __future__ import annotations

import threading
from collections import deque

import numpy as np

DEFAULT_MS = 2.0  # before any reply was timed (measured 1.3–2.8 ms on a quiet machine)
HOP_MS = 1.0  # what the service does not see: the zenoh hops to and from it and the
# client's side (the client's "rest" of a sampled reply less the service's overshoot,
# 0.5–1 ms at one client, bench/sampler_clients.py)
WINDOW = 64  # replies timed
QUANTILE = 0.95
# the allowance's range: never less than the fixed 2 ms it replaces (measured: the service's
# overshoot alone gave 1–1.5 ms, and the replies' p99 rose), and a stalled reply must not
# eat the budgets
MIN_MS, MAX_MS = DEFAULT_MS, 10.0


class WayBack:
    """Thread-safe window of sampled replies' overshoots (ms past their worker's stop)."""

    def __init__(self, window: int = WINDOW):
        self._ms: deque[float] = deque(maxlen=window)
        self._lock = threading.Lock()
        self._allowance = DEFAULT_MS

    def record(self, ms: float) -> None:
        """One reply's overshoot: ms from the moment its worker was to stop to the reply
        handed to zenoh (a reply that left before counts as 0; non-finite: ignored).

        The allowance is worked out here, after a reply has gone, not when a query arrives:
        numpy's quantile took 0.29 ms at p50 on the way to the worker (a service idle
        between queries runs cold; 68 µs in a tight loop)."""
        if np.isfinite(ms):
            with self._lock:
                self._ms.append(max(float(ms), 0.0))
                q = float(np.quantile(np.fromiter(self._ms, float), QUANTILE))
                self._allowance = float(np.clip(q + HOP_MS, MIN_MS, MAX_MS))

    def allowance_ms(self) -> float:
        """ms a worker keeps back from its query's budget: the QUANTILE of the recent
        overshoots plus HOP_MS, within [MIN_MS, MAX_MS]; DEFAULT_MS before any was timed."""
        return self._allowance
