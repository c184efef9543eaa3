"""A smooth surrogate of an object's signed distance: a tricubic B-spline on a regular grid.

The grasp program needs g, ∇g and ∇²g at every contact and collision sphere, each IPOPT
iteration. A GP's g is an m-term kernel sum (m ≈ 500), and a mesh has no smooth g at all;
a tricubic B-spline of the signed distance costs 64 coefficients per point whatever the
object, is C² (what IPOPT's exact Hessian needs), and is a distance (so it is its own
collision clearance). It is fitted once per object: signed distances at the grid nodes
(from the mesh, or from the GP for a point cloud), then the interpolating B-spline's
coefficients (scipy.ndimage.spline_filter), so the spline passes through the node values.

Grid: n × n × n nodes origin + spacing ⊙ (i, j, k) (the spacing per axis, so one grid size
fits long and flat objects alike); knots of the uniform cubic B-spline in index units at −2, −1, …, n + 1, so
coefficient i's basis is centred on node i and the spline is defined on [1, n − 2] per axis. Beyond that box a point is clamped onto
it and the distance to the box is added, so g keeps growing away from the object.
Node distances are accurate within ``cap`` (m) of the surface, coarser beyond it (the band
near the surface is what the program's constraints need; further out only the slope is used). ``error`` records the surrogate's error
against the source's own signed distance near the surface, measured at build time.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from graspdb.errors import InvalidValueError
from graspdb.objects.base import ImplicitSurface
from graspdb.validation import as_points

MARGIN_NODES = 2  # nodes beyond the band on each side, so the band lies in the spline's domain
EPS_OUT = 1e-4  # m: √(|p − q|² + ε²) − ε, the distance beyond the box, smooth where it starts


def _weights(t: np.ndarray, order: int = 2):
    """Uniform cubic B-spline weights of the 4 coefficients i−1 … i+2 at offset t ∈ [0, 1],
    and their first and second derivatives up to ``order`` (None beyond): three (N, 4)
    arrays."""
    t2, t3 = t * t, t * t * t
    s = 1.0 - t
    w = np.stack([s ** 3, 3 * t3 - 6 * t2 + 4, -3 * t3 + 3 * t2 + 3 * t + 1, t3], -1) / 6.0
    dw = np.stack([-0.5 * s ** 2, 1.5 * t2 - 2 * t, -1.5 * t2 + t + 0.5, 0.5 * t2], -1) \
        if order >= 1 else None
    ddw = np.stack([s, 3 * t - 2, -3 * t + 1, t], -1) if order >= 2 else None
    return w, dw, ddw


@dataclass(frozen=True, eq=False)
class GridSDF(ImplicitSurface):
    """Signed distance (m, < 0 inside) of an object as a tricubic B-spline on a grid."""

    origin: np.ndarray  # (3,) m, object frame: node (0, 0, 0)
    spacing: np.ndarray  # (3,) m between nodes, per axis
    coefficients: np.ndarray  # (n, n, n) B-spline coefficients, m
    radius: float  # m, bounding radius of the object about the origin of the object frame
    cap: float  # m, node distances are accurate within cap of the surface
    name: str = "sdf_grid"
    source: dict = field(default_factory=dict)  # what it was built from (file, mesh or GP)
    error: dict = field(default_factory=dict)  # max_m, p99_m, band_m against the source

    kind = "sdf_grid"
    approximates_truth = True  # a fit to a mesh (or a GP)
    embedded = True  # the program embeds this object's spline (builder/program_surface.py)
    # limited-memory: with the exact Hessian, IPOPT took about twice the iterations and
    # mostly ended in restoration failures or the iteration cap (Barrett on the soup can's
    # grid, 12 starts: 0 verified and 3 converged exact, 4 and 9 limited-memory; Allegro, 4
    # starts: 0 and 2 converged)
    program_hessian = "limited-memory"
    # most of a mesh build's time is solves that fail, most never within 0.01 of feasible by
    # iteration 200 (measured, builder/iterate_watch.py): stop those there. At iteration
    # 300 instead (bench/solver_options.py, soup can + mustard bottle, 2026-12-22): Allegro
    # 42 starts each 21 vs 21 verified for 1.13 × the CPU, Barrett + iCub 21 each 22 vs 21
    # for 1.08 ×
    program_stall = (200, 0.01)

    def __post_init__(self):
        c = np.asarray(self.coefficients, float)
        o = np.asarray(self.origin, float)
        h = np.broadcast_to(np.asarray(self.spacing, float), (3,)).copy()
        if c.ndim != 3 or len(set(c.shape)) != 1 or c.shape[0] < 4 or not np.all(np.isfinite(c)):
            raise InvalidValueError("grid coefficients", f"shape {c.shape}",
                                    "a finite (n, n, n) array, n ≥ 4")
        if o.shape != (3,) or not np.all(np.isfinite(o)):
            raise InvalidValueError("grid origin", o.tolist(), "a finite 3-vector, m")
        if not (np.all(np.isfinite(h)) and np.all(h > 0)):
            raise InvalidValueError("grid spacing", h.tolist(), "finite spacings > 0 m")
        object.__setattr__(self, "coefficients", c)
        object.__setattr__(self, "origin", o)
        object.__setattr__(self, "spacing", h)

    # --- evaluation ----------------------------------------------------------------------
    @property
    def n(self) -> int:
        return int(self.coefficients.shape[0])

    @property
    def domain(self) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi) corners (m) of the box where the spline itself is evaluated."""
        return self.origin + self.spacing, self.origin + self.spacing * (self.n - 2)

    def _eval(self, p: np.ndarray, order: int):
        """Value (N,), gradient (N, 3) and Hessian (N, 3, 3) up to ``order``."""
        lo, hi = self.domain
        q = np.clip(p, lo, hi)
        u = (q - self.origin) / self.spacing
        i = np.clip(np.floor(u).astype(int), 1, self.n - 3)  # t reaches 1 at the last node
        t = u - i
        W = [_weights(t[:, a], order) for a in range(3)]  # per axis: (w, dw, ddw), (N, 4)
        k = np.arange(-1, 3)
        C = self.coefficients[(i[:, 0, None] + k)[:, :, None, None],
                              (i[:, 1, None] + k)[:, None, :, None],
                              (i[:, 2, None] + k)[:, None, None, :]]  # (N, 4, 4, 4)
        # contracted one axis at a time (z, then y, then x) as batched matrix products,
        # each z-contraction shared by the terms that use it: a several-fold cheaper than
        # one four-operand einsum per term, the cost of the service's repair on a grid
        by_z: dict = {}

        def term(dx, dy, dz):
            if dz not in by_z:
                by_z[dz] = (C.reshape(-1, 16, 4) @ W[2][dz][:, :, None]).reshape(-1, 4, 4)
            cy = (by_z[dz] @ W[1][dy][:, :, None])[:, :, 0]  # (N, 4)
            return np.einsum("ni,ni->n", cy, W[0][dx])

        outside = p - q
        smooth = np.sqrt(np.sum(outside ** 2, axis=1) + EPS_OUT ** 2)
        value = term(0, 0, 0) + smooth - EPS_OUT
        if order == 0:
            return value, None, None
        h = self.spacing
        grad = np.stack([term(1, 0, 0), term(0, 1, 0), term(0, 0, 1)], -1) / h
        # a clamped axis: the spline is constant along it, the box distance's slope counts
        grad = np.where(outside != 0, outside / smooth[:, None], grad)
        if order == 1:
            return value, grad, None
        H = np.empty((len(p), 3, 3))
        for a, b in ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)):
            d = [0, 0, 0]
            d[a] += 1
            d[b] += 1
            H[:, a, b] = H[:, b, a] = term(*d) / (h[a] * h[b])
        return value, grad, H

    def g(self, p) -> np.ndarray:
        return self._eval(as_points(p), 0)[0]

    def grad(self, p) -> np.ndarray:
        return self._eval(as_points(p), 1)[1]

    def hessian(self, p) -> np.ndarray:
        """∇²g at p, (N, 3, 3) (inside the spline's box)."""
        return self._eval(as_points(p), 2)[2]

    def signed_distance(self, p) -> np.ndarray:
        """The surrogate is a distance: g itself (its error against the source: ``error``)."""
        return self.g(p)

    def distance_estimate(self, p) -> np.ndarray:
        return self.g(p)  # a distance field already

    @property
    def bounding_radius(self) -> float:
        return float(self.radius)

    def smoothed(self, sigma: float) -> GridSDF:
        """This grid with its coefficients smoothed by a Gaussian of ``sigma`` nodes (a
        rounder object for a first solve, builder/presolve.py; no longer a distance to the
        source, so its ``error`` is left empty)."""
        from scipy.ndimage import gaussian_filter

        c = gaussian_filter(self.coefficients, float(sigma), mode="nearest")
        return dataclasses.replace(self, coefficients=c, error={},
                                   source={**self.source, "smoothed_nodes": float(sigma)})

    # --- the grasp program ---------------------------------------------------------------
    @property
    def params(self) -> np.ndarray:
        """Nothing is fed per solve: the program embeds the grid (builder/sdf_external.py)."""
        return np.zeros(0)

    def program_key(self) -> str:
        """Identifies the spline a program embeds (hashed once: every solve asks)."""
        return self._program_key

    @cached_property
    def _program_key(self) -> str:
        import hashlib

        h = hashlib.sha256(self.coefficients.tobytes())
        h.update(np.concatenate([self.origin, self.spacing]).tobytes())
        return f"sdf_grid:{h.hexdigest()[:20]}"

    @staticmethod
    def casadi_g(p, params):
        raise InvalidValueError("surface kind", "sdf_grid",
                                "a program that embeds the surface (builder/sdf_external.py)")

    casadi_clearance = casadi_g

    # --- storage -------------------------------------------------------------------------
    def to_dict(self) -> dict:
        return {"kind": self.kind, "name": self.name, "frame": self.frame,
                "origin": self.origin.tolist(), "spacing": self.spacing.tolist(), "n": self.n,
                "coefficients": self.coefficients.ravel().tolist(), "radius": self.radius,
                "cap": self.cap, "source": self.source, "error": self.error}

    @classmethod
    def from_dict(cls, d: dict) -> GridSDF:
        if d.get("kind") != "sdf_grid":
            raise InvalidValueError("surface kind", d.get("kind"), "'sdf_grid'")
        n = int(d["n"])
        if not 4 <= n <= 128:
            raise InvalidValueError("grid size n", n, "4 ≤ n ≤ 128 nodes per axis")
        c = np.asarray(d["coefficients"], float)
        if c.size != n ** 3:
            raise InvalidValueError("grid coefficients", f"{c.size} values", f"n³ = {n ** 3}")
        return cls(np.asarray(d["origin"], float), np.asarray(d["spacing"], float),
                   c.reshape(n, n, n), float(d["radius"]), float(d["cap"]),
                   d.get("name", "sdf_grid"), dict(d.get("source") or {}),
                   dict(d.get("error") or {}))
