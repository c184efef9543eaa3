"""URDF → HandDescription, parsed by yourdfpy; meshes loaded by trimesh.

Revolute joints keep their axis, limits, effort and ``<mimic>``; continuous joints become
revolute over ±π (noted); fixed joints stay fixed. Prismatic, planar and floating joints
cannot be represented by the hand model and are refused by name. Mesh paths are resolved
relative to the URDF file, with ``package://<pkg>/`` stripped or found in a folder above.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

from graspdb.errors import HandModelError
from graspdb.hands.description import HandDescription, LinkGeometry
from graspdb.hands.model import Joint, Mimic


class HandFileError(HandModelError):
    """A hand description file that cannot be read or represented."""


def _resolve_mesh(filename: str, urdf_dir: Path) -> Path:
    name = filename
    if name.startswith("package://"):
        rest = name[len("package://"):]
        pkg, _, rel = rest.partition("/")
        for base in [urdf_dir, *urdf_dir.parents]:
            for cand in (base / rel, base / pkg / rel):
                if cand.is_file():
                    return cand
        raise HandFileError(f"mesh {filename!r}: package {pkg!r} not found next to or above "
                            f"{urdf_dir}; put the meshes there or use a relative path")
    if name.startswith("file://"):
        name = name[len("file://"):]
    path = Path(name)
    path = path if path.is_absolute() else urdf_dir / path
    if not path.is_file():
        raise HandFileError(f"mesh {filename!r} not found (looked for {path})")
    return path


def _geometry(link: str, item, urdf_dir: Path, collision: bool,
              meshes: dict) -> LinkGeometry | None:
    g, T = item.geometry, np.asarray(item.origin if item.origin is not None else np.eye(4))
    if g.sphere is not None:
        r = float(g.sphere.radius)
        mesh = trimesh.creation.icosphere(subdivisions=2, radius=r)
        mesh.apply_transform(T)
        return LinkGeometry(link, "sphere", mesh, collision, sphere=(tuple(T[:3, 3]), r))
    if g.box is not None:
        mesh = trimesh.creation.box(extents=np.asarray(g.box.size, float), transform=T)
        return LinkGeometry(link, "box", mesh, collision)
    if g.cylinder is not None:
        mesh = trimesh.creation.cylinder(radius=float(g.cylinder.radius),
                                         height=float(g.cylinder.length), transform=T)
        return LinkGeometry(link, "cylinder", mesh, collision)
    if g.mesh is not None:
        path = _resolve_mesh(g.mesh.filename, urdf_dir)
        if path not in meshes:  # visual and collision often name the same file: read it once
            try:
                meshes[path] = trimesh.load(path, force="mesh")
            except Exception as exc:  # trimesh raises many types for a broken file
                raise HandFileError(f"mesh {path} of link {link!r} cannot be read "
                                    f"({exc})") from exc
        mesh = meshes[path].copy()  # scaled and placed per use below
        scale = g.mesh.scale
        if scale is not None:
            mesh.apply_scale(np.broadcast_to(np.asarray(scale, float), 3)
                             if np.ndim(scale) else float(scale))
        mesh.apply_transform(T)
        return LinkGeometry(link, "mesh", mesh, collision)
    return None


def load_urdf(path) -> HandDescription:
    """Read a URDF file into a HandDescription (tree, limits, mimics, meshed geometry)."""
    import yourdfpy

    path = Path(path)
    if not path.is_file():
        raise HandFileError(f"{path}: no such URDF file")
    import xml.etree.ElementTree as ET

    try:  # yourdfpy's parser recovers from broken XML; a truncated file must not load
        ET.parse(path)
        urdf = yourdfpy.URDF.load(str(path), build_scene_graph=False, load_meshes=False)
    except Exception as exc:  # yourdfpy/lxml raise many types for a malformed file
        raise HandFileError(f"{path}: not a readable URDF ({exc})") from exc
    notes, joints = [], []
    for j in urdf.joint_map.values():
        if j.type in ("prismatic", "planar", "floating"):
            raise HandFileError(f"{path}: joint {j.name!r} is {j.type}; the hand model supports "
                                f"revolute, continuous and fixed joints (hold it fixed by "
                                f"editing the file)")
        origin = np.asarray(j.origin if j.origin is not None else np.eye(4), float)
        if j.type == "fixed":
            joints.append(Joint(j.name, j.parent, j.child, origin))
            continue
        lim = j.limit
        if j.type == "continuous":
            lo, hi = -np.pi, np.pi
            notes.append(f"continuous joint {j.name!r} limited to ±π")
        elif lim is None or lim.lower is None or lim.upper is None:
            raise HandFileError(f"{path}: revolute joint {j.name!r} has no <limit lower upper>")
        else:
            lo, hi = float(lim.lower), float(lim.upper)
        effort = float(lim.effort) if lim is not None and lim.effort else np.inf
        mimic = None
        if j.mimic is not None:
            mimic = Mimic(j.mimic.joint, float(j.mimic.multiplier if j.mimic.multiplier
                                               is not None else 1.0),
                          float(j.mimic.offset or 0.0))
        axis = np.asarray(j.axis if j.axis is not None else (1.0, 0.0, 0.0), float)
        joints.append(Joint(j.name, j.parent, j.child, origin, axis, lo, hi, effort, mimic))
    geometry, meshes = [], {}
    for link in urdf.link_map.values():
        for items, collision in ((link.collisions, True), (link.visuals, False)):
            for item in items:
                geom = _geometry(link.name, item, path.parent, collision, meshes)
                if geom is not None:
                    geometry.append(geom)
    children = {j.child for j in joints}
    roots = [n for n in urdf.link_map if n not in children]
    if len(roots) != 1:
        raise HandFileError(f"{path}: expected one root link, found {sorted(roots)}")
    return HandDescription(urdf.robot.name or path.stem, str(path), "urdf", roots[0],
                           tuple(joints), tuple(geometry), tuple(notes))
