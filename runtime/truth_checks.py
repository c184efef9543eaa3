"""The service check's look at the library's truth mesh: what the verifier checks on the
mesh (builder/verify.py ``truth_*`` and the real links' depth), asked of the same mesh.

A library built from a mesh stores that mesh (/object/truth_mesh) beside its grid. Without
it the check can only distrust the grid where it differs from the mesh — refusing contacts
on sharp features (``sharp_contact``) and keeping a margin on the grid's normals — which
refused most of a YCB library's own stored grasps (the Barrett's soup can 245 of 331, its
mug 161 of 174; with the mesh 28 and 36, docs/service.md). With it:

- contacts: within TRUTH_CONTACT_TOL of the mesh, the grid's normal within
  TRUTH_NORMAL_DEG of the mesh's 3 mm mean normal (over the contact's sheet,
  objects/mesh_sheet.py), and force closure with the mesh's
  normals on pyramids inside the verifier's even with those normals TRUTH_SLACK_DEG off
  (``truth_closure``);
- the hand's spheres and real links: where the grid says a point may be deeper than the
  check allows (within the grid's local error bound of it: twice the largest error
  measured against the mesh in its 5 mm cell and their neighbours, the verifier's own
  margin made local), the mesh's distance replaces the grid's.

The mesh's distances and normals are compiled (runtime/mesh_kernel.py) where numba is
installed and the engine allows, else objects/mesh_lookup.py's numpy. Object frame, m.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from graspdb.objects.mesh_lookup import MeshLookup

TRUTH_CONTACT_TOL = 2.5e-3  # m of a contact from the mesh (the verifier allows 3 mm)
TRUTH_NORMAL_DEG = 19.0  # the grid's normal from the mesh's (the verifier allows 20°)
TRUTH_SLACK_DEG = 0.25  # closure that holds with the mesh's normals turned this much
TRUTH_PENETRATION_TOL = 9e-4  # m a sphere may overlap the mesh (the verifier allows 1 mm)
ERROR_CELL = 5e-3  # m: the cells of the grid's local error bound
ERROR_POINTS = (30_000, 100_000)  # points the local bound is measured at: at least, at most
ERROR_SPACING = 1.5e-3  # m between them on the surface, where that is more than the least
ERROR_OFFSET = 4e-3  # m: the points lie within this of the surface, on both sides
BOUND_FLOOR = 1e-4  # m: the local bound at least
CHUNK = 128  # points asked of the mesh between looks at the deadline (about 0.5 ms)


@dataclass(frozen=True, eq=False)
class TruthMesh:
    """The library's truth mesh, and how far its grid's distance may be from the mesh's:
    ``bound`` m everywhere (None: unknown, every point the check looks at is asked of the
    mesh), and per cell of ERROR_CELL m near the surface (``local_bound``)."""

    mesh: MeshLookup
    bound: float | None
    cells_origin: np.ndarray | None = None  # (3,) m, object frame
    cells: np.ndarray | None = None  # (nx, ny, nz) m: the local bound per cell
    # (nx, ny, nz) m: the largest local bound within two cells (10 mm) of each cell, for
    # a ball of up to that radius about a point in it (runtime/real_links.py's groups)
    wide: np.ndarray | None = None

    @classmethod
    def of(cls, vertices, faces, surface, engine: str = "auto", seed: int = 0) -> TruthMesh:
        """The mesh (V, 3) m, (T, 3) of a library whose stored surface is ``surface``.

        Where the surface is a grid fitted to this mesh, its error is measured here, at
        points scattered within ERROR_OFFSET of the mesh's surface, per cell of
        ERROR_CELL: a cell's bound is twice the largest error in it and its neighbours
        (the verifier's own rule, twice the largest error measured, made local: the grid
        is 1–2 mm off at a can's rim and a tenth of that on its side)."""
        err = (getattr(surface, "error", None) or {}).get("max_m")
        built = (getattr(surface, "source", None) or {}).get("built_from")
        if built != "mesh" or err is None or not np.isfinite(err):
            return cls(MeshLookup(vertices, faces), None)
        mesh = MeshLookup(vertices, faces)
        rng = np.random.default_rng(seed)
        area = mesh.areas.sum()
        n = int(np.clip(area / ERROR_SPACING ** 2, *ERROR_POINTS))
        t = rng.choice(mesh.n_faces, size=n, p=mesh.areas / area)
        u, v = rng.uniform(size=(2, n))
        flip = u + v > 1
        u[flip], v[flip] = 1 - u[flip], 1 - v[flip]
        on = mesh._a[t] + u[:, None] * (mesh._b[t] - mesh._a[t]) \
            + v[:, None] * (mesh._c[t] - mesh._a[t])
        p = on + rng.uniform(-ERROR_OFFSET, ERROR_OFFSET, n)[:, None] * mesh.face_normals[t]
        from graspdb.runtime.surface_calls import estimate

        e = np.abs(estimate(surface, p, engine) - _signed(mesh, p, engine))
        lo = p.min(axis=0) - ERROR_CELL
        idx = np.floor((p - lo) / ERROR_CELL).astype(int)
        table = np.zeros(idx.max(axis=0) + 2)
        np.maximum.at(table, tuple(idx.T), e)
        from scipy.ndimage import maximum_filter

        table = np.maximum(2.0 * maximum_filter(table, size=3, mode="constant"), BOUND_FLOOR)
        return cls(mesh, 2.0 * float(err), lo, table,
                   maximum_filter(table, size=3, mode="nearest"))

    def local_bound(self, p, wide: bool = False, engine: str = "auto") -> np.ndarray:
        """(N,) m: how far the grid's distance may be from the mesh's at points p (N, 3):
        the cell's bound, or ``bound`` beyond the measured cells (inf where unknown).
        ``wide``: anywhere within 1 cm of each point. Compiled where the engine allows
        (runtime/mesh_kernel.py ``cell_values``: the check asks it four times)."""
        p = np.asarray(p, float).reshape(-1, 3)
        every = np.inf if self.bound is None else self.bound
        table = self.wide if wide else self.cells
        if table is None:
            return np.full(len(p), every)
        kernel = _kernel(engine)
        if kernel is not None:
            return kernel.cell_values(table, self.cells_origin, ERROR_CELL,
                                      np.ascontiguousarray(p), every)
        out = np.full(len(p), every)
        idx = np.floor((p - self.cells_origin) / ERROR_CELL).astype(int)
        inside = np.all((idx >= 0) & (idx < table.shape), axis=1)
        out[inside] = table[tuple(idx[inside].T)]
        return out

    def signed(self, p, engine: str = "auto") -> np.ndarray:
        """Signed distance (N,) m to the mesh (< 0 inside)."""
        return _signed(self.mesh, p, engine)

    def signed_and_normal(self, p, engine: str = "auto") -> tuple[np.ndarray, np.ndarray]:
        """Signed distance (N,) m and the verifier's mean normal (N, 3) at p (N, 3)."""
        kernel = _kernel(engine)
        return kernel.signed_and_normal(self.mesh, p) if kernel else \
            self.mesh.signed_and_normal(p)

    def corrected(self, p, sd_grid: np.ndarray, limit, engine: str = "auto",
                  deadline: float | None = None) -> np.ndarray | None:
        """``sd_grid`` (N,) m, the grid's distances at p (N, 3), with the mesh's where the
        grid cannot vouch that a point stays above ``limit`` (m, scalar or (N,)): below
        limit + its local bound. Compiled, a point whose limit the mesh's distances
        measured nearby already vouch for keeps a lower bound above its limit instead of
        its distance: which points fall below their limits, and by how much, is the same;
        a depth above the limits may be overstated (never beyond the limit). ``deadline``
        (time.perf_counter() s): None once it has passed, looked at between chunks of
        CHUNK points (a rim's real links can leave a thousand points in doubt:
        milliseconds)."""
        sd = np.array(sd_grid, float)
        p = np.asarray(p, float).reshape(-1, 3)
        limit = np.broadcast_to(np.asarray(limit, float), sd.shape)
        ask = sd < limit + self.local_bound(p, engine=engine)
        kernel = _kernel(engine)
        idx = np.flatnonzero(ask)
        for start in range(0, len(idx), CHUNK):
            if deadline is not None and time.perf_counter() > deadline:
                return None
            at = idx[start:start + CHUNK]
            # compiled: a point the mesh's distances already measured vouch for is given
            # a lower bound above its limit instead (the verdict is the same)
            sd[at] = kernel.signed_above_limits(self.mesh, p[at], limit[at]) if kernel \
                else self.mesh.signed(p[at])
        return sd


def _signed(mesh: MeshLookup, p, engine: str) -> np.ndarray:
    """mesh.signed(p), compiled where the engine allows."""
    kernel = _kernel(engine)
    return kernel.signed(mesh, p) if kernel else mesh.signed(p)


def _kernel(engine: str):
    if engine == "numpy":
        return None
    try:
        from graspdb.runtime import mesh_kernel
    except ModuleNotFoundError:  # no numba: the numpy lookup
        return None
    return mesh_kernel


def truth_contacts(truth: TruthMesh, pts: np.ndarray, n_model: np.ndarray,
                   engine: str = "auto") -> tuple[str | None, dict, np.ndarray]:
    """The verifier's truth tests of contacts ``pts`` (F, 3) m with the grid's outward
    normals ``n_model`` (F, 3), but closure: (the first that fails or None, figures, the
    mesh's normals (F, 3), for closure with them: ``truth_closure``)."""
    d, n_true = truth.signed_and_normal(pts, engine)
    angle = np.degrees(np.arccos(np.clip(np.sum(n_true * n_model, axis=1), -1.0, 1.0)))
    figures = {"truth_contact_distance_m": float(np.max(np.abs(d))),
               "truth_normal_angle_deg": float(np.max(angle))}
    if figures["truth_contact_distance_m"] > TRUTH_CONTACT_TOL:
        return "truth_contact_distance", figures, n_true
    if figures["truth_normal_angle_deg"] > TRUTH_NORMAL_DEG:
        return "truth_normal", figures, n_true
    return None, figures, n_true


def truth_clearance(truth: TruthMesh, centres: np.ndarray, sd_grid: np.ndarray,
                    radii: np.ndarray, engine: str = "auto") -> float:
    """m: the least clearance of spheres (centres (S, 3) m, radii (S,)) to the mesh, from
    the grid's distances ``sd_grid`` (S,) of their centres where those vouch that a sphere
    overlaps the mesh by less than TRUTH_PENETRATION_TOL, the mesh's elsewhere."""
    return float(np.min(truth.corrected(centres, sd_grid, radii - TRUTH_PENETRATION_TOL,
                                        engine) - radii))


def truth_closure(pts: np.ndarray, n_true: np.ndarray, mu: float, sides: int,
                  torque_length: float) -> bool:
    """Force closure with the mesh's normals ``n_true`` (F, 3), on pyramids inside the
    verifier's 16-sided ones even with those normals TRUTH_SLACK_DEG off
    (runtime/closure_tests.py ``closure_with_normal_margin``)."""
    from graspdb.runtime.closure_tests import closure_with_normal_margin

    return closure_with_normal_margin(pts, n_true, mu, sides, torque_length, TRUTH_SLACK_DEG)
