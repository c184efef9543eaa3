"""Load real objects: point clouds (xyz text with extra columns, .ply, .pcd) and meshes
(.ply, .obj, .stl) through trimesh and pypcd4, checked, and expressed in an object frame.

The object frame (unless the caller gives one) has its origin at the centroid and its axes
along the principal axes of the points (largest extent first), right-handed. Every loader
returns points in that frame and the transform from the file's frame. A cloud that covers
only one side of the object (one camera view) is recognised and carries a ``SingleView``
saying how its unseen side is to be completed.
"""

from __future__ import annotations

import re

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from graspdb.errors import GraspdbError, InvalidValueError
from graspdb.objects.cloud_reduce import cube_keys, reduce_cloud
from graspdb.objects.single_view import SingleView, complete_single_view

POINT_SUFFIXES = (".txt", ".xyz", ".xyzrgb", ".ply", ".pcd")
MESH_SUFFIXES = (".ply", ".obj", ".stl")
MIN_POINTS = 50
MAX_EXTENT = 1.0  # m: larger than any object these hands grasp: the file is not in metres


class ObjectFileError(GraspdbError):
    """A point-cloud or mesh file that cannot be made into an object."""


@dataclass(frozen=True, eq=False)
class LoadedObject:
    """Points (N, 3) in the object frame, and where they came from."""

    points: np.ndarray  # (N, 3) m, object frame
    file_to_object: np.ndarray  # (4, 4): p_object = T @ p_file
    source: str
    kind: str  # "cloud" or "mesh"
    mesh: trimesh.Trimesh | None = None  # in the object frame, when the file is a mesh
    repairs: tuple[str, ...] = ()  # what was fixed on load, in words
    single_view: SingleView | None = None  # set for a cloud seen from one side only


def principal_frame(points: np.ndarray) -> np.ndarray:
    """4x4 transform file → object: centroid origin, principal axes, right-handed."""
    c = points.mean(axis=0)
    _, _, vt = np.linalg.svd(points - c, full_matrices=False)
    R = vt.copy()  # rows: principal directions, largest variance first
    if np.linalg.det(R) < 0:
        R[2] *= -1
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, -R @ c
    return T


def _check_points(pts: np.ndarray, source: str, scale: float = 1.0) -> np.ndarray:
    if pts.ndim != 2 or pts.shape[1] < 3:
        raise ObjectFileError(f"{source}: expected rows of at least 3 numbers (x y z ...), "
                              f"got an array of shape {pts.shape}")
    pts = pts[:, :3] * scale
    bad = ~np.all(np.isfinite(pts), axis=1)
    if bad.any():
        rows = np.flatnonzero(bad)[:5] + 1
        raise ObjectFileError(f"{source}: {bad.sum()} rows with NaN or infinite coordinates "
                              f"(first rows: {rows.tolist()}); remove them or fix the export")
    if len(pts) < MIN_POINTS:
        raise ObjectFileError(f"{source}: {len(pts)} points; need at least {MIN_POINTS}")
    extent = float(np.max(np.ptp(pts, axis=0)))
    if extent > MAX_EXTENT:
        raise ObjectFileError(
            f"{source}: the object is {extent:.4g} units across; graspdb works in metres, for "
            f"objects up to {MAX_EXTENT} m: the file is not in metres (give a scale, e.g. "
            f"0.001 for millimetres: --scale / scale=)")
    if extent < 1e-3:
        raise ObjectFileError(f"{source}: the object is {extent:.3g} m across (< 1 mm)")
    return pts


def load_points_text(path: Path) -> np.ndarray:
    """Whitespace- or comma-separated rows: x y z [r g b ...]."""
    if not path.read_text(errors="replace").strip():
        raise ObjectFileError(f"{path}: the file holds no points")
    try:
        data = np.loadtxt(path, ndmin=2, delimiter="," if path.suffix == ".csv" else None)
    except ValueError as exc:
        raise ObjectFileError(f"{path}: not a table of numbers ({exc})") from exc
    if data.size == 0:
        raise ObjectFileError(f"{path}: the file holds no points")
    return data


def load_points_pcd(path: Path) -> tuple[np.ndarray, np.ndarray | None]:
    """A PCD file (any encoding) via pypcd4: (x y z rows, sensor position or None).

    Organised clouds mark missing returns with NaN; those rows are the format's way of
    saying "nothing here" and are dropped by the caller, not reported as corrupt."""
    from pypcd4 import PointCloud

    try:
        pc = PointCloud.from_path(path)
        fields = tuple(pc.fields)
        if not {"x", "y", "z"} <= set(fields):
            raise ObjectFileError(f"{path}: PCD fields {list(fields)} lack x, y and z")
        xyz = np.asarray(pc.numpy(("x", "y", "z")), dtype=float)
        vp = np.asarray(pc.metadata.viewpoint[:3], dtype=float)
    except ObjectFileError:
        raise
    except Exception as exc:  # pypcd4 raises several types for a broken header or body
        raise ObjectFileError(f"{path}: not a readable PCD file ({exc})") from exc
    # PCL writes the identity viewpoint when the sensor pose is unknown: keep it, because
    # PCL's own convention is that points are then in the sensor frame (camera at 0)
    return xyz, vp


def load_object_file(path, frame: np.ndarray | None = None, scale: float = 1.0,
                     mesh_samples: int = 4000, seed: int = 0,
                     viewpoint=None, cloud_points: int = 4000) -> LoadedObject:
    """A cloud or mesh file as points in the object frame.

    A mesh is sampled at ``mesh_samples`` points; a cloud of more than ``cloud_points``
    points is reduced to at most that many voxel means (objects/cloud_reduce.py), after its
    stray clusters are dropped on the full cloud, and ``repairs`` says so.

    ``scale`` multiplies the file's coordinates into metres; ``frame`` (4x4, scaled file
    frame → object frame) replaces the principal-axes frame; ``viewpoint`` (3,) is the
    camera position in the file's frame (file units) for a single-view cloud: a .pcd
    file's own VIEWPOINT is used when none is given, else the direction is estimated.
    """
    if not (np.isfinite(scale) and scale > 0):
        raise InvalidValueError("scale", scale, "a factor > 0 from file units to metres")
    path = Path(path)
    if not path.is_file():
        raise ObjectFileError(f"{path}: no such file")
    suffix = path.suffix.lower()
    if suffix not in POINT_SUFFIXES + MESH_SUFFIXES:
        raise ObjectFileError(f"{path}: unknown file type {suffix!r}; valid: "
                              f"{', '.join(sorted(set(POINT_SUFFIXES + MESH_SUFFIXES)))}")
    repairs: list[str] = []
    mesh = None
    if viewpoint is not None:
        viewpoint = np.asarray(viewpoint, dtype=float)
        if viewpoint.shape != (3,) or not np.all(np.isfinite(viewpoint)):
            raise InvalidValueError("viewpoint", viewpoint, "3 finite numbers (x y z)")
    if suffix in (".txt", ".xyz", ".xyzrgb"):
        pts = _check_points(load_points_text(path), str(path), scale)
        pts, repairs = _cloud(pts, str(path), cloud_points)
        kind = "cloud"
    elif suffix == ".pcd":
        raw, vp = load_points_pcd(path)
        missing = ~np.all(np.isfinite(raw), axis=1)
        if missing.any():
            repairs.append(f"dropped {int(missing.sum())} NaN points (no sensor return)")
        pts = _check_points(raw[~missing], str(path), scale)
        pts, more = _cloud(pts, str(path), cloud_points)
        repairs += more
        kind = "cloud"
        viewpoint = vp if viewpoint is None else viewpoint
    else:
        try:
            geom = trimesh.load(path, force=None)
        except Exception as exc:  # trimesh raises many types for a broken file
            raise ObjectFileError(f"{path}: cannot be read as a mesh or cloud ({exc})") from exc
        if isinstance(geom, trimesh.Scene):
            geom = geom.to_geometry() if hasattr(geom, "to_geometry") else geom.dump(concatenate=True)
        if isinstance(geom, trimesh.PointCloud):
            pts = _check_points(np.asarray(geom.vertices, float), str(path), scale)
            pts, repairs = _cloud(pts, str(path), cloud_points)
            kind = "cloud"
        elif isinstance(geom, trimesh.Trimesh) and len(geom.faces):
            _check_points(np.asarray(geom.vertices, float), str(path), scale)
            geom.apply_scale(scale)
            mesh, repairs = _repaired(geom, str(path))
            pts, _ = trimesh.sample.sample_surface_even(mesh, mesh_samples, seed=seed)
            kind = "mesh"
        else:
            raise ObjectFileError(f"{path}: holds neither triangles nor points")
    T = principal_frame(pts) if frame is None else _check_frame(frame)
    obj_pts = pts @ T[:3, :3].T + T[:3, 3]
    if mesh is not None:
        mesh = mesh.copy()
        mesh.apply_transform(T)
    single = None
    if kind == "cloud":
        vp_obj = None if viewpoint is None else T[:3, :3] @ (viewpoint * scale) + T[:3, 3]
        single = complete_single_view(obj_pts, vp_obj)
        if single is not None:
            repairs.append(single.describe())
    return LoadedObject(obj_pts, T, str(path), kind, mesh, tuple(repairs), single)


def _cloud(pts: np.ndarray, source: str, target: int) -> tuple[np.ndarray, list[str]]:
    """A cloud's stray clusters dropped (on every point: a reduced cloud's spacing would
    merge a stray cluster a few millimetres off), then reduced to ≤ ``target`` points."""
    if not (isinstance(target, int) and target >= MIN_POINTS):
        raise InvalidValueError("cloud_points", target, f"an integer >= {MIN_POINTS}")
    pts, repairs = _largest_cluster(pts, source)
    pts, reduction = reduce_cloud(pts, target)
    if reduction.points_out < reduction.points_in:
        repairs.append(reduction.describe())
    return pts, repairs


def _largest_cluster(pts: np.ndarray, source: str) -> tuple[np.ndarray, list[str]]:
    """Keep the largest cluster of a cloud: real segmented clouds carry stray points that
    would inflate the object.

    Points are binned into cubes of 4 median spacings; occupied cubes that touch (26
    neighbours) are one cluster, so points closer than 4 spacings are always joined and none
    farther than 14 are (a camera's stray returns lie centimetres off). Linear in the cloud:
    the pairwise search within 4 spacings that this replaces took 1.6 s of a 200,000-point
    cloud's 3.5 s load and fit."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    probe = pts if len(pts) <= 20_000 else \
        pts[np.random.default_rng(0).choice(len(pts), 20_000, replace=False)]
    spacing = float(np.median(cKDTree(pts).query(probe, k=2)[0][:, 1]))
    h = 4.0 * max(spacing, 1e-9)
    key, dims = cube_keys(pts, h, border=1)
    occupied, inverse = np.unique(key, return_inverse=True)
    rows, cols = [], []
    for off in np.array(np.meshgrid([-1, 0, 1], [-1, 0, 1], [-1, 0, 1])).reshape(3, -1).T:
        if tuple(off) <= (0, 0, 0):  # each touching pair once, from its lower cube
            continue
        want = occupied + (off[0] * dims[1] + off[1]) * dims[2] + off[2]
        at = np.minimum(np.searchsorted(occupied, want), len(occupied) - 1)
        hit = occupied[at] == want
        rows.append(np.flatnonzero(hit))
        cols.append(at[hit])
    r, c = np.concatenate(rows), np.concatenate(cols)
    graph = coo_matrix((np.ones(len(r)), (r, c)), shape=(len(occupied),) * 2)
    n, cube_label = connected_components(graph, directed=False)
    if n == 1:
        return pts, []
    label = cube_label[inverse]
    keep = label == np.argmax(np.bincount(label))
    kept = _check_points(pts[keep], source)
    return kept, [f"dropped {int((~keep).sum())} outlying points ({n - 1} clusters apart from "
                  f"the object)"]


def _check_frame(frame) -> np.ndarray:
    T = np.asarray(frame, dtype=float)
    if T.shape != (4, 4) or not np.allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-6):
        raise InvalidValueError("object frame", "matrix", "a 4x4 rigid transform (file → object)")
    return T


def _repaired(mesh: trimesh.Trimesh, source: str) -> tuple[trimesh.Trimesh, list[str]]:
    """Keep the largest bodies, drop slivers, fill small holes; say what was done."""
    repairs = []
    if not mesh.is_watertight:
        parts = mesh.split(only_watertight=False)
        if len(parts) > 1:
            big = max(p.area for p in parts)
            kept = [p for p in parts if p.area > 0.01 * big]
            dropped = len(parts) - len(kept)
            if dropped:
                repairs.append(f"dropped {dropped} stray fragment(s) under 1% of the largest "
                               f"body's area")
            mesh = trimesh.util.concatenate(kept)
        if not mesh.is_watertight:
            trimesh.repair.fill_holes(mesh)
            repairs.append("filled holes" if mesh.is_watertight else
                           "could not close every hole: the mesh stays open")
    return mesh, repairs


#: file stems that say how a file was made, not what it shows (YCB's scans and the like)
GENERIC_STEMS = re.compile(r"^(decimated(_\d+k)?|google_\d+k(_\w+)?|(non)?textured|"
                           r"model(_\w+)?|mesh|points?|cloud|poisson(_\w+)?|tsdf(_\w+)?)$")


def object_name(path) -> str:
    """The object's name from its file: the stem, or the folder's name when the stem only
    says how the file was made (``005_tomato_soup_can/decimated_3k.ply`` → the can)."""
    p = Path(path)
    return p.parent.name if GENERIC_STEMS.match(p.stem.lower()) and p.parent.name else p.stem
