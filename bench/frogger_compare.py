"""graspdb against FRoGGeR, side by side: CPU time per Allegro grasp that passes an
independent check, on the shared YCB meshes.

    python bench/frogger_compare.py --frogger-python ENV/bin/python [--objects …]
                                    [--starts 12] [--frogger-grasps 10] [--minutes 4]

FRoGGeR (Li et al., "Fast Robust Grasp Generation via the Min-Weight Metric"; its own
floating Allegro model and heuristic starts, through bench/frogger_side.py in an
environment that has it) and graspdb (`graspdb build` of the Allegro from its MJCF +
sidecar: facing starts, one worker, the nightly's Allegro policy; ``--task payload``, the
default, at weight ratio 0.22 held along all six axes, or ``--task closure``, FRoGGeR's own
task: force closure with no payload; ``--first-stage default on off`` runs graspdb with its
spec defaults, with its grid first stage in every cell, and with none: FIRST_STAGE), both
at ``--mu`` (0.5)
run at the same time, one per core (FRoGGeR on core 1, graspdb on core 0, each pinned, one
thread each), one mesh after the other. FRoGGeR is stopped after ``--minutes`` or
``--frogger-grasps`` grasps; the CPU of an unfinished search counts.

The independent check of FRoGGeR's grasps, against the mesh (graspdb/mesh_distance.py's exact
distances) and the Allegro's real link meshes (its SDF's visual meshes, posed by Drake):
every fingertip's real mesh within 3 mm of the object (its contact: the vertex nearest the
object); force closure with the mesh's normals at the contacts (Ferrari–Canny Q1 > 0, 16-sided pyramids inscribed in the μ cones, torque
length 0.05 m); no vertex of any link's real mesh more than 1 mm inside the object. These
are the builder verifier's tolerances for the true surface and the real geometry
(builder/verify.py Tolerances). graspdb's grasps are those its own verifier accepted: the
same three checks (the real geometry from the MJCF's collision geoms, 0 mm for the links
that touch nothing) and the gravity load within the friction cones, force and torque
limits, which FRoGGeR does not plan for. Prints per mesh and in all: FRoGGeR's grasps, how
many pass each check, CPU per passing grasp; graspdb's trials, verified, CPU per verified
grasp (its worker's CPU in trials); and the ratio.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from nightly import hand_entries, object_entries  # noqa: E402  (bench/nightly.py)

from graspdb.hands.real_geometry import shared_data_root  # noqa: E402

ONE_THREAD = {v: "1" for v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
                               "NUMBA_NUM_THREADS")}
CONTACT_M, PENETRATION_M, TORQUE_LENGTH, SIDES = 3e-3, 1e-3, 0.05, 16


def frogger_run(python: str, mesh: str, name: str, out: Path, grasps: int, mu: float,
                seconds: float, core: int) -> subprocess.Popen:
    env = {**os.environ, **ONE_THREAD,
           "XLA_FLAGS": "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"}
    return subprocess.Popen([python, str(REPO / "bench/frogger_side.py"), mesh, name, str(out),
                             "--grasps", str(grasps), "--mu", str(mu)], env=env,
                            preexec_fn=lambda: os.sched_setaffinity(0, {core}),
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def check_frogger(npz: Path, mesh_file: str, mu: float) -> dict:
    """Each returned grasp through the independent check (module docstring). A fingertip's
    contact is the vertex of its real mesh nearest the object (deepest inside, if any), not
    FRoGGeR's own p_tips: those are Drake's witness points taken in the body frame where
    Drake gives them in the geometry's (robots/robot_core.py), 17–34 mm off the tips on the
    soup can."""
    import trimesh

    from graspdb.objects.mesh_truth import MeshTruth
    from graspdb.quality import (ferrari_canny_epsilon, friction_cone_edges,
                                 positively_spans, primitive_wrenches)

    d = np.load(npz)
    truth = MeshTruth(trimesh.load(mesh_file, force="mesh"))
    names, touching = d["link_names"], d["link_touching"]
    tips_of = sorted({n for n, t in zip(names, touching) if t})
    out = {"returned": len(d["cpu_s"]), "cpu_s": float(d["cpu_s"].sum()), "contact": 0,
           "closure": 0, "penetration": 0, "passed": 0}
    for verts, link in zip(d["vertices_O"], d["vertex_link"]):
        sd = truth.signed_distance(verts)
        body = names[link]
        pts, gaps = [], []
        for tip in tips_of:
            k = np.flatnonzero(body == tip)
            j = k[np.argmin(sd[k])]
            pts.append(verts[j])
            gaps.append(sd[j])
        pts = np.array(pts)
        _, _, on_surface = truth.distance.closest(pts)
        normals = truth.normal(on_surface)
        edges = np.stack([friction_cone_edges(-n, mu, SIDES) for n in normals])
        w = primitive_wrenches(on_surface, edges, TORQUE_LENGTH)
        closure = ferrari_canny_epsilon(w) > 0 and positively_spans(w)
        ok = (max(gaps) <= CONTACT_M, closure, float(np.min(sd)) >= -PENETRATION_M)
        out["contact"] += ok[0]
        out["closure"] += ok[1]
        out["penetration"] += ok[2]
        out["passed"] += all(ok)
    return out


#: graspdb's task beside FRoGGeR's. "payload": the nightly's Allegro (weight ratio 0.22, i.e.
#: 8.8 N, held along all six axes inside μ(1 − 0.3), its sidecar's margins), a harder task
#: than FRoGGeR's; "closure": FRoGGeR's own task, force closure with no payload (weight 0,
#: no all-loads margin; the sidecar's friction margin and the least normal force stay)
TASK_LOADS = {"payload": {"weight_ratios": [0.22]}, "closure": {"weights": [0.0]}}
TASKS = tuple(TASK_LOADS)


def task_hand(hand, task: str):
    """The spec's hand entry (a built-in's name or a mapping) for ``task`` (TASKS)."""
    if task == "closure":
        hand = {"builtin": hand} if isinstance(hand, str) else hand
        return {**hand, "all_loads": False}
    return hand


#: graspdb's grid first stage (builder/presolve.py): "default" (the spec's defaults: on for
#: the payload, none for the closure task's weight-0 cell), "on" for every cell
#: (``solver.presolve_unloaded: true``), or "off" (``solver.presolve_smoothing: 0``)
FIRST_STAGE = {"default": {}, "on": {"presolve_unloaded": True},
               "off": {"presolve_smoothing": 0}}


def graspdb_run(data: Path, obj: str, starts: int, mu: float, folder: Path,
                task: str = "payload", first_stage: str = "default"):
    from graspdb.builder.build import build
    from graspdb.builder.spec import parse_spec

    hand = task_hand({**hand_entries(data, ["allegro"])[0], "retry_cold": False,
                      "skip_dominated": True}, task)
    doc = {"name": "frogger-compare", "hands": [hand], "objects": object_entries(data, [obj]),
           "mu": [mu], **TASK_LOADS[task], "starts": {"scheme": "facing", "count": starts},
           "solver": {"continuation": True, "retry_cold": True, "compile": "auto",
                      **FIRST_STAGE[first_stage]},
           "output": str(folder)}
    spec = parse_spec(doc, folder, "(bench/frogger_compare.py)")
    return build(spec, workers=1, force=True, quiet=True).libraries[0]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frogger-python", required=True)
    ap.add_argument("--objects", nargs="+", default=["005_tomato_soup_can",
                                                     "006_mustard_bottle", "011_banana",
                                                     "003_cracker_box"])
    ap.add_argument("--starts", type=int, default=12, help="graspdb's facing starts per mesh")
    ap.add_argument("--frogger-grasps", type=int, default=10)
    ap.add_argument("--minutes", type=float, default=4.0, help="FRoGGeR's wall limit per mesh")
    ap.add_argument("--mu", type=float, default=0.5)
    ap.add_argument("--task", choices=TASKS, default="payload",
                    help="graspdb's task (TASKS): the nightly's payload, or FRoGGeR's closure")
    ap.add_argument("--first-stage", nargs="+", choices=tuple(FIRST_STAGE),
                    default=["default"],
                    help="graspdb's grid first stage, one run per setting (FIRST_STAGE)")
    a = ap.parse_args()
    data = shared_data_root()
    os.sched_setaffinity(0, {0})  # graspdb and its worker on core 0
    os.environ.update(ONE_THREAD)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for obj in a.objects:
            entry = object_entries(data, [obj])[0]
            npz = Path(tmp) / f"{entry['name']}.npz"
            fr = frogger_run(a.frogger_python, entry["file"], entry["name"], npz,
                             a.frogger_grasps, a.mu, a.minutes * 60, core=1)
            t0 = time.monotonic()
            ours = {fs: graspdb_run(data, obj, a.starts, a.mu,
                                    Path(tmp) / f"{entry['name']}-{fs}", a.task, fs)
                    for fs in a.first_stage}
            try:  # FRoGGeR's limit counts from its start, beside graspdb's runs
                fr.wait(max(a.minutes * 60 - (time.monotonic() - t0), 1.0))
            except subprocess.TimeoutExpired:
                fr.kill()
                fr.wait()
            log = fr.stdout.read()
            if not npz.exists():
                print(f"{entry['name']}: FRoGGeR returned no grasp\n{log[-2000:]}")
            rows.append((entry["name"], check_frogger(npz, entry["file"], a.mu)
                         if npz.exists() else None, ours))
    print(f"\nFRoGGeR (core 1) beside graspdb (core 0), Allegro, μ {a.mu:g}; FRoGGeR at most "
          f"{a.frogger_grasps} grasps or {a.minutes:g} min per mesh, graspdb {a.starts} "
          f"facing starts, task {a.task}: " + ("weight ratio 0.22 along all six axes"
                                                if a.task == "payload" else "closure, no payload")
          + "; graspdb's first stage " + " and ".join(a.first_stage))
    print(f"{'mesh':18s} {'FRoGGeR: grasps':>15s} {'contact':>8s} {'closure':>8s} "
          f"{'no pen.':>8s} {'passed':>7s} {'CPU/passed':>11s} | graspdb, per first stage: "
          "trials, verified, CPU per verified")
    fr_tot = np.zeros(2)
    our_tot = {fs: np.zeros(2) for fs in a.first_stage}
    for name, f, ours in rows:
        per_f = f["cpu_s"] / f["passed"] if f and f["passed"] else float("inf")
        fr_cells = ("-",) * 6 if f is None else (
            f["returned"], f["contact"], f["closure"], f["penetration"], f["passed"],
            f"{per_f:.1f} s")
        cells = []
        for fs, o in ours.items():
            per_o = o.worker_cpu_s / o.verified if o.verified else float("inf")
            cells.append(f"{fs}: {o.trials}, {o.verified}, {per_o:.1f} s")
            our_tot[fs] += [o.worker_cpu_s, o.verified]
        print(f"{name:18s} {fr_cells[0]:>15} {fr_cells[1]:>8} {fr_cells[2]:>8} "
              f"{fr_cells[3]:>8} {fr_cells[4]:>7} {fr_cells[5]:>11} | " + "; ".join(cells))
        if f:
            fr_tot += [f["cpu_s"], f["passed"]]
    per_f = fr_tot[0] / fr_tot[1] if fr_tot[1] else float("inf")
    print(f"all: FRoGGeR {fr_tot[0]:.0f} s CPU for {int(fr_tot[1])} passing grasps "
          f"({per_f:.1f} s each)")
    for fs, (cpu, n) in our_tot.items():
        per_o = cpu / n if n else float("inf")
        print(f"all: graspdb, first stage {fs}: {cpu:.0f} s for {int(n)} verified "
              f"({per_o:.1f} s each); CPU per grasp graspdb / FRoGGeR = {per_o / per_f:.3f}")


if __name__ == "__main__":
    main()
