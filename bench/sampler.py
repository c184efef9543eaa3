"""The service's sampler (runtime/sampler.py) against stored grasps only, on real libraries.

For palm poses near the object it asks for one grasp within a budget. Two kinds of request
(``--requests``): ``near`` — a stored grasp's palm pose moved by a Gaussian of ``--spread``
m and turned by up to ``--turn`` rad (most such poses admit no grasp at all); ``held-out``
— a stored grasp's own palm pose with that grasp, and its copies stored for other cells
(builder/copies.py, as the build report counts them), removed from the library the sampler
starts from (a pose where a grasp exists, in a gap of the rest; the density was still
fitted with it). It reports, side by side in one run: the palm distance (‖Δp‖ + 0.1 m/rad ·
Δθ, the service's ranking) from the requested pose to the nearest stored grasp and to the
sampled grasp (when one was accepted), the acceptance rate, the sampler's latency, and what the offline verifier
(builder/verify.py: the library's own surface, the object's mesh when it was built from one,
the hand's real collision geometry from its URDF/MJCF, the library's margins) says of every
accepted sample.

With ``--physics`` every accepted sample is also held in MuJoCo exactly as `graspdb validate`
holds the stored grasps (builder/physics: the hand from its URDF/MJCF, eq. 17 closing to the
sample's planned forces, the weight along the designed direction and ±x, ±y, ±z), and its
hold rates are printed beside the library's stored ones (its /physics group).

    python bench/sampler.py graspdb-build/barrett_cylinder.h5 --queries 200 [--physics]
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from collections import Counter

import numpy as np

from graspdb.runtime.library_index import load_library
from graspdb.runtime.sampler import LibrarySampler


def _random_turn(q, angle, rng):
    from graspdb.runtime.hand_chain import quat_mul, rotvec_to_quat
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    out = quat_mul(rotvec_to_quat(axis * angle * rng.uniform()), q)
    return out / np.linalg.norm(out)


def _truth_and_geometry(path, hand):
    """The object's true surface (its mesh, when the library was built from one) and the
    hand's real collision geometry (its URDF/MJCF), as the builder verified with."""
    from graspdb.databases import GraspLibrary
    from graspdb.hands.real_geometry import hand_geometry

    with GraspLibrary.open(path, "r") as f:
        spec = f.spec()
    truth, description = None, (spec.get("hand") or {}).get("file")
    obj = spec.get("object") or {}
    if obj.get("kind") == "file" and obj.get("file"):
        from graspdb.objects.loading import load_object_file
        from graspdb.objects.mesh_truth import MeshTruth

        lo = load_object_file(obj["file"], scale=float(obj.get("scale", 1.0)))
        if lo.mesh is not None:
            truth = MeshTruth(lo.mesh, obj["file"])
    return truth, hand_geometry(hand, description)


def _offline(sampler, lib, g, truth, geometry):
    from graspdb.builder.margins import Margins
    from graspdb.builder.verify import Tolerances, check_grasp

    s = sampler.cells[sampler.cell[g.anchor_row]]
    m = Margins(friction=s.friction_margin, epsilon_min=s.epsilon_min,
                min_normal_force_ratio=s.min_normal_force_ratio, all_loads=s.all_loads)
    verdict, _ = check_grasp(sampler.hand, sampler.surface, g.position, g.quaternion_xyzw,
                             sampler.hand.q_of(g.theta),
                             g.check.forces, s.mu, s.weight, s.gravity,
                             tol=Tolerances(margins=m), contact_points=g.check.contact_points,
                             truth=truth, geometry=geometry, axis_forces=g.check.axis_forces,
                             centre_of_mass=s.centre_of_mass)
    return verdict


class _Physics:
    """The MuJoCo hold test (builder/physics) of a library's scene, for sampled grasps: the
    same scene, controller and loads as `graspdb validate` gives the stored ones."""

    def __init__(self, path, sampler):
        from graspdb.builder.physics.object_mesh import object_geometry
        from graspdb.builder.physics.scene import build_scene
        from graspdb.builder.physics.sources import hand_source
        from graspdb.builder.physics.validate import read_validation
        from graspdb.databases import GraspLibrary

        with GraspLibrary.open(path, "r") as f:
            spec = f.spec()
        hand = sampler.hand
        self.scene = build_scene(hand, hand_source(hand.name, spec),
                                 object_geometry(spec, sampler.surface))
        try:
            arrays, _ = read_validation(path)
            self.stored = arrays["held"]
        except Exception as exc:  # noqa: BLE001 (no /physics yet: say so in the table)
            self.stored, self.why = None, str(exc)
        self.held = []

    def hold(self, sampler, g, verdict) -> None:
        from graspdb.builder.physics.hold import GraspState, gripped, hold_test

        s = sampler.cells[sampler.cell[g.anchor_row]]
        n = g.check.contact_normals
        state = GraspState(g.position, g.quaternion_xyzw, g.theta, n,
                           gripped(g.check.forces, n, verdict.all_loads_squeeze), s.mu,
                           s.weight, np.asarray(s.gravity, float), g.check.contact_points)
        self.held.append(hold_test(self.scene, state).held)

    def report(self) -> str:
        def rates(h):
            h = np.asarray(h, bool)
            return (f"designed {h[:, 0].mean():.0%}, all six {h[:, 1:].all(1).mean():.0%} "
                    f"(of {len(h)})") if len(h) else "none"
        stored = rates(self.stored) if self.stored is not None else f"not validated ({self.why})"
        return (f"  MuJoCo hold test of the accepted samples: {rates(self.held)}; the stored "
                f"grasps (/physics): {stored}")


def _without(sampler, keep):
    """The sampler with only the stored grasps ``keep`` (N,) bool as its anchors."""
    out = dataclasses.replace(sampler, palm_position=sampler.palm_position[keep],
                              palm_quaternion=sampler.palm_quaternion[keep],
                              joints=sampler.joints[keep], cell=sampler.cell[keep],
                              grip=None if sampler.grip is None else sampler.grip[keep])
    object.__setattr__(out, "costs", sampler.costs)  # the same library's running costs
    # and the same stored grasps' kept LP bases, under their rows in the copy
    object.__setattr__(out, "lp_starts", {i: sampler.lp_start(int(k))
                                          for i, k in enumerate(np.flatnonzero(keep))})
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("libraries", nargs="+")
    ap.add_argument("--queries", type=int, default=100)
    ap.add_argument("--budget-ms", type=float, default=50.0)
    ap.add_argument("--spread", type=float, default=0.03, help="m")
    ap.add_argument("--turn", type=float, default=0.3, help="rad")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--requests", choices=("near", "held-out"), default="near")
    ap.add_argument("--engines", default="auto",
                    help="comma-separated repair engines (runtime.repair.ENGINES), each run on "
                         "the same requests in this process, e.g. numpy,compiled")
    ap.add_argument("--physics", action="store_true",
                    help="also hold every accepted sample in MuJoCo (as `graspdb validate`)")
    a = ap.parse_args()
    for path in a.libraries:
        lib = load_library(path)
        if lib.density is None:
            print(f"{path}: no density, nothing to sample")
            continue
        t = time.perf_counter()
        loaded = LibrarySampler.load(path, lib.density)
        load_ms = (time.perf_counter() - t) * 1e3
        truth, geometry = _truth_and_geometry(path, loaded.hand)
        for engine in a.engines.split(","):
            _run(a, path, lib, dataclasses.replace(loaded, engine=engine), load_ms, truth,
                 geometry)


def _run(a, path, lib, sampler, load_ms, truth, geometry) -> None:
    """The requests on one library with one sampler (its repair engine), and the report."""
    sampler.warm_up()  # this engine's costs, and its kernels loaded outside the timings
    physics = _Physics(path, sampler) if a.physics else None
    # the requests' draws apart from the sampler's, so that every variant of the sampler
    # answers the same requests
    rng, srng = np.random.default_rng(a.seed), np.random.default_rng(a.seed + 10_000)
    stored, sampled, paired, lat, offline, why = [], [], [], [], Counter(), Counter()
    replied = []
    drawn, kinds, held_out = 0, Counter(), 0
    if a.requests == "held-out":  # the build report's copies (builder/copies.py)
        from graspdb.builder.copies import copy_groups

        groups = copy_groups(lib.palm_position, lib.palm_quaternion, sampler.joints)
    for _ in range(a.queries):
        k = rng.integers(lib.n_grasps)
        if a.requests == "near":
            p = lib.palm_position[k] + rng.normal(size=3) * a.spread
            q = _random_turn(lib.palm_quaternion[k], a.turn, rng)
            s, others = sampler, np.ones(lib.n_grasps, bool)
        else:
            p, q = lib.palm_position[k], lib.palm_quaternion[k]
            # the grasp out, and its copies: a start that holds in several cells is stored
            # once per cell, often as the same grasp to the µm (the Barrett's banana of the
            # nightly bench of 2026-12-24: 241 of its 383 rows have such a copy)
            others = groups != groups[k]
            held_out += int(lib.n_grasps - others.sum())
            s = _without(sampler, others)
        d_stored = float(LibrarySampler.distance(lib.palm_position[others],
                                              lib.palm_quaternion[others], p, q).min())
        stored.append(d_stored)
        t = time.perf_counter()
        out, st = s.sample(p, q, 1, a.budget_ms / 1e3, srng)
        lat.append(time.perf_counter() - t)
        drawn += st.drawn
        why.update(st.rejected_by or {})
        replied.append(d_stored)
        if out:
            g = out[0]
            d = float(LibrarySampler.distance(g.position[None], g.quaternion_xyzw[None],
                                              p, q)[0])
            replied[-1] = min(d, d_stored)  # the service returns the nearer of the two
            sampled.append(d)
            paired.append((d_stored, d))
            v = _offline(s, lib, g, truth, geometry)
            offline.update(["accepted"] if v.ok else v.failed)
            if not v.ok:  # every refusal, in words: the service's check let it through
                print(f"  REFUSED by the offline verifier: {g.kind} from stored row "
                      f"{g.anchor_row}, ε {g.check.epsilon:.4g} (check), {v.epsilon:.4g} "
                      f"(verifier): {'; '.join(v.reasons)}")
            if physics is not None:
                physics.hold(s, g, v)
            kinds[g.kind] += 1
    lat_ms = np.array(lat) * 1e3
    n_acc = len(sampled)
    print(f"\n{path}: {lib.n_grasps} stored grasps, density K={lib.density.n_components}, "
          f"sampler built in {load_ms:.0f} ms; {a.queries} {a.requests} queries, budget "
          f"{a.budget_ms:g} ms; repair engine {sampler.engine}")
    if a.requests == "held-out":
        print(f"  held out per request: the grasp and its copies (builder/copies.py), "
              f"{held_out / a.queries:.2f} rows on average")
    print(f"  queries answered by a sample: {n_acc}/{a.queries}; samples drawn {drawn}, "
          f"acceptance {n_acc / max(drawn, 1):.1%}; rejected by {dict(why.most_common())}")
    print(f"  latency per query: p50 {np.median(lat_ms):.1f} ms, p90 "
          f"{np.percentile(lat_ms, 90):.1f} ms, p99 {np.percentile(lat_ms, 99):.1f} ms")
    print(f"  palm distance to the nearest stored grasp: median {np.median(stored) * 1e3:.1f}"
          f" mm, p90 {np.percentile(stored, 90) * 1e3:.1f} mm (all queries)")
    print(f"  palm distance to the grasp a sampling reply returns first: median "
          f"{np.median(replied) * 1e3:.1f} mm, p90 {np.percentile(replied, 90) * 1e3:.1f} mm "
          f"(stored only: the line above); ratio of medians "
          f"{np.median(stored) / max(np.median(replied), 1e-12):.2f}")
    if paired:
        ps, pd = np.array(paired).T
        print(f"  on the {n_acc} answered: stored median {np.median(ps) * 1e3:.1f} mm, "
              f"sampled median {np.median(pd) * 1e3:.1f} mm (p90 {np.percentile(pd, 90) * 1e3:.1f}"
              f"), ratio of medians {np.median(ps) / np.median(pd):.2f}; sampled closer in "
              f"{np.mean(pd < ps):.0%}")
        print(f"  accepted by kind: {dict(kinds)}; offline verifier on the accepted "
              f"samples: {dict(offline.most_common())}")
    if physics is not None:
        print(physics.report())


if __name__ == "__main__":
    main()
