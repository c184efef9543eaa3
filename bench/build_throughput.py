"""Throughput of ``graspdb build``: local process pool vs Dask LocalCluster, 1 and 2 workers.

    python bench/build_throughput.py [--starts 42] [--paper]

The same work on every backend (Barrett on the paper's cylinder, ``--starts`` starts × 3 μ ×
2 weight ratios, continuation + retry, compiled program), each into a fresh folder; prints
trials/s over the whole build (worker start-up, clustering, density and finalising
included) and over the solving phase (first unit started → library final), and the 2/1
worker scaling ratio per backend. On a shared machine the workers' CPU time per trial and
the cores they obtained (their CPU time / the solving wall time) say how much of a poor
ratio is other load. ``--paper``: the paper's full experiment (§8.1: 126 starts
× μ {0.1 … 0.9} × ratio {0.22, 0.44, 0.66} = 1890 trials per hand, both hands) on the local
pool with 2 workers, wall time and verified yield next to the paper's 791/1890 (Barrett) and
612/1890 (iCub).
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

PAPER = {"barrett": 791, "icub": 612}
PAPER_S = {"barrett": 12.14, "icub": 2.65}  # mean s per solve, 2013 CPU


def _spec(doc: dict, out: Path):
    from graspdb.builder.spec import parse_spec

    return parse_spec({**doc, "output": str(out)}, out, "(bench)")


def throughput(starts: int) -> None:
    from graspdb.builder.build import build

    doc = {"name": "throughput", "hands": ["barrett"], "objects": ["cylinder"],
           "mu": [0.5, 0.7, 0.9], "weight_ratios": [0.22, 0.44], "starts": {"count": starts}}
    rows = {}
    for scheduler in (None, "local-dask"):
        for workers in (1, 2):
            with tempfile.TemporaryDirectory() as tmp:
                r = build(_spec(doc, Path(tmp)), workers=workers, scheduler=scheduler,
                          quiet=True)
            lib = r.libraries[0]
            assert lib.status == "built", lib.error
            rows[scheduler, workers] = (lib.trials, r.wall_s, lib.wall_s, lib.verified)
            name = "local pool" if scheduler is None else "Dask LocalCluster"
            print(f"{name:18s} {workers} worker(s): {lib.trials} trials, {lib.verified} "
                  f"verified; whole build {r.wall_s:5.1f} s = {lib.trials / r.wall_s:5.1f} "
                  f"trials/s; solving {lib.wall_s:5.1f} s = {lib.trials / lib.wall_s:5.1f} "
                  f"trials/s; worker CPU {1e3 * lib.worker_cpu_s / lib.trials:.0f} ms/trial, "
                  f"cores obtained {lib.worker_cpu_s / lib.wall_s:.2f}", flush=True)
    for scheduler, name in ((None, "local pool"), ("local-dask", "Dask LocalCluster")):
        one, two = rows[scheduler, 1], rows[scheduler, 2]
        print(f"{name}: scaling 2 vs 1 worker {one[1] / two[1]:.2f}× (whole build), "
              f"{one[2] / two[2]:.2f}× (solving)")
    local, dask = rows[None, 2], rows["local-dask", 2]
    print(f"2 workers, Dask / local pool wall: {dask[1] / local[1]:.2f}× (whole build), "
          f"{dask[2] / local[2]:.2f}× (solving)")


def paper(workers: int) -> None:
    import numpy as np

    from graspdb.builder.build import build
    from graspdb.databases import GraspLibrary

    doc = {"name": "paper", "hands": ["barrett", "icub"], "objects": ["cylinder"]}
    with tempfile.TemporaryDirectory() as tmp:
        r = build(_spec(doc, Path(tmp)), workers=workers, quiet=False)
        print(f"\npaper experiment, {r.backend}: whole build {r.wall_s:.0f} s")
        print(r.table())
        for lib in r.libraries:
            hand = lib.name.split("_")[0]
            with GraspLibrary.open(lib.path) as f:
                t = f.trials()
                c = f.clusters()
            per = (t.solve_time_s + t.attempts_time_s)
            print(f"{hand}: {lib.verified} of {lib.trials} verified ({lib.yield_pct:.0f} %), "
                  f"paper {PAPER[hand]} of 1890 ({100 * PAPER[hand] / 1890:.0f} %); mean "
                  f"solve {per.mean():.3f} s (paper {PAPER_S[hand]} s), median "
                  f"{np.median(per):.3f} s; worker CPU {lib.worker_cpu_s / lib.trials:.3f} "
                  f"s/trial; library wall {lib.wall_s:.0f} s; {len(c)} clusters (paper: "
                  f"{11 if hand == 'barrett' else 20}), silhouette "
                  f"{ {int(k): round(v, 3) for k, v in c.method['silhouette'].items()} }")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--starts", type=int, default=42, help="starts of the throughput run")
    ap.add_argument("--paper", action="store_true", help="also the full paper experiment")
    ap.add_argument("--skip-throughput", action="store_true")
    ap.add_argument("--workers", type=int, default=2, help="workers of the --paper run")
    args = ap.parse_args()
    import os

    print("load average (1, 5, 15 min): %.2f %.2f %.2f; %d CPUs" % (*os.getloadavg(),
                                                                    os.cpu_count()))
    if not args.skip_throughput:
        throughput(args.starts)
    if args.paper:
        paper(args.workers)
    print("load average (1, 5, 15 min): %.2f %.2f %.2f" % os.getloadavg())


if __name__ == "__main__":
    main()
