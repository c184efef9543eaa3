"""Which hand links carry the object in MuJoCo, for the stored grasps of validated libraries.

    python bench/physics_links.py LIB.h5 [LIB.h5 ...] [--min-force 0.2]

For each grasp of a library that `graspdb validate` (or `validate: true`) has held, the
grasp is closed again as the hold test closes it (builder/physics: the settling weld, eq. 17
to the planned normal forces for 0.3 s), then loaded along its designed direction for
0.1 s. At both moments the contact normal force between the object and each hand body is
summed (``mj_contactForce``). Printed per grasp that let go of the designed load: its
initial penetration and displacement, the planned normal forces, the force on each body
after settling, and the contact links that lost contact under the load; then, over every
grasp, a table of hold rate by whether a link without a contact carried more than
--min-force after settling. A diagnostic of the hold test, not a benchmark of speed.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import defaultdict
from pathlib import Path

import mujoco as mj
import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from graspdb.builder.physics.control import FingerController  # noqa: E402
from graspdb.builder.physics.hold import G, GraspState, HoldSettings  # noqa: E402
from graspdb.builder.physics.object_mesh import object_geometry  # noqa: E402
from graspdb.builder.physics.scene import SceneSettings, build_scene  # noqa: E402
from graspdb.builder.physics.sources import hand_source  # noqa: E402
from graspdb.builder.physics.validate import read_validation  # noqa: E402
from graspdb.builder.verify import Verdict  # noqa: E402
from graspdb.databases import GraspLibrary  # noqa: E402


def body_forces(m, d, obj_body: int) -> dict:
    """Normal force (N) on the object from each other body, by the body's short name."""
    out, f6 = defaultdict(float), np.zeros(6)
    for i in range(d.ncon):
        c = d.contact[i]
        b1, b2 = m.geom_bodyid[c.geom1], m.geom_bodyid[c.geom2]
        if obj_body not in (b1, b2):
            continue
        mj.mj_contactForce(m, d, i, f6)
        name = mj.mj_id2name(m, mj.mjtObj.mjOBJ_BODY, int(b2 if b1 == obj_body else b1))
        out[name.split("/")[-1]] += float(f6[0])
    return dict(out)


def run(m, scene, d, ctrl, seconds: float, st: HoldSettings) -> None:
    per = max(1, int(round(st.control.period / m.opt.timestep)))
    for _ in range(int(round(seconds / m.opt.timestep)) // per):
        mj.mj_step(m, d, nstep=per)
        if ctrl is not None:
            ctrl.update(d)


def library(path: Path, min_force: float) -> list[tuple[bool, bool]]:
    """(held the designed load, a contact-free link carried > min_force) per grasp."""
    with GraspLibrary.open(path) as lib:
        spec, hand, surface = lib.spec(), lib.hand_model(), lib.surface()
        grasps, trials = lib.grasps(), lib.trials()
    arrays, _ = read_validation(path)
    held = arrays["held"][:, 0]
    scene = build_scene(hand, hand_source(hand.name, spec), object_geometry(spec, surface),
                        SceneSettings())
    m, ob, st = scene.model, scene.object_body, HoldSettings()
    tips = hand.contact_links
    rows = []
    print(f"{path}: {len(held)} grasps, {100 * held.mean():.0f} % hold the designed load")
    for i in range(len(held)):
        t = int(grasps.trial[i])
        grip = Verdict.from_dict(json.loads(trials.verdict_json[t])).all_loads_squeeze
        g = GraspState.from_table(grasps, i, trials.gravity[t], grip)
        d = mj.MjData(m)
        scene.reset(d, g.palm_position, g.palm_quaternion_xyzw, g.joint_positions, g.mu,
                    g.weight / G)
        ctrl = FingerController(scene, g.joint_positions, g.contact_normals, g.contact_forces,
                                st.control, g.contact_points)
        ctrl.start(d)
        d.eq_active[scene.pin] = True
        run(m, scene, d, ctrl, st.settle_s, st)
        settled = body_forces(m, d, ob)
        d.eq_active[scene.pin] = False
        d.xfrc_applied[ob, :3] = g.weight * np.asarray(g.gravity) / np.linalg.norm(g.gravity)
        run(m, scene, d, None, 0.1, st)  # servos hold their settled targets, as in the test
        loaded = body_forces(m, d, ob)
        extra = {k: v for k, v in settled.items() if k not in tips and v > min_force}
        rows.append((bool(held[i]), bool(extra)))
        if not held[i]:
            lost = sorted(k for k in tips if loaded.get(k, 0.0) < min_force)
            print(f"  grasp {i}: initial penetration "
                  f"{arrays['initial_penetration_m'][i] * 1e3:.1f} mm, moved "
                  f"{arrays['displacement_m'][i, 0] * 1e3:.0f} mm; planned normal forces "
                  f"{np.round(ctrl.f_d, 1).tolist()} N; settled "
                  f"{ {k: round(v, 1) for k, v in sorted(settled.items())} } N; "
                  f"lost under the load: {lost or 'none'}")
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("libraries", nargs="+", type=Path)
    ap.add_argument("--min-force", type=float, default=0.2, help="N that counts as carrying")
    args = ap.parse_args()
    rows = [r for p in args.libraries for r in library(p, args.min_force)]
    print(f"\n{'contact-free link carrying':28s} grasps  hold designed")
    for flag, label in ((True, "yes"), (False, "no")):
        sel = [h for h, e in rows if e == flag]
        rate = f"{100 * np.mean(sel):.0f} %" if sel else "-"
        print(f"{label:28s} {len(sel):6d}  {rate}")


if __name__ == "__main__":
    main()
