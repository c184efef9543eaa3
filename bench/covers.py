"""Collision covers side by side: the same starts solved with variants of one hand's cover.

Each variant is a hand: the built-in Barrett as shipped (``builtin``), the built-in Barrett
with its cover before 2026-12-22 (``builtin-inscribed``: three 12.5 mm inscribed spheres
per proximal link, none on the knuckles), or an imported hand (``--hand allegro`` or
``barrett-urdf``) with its sidecar's ``collision`` entries changed by a JSON object, e.g.
``bound6='{"bounding_spheres_per_link": 6}'``. Every start is solved by every variant in
turn (the order alternating from start to start, so that all see the same machine load), on
the mesh's grid with the two stages a build uses, μ 0.5, weight ratio 0.22, verified
against the mesh and the hand's real geometry. Printed per object and in all: verified,
solved, the checks that failed solved trials, and the CPU time of the trials.

    python bench/covers.py --hand barrett --variant builtin --variant builtin-inscribed
    python bench/covers.py --hand allegro --starts 12 \\
        --variant shipped='{}' --variant bound6='{"bounding_spheres_per_link": 6}'
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import tempfile
from collections import Counter
from pathlib import Path

import numpy as np
import yaml

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from bench.real_objects import OBJECTS, SCALES, object_file  # noqa: E402
from graspdb.builder.program import ProgramOptions, TrialParams  # noqa: E402
from graspdb.builder.starts import paper_starts  # noqa: E402
from graspdb.builder.synth import run_trial  # noqa: E402
from graspdb.hands import load_hand  # noqa: E402
from graspdb.hands.model import CollisionSphere  # noqa: E402
from graspdb.hands.real_geometry import hand_geometry, shared_data_root  # noqa: E402
from graspdb.hands.registry import load_hand_files  # noqa: E402
from graspdb.objects.loading import load_object_file  # noqa: E402
from graspdb.objects.mesh_truth import MeshTruth  # noqa: E402
from graspdb.objects.sdf_fit import grid_from_mesh  # noqa: E402

IMPORTED = {"allegro": ("hands/wonik_allegro_mjcf/right_hand.xml", "allegro_right.yaml"),
            "barrett-urdf": ("hands/barrett_bh280_urdf/bh280.urdf", "barrett_bh280.yaml")}


def _builtin_inscribed():
    """The built-in Barrett with its cover of before 2026-12-22."""
    hand = load_hand("barrett")
    kept = [s for s in hand.spheres if not s.link.endswith(("1_link", "2_link"))]
    kept += [CollisionSphere(f"bh_finger_{k}2_link", (x, 0.001, 0.0), 0.0125)
             for k in (1, 2, 3) for x in (-0.018, -0.040, -0.060)]
    return dataclasses.replace(hand, spheres=tuple(kept))


def _builtin_tips(points: int = 8, clear_deg: float = 0.0, from_mm: float = 15.0):
    """The built-in Barrett with ``points`` zero-radius outer points on each fingertip's tip
    end (hands.collision_points.outer_points on finger_tip.stl): where its surface faces
    ``clear_deg`` or more beyond the pad's touching part and lies ``from_mm`` or more past
    the pad's centre towards the tip. Why there: of the converged trials of the full
    nightly's Barrett libraries that the real geometry refused, 355 of 400 had a fingertip
    deepest, most 25-35 mm past the pad's centre, where its 4 inscribed spheres leave the
    finger 4-10 mm bare."""
    from types import SimpleNamespace

    import trimesh

    from graspdb.hands.collision_points import outer_points

    hand = load_hand("barrett")
    geometry = hand_geometry(hand, None)
    extra = []
    for c in hand.contacts:
        mesh = trimesh.Trimesh(*geometry.meshes[c.link], process=False)
        pad = c.pad
        along = pad.rotation[:, 1]  # the pad's long axis, from the knuckle towards the tip

        def keep(P, N, pad=pad, along=along):
            return (pad.tilt_excess_deg(N) >= clear_deg) & \
                (((P - pad.centre) @ along) >= from_mm * 1e-3)

        own = [(np.asarray(s.center, float), s.radius) for s in hand.spheres if s.link == c.link]
        extra += [CollisionSphere(c.link, tuple(map(float, p)), 0.0)
                  for p, _ in outer_points([SimpleNamespace(mesh=mesh)], own, points,
                                           keep=keep)]
    return dataclasses.replace(hand, spheres=tuple(hand.spheres) + tuple(extra))


def _imported(data: Path, name: str, collision: dict):
    description, sidecar = IMPORTED[name]
    doc = yaml.safe_load((REPO / "hands/sidecars" / sidecar).read_text())
    doc.setdefault("collision", {}).update(collision)
    with tempfile.NamedTemporaryFile("w", suffix=".yaml", dir=REPO / "hands/sidecars",
                                     delete=False) as f:
        yaml.safe_dump(doc, f)
    try:  # beside the shipped sidecar, so that its relative paths still resolve
        return load_hand_files(data / description, f.name).model
    finally:
        Path(f.name).unlink()


def variants(data: Path, hand: str, specs: list[str]) -> dict:
    out = {}
    for spec in specs:
        name, _, changes = spec.partition("=")
        if hand == "barrett":
            if name not in ("builtin", "builtin-inscribed", "builtin-tips"):
                raise SystemExit(f"--hand barrett: variant {name!r}; valid: builtin, "
                                 f"builtin-inscribed, builtin-tips[=JSON of _builtin_tips' "
                                 f"arguments]")
            if name == "builtin":
                out[name] = load_hand("barrett")
            elif name == "builtin-inscribed":
                out[name] = _builtin_inscribed()
            else:  # named with its arguments, so that two tip variants stay apart
                out[spec] = _builtin_tips(**json.loads(changes or "{}"))
        else:
            out[name] = _imported(data, hand, json.loads(changes or "{}"))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hand", choices=["barrett", *IMPORTED], default="barrett")
    ap.add_argument("--variant", action="append", default=[])
    ap.add_argument("--starts", type=int, default=21)
    ap.add_argument("--objects", nargs="+", default=list(OBJECTS))
    a = ap.parse_args()
    data = shared_data_root()
    hands = variants(data, a.hand, a.variant or (
        ["builtin", "builtin-inscribed"] if a.hand == "barrett" else ["shipped={}"]))
    first = next(iter(hands.values()))
    description = None if a.hand == "barrett" else data / IMPORTED[a.hand][0]
    geometry = hand_geometry(first, description)
    for name, h in hands.items():
        print(f"{name}: {len(h.spheres)} collision points", flush=True)
    options = ProgramOptions(compile=True)
    total = {name: Counter() for name in hands}
    for obj in a.objects:
        path = object_file(data, obj)
        loaded = load_object_file(path, scale=SCALES.get(obj, 1.0))
        truth, grid = MeshTruth(loaded.mesh, str(path)), grid_from_mesh(loaded.mesh, obj)
        starts = paper_starts(grid.bounding_radius, palm_normal=first.palm_normal, n=a.starts)
        results = {name: [] for name in hands}
        for i, start in enumerate(starts):
            order = list(hands) if i % 2 == 0 else list(hands)[::-1]
            for name in order:
                h = hands[name]
                results[name].append(run_trial(h, grid, TrialParams(0.5, h.weight_for_ratio(0.22)),
                                               start, options, truth=truth, geometry=geometry))
        for name, rs in results.items():
            failed = Counter(f for r in rs if r.solution.success and not r.verified
                             for f in r.verdict.failed)
            cpu = float(np.sum([r.solution.solve_time + r.attempts_time for r in rs]))
            t = total[name]
            t.update(verified=sum(r.verified for r in rs), solved=sum(r.solution.success for r in rs),
                     trials=len(rs))
            t["cpu"] += cpu
            print(f"| {obj} | {name} | {sum(r.verified for r in rs)}/{len(rs)} | "
                  f"{sum(r.solution.success for r in rs)} | {dict(failed)} | {cpu:.1f} s |",
                  flush=True)
    ref = next(iter(total.values()))["cpu"]
    for name, t in total.items():
        print(f"| all | {name} | {t['verified']}/{t['trials']} | {t['solved']} | | "
              f"{t['cpu']:.0f} s ({t['cpu'] / max(ref, 1e-9):.2f}×) |")


if __name__ == "__main__":
    main()
