"""A nightly build of real objects: the shared YCB meshes × Barrett, iCub, Allegro on 2 workers.

    python bench/nightly.py [--starts 126] [--hands barrett icub allegro] [--objects ...]
                            [--workers 2] [--keep DIR]

The spec is what a nightly job would run: the 8 shared meshes (the YCB Google 16k scans
and the toy duck, an open mesh, at its URDF's scale 0.05), the grid surrogate in the
program, every grasp verified against the mesh and the hand's real geometry; the built-in
Barrett and iCub and the Allegro from its MJCF + sidecar; the paper's 42 orientations
aimed at the object (``--scheme facing``, the default since 2026-12-23: 42 % more verified
trials than the paper's starts for 0.93 × the CPU, bench/start_schemes.py) or the paper's
own starts (``--scheme paper``, the runs before), μ {0.5, 0.9}
× weight ratio {0.22, 0.44}, continuation and cold retries (the Allegro without, and skipping
the cells harder than one a start failed: ALLEGRO_NOTE below; ``--allegro-as-before``), compiled programs, on the local
process pool. A cell no grasp of a hand can hold is not solved (builder/strength_bound.py):
the Allegro's 17.6 N at μ 0.5. Printed: the build's table, its wall time, trials/s, and per hand the
verified yield and the median solve.

With ``--starts`` below 126 the wall time is also extrapolated to the full 126 starts (the
workers' CPU time in trials scaled by 126 / starts; the rest of the wall time — grid
builds, compiles, clustering, density fits — counted once), stated as an extrapolation.
The program cache (``GRASPDB_CACHE``) is used as a nightly job would; a cold cache adds one
compile per hand.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from graspdb.builder.build import build  # noqa: E402
from graspdb.builder.spec import parse_spec  # noqa: E402
from graspdb.hands.real_geometry import shared_data_root  # noqa: E402

# The Allegro's failed warm solves are not retried cold: paired (bench/solver_options.py,
# soup can, banana, mustard × 8 facing starts through the nightly's cells, 2026-12-23) 17
# against 19 of 72 trials verified for 0.70 × the CPU; in the nightly run before, 0 of its
# 72 cold retries verified (Barrett 14 of 28, iCub 4 of 31: they keep theirs). And a start
# that fails a cell skips the cells harder than it (skip_dominated): replayed on the two
# nightly runs of 2026-12-23, all 28 verified Allegro trials of each came from starts whose
# easiest cell verified, for 0.67 and 0.58 of its trial time (the Barrett would lose 30 of
# 132, the iCub 22 of 67: they solve every cell)
ALLEGRO_NOTE = "Allegro: retry_cold false, skip_dominated true"

MESHES = ("003_cracker_box", "005_tomato_soup_can", "006_mustard_bottle", "011_banana",
          "022_windex_bottle", "025_mug", "035_power_drill", "duck")


def hand_entries(data: Path, names) -> list:
    out = []
    for name in names:
        if name == "allegro":
            out.append({"file": str(data / "hands/wonik_allegro_mjcf/right_hand.xml"),
                        "sidecar": str(REPO / "hands/sidecars/allegro_right.yaml"),
                        "name": "allegro"})
        else:
            out.append(name)
    return out


def object_entries(data: Path, names) -> list:
    out = []
    for name in names:
        if name == "duck":  # an open mesh, at its URDF's scale (file units → m)
            out.append({"file": str(data / "objects/misc/duck/duck.obj"), "scale": 0.05,
                        "name": "duck"})
            continue
        folder = data / "objects/ycb" / name
        f = folder / "google_16k_nontextured.ply"
        out.append({"file": str(f if f.is_file() else next(folder.glob("*.ply"))),
                    "name": name.split("_", 1)[1]})
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--starts", type=int, default=126)
    ap.add_argument("--hands", nargs="+", default=["barrett", "icub", "allegro"])
    ap.add_argument("--objects", nargs="+", default=list(MESHES), choices=MESHES)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--scheme", default="facing", choices=("facing", "paper"),
                    help="the start scheme (default facing: builder/facing_starts.py)")
    ap.add_argument("--allegro-as-before", action="store_true",
                    help="the Allegro with cold retries and every cell solved (the runs "
                         "before 2026-12-23; see ALLEGRO_NOTE)")
    ap.add_argument("--keep", type=Path, help="write the libraries here (default: a temp dir)")
    a = ap.parse_args()
    data = shared_data_root()
    allegro = {} if a.allegro_as_before else {"retry_cold": False, "skip_dominated": True}
    hands = [{**h, **allegro} if isinstance(h, dict) and h.get("name") == "allegro" else h
             for h in hand_entries(data, a.hands)]
    doc = {"name": "nightly-bench", "hands": hands,
           "objects": object_entries(data, a.objects), "mu": [0.5, 0.9],
           "weight_ratios": [0.22, 0.44], "starts": {"scheme": a.scheme, "count": a.starts},
           "solver": {"continuation": True, "retry_cold": True, "compile": "auto"}}
    with tempfile.TemporaryDirectory() as tmp:
        out = a.keep or Path(tmp)
        spec = parse_spec({**doc, "output": str(out)}, out, "(bench/nightly.py)")
        t0 = time.perf_counter()
        report = build(spec, workers=a.workers, force=True, quiet=True)
        wall = time.perf_counter() - t0
    print(report.table())
    trials = sum(o.trials for o in report.libraries)
    cpu = sum(o.worker_cpu_s for o in report.libraries)  # the workers' time in trials
    print(f"\n{len(report.libraries)} libraries, {trials} trials on {a.workers} workers: "
          f"wall {wall / 60:.1f} min, {trials / wall:.2f} trials/s; the workers' CPU time in "
          f"trials {cpu / 60:.1f} min ({cpu / max(wall * a.workers, 1e-9):.0%} of "
          f"{a.workers} × wall)")
    for hand in a.hands:  # libraries are named <hand>_<object>
        libs = [o for o in report.libraries if o.name.startswith(f"{hand}_")]
        t = sum(o.trials for o in libs)
        v = sum(o.verified for o in libs)
        med = sorted(o.median_solve_s for o in libs if o.median_solve_s is not None)
        cut = sum(len(o.refused_cells) for o in libs)
        hand_cpu = sum(o.worker_cpu_s for o in libs)
        print(f"{hand}: {v}/{t} verified ({100 * v / max(t, 1):.1f} %), median of the "
              f"libraries' median solves {1e3 * med[len(med) // 2]:.0f} ms, the workers' "
              f"CPU in its trials {hand_cpu:.0f} s" if med else hand,
              f"; {cut} cell(s) not solved, no grasp can hold them (builder/strength_bound.py)"
              if cut else "")
    if a.starts < 126:
        # the trials scale with the starts; the rest (grid builds, compiles, clustering,
        # density fits, idle workers) is counted once, as it is
        extra = max(wall - cpu / a.workers, 0.0)
        full = extra + cpu / a.workers * 126 / a.starts
        print(f"extrapolated to 126 starts ({126 * trials // a.starts} trials): about "
              f"{full / 3600:.2f} h (an extrapolation from {a.starts} starts, not a run)")
    failed = [o for o in report.libraries if o.status == "failed"]
    for o in failed:
        print(f"FAILED {o.name}: {o.error}")
    print(json.dumps({"wall_s": wall, "trials": trials, "workers": a.workers,
                      "starts": a.starts}))


if __name__ == "__main__":
    main()
