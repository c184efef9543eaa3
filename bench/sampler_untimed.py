"""The sampler's repair and check without a deadline: what each candidate would give, apart
from how fast the machine is.

At a 10 ms budget the requests answered of 100 moved between 16 and 63 in runs of the same
code one after another on this 2-core machine (2026-12-25: its speed changes within
minutes), more than most changes of the repair or the check move them. This bench takes the time out: for held-out
requests (bench/sampler.py's: a stored grasp's palm pose, with it and its copies removed
from the anchors) every one of the first group of candidates (runtime/sampler.py
``candidates``: the ANCHORS nearest stored grasps, each slid far and near) is repaired and
checked with no budget, and it counts what converged, what the check accepted, how many
requests had an accepted candidate among their first 1, 2, 4 and all of them (the order
the sampler tries them in), the repair's evaluations (its work) and what refused the others.
Counts, not times: they differ between CPUs only where floating point does. Times per
candidate are printed too, as a guide.

    python bench/sampler_untimed.py LIBRARY.h5 [--queries 60] [--seed 21] [--engine auto]
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from bench.sampler import _without  # noqa: E402
from graspdb.builder.copies import copy_groups  # noqa: E402
from graspdb.runtime.library_index import load_library  # noqa: E402
from graspdb.runtime.sampler import SETTLE, LibrarySampler  # noqa: E402

WITHIN = (1, 2, 4)  # first candidates counted, besides all of them


def run(path: str, queries: int, seed: int, engine: str) -> str:
    lib = load_library(path)
    sampler = dataclasses.replace(LibrarySampler.load(path, lib.density), engine=engine)
    sampler.warm_up()
    groups = copy_groups(lib.palm_position, lib.palm_quaternion, sampler.joints)
    rng = np.random.default_rng(seed)
    refused, first = Counter(), []
    n = converged = accepted = evaluations = 0
    repair_s = check_s = 0.0
    for _ in range(queries):
        k = rng.integers(lib.n_grasps)
        p, q = lib.palm_position[k], lib.palm_quaternion[k]
        s = _without(sampler, groups != groups[k])
        target = (np.asarray(p, float), np.asarray(q, float))
        found = None
        for i, (_, row, pp, qq, th, (steps, pull)) in enumerate(next(s.candidates(p, q, rng))):
            t = time.perf_counter()
            r = s._repair(pp, qq, th, steps + SETTLE, steps, pull, target, None)
            repair_s += time.perf_counter() - t
            n += 1
            evaluations += r.iterations + 1
            if not r.converged:
                refused["repair"] += 1
                continue
            converged += 1
            t = time.perf_counter()
            chk = s._check(r, row)
            check_s += time.perf_counter() - t
            if not chk.ok:
                refused[chk.failed[0]] += 1
                continue
            accepted += 1
            found = i if found is None else found
        first.append(np.inf if found is None else found)
    first = np.array(first)
    within = "/".join(str(int(np.sum(first < w))) for w in WITHIN)
    return (f"{path}: {queries} held-out requests (seed {seed}), engine {engine}\n"
            f"  candidates {n}: converged {converged}, accepted {accepted}\n"
            f"  requests with an accepted candidate among their first {'/'.join(map(str, WITHIN))}"
            f"/all: {within}/{int(np.sum(np.isfinite(first)))} of {queries}\n"
            f"  repair evaluations {evaluations}; {repair_s * 1e3 / max(n, 1):.2f} ms a repair, "
            f"{check_s * 1e3 / max(converged, 1):.2f} ms a check (a guide only)\n"
            f"  refused by {dict(refused.most_common())}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("libraries", nargs="+")
    ap.add_argument("--queries", type=int, default=60)
    ap.add_argument("--seed", type=int, default=21)
    ap.add_argument("--engine", default="auto", help="runtime.repair.ENGINES")
    a = ap.parse_args()
    for path in a.libraries:
        print(run(path, a.queries, a.seed, a.engine), flush=True)


if __name__ == "__main__":
    main()
