"""Grasp density speed: this runtime's numpy mixture against scikit-learn's, on one fitted model.

    python bench/density_speed.py [--joints 4] [--families 4] [--grasps 1000] [--calls 10000]

Synthesises grasp-like features (palm poses in --families clusters around an object, joint
angles per family), fits the density (builder/density_fit.py, BIC over K = 1 … 8), then times
each call alone (perf_counter_ns around it; median and p99 of --calls calls, after a warm-up):
scikit-learn GaussianMixture.sample(1) vs GraspDensity.sample(1), and score_samples on 64
points for both; plus the runtime's decoded sample_grasps(1) and score_grasps(64). Both run
on the same fitted arrays; sklearn on standardised features (its space), ours on raw ones.
On a busy machine a call preempted by the scheduler costs one tick (≈ 4 ms): the longer a
call, the more often that lands in its p99, so the load average is printed too.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # runtime/ from a checkout

from graspdb.builder.density_fit import fit_grasp_density_report  # noqa: E402
from graspdb.runtime.features import decode, encode  # noqa: E402
from graspdb.runtime.rotations import matrix_to_quat, quat_to_matrix  # noqa: E402


def synthetic_grasps(n: int, joints: int, families: int, seed: int = 0):
    """(position (n, 3) m, quaternion (n, 4), joints (n, J) rad) in `families` clusters."""
    rng = np.random.default_rng(seed)
    centre = rng.normal(size=(families, 3))
    centre = 0.08 * centre / np.linalg.norm(centre, axis=1, keepdims=True)  # palm 8 cm out
    base_q = rng.normal(size=(families, 4))
    base_j = rng.uniform(0.2, 1.2, (families, joints))
    fam = rng.integers(0, families, n)
    small = np.concatenate([rng.normal(0, 0.05, (n, 3)), np.ones((n, 1))], axis=1)  # ≈ 6°
    R = quat_to_matrix(base_q)[fam] @ quat_to_matrix(small)
    return (centre[fam] + rng.normal(0, 0.005, (n, 3)), matrix_to_quat(R),
            base_j[fam] + rng.normal(0, 0.08, (n, joints)))


def time_calls(fn, calls: int, warmup: int = 200) -> np.ndarray:
    """Per-call wall time (µs) of `calls` calls of fn()."""
    for _ in range(warmup):
        fn()
    out = np.empty(calls)
    clock = time.perf_counter_ns
    for i in range(calls):
        t0 = clock()
        fn()
        out[i] = clock() - t0
    return out / 1e3


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--joints", type=int, default=4, help="J (Barrett 4, iCub 8)")
    ap.add_argument("--families", type=int, default=4)
    ap.add_argument("--grasps", type=int, default=1000)
    ap.add_argument("--calls", type=int, default=10_000)
    args = ap.parse_args()

    p, q, j = synthetic_grasps(args.grasps, args.joints, args.families)
    X = encode(p, q, j)
    t0 = time.perf_counter()
    fit = fit_grasp_density_report(X, max_components=8)
    d, gm = fit.density, fit.estimator
    print(f"fit: N {X.shape[0]}, D {X.shape[1]}, K by BIC {d.n_components} "
          f"({time.perf_counter() - t0:.2f} s); BIC by K: "
          + ", ".join(f"{k}: {s:.0f}" for k, s in zip(fit.candidates, fit.scores)))

    query = X[np.random.default_rng(1).choice(len(X), 64)]
    zq = (query - d.feature_mean) / d.feature_scale
    gap = np.abs(d.score_samples(query) - (gm.score_samples(zq) - np.log(d.feature_scale).sum()))
    print(f"score_samples vs sklearn on 64 points: max |difference| {gap.max():.1e}")
    qp, qq, qj = decode(query)
    rng = np.random.default_rng(0)

    rows = [("sample(1)", lambda: gm.sample(1), lambda: d.sample(1, rng)),
            ("score_samples(64)", lambda: gm.score_samples(zq), lambda: d.score_samples(query))]
    extra = [("sample_grasps(1), decoded + clipped", lambda: d.sample_grasps(1, rng)),
             ("score_grasps(64), encoded", lambda: d.score_grasps(qp, qq, qj))]
    load = ", ".join(f"{x:.1f}" for x in os.getloadavg())
    print(f"\n{args.calls} calls each, µs per call ({platform.processor() or platform.machine()}, "
          f"{os.cpu_count()} CPUs, load average {load}, numpy {np.__version__}, "
          f"Python {platform.python_version()}); >1ms: share of calls over 1 ms")
    print(f"{'call':36s} {'sklearn med':>11s} {'p99':>7s} {'>1ms':>6s} {'ours med':>9s}"
          f" {'p99':>6s} {'>1ms':>6s} {'× med':>6s} {'× p99':>6s}")
    for name, theirs, ours in rows:
        a, b = time_calls(theirs, args.calls), time_calls(ours, args.calls)
        am, ap99, bm, bp99 = np.median(a), np.percentile(a, 99), np.median(b), np.percentile(b, 99)
        print(f"{name:36s} {am:11.1f} {ap99:7.1f} {np.mean(a > 1e3):6.2%} {bm:9.1f} {bp99:6.1f}"
              f" {np.mean(b > 1e3):6.2%} {am / bm:6.1f} {ap99 / bp99:6.1f}")
    for name, ours in extra:
        b = time_calls(ours, args.calls)
        print(f"{name:36s} {'':11s} {'':7s} {'':6s} {np.median(b):9.1f}"
              f" {np.percentile(b, 99):6.1f} {np.mean(b > 1e3):6.2%}")


if __name__ == "__main__":
    main()
