"""``graspdb hand check|show|geometry``: validate an imported hand, draw it, list its links'
geometry (to place a pad by hand)."""

from __future__ import annotations

import numpy as np


def add_hand_parser(sub) -> None:
    p = sub.add_parser("hand", help="hands from URDF/MJCF + sidecar: check and draw them")
    hs = p.add_subparsers(dest="hand_command", required=True)
    for name, func, text in (("check", _cmd_check, "validate a description and its sidecar, "
                                                   "listing every problem"),
                             ("show", _cmd_show, "draw links, contacts and collision points")):
        c = hs.add_parser(name, help=text)
        c.add_argument("file", help="the hand's URDF (.urdf) or MJCF (.xml) file")
        c.add_argument("--sidecar", required=True, help="its grasp sidecar (YAML)")
        if name == "show":
            c.add_argument("--q", nargs="+", type=float,
                           help="independent joint coordinates, rad (default: mid-range)")
            c.add_argument("--out", required=True, help="PNG to write")
        c.set_defaults(func=func)
    g = hs.add_parser("geometry", help="list each link's geometry in its own frame (no "
                                       "sidecar needed): kind, collision or visual, bounds")
    g.add_argument("file", help="the hand's URDF (.urdf) or MJCF (.xml) file")
    g.add_argument("--link", action="append", help="only this link (repeatable)")
    g.set_defaults(func=_cmd_geometry)


def _cmd_check(args) -> int:
    from graspdb.hands.assemble import check_hand, load_description
    from graspdb.hands.sidecar import load_sidecar

    sc = load_sidecar(args.sidecar)
    desc = load_description(args.file)
    problems, hand = check_hand(desc, sc)
    print(f"{desc.source} ({desc.format.upper()}): {len(desc.links)} links, "
          f"{sum(j.revolute for j in desc.joints)} moving joints, root {desc.root!r}")
    if problems:
        print(f"{len(problems)} problem(s) in {args.sidecar}:")
        for p in problems:
            print(f"  - {p}")
        return 1
    m = hand.model
    lo, hi = m.q_bounds
    print(f"hand {m.name!r}: palm {m.palm_link!r}, palm normal "
          f"{np.round(m.palm_normal, 3).tolist()}, {len(m.contacts)} contact fingers, "
          f"{len(m.spheres)} collision points, max contact force {m.max_contact_force} N")
    print("independent joints (q):")
    for n, a, b in zip(m.dof_names, lo, hi):
        print(f"  {n:28s} [{a:+.3f}, {b:+.3f}] rad, τmax {m.joint(n).effort:g} N·m")
    coupled = [j for j in m.revolute_joints if j.mimic is not None or j.held_at is not None]
    for j in coupled:
        how = (f"held at {j.held_at:.4f} rad" if j.held_at is not None else
               f"= {j.mimic.multiplier:g}·{j.mimic.joint} {j.mimic.offset:+g}")
        print(f"  {j.name:28s} {how}")
    for c in m.contacts:
        print(f"contact {c.finger:10s} on {c.link}: point {np.round(c.point * 1e3, 2).tolist()} "
              f"mm, pad normal {np.round(c.normal, 3).tolist()}")
    for n in hand.notes:
        print(f"note: {n}")
    print("OK")
    return 0


def _cmd_show(args) -> int:
    from graspdb.hands.draw import draw_hand
    from graspdb.hands.registry import load_hand_files

    hand = load_hand_files(args.file, args.sidecar)
    m = hand.model
    q = None
    if args.q is not None:
        from graspdb.errors import InvalidValueError

        if len(args.q) != len(m.dof_names):
            raise InvalidValueError("--q", args.q, f"{len(m.dof_names)} numbers, for "
                                    f"{', '.join(m.dof_names)}")
        q = np.asarray(args.q)
    info = draw_hand(m, hand.link_meshes, args.out, q)
    print(f"{args.out}: {info['links']} links, {info['contacts']} contacts, "
          f"{info['spheres']} collision points")
    return 0


def _cmd_geometry(args) -> int:
    from graspdb.errors import UnknownNameError
    from graspdb.hands.assemble import load_description

    desc = load_description(args.file)
    links = sorted(desc.links)
    for name in args.link or ():
        if name not in desc.links:
            raise UnknownNameError("link", name, links)
    print(f"{desc.source} ({desc.format.upper()}): geometry per link, in the link's own frame "
          f"(mm)")
    for link in args.link or links:
        parts = desc.link_geometry(link)
        if not parts:
            print(f"{link}: no geometry")
            continue
        print(f"{link}:")
        for g in parts:
            lo, hi = g.mesh.bounds * 1e3
            shape = ""
            if g.sphere is not None:
                shape = (f", sphere centre {np.round(np.asarray(g.sphere[0]) * 1e3, 2).tolist()}"
                         f" r {g.sphere[1] * 1e3:.2f}")
            elif g.capsule is not None:
                a, b, r = g.capsule
                shape = (f", capsule {np.round(np.asarray(a) * 1e3, 2).tolist()} → "
                         f"{np.round(np.asarray(b) * 1e3, 2).tolist()} r {r * 1e3:.2f}")
            print(f"  {g.kind:9s} {'collision' if g.collision else 'visual':9s} "
                  f"x [{lo[0]:+.1f}, {hi[0]:+.1f}] y [{lo[1]:+.1f}, {hi[1]:+.1f}] "
                  f"z [{lo[2]:+.1f}, {hi[2]:+.1f}], centroid "
                  f"{np.round(g.mesh.centroid * 1e3, 1).tolist()}, "
                  f"{len(g.mesh.vertices)} vertices{shape}")
    return 0
