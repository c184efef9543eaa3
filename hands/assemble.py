"""A description file plus its sidecar → the HandModel of the synthesis core.

No per-hand code: every step is driven by the two files. The palm link becomes the model's
root; links rigidly fixed to it (a chain of fixed joints up to the first moving joint or the
file's root) are merged into it, and everything outside the palm's subtree (an arm, a world
link) is dropped. ``check_hand`` collects every problem before any is raised, so a user
fixing a sidecar sees all of them at once.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh

from graspdb.errors import GraspdbError
from graspdb.hands.collision_points import (behind_pad, bounding_link_spheres, link_spheres,
                                            off_pad, outer_points)
from graspdb.hands.description import HandDescription
from graspdb.hands.model import CollisionSphere, Contact, HandModel, Joint, Mimic
from graspdb.hands.pad_defaults import chain_to, closing_directions, default_pad
from graspdb.hands.pad_fit import MIN_ROUND_SEMI_AXIS, fit_pad
from graspdb.hands.pads import point_pad
from graspdb.hands.sidecar import PadSpec, Sidecar, SidecarError, load_sidecar

MAX_PAD_DISTANCE = 0.010  # m: a contact point farther than this from its link's geometry
NOTE_PAD_DISTANCE = 0.002  # m: farther than this is worth a note (a pad not in the mesh?)
MAX_RADIUS = 0.1  # m: no collision point of a hand is this fat
MAX_EFFORT = 100.0  # N·m: a larger file "effort" is a placeholder, not a finger's limit
PAD_CLEAR_DEG = 15.0  # deg: a fingertip's outer points face this much beyond its pad's angles


@dataclass(frozen=True, eq=False)
class ImportedHand:
    """The model, with what it came from and what was defaulted (``notes``)."""

    model: HandModel
    description: HandDescription
    sidecar: Sidecar
    link_meshes: dict  # model link → trimesh.Trimesh in that link's frame (for drawing)
    notes: tuple[str, ...]


def load_description(path) -> HandDescription:
    from graspdb.hands.mjcf_loader import load_mjcf
    from graspdb.hands.urdf_loader import HandFileError, load_urdf

    suffix = Path(path).suffix.lower()
    if suffix == ".urdf":
        return load_urdf(path)
    if suffix in (".xml", ".mjcf"):
        return load_mjcf(path)
    raise HandFileError(f"{path}: unknown description type {suffix!r}; valid: .urdf, .xml "
                        f"(MJCF), .mjcf")


def _reroot(desc: HandDescription, palm: str):
    """Joints of the palm's subtree with the palm as root, and link → (merged link, T)."""
    by_child = {j.child: j for j in desc.joints}
    chain, T_up = [palm], np.eye(4)  # the fixed chain palm → ... → anchor; T: anchor → palm
    while chain[-1] in by_child and not by_child[chain[-1]].revolute:
        T_up = by_child[chain[-1]].origin @ T_up
        chain.append(by_child[chain[-1]].parent)
    to_palm = {palm: np.eye(4)}  # merged link → transform into the palm frame
    T_anchor_in_palm = np.linalg.inv(T_up)
    T = T_anchor_in_palm
    for k in range(len(chain) - 1, 0, -1):  # anchor down to the palm
        to_palm[chain[k]] = T
        T = T @ by_child[chain[k - 1]].origin
    joints = []
    frontier = list(to_palm)
    while frontier:
        link = frontier.pop()
        for j in desc.joints:
            if j.parent != link or j.child in to_palm:
                continue
            if link in to_palm and link != palm:
                j = dataclasses.replace(j, parent=palm, origin=to_palm[link] @ j.origin)
            joints.append(j)
            frontier.append(j.child)
    order = {j.name: i for i, j in enumerate(desc.joints)}
    joints.sort(key=lambda j: order[j.name])
    return joints, to_palm


def _coupling_loops(joints: list[Joint]) -> list[str]:
    follows = {j.name: j.mimic.joint for j in joints if j.mimic is not None}
    loops = []
    for start in follows:
        seen, cur = [start], follows[start]
        while cur in follows and cur not in seen:
            seen.append(cur)
            cur = follows[cur]
        if cur == start:
            loops.append(" -> ".join(seen + [start]))
    return sorted({min(loop.split(" -> ")[:-1]) + ": " + loop for loop in loops})


def check_hand(desc: HandDescription, sc: Sidecar) -> tuple[list[str], ImportedHand | None]:
    """Every problem of (description, sidecar), and the hand when there are none."""
    problems, notes = [], list(desc.notes)
    links = set(desc.links)
    if sc.palm_link not in links:
        return [f"palm_link {sc.palm_link!r} is not a link of {desc.source}; links: "
                f"{', '.join(sorted(links))}"], None
    joints, to_palm = _reroot(desc, sc.palm_link)
    sub = {sc.palm_link} | {j.child for j in joints}
    problems += _name_problems(sc, joints, sub)
    fixed = [_joint(j, sc, problems) if j.revolute else j for j in joints]
    problems += [f"coupling loop {loop}" for loop in _coupling_loops(fixed)]
    link_meshes = _link_meshes(desc, sc.palm_link, to_palm, sub)
    by_child = {j.child: j for j in fixed}
    contacts = []
    for f in sc.fingers:
        if f.link not in sub:
            problems.append(f"finger {f.name!r}: link {f.link!r} is not under the palm "
                            f"{sc.palm_link!r}; links: {', '.join(sorted(sub))}")
            continue
        contact = _contact(f, desc, chain_to(by_child, f.link, sc.palm_link), problems, notes)
        if contact is not None:
            contacts.append(contact)
    spheres = _spheres(desc, sc, sub, to_palm, {c.link: c for c in contacts})
    spheres += _extra_spheres(sc, sub, problems)
    if problems:
        return problems, None
    try:
        model = _model(desc, sc, fixed, contacts, spheres, notes)
    except GraspdbError as exc:
        return [str(exc)], None
    return [], ImportedHand(model, desc, sc, link_meshes, tuple(notes))


def _name_problems(sc: Sidecar, joints, sub: set) -> list[str]:
    """Sidecar entries that name joints or links the hand (under its palm) does not have."""
    problems = []
    revolute = sorted(j.name for j in joints if j.revolute)
    for what, table in (("held", sc.held), ("couplings", sc.couplings),
                        ("joint_limits", sc.joint_limits),
                        ("torque_limits.joints", sc.torque_joints)):
        for name in table:
            if name not in revolute:
                problems.append(f"{what}: {name!r} is not a moving joint under the palm; "
                                f"valid: {', '.join(revolute)}")
    for follower, c in sc.couplings.items():
        if c.follows not in revolute:
            problems.append(f"couplings.{follower}.follows: {c.follows!r} is not a moving "
                            f"joint under the palm; valid: {', '.join(revolute)}")
    for name in sc.exclude_links:
        if name not in sub:
            problems.append(f"collision.exclude_links: {name!r} is not a link under the palm")
    return problems


def _joint(j, sc: Sidecar, problems: list[str]):
    """A revolute joint with the sidecar's limits, torque limit, coupling and held angle."""
    lo, hi = sc.joint_limits.get(j.name, (j.lower, j.upper))
    effort = sc.torque_joints.get(j.name, sc.torque_all if sc.torque_all is not None
                                  else j.effort)
    if not np.isfinite(effort):
        effort = sc.torque_default if sc.torque_default is not None else effort
    if not np.isfinite(effort) and j.name not in sc.held:
        problems.append(f"joint {j.name!r}: the file gives no torque limit; set "
                        f"torque_limits.default or torque_limits.joints.{j.name} (N·m)")
        effort = 1.0
    elif effort > MAX_EFFORT and j.name not in sc.held:
        problems.append(f"joint {j.name!r}: effort {effort:g} N·m is a placeholder, "
                        f"not a finger's torque limit (> {MAX_EFFORT:g}); set "
                        f"torque_limits.all or torque_limits.joints.{j.name}")
    mimic = j.mimic
    if j.name in sc.couplings:
        c = sc.couplings[j.name]
        mimic = Mimic(c.follows, c.multiplier, c.offset)
    held = sc.held.get(j.name, j.held_at)
    if held is not None and not lo - 1e-9 <= held <= hi + 1e-9:
        problems.append(f"held.{j.name}: {held} rad is outside its limits [{lo}, {hi}]")
    return dataclasses.replace(j, lower=lo, upper=hi, effort=max(effort, 1e-9), mimic=mimic,
                               held_at=held)


def _link_meshes(desc: HandDescription, palm_link: str, to_palm: dict, sub: set) -> dict:
    """Each model link's geometry in its own frame (links merged into the palm carried
    there)."""
    merged = {}
    for g in desc.geometry:
        if g.link in to_palm:
            merged.setdefault(palm_link, []).append(g.mesh.copy().apply_transform(
                to_palm[g.link]))
        elif g.link in sub:
            merged.setdefault(g.link, []).append(g.mesh)
    return {k: trimesh.util.concatenate(v) for k, v in merged.items()}


def _contact(f, desc: HandDescription, chain, problems: list[str],
             notes: list[str]) -> Contact | None:
    """Finger ``f``'s contact: a fitted pad, or a point and normal (given, or from the
    tip's geometry), checked against that geometry."""
    mesh = _tip_geometry(desc, chain)
    point, normal = f.point, f.normal
    spec = f.pad or (PadSpec("point") if point is not None else PadSpec())
    if spec.kind == "fit":
        return _fitted_contact(f, spec, chain, mesh, problems, notes)
    if point is None or normal is None:
        guess = default_pad(chain, mesh)
        if guess is None:
            problems.append(f"finger {f.name!r}: link {f.link!r} has no geometry (nor has "
                            f"its parent) to place the contact; give point and normal")
            return None
        if point is None:
            point = guess[0]
            notes.append(f"finger {f.name}: contact point from geometry "
                         f"{np.round(np.asarray(point) * 1e3, 1).tolist()} mm")
        if normal is None:
            normal = guess[1]
            notes.append(f"finger {f.name}: pad normal from the closing direction "
                         f"{np.round(normal, 3).tolist()}")
    if mesh is not None:
        dist = float(abs(trimesh.proximity.signed_distance(mesh, [point])[0]))
        if dist > MAX_PAD_DISTANCE:
            problems.append(f"finger {f.name!r}: contact point {list(point)} is "
                            f"{dist * 1e3:.1f} mm from the geometry of {f.link!r} (more "
                            f"than {MAX_PAD_DISTANCE * 1e3:.0f} mm): wrong link or units?")
        elif dist > NOTE_PAD_DISTANCE:
            notes.append(f"finger {f.name}: contact point {dist * 1e3:.1f} mm off the "
                         f"geometry of {f.link} (a pad or skin the mesh lacks?)")
    return Contact(f.name, f.link, point, normal)


def _extra_spheres(sc: Sidecar, sub: set, problems: list[str]) -> list[CollisionSphere]:
    out = []
    for s in sc.extra_spheres:
        if s.link not in sub:
            problems.append(f"collision.extra_spheres: link {s.link!r} is not under the palm")
        elif s.radius >= MAX_RADIUS:
            problems.append(f"collision.extra_spheres on {s.link!r}: radius {s.radius} m is "
                            f"absurd for a hand (valid: 0 < r < {MAX_RADIUS} m)")
        else:
            out.append(CollisionSphere(s.link, s.center, s.radius))
    return out


def _model(desc: HandDescription, sc: Sidecar, joints, contacts, spheres,
           notes: list[str]) -> HandModel:
    """The HandModel, with its default palm normal (noted) when the sidecar gives none."""
    palm_normal = sc.palm_normal
    model = HandModel(
        name=sc.name, palm_link=sc.palm_link, joints=tuple(joints), contacts=tuple(contacts),
        spheres=tuple(spheres), max_contact_force=sc.max_contact_force,
        description=f"{desc.format.upper()} {desc.source} + sidecar {sc.source}",
        palm_normal=palm_normal or (0.0, 0.0, 1.0))
    if palm_normal is None:
        model = dataclasses.replace(model, palm_normal=_default_palm_normal(model))
        notes.append(f"palm normal (the side the hand grasps on) from the palm origin "
                     f"towards the mean fingertip contact at mid-range: "
                     f"{np.round(model.palm_normal, 3).tolist()}; where the palm face "
                     f"looks elsewhere, set palm_normal in the sidecar")
    notes += _narrowed_ranges(model)
    return model


def _fitted_contact(f, spec, chain, mesh, problems, notes) -> Contact | None:
    """The contact of finger ``f`` on a pad fitted to its tip geometry (hands.pad_fit)."""
    found = closing_directions(chain, mesh)
    if found is None:
        problems.append(f"finger {f.name!r}: link {f.link!r} has no geometry (nor has its "
                        f"parent) to fit a pad to; give point and normal with pad: "
                        f"{{kind: point}}")
        return None
    _, normal, along = found
    if f.normal is not None:
        normal = np.asarray(f.normal, float)
    fit = fit_pad(mesh, normal, along, spec.half_angle_deg, spec.edge_radius,
                  spec.side_half_angle_deg)
    if spec.extent is not None:
        fit = dataclasses.replace(fit, pad=dataclasses.replace(fit.pad, extent=spec.extent))
    notes.append(f"finger {f.name}: pad fitted to the geometry of {f.link} (axis "
                 f"{np.round(fit.pad.axis, 3).tolist()}, ρ {fit.pad.radius * 1e3:.1f} mm): "
                 f"{fit.rms_error * 1e3:.2f} mm rms, {fit.max_error * 1e3:.2f} mm max; the "
                 f"link reaches {fit.inside * 1e3:.2f} mm beyond it"
                 + (f" (its ellipsoid kept {MIN_ROUND_SEMI_AXIS * 1e3:.0f} mm thick, so the "
                    f"contact point is well defined on a flat side)" if fit.thickened else ""))
    if fit.max_error > MAX_PAD_DISTANCE:
        problems.append(f"finger {f.name!r}: the pad fitted to {f.link!r} is "
                        f"{fit.max_error * 1e3:.1f} mm off its geometry (more than "
                        f"{MAX_PAD_DISTANCE * 1e3:.0f} mm): narrow pad.half_angle_deg or "
                        f"pad.side_half_angle_deg, or give pad: {{kind: point}}")
    return Contact.on_pad(f.name, f.link, fit.pad)


def _tip_geometry(desc, chain):
    """The tip link's geometry in its frame, or its nearest ancestor's carried into it."""
    T = np.eye(4)
    for j in reversed(chain):
        mesh = desc.link_mesh(j.child)
        if mesh is not None:
            return mesh.copy().apply_transform(np.linalg.inv(T))
        if j.revolute:
            break  # beyond a moving joint the geometry moves relative to the tip
        T = j.origin @ T
    return None


def _spheres(desc, sc, sub, to_palm, tips: dict):
    out = []
    for link in sorted(sub):
        if link in sc.exclude_links:
            continue
        parts = [g for g in desc.geometry if g.link == link and g.collision] or \
                [g for g in desc.geometry if g.link == link]
        tip = tips.get(link)
        if tip is None and link != sc.palm_link and sc.bounding_spheres_per_link:
            # a link without a contact must not touch the object at all: spheres that hold
            # all of it (the palm keeps inscribed ones: bounding a flat face overshoots it
            # by 5-10 mm, where objects rest in power grasps)
            out += [CollisionSphere(link, c, r * sc.radius_scale)
                    for c, r in bounding_link_spheres(parts, sc.bounding_spheres_per_link)]
            continue
        found = link_spheres(parts, sc.max_spheres_per_link, sc.radius_scale)
        if tip is not None:
            found = behind_pad(found, tip.point, tip.normal)
        if sc.outer_points_per_link:  # on a fingertip: off its pad, which must touch
            keep = None if tip is None else off_pad(
                tip.pad if tip.pad is not None else point_pad(tip.point, tip.normal),
                PAD_CLEAR_DEG)
            found = found + outer_points(parts, found, sc.outer_points_per_link, keep=keep)
        out += [CollisionSphere(link, c, r) for c, r in found]
    for link, T in to_palm.items():  # links merged into the palm
        if link == sc.palm_link or link in sc.exclude_links:
            continue
        parts = [g for g in desc.geometry if g.link == link and g.collision]
        for c, r in link_spheres(parts, sc.max_spheres_per_link, sc.radius_scale):
            out.append(CollisionSphere(sc.palm_link, T[:3, :3] @ c + T[:3, 3], r))
    return out


def _narrowed_ranges(model: HandModel) -> list[str]:
    """A note per independent joint whose usable range a coupling narrows: a follower's own
    limits cut the leader's (hands.model.HandModel.q_bounds)."""
    lo, hi = model.q_bounds
    out = []
    for name, a, b in zip(model.dof_names, lo, hi):
        j = model.joint(name)
        if a > j.lower + 1e-9 or b < j.upper - 1e-9:
            by = [f.name for f in model.revolute_joints
                  if f.mimic is not None and f.mimic.joint == name]
            out.append(f"joint {name!r}: its range [{j.lower:+.4g}, {j.upper:+.4g}] rad is "
                       f"narrowed to [{a:+.4g}, {b:+.4g}] rad by the limits of "
                       f"{', '.join(by) or 'the joints coupled to it'}")
    return out


def _default_palm_normal(model: HandModel) -> tuple[float, float, float]:
    from graspdb.hands.kinematics import hand_points

    pts = hand_points(model, model.theta(model.mid_q())).contact_points
    v = np.mean(pts, axis=0)
    return tuple(float(x) for x in v / np.linalg.norm(v))


def import_hand(description, sidecar) -> ImportedHand:
    """Load and assemble; raise SidecarError listing every problem."""
    sc = load_sidecar(sidecar) if not isinstance(sidecar, Sidecar) else sidecar
    desc = load_description(description)
    problems, hand = check_hand(desc, sc)
    if problems:
        raise SidecarError(f"{sc.source} with {desc.source}: {len(problems)} problem(s):\n  - "
                           + "\n  - ".join(problems))
    return hand
