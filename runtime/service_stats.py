"""The service's counters: queries, errors by code, server times, pose messages; thread-safe
(zenoh calls the handlers on several threads)."""

from __future__ import annotations

import threading
import time
from collections import Counter, deque

import numpy as np


class ServiceStats:
    """Counts and server times (µs) since the last summary; thread-safe."""

    def __init__(self):
        self.lock = threading.Lock()
        self.total = self.total_errors = 0
        self.reset()

    def reset(self) -> None:
        self.times_us: deque[float] = deque(maxlen=100_000)  # bounded without summaries
        self.errors: Counter = Counter()
        self.poses = self.bad_poses = 0
        self.late = 0  # sampling queries answered with stored grasps past their budget
        self.busy = 0  # sampling queries answered with stored grasps: every worker full
        self.since = time.monotonic()

    def count_late(self) -> None:
        with self.lock:
            self.late += 1

    def count_busy(self) -> None:
        with self.lock:
            self.busy += 1

    def summary(self, reset: bool = False) -> dict:
        with self.lock:
            t = np.asarray(self.times_us) if self.times_us else None
            out = {"queries": len(self.times_us), "errors": dict(self.errors),
                   "late_sampling_replies": self.late,
                   "busy_sampling_replies": self.busy, "pose_messages": self.poses,
                   "bad_pose_messages": self.bad_poses,
                   "interval_s": time.monotonic() - self.since,
                   "p50_us": None if t is None else float(np.percentile(t, 50)),
                   "p99_us": None if t is None else float(np.percentile(t, 99)),
                   "total_queries": self.total, "total_errors": self.total_errors}
            if reset:
                self.reset()
        return out
