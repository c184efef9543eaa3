"""Fingertip pads: the real contact surface of a contact finger, for rolling contact.

A pad is a smooth convex body in the frame of its link: an ellipsoid with semi-axes A
(in the pad frame) grown by a sphere of radius ρ (a Minkowski sum), centred at ``centre``.
A sphere tip is A = 0; a rounded flat pad is a thin ellipsoid (small A along the pad axis,
large across it) with a small ρ at its rim. Its support point for an outward unit normal ν
(pad frame) is closed form and smooth,

    S(ν) = centre + R (A² ν / ‖A ν‖ + ρ ν),

so the point where the finger touches an object is wherever the object's normal is opposite
the pad's: p = S(−n_object(p)). A flat pad touching at a tilt therefore touches with its rim,
as a real one does. Only the part of the pad whose normal lies within ``half_angle_deg`` of
the pad axis (+x of the pad frame, the direction the finger closes) may touch: the rest is
the back or the side of the finger.

A *point pad* (A = 0, ρ = 0) is the older model: a fixed contact point with a tilt bound.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from graspdb.errors import HandModelError

#: keeps ‖Aν‖ differentiable when A = 0 (m²); 1e-8 of the smallest fitted semi-axis (0.1 mm)²
_SMOOTH = 1e-16
SUPPORT_SMOOTHING = _SMOOTH  # m²: keeps the support smooth at a degenerate (flat) pad


def _unit(v, what: str) -> np.ndarray:
    a = np.asarray(v, dtype=float).reshape(-1)
    if a.shape != (3,) or not np.all(np.isfinite(a)) or np.linalg.norm(a) < 1e-9:
        raise HandModelError(f"{what} must be a nonzero finite 3-vector, got {v!r}")
    return a / np.linalg.norm(a)


def pad_frame(axis, along=None) -> np.ndarray:
    """Rotation (3, 3) whose columns are the pad axis x, a direction y ⊥ x (towards
    ``along`` when given, e.g. from the last joint to the tip) and z = x × y."""
    x = _unit(axis, "pad axis")
    hint = np.asarray(along, float) if along is not None else np.eye(3)[int(np.argmin(np.abs(x)))]
    y = hint - (hint @ x) * x
    if np.linalg.norm(y) < 1e-9:
        y = np.eye(3)[int(np.argmin(np.abs(x)))]
        y = y - (y @ x) * x
    y /= np.linalg.norm(y)
    return np.stack([x, y, np.cross(x, y)], axis=1)


@dataclass(frozen=True, eq=False)
class FingertipPad:
    """The contact surface of one finger, in its link frame (m, rad)."""

    centre: np.ndarray  # (3,) m, link frame
    rotation: np.ndarray  # (3, 3) pad frame → link frame; column 0 is the pad axis
    semi_axes: np.ndarray  # (3,) m, the ellipsoid's, in the pad frame
    radius: float  # m, ρ: the sphere the ellipsoid is grown by
    half_angle_deg: float = 60.0  # the touching part: normals within this of the pad axis
    side_half_angle_deg: float = 90.0  # ... and within this of the pad's x-y plane (a long
    # pad's flat sides are not pad: a finger tilted across its width touches with its rim)
    # (y_min, y_max, z_min, z_max) m: where on the pad a contact may lie, in the pad frame
    # about ``centre``: a flat face's contact point moves far for a small tilt, and must stay
    # on the real face; None: anywhere the angles allow
    extent: tuple[float, float, float, float] | None = None

    def __post_init__(self):
        c = np.asarray(self.centre, float).reshape(-1)
        R = np.asarray(self.rotation, float)
        A = np.asarray(self.semi_axes, float).reshape(-1)
        if c.shape != (3,) or not np.all(np.isfinite(c)):
            raise HandModelError(f"pad centre must be 3 finite numbers, got {self.centre!r}")
        if R.shape != (3, 3) or not np.allclose(R.T @ R, np.eye(3), atol=1e-6) \
                or np.linalg.det(R) < 0:
            raise HandModelError("pad rotation must be a proper rotation matrix (3, 3)")
        if A.shape != (3,) or not np.all(np.isfinite(A)) or np.any(A < 0) or np.any(A > 0.2):
            raise HandModelError(f"pad semi-axes {self.semi_axes!r}; valid: 3 numbers in "
                                 "[0, 0.2] m")
        if not (np.isfinite(self.radius) and 0.0 <= self.radius < 0.2):
            raise HandModelError(f"pad radius {self.radius!r}; valid: 0 <= r < 0.2 m")
        for name in ("half_angle_deg", "side_half_angle_deg"):
            v = getattr(self, name)
            if not (np.isfinite(v) and 0.0 < v <= 90.0):
                raise HandModelError(f"pad {name} {v!r}; valid: (0, 90] deg")
            object.__setattr__(self, name, float(v))
        if self.extent is not None:
            e = tuple(float(v) for v in self.extent)
            if len(e) != 4 or not all(np.isfinite(e)) or e[0] >= e[1] or e[2] >= e[3]:
                raise HandModelError(f"pad extent {self.extent!r}; valid: (y_min, y_max, "
                                     "z_min, z_max) m with min < max")
            object.__setattr__(self, "extent", e)
        object.__setattr__(self, "centre", c)
        object.__setattr__(self, "rotation", R)
        object.__setattr__(self, "semi_axes", A)
        object.__setattr__(self, "radius", float(self.radius))

    @property
    def axis(self) -> np.ndarray:
        """The pad axis (3,), link frame: the outward normal of the pad's middle."""
        return self.rotation[:, 0]

    @property
    def is_point(self) -> bool:
        return self.radius == 0.0 and not np.any(self.semi_axes)

    @property
    def cos_half_angle(self) -> float:
        return float(np.cos(np.radians(self.half_angle_deg)))

    @property
    def sin_side_angle(self) -> float:
        return float(np.sin(np.radians(self.side_half_angle_deg)))

    def tilt_deg(self, nu) -> tuple[np.ndarray, np.ndarray]:
        """(angle from the pad axis, angle out of the pad's x-y plane) (N,) deg of outward
        normals ν (N, 3), link frame."""
        local = np.atleast_2d(np.asarray(nu, float)) @ self.rotation
        return (np.degrees(np.arccos(np.clip(local[:, 0], -1, 1))),
                np.degrees(np.arcsin(np.clip(np.abs(local[:, 2]), 0, 1))))

    def tilt_excess_deg(self, nu) -> np.ndarray:
        """(N,) deg by which normals ν (N, 3), link frame, lie beyond the touching part (the
        half angle or the side angle, whichever is exceeded more; ≤ 0 on it)."""
        angle, side = self.tilt_deg(nu)
        return np.maximum(angle - self.half_angle_deg, side - self.side_half_angle_deg)

    def allows(self, nu) -> np.ndarray:
        """Whether the outward normals ν (N, 3), link frame, lie on the pad's touching part."""
        return self.tilt_excess_deg(nu) <= 1e-9

    def on_face(self, points, tol: float = 1e-9) -> np.ndarray:
        """Whether link-frame points (N, 3) lie within the pad's extent, give or take ``tol``
        m (True without an extent)."""
        local = (np.atleast_2d(np.asarray(points, float)) - self.centre) @ self.rotation
        if self.extent is None:
            return np.ones(len(local), bool)
        y0, y1, z0, z1 = self.extent
        return ((local[:, 1] >= y0 - tol) & (local[:, 1] <= y1 + tol)
                & (local[:, 2] >= z0 - tol) & (local[:, 2] <= z1 + tol))

    def support(self, nu) -> np.ndarray:
        """Points (N, 3), link frame, where the pad's outward normal is ν (N, 3) (link frame,
        unit)."""
        nu = np.atleast_2d(np.asarray(nu, float))
        local = nu @ self.rotation  # pad frame
        an = local * self.semi_axes
        ell = (an * self.semi_axes) / np.sqrt(np.sum(an ** 2, axis=1, keepdims=True) + _SMOOTH)
        return self.centre + (ell + self.radius * local) @ self.rotation.T

    def casadi_support(self, nu, ca):
        """S(ν) for a CasADi 3-vector ν (link frame, unit): the same formula, symbolic."""
        R, A = ca.DM(self.rotation), ca.DM(self.semi_axes)
        local = ca.mtimes(R.T, nu)
        an = A * local
        ell = (A * an) / ca.sqrt(ca.sumsqr(an) + _SMOOTH)
        return ca.DM(self.centre) + ca.mtimes(R, ell + self.radius * local)

    @property
    def middle(self) -> np.ndarray:
        """The point (3,) the pad touches with when pushed straight along its axis."""
        return self.support(self.axis[None])[0]

    def to_dict(self) -> dict:
        return {"centre": self.centre.tolist(), "rotation": self.rotation.tolist(),
                "semi_axes": self.semi_axes.tolist(), "radius": self.radius,
                "half_angle_deg": self.half_angle_deg,
                "side_half_angle_deg": self.side_half_angle_deg,
                "extent": None if self.extent is None else list(self.extent)}

    @classmethod
    def from_dict(cls, d: dict) -> FingertipPad:
        try:
            return cls(np.asarray(d["centre"], float), np.asarray(d["rotation"], float),
                       np.asarray(d["semi_axes"], float), float(d["radius"]),
                       float(d.get("half_angle_deg", 60.0)),
                       float(d.get("side_half_angle_deg", 90.0)),
                       None if d.get("extent") is None else tuple(d["extent"]))
        except (KeyError, TypeError, ValueError) as exc:
            raise HandModelError(f"not a pad description ({exc}); valid keys: centre, "
                                 "rotation, semi_axes, radius, half_angle_deg, "
                                 "side_half_angle_deg, extent") from exc


def point_pad(point, normal, half_angle_deg: float = 60.0) -> FingertipPad:
    """A fixed contact point with a tilt bound (the model before rolling contact)."""
    return FingertipPad(np.asarray(point, float), pad_frame(normal), np.zeros(3), 0.0,
                        half_angle_deg)


def sphere_pad(centre, radius: float, axis, half_angle_deg: float = 75.0) -> FingertipPad:
    """A round fingertip of ``radius`` m about ``centre`` whose touching side faces ``axis``."""
    return FingertipPad(np.asarray(centre, float), pad_frame(axis), np.zeros(3), radius,
                        half_angle_deg)
