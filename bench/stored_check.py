"""The service's check (runtime/sample_check.py) on a library's own stored grasps.

Every stored grasp was verified offline, against the object's mesh where it was built from
one. The service's check, which sees the library's grid rather than the mesh, should
accept them too; what it refuses of them it refuses of samples slid from them. For each
library it checks every stored grasp as the sampler would (its cell's settings, the hand's
real collision geometry when it loads) two ways, alternated grasp by grasp: with the
library's truth mesh (/object/truth_mesh, runtime/truth_checks.py) and without it (the
fitted-surface rules: ``sharp_contact``, ``normal_margin``). It prints how many each
accepts, the first failing test of the others, and the median and p90 time per check.

    python bench/stored_check.py graspdb-build/barrett_tomato_soup_can.h5 [...]
"""

from __future__ import annotations

import argparse
import time
from collections import Counter

import numpy as np

from graspdb.runtime.library_index import load_library
from graspdb.runtime.sample_check import check_sample
from graspdb.runtime.sampler import LibrarySampler


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("libraries", nargs="+")
    ap.add_argument("--limit", type=int, default=0, help="check at most this many grasps")
    args = ap.parse_args()
    for path in args.libraries:
        lib = load_library(path)
        s = LibrarySampler.load(path, lib.density)
        if s.truth is None:
            print(f"{path}: no truth mesh stored; only the fitted-surface rules apply")
        ways = {"truth mesh": s.truth, "fitted rules": None} if s.truth is not None else \
            {"fitted rules": None}
        counts = {w: Counter() for w in ways}
        times = {w: [] for w in ways}
        n = lib.n_grasps if args.limit <= 0 else min(args.limit, lib.n_grasps)
        for i in range(n):
            for way, truth in ways.items():
                t = time.perf_counter()
                r = check_sample(s.hand, s.surface, lib.palm_position[i],
                                 lib.palm_quaternion[i], lib.joint_positions[i],
                                 lib.contact_points[i], s.cells[s.cell[i]],
                                 geometry=s.geometry, engine=s.engine, truth=truth)
                times[way].append(time.perf_counter() - t)
                counts[way]["accepted" if r.ok else r.failed[0]] += 1
        print(f"{path}: {n} stored grasps; real geometry: "
              f"{'yes' if s.geometry is not None else s.geometry_note}; grid error bound "
              f"{'-' if s.truth is None or s.truth.bound is None else f'{s.truth.bound * 1e3:.2f} mm'}")
        for way in ways:
            t = np.array(times[way]) * 1e3
            print(f"  {way:>12}: accepted {counts[way]['accepted']:4d} of {n}; refused "
                  f"{dict((k, v) for k, v in counts[way].most_common() if k != 'accepted')}; "
                  f"check ms p50 {np.median(t):.2f} p90 {np.quantile(t, 0.9):.2f}")


if __name__ == "__main__":
    main()
