"""How deep the real hand is inside the object, for the stored grasps of libraries, measured
apart from the verifier: exact mesh distances, both ways.

    python bench/penetration.py LIB.h5 [LIB.h5 ...] [--worst 5]

For each grasp every link mesh of the hand's description file (the URDF/MJCF the library's
hand came from; the built-in Barrett's shared URDF) is put at the grasp's link frame, and
the object's true surface (the mesh the library was built from; a superquadric's own
meshing) is compared with it two ways: how deep the link's vertices and a 0.5 mm sample of
its surface lie inside the object (trimesh's signed distance to the object mesh), and how
deep the object mesh's vertices lie inside the link (its signed distance to the link mesh,
which must be watertight: links that are not are named and skipped in that direction). A
grasp's penetration is the larger. Printed per library: median, p90, max and the share over
1 and 2 mm, then the worst grasps with the link, the direction and the verifier's own
``real_penetration``. A check of the verifier, not a benchmark of speed.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import trimesh

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from graspdb.builder.physics.object_mesh import library_object_mesh  # noqa: E402
from graspdb.builder.physics.sources import hand_source  # noqa: E402
from graspdb.builder.verify import Verdict  # noqa: E402
from graspdb.databases import GraspLibrary  # noqa: E402
from graspdb.hands.assemble import load_description  # noqa: E402
from graspdb.hands.kinematics import hand_points_in_object  # noqa: E402

SPACING = 5e-4  # m between the samples of a link's surface
NEAR = 3e-3  # m: only points this close to the other body's bounding box are measured


def _inside(body: trimesh.Trimesh, P: np.ndarray) -> float:
    """Deepest (m, ≥ 0) of points P inside ``body`` (trimesh: signed distance > 0 inside),
    only those near its bounding box asked."""
    near = np.all((P > body.bounds[0] - NEAR) & (P < body.bounds[1] + NEAR), axis=1)
    if not near.any():
        return 0.0
    return float(max(0.0, trimesh.proximity.signed_distance(body, P[near]).max()))


def grasp_penetration(links: dict, samples: dict, obj: trimesh.Trimesh, frames: dict):
    """(depth m, link, direction) of the deepest overlap of one grasp's links with the
    object; ``links`` link → mesh (link frame), ``samples`` link → (n, 3) link frame."""
    worst = (0.0, "", "")
    V = np.asarray(obj.vertices)
    for k, mesh in links.items():
        if k not in frames:
            continue
        R, t = (np.asarray(a, float) for a in frames[k])
        t = t.ravel()
        link_in_obj = _inside(obj, samples[k] @ R.T + t)
        obj_in_link = 0.0
        if mesh.is_watertight:
            obj_in_link = _inside(mesh, (V - t) @ R)  # the object's vertices in the link frame
        depth = max(link_in_obj, obj_in_link)
        if depth > worst[0]:
            worst = (depth, k, "link in object" if link_in_obj >= obj_in_link
                     else "object in link")
    return worst


def library_penetration(path: Path, worst: int) -> None:
    with GraspLibrary.open(path) as lib:
        spec, hand, surface, g, trials = (lib.spec(), lib.hand_model(), lib.surface(),
                                          lib.grasps(), lib.trials())
    source = hand_source(hand.name, spec)
    desc = load_description(source.file)
    links = {k: desc.link_mesh(k) for k in hand.links}
    links = {k: m for k, m in links.items() if m is not None and len(m.faces)}
    open_links = sorted(k for k, m in links.items() if not m.is_watertight)
    samples = {}
    for k, m in links.items():
        pts, _ = trimesh.sample.sample_surface(m, int(max(200, m.area / SPACING ** 2)), seed=2)
        samples[k] = np.vstack([pts, m.vertices])
    obj, obj_source = library_object_mesh(spec, surface)
    rows = []
    for i in range(len(g.palm_position)):
        hp = hand_points_in_object(hand, g.palm_position[i], g.palm_quaternion_xyzw[i],
                                   hand.q_of(g.joint_positions[i]))
        v = Verdict.from_dict(json.loads(trials.verdict_json[int(g.trial[i])]))
        rows.append((*grasp_penetration(links, samples, obj, hp.link_frames), i,
                     v.real_penetration))
    d = np.array([r[0] for r in rows]) if rows else np.zeros(0)
    print(f"{path}: {hand.name} on {obj_source}, {len(d)} grasps")
    if open_links:
        print(f"  not watertight, object-in-link skipped: {', '.join(open_links)}")
    if not len(d):
        return
    print(f"  penetration median {1e3 * np.median(d):.2f} mm, p90 "
          f"{1e3 * np.percentile(d, 90):.2f}, max {1e3 * d.max():.2f}; over 1 mm "
          f"{100 * np.mean(d > 1e-3):.0f} %, over 2 mm {100 * np.mean(d > 2e-3):.0f} %")
    for depth, link, way, i, verifier in sorted(rows, reverse=True)[:worst]:
        print(f"    grasp {i}: {1e3 * depth:.2f} mm, {link}, {way}; the verifier's "
              f"real_penetration {1e3 * verifier:.2f} mm")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("libraries", nargs="+", type=Path)
    ap.add_argument("--worst", type=int, default=5, help="grasps listed per library")
    a = ap.parse_args()
    for path in a.libraries:
        library_penetration(path, a.worst)


if __name__ == "__main__":
    main()
