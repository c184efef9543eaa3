"""Deadlines for the service's sampled replies: one thread, a heap of due times.

A sampling worker keeps its query's budget (runtime/sampler.py), but it cannot answer while
it is busy elsewhere: loading a library, a first numba compile, a long garbage collection, a
machine that stalls it. So the service also holds each such query to its budget plus a
grace (``grace_ms``): when that passes before the worker's answer, the query is answered
with its stored grasps (``sampling.late``), and the worker's answer, when it comes, is
dropped. ``Deadlines.claim`` is the single point where a query is answered once.
"""

from __future__ import annotations

import heapq
import itertools
import logging
import threading
import time
from typing import Callable

#: ms a sampled reply may be later than its budget before the stored grasps go out instead:
#: the hand-over to a worker and back measured 1–2 ms (bench/sampler_clients.py)
GRACE_MS = 3.0
GRACE_FRACTION = 0.2  # of the budget, added to GRACE_MS: estimates overrun by a few ms


def grace_ms(budget_ms: float) -> float:
    """ms past ``budget_ms`` a sampled reply is waited for."""
    return GRACE_MS + GRACE_FRACTION * max(float(budget_ms), 0.0)


class Deadlines:
    """``add(due, fn)`` runs ``fn()`` at time.monotonic() ``due`` unless the entry was
    claimed first; ``claim(entry)`` -> True for the first claimant only."""

    def __init__(self):
        self._heap: list = []
        self._cv = threading.Condition()
        self._count = itertools.count()
        self._claimed: set[int] = set()
        self._closed = False
        self._thread = threading.Thread(target=self._run, name="graspdb-deadlines",
                                        daemon=True)
        self._thread.start()

    def add(self, due: float, fn: Callable[[], None], wake: bool = True) -> int:
        """An entry id; ``fn`` runs in the deadline thread at ``due`` if unclaimed.

        wake False: the thread is not told yet, and ``wake()`` must follow. The service adds
        a sampling query's deadline before it hands the query to a worker, and wakes the
        thread after: woken at once, the thread takes the GIL back from the handler at its
        pipe write, and that hand-over took 2.2 ms at p90 and 4.1 ms at p99 of the write
        (against 0.34 and 0.42 ms without it; the default Barrett library, 1 client, 10 ms
        budgets, 150 queries, this 2-core machine). The due time is the budget and a grace
        away, so the thread hears of it in time either way."""
        with self._cv:
            n = next(self._count)
            heapq.heappush(self._heap, (due, n, fn))
            if wake:
                self._cv.notify()
            return n

    def wake(self) -> None:
        """Tell the thread of entries added with ``wake=False``."""
        with self._cv:
            self._cv.notify()

    def claim(self, entry: int) -> bool:
        """True once per entry: whoever claims first answers the query."""
        with self._cv:
            if entry in self._claimed:
                self._claimed.discard(entry)  # both sides have seen it: forget it
                return False
            self._claimed.add(entry)
            return True

    def _run(self) -> None:
        while True:
            with self._cv:
                while not self._closed and (not self._heap
                                            or self._heap[0][0] > time.monotonic()):
                    timeout = None if not self._heap else self._heap[0][0] - time.monotonic()
                    self._cv.wait(timeout)
                if self._closed:
                    return
                _, n, fn = heapq.heappop(self._heap)
            if self.claim(n):
                try:
                    fn()
                except Exception:  # noqa: BLE001 (one late reply must not stop the others)
                    logging.getLogger("graspdb.service").exception("late reply failed")

    def pending(self) -> int:
        with self._cv:
            return len(self._heap)

    def close(self) -> None:
        with self._cv:
            self._closed = True
            self._cv.notify()
        self._thread.join(timeout=1.0)
