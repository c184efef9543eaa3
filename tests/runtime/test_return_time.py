"""runtime/return_time.py: what a sampling worker keeps back of its budget, from how late the
recent sampled replies left."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from graspdb.runtime.return_time import (DEFAULT_MS, HOP_MS, MAX_MS, MIN_MS, QUANTILE, WINDOW,
                                         WayBack)


def test_the_default_before_any_answer_was_timed():
    assert WayBack().allowance_ms() == DEFAULT_MS


def test_the_quantile_of_the_recent_overshoots_plus_the_hop():
    w = WayBack()
    ms = np.linspace(2.0, 4.0, 21)
    for v in ms:
        w.record(v)
    assert w.allowance_ms() == pytest.approx(np.quantile(ms, QUANTILE) + HOP_MS)


def test_only_the_last_window_counts_and_the_allowance_stays_in_range():
    w = WayBack()
    for _ in range(WINDOW):
        w.record(50.0)  # a stalled machine: the allowance is capped
    assert w.allowance_ms() == MAX_MS
    for _ in range(WINDOW):
        w.record(0.0)  # the stall has left the window; a floor remains
    assert w.allowance_ms() == MIN_MS


def test_bad_timings_are_ignored_and_early_replies_count_as_on_time():
    w = WayBack()
    for v in (float("nan"), float("inf")):
        w.record(v)
    assert w.allowance_ms() == DEFAULT_MS
    w.record(-3.0)  # left before its worker's stop: no overshoot
    assert list(w._ms) == [0.0] and w.allowance_ms() == MIN_MS
    w.record(4.0)
    assert w.allowance_ms() == pytest.approx(np.quantile([0.0, 4.0], QUANTILE) + HOP_MS)


def test_threads_may_record_and_read_at_once():
    w = WayBack()

    def work():
        for i in range(2000):
            w.record(1.0 + (i % 7) * 0.1)
            w.allowance_ms()

    threads = [threading.Thread(target=work) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(w._ms) == WINDOW
    assert MIN_MS <= w.allowance_ms() <= max(MIN_MS, 1.6 + HOP_MS)
