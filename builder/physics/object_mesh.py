"""The object's collision geometry for MuJoCo: a mesh in the object frame, cut into convex
pieces, and its mass properties at uniform density.

Where the mesh comes from, in this order: the library's object file when it is a mesh
(loaded exactly as ``objects.models.gp_from_file`` loads it, so it is in the same object
frame as the surface the grasps were planned on); else the implicit surface itself — a
superquadric's parametric surface (convex: its hull is one piece), a GP's zero level set by
marching cubes of g. MuJoCo collides every mesh geom as its convex hull, so a non-convex mesh
is decomposed by V-HACD (``vhacdx``); the pieces are cached on disk per mesh and settings.
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh

from graspdb.builder.physics.sources import PhysicsError
from graspdb.objects.base import ImplicitSurface
from graspdb.objects.mass import mesh_mass_properties

# 128 pieces at 0.1 % volume error: measured on the YCB soup can, 24 pieces at 1 % (the
# earlier setting) bridged its recessed lid by up to 5.5 mm (p99 of the pieces' surface
# outside the mesh 4.7 mm), so fingertips on the lid started 5 mm "inside" the object in
# MuJoCo; 128 pieces: 2.8 mm, p99 1.5 mm (more pieces or finer voxels gained little, CoACD
# at threshold 0.05 gave 2.6 / 1.7 mm in 60 s). V-HACD takes ~7 s per mesh, once (cached).
VHACD = {"maxConvexHulls": 128, "resolution": 200_000, "maxNumVerticesPerCH": 48,
         "minimumVolumePercentErrorAllowed": 0.1}
EXCESS_SAMPLES = 20_000  # points on the pieces' surfaces to measure how far they bulge out
MC_CELLS = 72  # marching-cubes cells along the longest side of a GP's box
SQ_GRID = (48, 64)  # superquadric samples (η from pole to pole, ω around z)


@dataclass(frozen=True, eq=False)
class ObjectGeometry:
    """Collision pieces and mass properties of the object, object frame, SI."""

    name: str
    source: str  # in words: which mesh, and how it was made
    mesh: trimesh.Trimesh  # the whole surface
    parts: tuple[tuple[np.ndarray, np.ndarray], ...]  # convex pieces: (V, 3) m, (T, 3)
    com: np.ndarray  # (3,) m, centre of mass at uniform density
    inertia_per_kg: np.ndarray  # (3, 3) m², inertia about the com per kg of mass
    # how far the pieces' surfaces lie outside the mesh (m): max and 99th percentile over
    # EXCESS_SAMPLES points (0 for a convex mesh, its own single piece)
    excess_m: tuple[float, float] = (0.0, 0.0)

    @property
    def extent(self) -> float:
        return float(np.max(self.mesh.extents))


def cache_dir() -> Path:
    root = os.environ.get("GRASPDB_CACHE", Path.home() / ".cache" / "graspdb")
    return Path(root) / "physics"


def superquadric_mesh(a, b, c, eps1, eps2, grid=SQ_GRID) -> trimesh.Trimesh:
    """Convex hull of points of the superquadric surface (Barr's parametrisation, which
    matches objects/superquadric.py: ε1 along z, ε2 around z); vertices lie on the surface."""
    eta = np.linspace(-np.pi / 2, np.pi / 2, grid[0])[1:-1]  # the poles are added once
    omega = np.linspace(-np.pi, np.pi, grid[1], endpoint=False)
    E, W = np.meshgrid(eta, omega, indexing="ij")
    f = lambda t, e: np.sign(t) * np.abs(t) ** e  # noqa: E731
    pts = np.stack([a * f(np.cos(E), eps1) * f(np.cos(W), eps2),
                    b * f(np.cos(E), eps1) * f(np.sin(W), eps2),
                    c * f(np.sin(E), eps1)], axis=-1).reshape(-1, 3)
    return trimesh.convex.convex_hull(np.vstack([pts, [[0, 0, c], [0, 0, -c]]]))


def gp_mesh(surface: ImplicitSurface, cells: int = MC_CELLS) -> trimesh.Trimesh:
    """The zero level set of g by marching cubes over the training points' box (+15 %)."""
    from skimage.measure import marching_cubes

    pts = np.asarray(surface.to_dict()["points"], float)
    lo, hi = pts.min(0), pts.max(0)
    pad = 0.15 * (hi - lo) + 0.005
    lo, hi = lo - pad, hi + pad
    h = float(np.max(hi - lo)) / cells
    axes = [np.arange(lo[i], hi[i] + h, h) for i in range(3)]
    X = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    g = np.concatenate([surface.g(X[i:i + 20_000]) for i in range(0, len(X), 20_000)])
    g = g.reshape(tuple(len(a) for a in axes))
    if not (g.min() < 0 < g.max()):
        raise PhysicsError(f"{surface.to_dict().get('name')}: g has no zero level set in the "
                           "training points' box; cannot mesh the GP")
    v, f, _, _ = marching_cubes(g, level=0.0, spacing=(h, h, h))
    mesh = trimesh.Trimesh(v + lo, f, process=True)
    parts = mesh.split(only_watertight=False)
    mesh = max(parts, key=lambda m: abs(m.volume)) if len(parts) > 1 else mesh
    mesh.fix_normals()
    return mesh


def library_object_mesh(spec: dict, surface: ImplicitSurface) -> tuple[trimesh.Trimesh, str]:
    """(mesh in the object frame, where it came from) for a library's object."""
    doc = spec.get("object", {}) if isinstance(spec, dict) else {}
    doc = doc if isinstance(doc, dict) else {}  # a spec written by hand may name it only
    if doc.get("kind") == "file" and doc.get("file"):
        from graspdb.objects.loading import load_object_file

        path = Path(doc["file"])
        if not path.is_file():
            raise PhysicsError(f"object file {path} (named by the library's spec) not found; "
                               "run from the folder the build ran in, or restore the file")
        loaded = load_object_file(path, scale=float(doc.get("scale") or 1.0),
                                  viewpoint=doc.get("viewpoint"))
        if loaded.mesh is not None:
            return loaded.mesh, f"mesh file {path}"
    if surface.kind == "superquadric":
        d = surface.to_dict()
        return (superquadric_mesh(*(d[k] for k in ("a", "b", "c", "eps1", "eps2"))),
                f"superquadric {d.get('name')} (parametric surface, {SQ_GRID[0]}×{SQ_GRID[1]})")
    if surface.kind == "gp":
        return gp_mesh(surface), f"GP zero level set (marching cubes, {MC_CELLS} cells)"
    raise PhysicsError(f"object kind {surface.kind!r} cannot be meshed; valid: a mesh file, "
                       "superquadric, gp")


def _mesh_key(mesh: trimesh.Trimesh) -> str:
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(mesh.vertices, np.float64).tobytes())
    h.update(np.ascontiguousarray(mesh.faces, np.int64).tobytes())
    h.update(repr(sorted(VHACD.items())).encode())
    return h.hexdigest()[:24]


def pieces_excess(mesh: trimesh.Trimesh, parts, samples: int = EXCESS_SAMPLES,
                  seed: int = 0) -> tuple[float, float]:
    """(max, 99th percentile) m of how far the convex pieces' surfaces lie outside ``mesh``:
    where a piece bridges a concavity, MuJoCo's object is fatter than the true one by that
    much. Points are spread over the pieces by area."""
    pieces = [trimesh.Trimesh(v, f, process=False) for v, f in parts]
    areas = np.array([p.area for p in pieces])
    counts = np.maximum(1, np.round(samples * areas / max(areas.sum(), 1e-300))).astype(int)
    pts = np.vstack([trimesh.sample.sample_surface(p, int(k), seed=seed + i)[0]
                     for i, (p, k) in enumerate(zip(pieces, counts))])
    outside = -trimesh.proximity.ProximityQuery(mesh).signed_distance(pts)  # > 0: outside
    outside = np.maximum(outside, 0.0)
    return float(outside.max()), float(np.percentile(outside, 99))


def _vhacd(mesh: trimesh.Trimesh) -> tuple:
    """V-HACD's convex pieces of ``mesh`` (VHACD settings): ((V, 3) m, (T, 3)) each."""
    from vhacdx import compute_vhacd

    faces = np.column_stack([np.full(len(mesh.faces), 3), mesh.faces]).ravel().astype(np.uint32)
    parts = tuple((np.asarray(v, float), np.asarray(f, np.int64).reshape(-1, 3))
                  for v, f in compute_vhacd(np.asarray(mesh.vertices, float), faces, **VHACD))
    if not parts:
        raise PhysicsError("V-HACD returned no convex pieces for the object mesh")
    return parts


def convex_parts(mesh: trimesh.Trimesh, cache: Path | None = None, convex: bool = False):
    """(convex pieces of ``mesh``, their excess (max, p99) m: ``pieces_excess``): the mesh
    itself if it is (known to be) convex, else V-HACD's (cached with their excess)."""
    if convex or mesh.is_convex:
        return ((np.asarray(mesh.vertices, float), np.asarray(mesh.faces, np.int64)),), (0.0, 0.0)
    cache = cache_dir() if cache is None else cache
    path = cache / f"vhacd-{_mesh_key(mesh)}.npz"
    if path.is_file():
        z = np.load(path)
        parts = tuple((z[f"v{i}"], z[f"f{i}"]) for i in range(int(z["n"])))
        if "excess" in z:
            return parts, tuple(float(x) for x in z["excess"])
        # a cache from before the excess was measured: its pieces kept, the excess added
    else:
        parts = _vhacd(mesh)
    excess = pieces_excess(mesh, parts)
    cache.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f"{path.stem}.tmp-{os.getpid()}.npz")
    np.savez(tmp, n=len(parts), excess=np.array(excess),
             **{f"v{i}": v for i, (v, _) in enumerate(parts)},
             **{f"f{i}": f for i, (_, f) in enumerate(parts)})
    os.replace(tmp, path)
    return parts, excess


def object_geometry(spec: dict, surface: ImplicitSurface, cache: Path | None = None
                    ) -> ObjectGeometry:
    """The object of a library, ready for the scene (mass properties per kg: the mass is the
    grasp's weight / g, set per grasp)."""
    mesh, source = library_object_mesh(spec, surface)
    props = mesh_mass_properties(mesh)  # the builder's too (objects/mass.py)
    if not mesh.is_watertight:
        source += " (not watertight: mass properties of its convex hull)"
    com, inertia = props.centre_of_mass, props.inertia_per_kg
    convex = surface.kind == "superquadric" and source.startswith("superquadric")
    parts, excess = convex_parts(mesh, cache, convex)
    return ObjectGeometry(str(surface.to_dict().get("name", surface.kind)), source, mesh,
                          parts, com, inertia, excess)
