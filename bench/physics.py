"""Do stored grasps hold in physics? Before and after rolling pads, real-geometry checks and
margins, side by side in one run.

*before*: the model up to 2026-12-14 — a fixed contact point per finger with a 60° tilt
bound (the Barrett's old point 6.8 mm outside its fingertip, its old distal spheres; the
Allegro's default point on its capsule), no margins, and no check of the real hand geometry.
*after*: rolling contact on pads fitted to the fingertip meshes, friction margin 0.1, ε ≥
0.002, the default least normal force (30 % of f_max since 2026-12-21, 5 % before) and
link clearance (1 mm, since 2026-12-21), and the verifier's real-geometry checks;
*after + all loads*: the program also balances the weight along ±x, ±y, ±z
(``margins.all_loads``), and the verifier checks those forces.

Every verified grasp then goes through the MuJoCo hold test (builder/physics: the hand from
its URDF/MJCF, the object a free convex-decomposed body at the trial's weight and μ, eq. 17
force control, gravity along the designed direction and ±x, ±y, ±z), and its initial
penetration of the real hand geometry is measured by MuJoCo. Printed per (model, hand,
object): trials, verified, median solve time, hold rates, initial penetration.

    python bench/physics.py [--starts 42] [--allegro-starts 8] [--no-allegro]
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from graspdb.builder.margins import Margins  # noqa: E402
from graspdb.builder.physics.hold import GraspState, gripped, hold_test  # noqa: E402
from graspdb.builder.physics.object_mesh import object_geometry  # noqa: E402
from graspdb.builder.physics.scene import build_scene  # noqa: E402
from graspdb.builder.physics.sources import hand_source  # noqa: E402
from graspdb.builder.program import ProgramOptions, TrialParams  # noqa: E402
from graspdb.builder.starts import paper_starts  # noqa: E402
from graspdb.builder.synth import sweep_cells  # noqa: E402
from graspdb.hands import load_hand  # noqa: E402
from graspdb.hands.model import CollisionSphere, Contact  # noqa: E402
from graspdb.hands.real_geometry import hand_geometry, shared_data_root  # noqa: E402
from graspdb.hands.registry import load_hand_files  # noqa: E402
from graspdb.hands.transforms import rot_z  # noqa: E402
from graspdb.objects.models import gp_from_file  # noqa: E402
from graspdb.objects.mesh_truth import MeshTruth  # noqa: E402
from graspdb.objects.registry import load_object  # noqa: E402

BEFORE = Margins(friction=0.0, epsilon_min=0.0, min_normal_force_ratio=0.0, link_clearance=0.0,
                 all_loads=False)
AFTER = Margins(all_loads=False)
ALL_LOADS = Margins(all_loads=True)
YCB = ("005_tomato_soup_can", "006_mustard_bottle")


def legacy_barrett():
    """The built-in Barrett as it was: pad point (0.0095, 0.045, 0) of the tip frame, pad
    normal +x of it, two distal spheres of 10.5 mm at x = −0.002."""
    hand = load_hand("barrett")
    turn = rot_z(0.698132)[:3, :3]
    contacts = tuple(Contact(c.finger, c.link, turn @ [0.0095, 0.045, 0.0], turn @ [1, 0, 0])
                     for c in hand.contacts)
    spheres = tuple(s for s in hand.spheres if not s.link.endswith("3_link"))
    spheres += tuple(CollisionSphere(f"bh_finger_{k}3_link", turn @ np.array([-0.002, y, 0.0]),
                                     0.0105) for k in (1, 2, 3) for y in (0.012, 0.030))
    return dataclasses.replace(hand, name="barrett", contacts=contacts, spheres=spheres)


def legacy_sidecar(path: Path, out: Path) -> Path:
    doc = yaml.safe_load(path.read_text())
    for f in doc["fingers"]:
        f["pad"] = {"kind": "point"}
    out.write_text(yaml.safe_dump(doc))
    return out


def run(label, hand, hand_spec, surface, truth, obj_spec, margins, geometry, starts, trial):
    opts = ProgramOptions(compile=surface.kind == "superquadric", margins=margins)
    t0 = time.perf_counter()
    grasps = [g for s in starts for g in sweep_cells(hand, surface, [trial], s, True, True,
                                                     opts, truth=truth, geometry=geometry)]
    wall = time.perf_counter() - t0
    ok = [g for g in grasps if g.verified]
    scene = build_scene(hand, hand_source(hand.name, hand_spec), object_geometry(obj_spec, surface))
    held = []
    for g in ok:
        # as `graspdb validate` does: the planned grip for every load, when there is one
        forces = gripped(g.solution.forces, g.contact_normals, g.verdict.all_loads_squeeze)
        st = GraspState(g.solution.position, g.solution.quaternion, g.joint_positions,
                        g.contact_normals, forces, trial.mu, trial.weight,
                        np.asarray(trial.gravity), g.contact_points)
        held.append(hold_test(scene, st))
    des = np.mean([h.held_designed for h in held]) if held else float("nan")
    six = np.mean([h.held[1:].all() for h in held]) if held else float("nan")
    pen = np.array([h.initial_penetration for h in held]) if held else np.zeros(0)
    solve = np.median([g.solution.solve_time for g in grasps])
    print(f"| {label} | {len(grasps)} | {len(ok)} | {solve * 1e3:.0f} | {wall:.0f} | "
          f"{100 * des:.0f} % | {100 * six:.0f} % | "
          f"{np.median(pen) * 1e3 if len(pen) else float('nan'):.1f} | "
          f"{100 * np.mean(pen > 0.002) if len(pen) else float('nan'):.0f} % |", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--starts", type=int, default=42, help="Barrett starts (paper order)")
    ap.add_argument("--allegro-starts", type=int, default=8)
    ap.add_argument("--no-allegro", action="store_true")
    ap.add_argument("--mu", type=float, default=0.5)
    ap.add_argument("--ratio", type=float, default=0.22)
    a = ap.parse_args()
    print("| model, hand, object | trials | verified | median solve ms | wall s | "
          "hold designed | hold all 6 | initial penetration median mm | > 2 mm |")
    print("|---|---|---|---|---|---|---|---|---|")
    cyl = load_object("cylinder")
    new = load_hand("barrett")
    trial = TrialParams(a.mu, new.weight_for_ratio(a.ratio))
    starts = paper_starts(cyl.bounding_radius, palm_normal=new.palm_normal, n=a.starts)
    spec = {"hand": {"name": "barrett", "builtin": "barrett"}}
    sq = {"object": {"kind": "builtin", "builtin": "cylinder"}}
    run("before, Barrett, cylinder", legacy_barrett(), spec, cyl, None, sq, BEFORE, None,
        starts, trial)
    run("after, Barrett, cylinder", new, spec, cyl, None, sq, AFTER, hand_geometry(new),
        starts, trial)
    run("after + all loads, Barrett, cylinder", new, spec, cyl, None, sq, ALL_LOADS,
        hand_geometry(new), starts, trial)
    if a.no_allegro:
        return
    data = shared_data_root()
    mjcf = data / "hands/wonik_allegro_mjcf/right_hand.xml"
    sidecar = REPO / "hands/sidecars/allegro_right.yaml"
    with tempfile.TemporaryDirectory() as tmp:
        old_sc = legacy_sidecar(sidecar, Path(tmp) / "allegro_point.yaml")
        hands = {"before": load_hand_files(mjcf, old_sc).model,
                 "after": load_hand_files(mjcf, sidecar).model}
        hspec = {"hand": {"name": "allegro", "file": str(mjcf)}}
        for name in YCB:
            path = data / "objects/ycb" / name / "decimated_3k.ply"
            gp, loaded = gp_from_file(path)
            truth = MeshTruth(loaded.mesh, str(path))
            ospec = {"object": {"kind": "file", "file": str(path)}}
            st = paper_starts(gp.bounding_radius, palm_normal=hands["after"].palm_normal,
                              n=a.allegro_starts)
            w = TrialParams(a.mu, hands["after"].weight_for_ratio(a.ratio))
            for label, margins in (("before", BEFORE), ("after", AFTER),
                                   ("after + all loads", ALL_LOADS)):
                h = hands["before" if label == "before" else "after"]
                geo = hand_geometry(h, mjcf) if label != "before" else None
                run(f"{label}, Allegro, {name}", h, hspec, gp, truth, ospec, margins, geo,
                    st, w)


if __name__ == "__main__":
    main()
