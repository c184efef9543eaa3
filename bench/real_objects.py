"""Real objects: the GP program against the grid surrogate program, side by side in one run.

For each shared YCB mesh (and the duck) and each hand: *gp* fits the GP to the mesh
(objects.models.gp_from_file) and solves with the GP in the program (limited-memory
Hessian, CasADi's VM); *grid* builds the tricubic signed-distance grid from the mesh
as a build does (objects/sdf_fit.py grid_for_mesh: the fine grid where the coarse one gets
the surface's normals wrong, the mug's) and solves with it (compiled, with the tricubic C linked in; the first
grid program of a hand compiles once, then is cached; the Hessian its kind asks for). Both
are verified against the mesh itself (MeshTruth) and with the hand's real geometry, with
the same starts, μ and weight ratio. Printed per (object, hand, model): preparation time
(GP fit or grid build), program build, median and p90 solve time, iterations, verified
yield, and the surrogate's error against the mesh (grid) or the GP's fit figures. Each hand first
solves the paper's cylinder (its superquadric, compiled, exact Hessian) from the same number
of starts, and the last table gives each real object's median solve as a multiple of that
hand's cylinder median in this run (issue 14's target: ≤ 3×).

    python bench/real_objects.py [--starts 42] [--objects NAME ...] [--hands barrett ...]
                                 [--scheme paper|facing]
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from graspdb.builder.program import ProgramOptions, TrialParams  # noqa: E402
from graspdb.builder.facing_starts import facing_starts  # noqa: E402
from graspdb.builder.starts import paper_starts  # noqa: E402
from graspdb.builder.synth import program_of, run_trial  # noqa: E402
from graspdb.hands import load_hand  # noqa: E402
from graspdb.hands.real_geometry import hand_geometry, shared_data_root  # noqa: E402
from graspdb.hands.registry import load_hand_files  # noqa: E402
from graspdb.objects.loading import load_object_file  # noqa: E402
from graspdb.objects.mesh_truth import MeshTruth  # noqa: E402
from graspdb.objects.models import gp_from_file  # noqa: E402
from graspdb.objects.registry import load_object  # noqa: E402
from graspdb.objects.sdf_fit import grid_for_mesh  # noqa: E402

OBJECTS = ("003_cracker_box", "005_tomato_soup_can", "006_mustard_bottle", "011_banana",
           "022_windex_bottle", "025_mug", "035_power_drill", "duck")
SCALES = {"duck": 0.05}  # file units → m (the duck's URDF scales its mesh by 0.05)


def object_file(data: Path, name: str) -> Path:
    if name == "duck":
        found = sorted((data / "objects/misc").rglob("*.obj")) + sorted(
            (data / "objects/misc").rglob("*.ply"))
        return next(p for p in found if "duck" in str(p).lower())
    folder = data / "objects/ycb" / name
    for f in ("google_16k_nontextured.ply", "decimated_3k.ply"):
        if (folder / f).is_file():
            return folder / f
    return next(folder.glob("*.ply"))


def hands(data: Path, names):
    for name in names:
        if name == "allegro":
            mjcf = data / "hands/wonik_allegro_mjcf/right_hand.xml"
            h = load_hand_files(mjcf, REPO / "hands/sidecars/allegro_right.yaml").model
            yield name, h, hand_geometry(h, mjcf)
        else:
            h = load_hand(name)
            yield name, h, hand_geometry(h)


def run(label, hand, surface, truth, geometry, starts, trial, prep_s, extra, presolve=True):
    # as the build does: the GP program stays in the VM (its C would be ≈ 100 MB), the grid
    # program and the superquadric's are compiled (the grid's with the tricubic C linked in);
    # a grid's first stage as the build's default unless ``presolve`` is off
    opts = ProgramOptions(compile=surface.kind != "gp")
    if not presolve:
        opts = dataclasses.replace(opts, presolve_sigma=0.0)
    t0 = time.perf_counter()
    program_of(hand, surface, opts)
    build = time.perf_counter() - t0
    grasps = [run_trial(hand, surface, trial, s, opts, truth=truth, geometry=geometry)
              for s in starts]
    # a trial's whole time: its reported solve and earlier attempts (a grid's first stage)
    t = np.array([g.solution.solve_time + g.attempts_time for g in grasps])
    it = np.array([g.solution.iterations + g.attempts_iterations for g in grasps])
    v = sum(g.verified for g in grasps)
    print(f"| {label} | {prep_s:.1f} | {build:.1f} | {np.median(t):.2f} | "
          f"{np.quantile(t, 0.9):.2f} | {np.median(it):.0f} | "
          f"{1e3 * np.median(t / np.maximum(it, 1)):.1f} | {v}/{len(grasps)} | {extra} |",
          flush=True)
    return t, v


def make_starts(scheme: str, surface, hand, n: int) -> list:
    """``n`` starts of ``scheme`` for ``hand`` on ``surface``: the paper's on its bounding
    sphere, or those aimed at it (object frame)."""
    if scheme == "facing":
        return facing_starts(surface, palm_normal=hand.palm_normal, n=n)
    return paper_starts(surface.bounding_radius, palm_normal=hand.palm_normal, n=n)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--starts", type=int, default=42)
    ap.add_argument("--objects", nargs="+", default=list(OBJECTS))
    ap.add_argument("--hands", nargs="+", default=["barrett", "icub", "allegro"])
    ap.add_argument("--scheme", choices=("paper", "facing"), default="paper",
                    help="the starts: the paper's, or aimed at the object as the nightly's "
                         "(builder/facing_starts.py)")
    ap.add_argument("--mu", type=float, default=0.5)
    ap.add_argument("--ratio", type=float, default=0.22)
    ap.add_argument("--models", nargs="+", default=["gp", "grid"],
                    choices=["gp", "grid", "grid-direct"],
                    help="grid: two stages (builder/presolve.py); grid-direct: the raw grid only")
    a = ap.parse_args()
    data = shared_data_root()
    print("| object, hand, model | prepare s | program build s | median solve s | p90 solve s |"
          " median iterations | ms / iteration | verified | surface |")
    print("|---|---|---|---|---|---|---|---|---|")
    hand_list = list(hands(data, a.hands))
    cyl, medians = load_object("cylinder"), {}
    for hname, hand, geo in hand_list:
        starts = make_starts(a.scheme, cyl, hand, a.starts)
        t, _ = run(f"cylinder, {hname}, superquadric", hand, cyl, None, geo, starts,
                   TrialParams(a.mu, hand.weight_for_ratio(a.ratio)), 0.0, "the baseline")
        medians[hname, "cylinder"] = float(np.median(t))
    for name in a.objects:
        path = object_file(data, name)
        scale = SCALES.get(name, 1.0)
        loaded = load_object_file(path, scale=scale)
        truth = MeshTruth(loaded.mesh, str(path))
        models = {}
        if "gp" in a.models:
            t0 = time.perf_counter()
            gp, _ = gp_from_file(path, scale)
            models["gp"] = (gp, time.perf_counter() - t0,
                            f"GP m = {len(gp.points)}, {len(loaded.mesh.vertices)} vertices")
        if {"grid", "grid-direct"} & set(a.models):
            t0 = time.perf_counter()
            grid = grid_for_mesh(loaded.mesh, name)  # as a build makes it: fine where needed
            e = grid.error
            about = (f"grid {grid.n}³, spacing {np.round(grid.spacing * 1e3, 1).tolist()}"
                     f" mm; error max {e['max_m'] * 1e3:.2f} mm, p99 {e['p99_m'] * 1e3:.2f} mm")
            for m in {"grid", "grid-direct"} & set(a.models):
                models[m] = (grid, time.perf_counter() - t0, about)
        for hname, hand, geo in hand_list:
            starts = make_starts(a.scheme, max((s for s, _, _ in models.values()),
                                               key=lambda s: s.bounding_radius), hand, a.starts)
            trial = TrialParams(a.mu, hand.weight_for_ratio(a.ratio))
            for m, (surface, prep, extra) in models.items():
                t, _ = run(f"{name}, {hname}, {m}", hand, surface, truth, geo, starts, trial,
                           prep, extra, presolve=m != "grid-direct")
                medians[hname, name, m] = float(np.median(t))
    print("\n| object, model | " + " | ".join(f"{h} median / cylinder" for h, _, _ in hand_list)
          + " |")
    print("|---|" + "---|" * len(hand_list))
    for name in a.objects:
        for m in a.models:
            cells = [f"{medians[h, name, m] / medians[h, 'cylinder']:.1f}×"
                     for h, _, _ in hand_list]
            print(f"| {name}, {m} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
