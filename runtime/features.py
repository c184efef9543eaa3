"""Grasp features in the object frame, and their standardisation; numpy only.

A grasp's raw feature vector (D = 9 + J) is

    [palm position x y z (m) | R[:, 0] (3) | R[:, 1] (3) | joint angles (J, rad)]

with R the palm rotation. The 6-D rotation part (Zhou et al. 2019) is continuous over SO(3)
and identical for q and −q, unlike a quaternion, so a density over it has no seams.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from graspdb.errors import InvalidValueError
from graspdb.runtime.rotations import quat_to_sixd, sixd_to_quat

POSITION = slice(0, 3)
ROTATION = slice(3, 9)
POSE_FEATURES = 9  # features before the joint angles


def _rows(name: str, value, width: int | None) -> np.ndarray:
    a = np.asarray(value, dtype=float)
    if a.ndim != 2 or (width is not None and a.shape[1] != width):
        want = f"(N, {width})" if width is not None else "(N, J)"
        raise InvalidValueError(name, f"shape {a.shape}", want)
    if not np.all(np.isfinite(a)):
        raise InvalidValueError(name, "non-finite entries", "finite numbers")
    return a


def encode(position, quaternion_xyzw, joints) -> np.ndarray:
    """(N, 9 + J) raw features of N grasps: position (N, 3) m, (N, 4) xyzw, joints (N, J) rad."""
    p = _rows("position", position, 3)
    q = _rows("quaternion_xyzw", quaternion_xyzw, 4)
    j = _rows("joints", joints, None)
    if not p.shape[0] == q.shape[0] == j.shape[0]:
        raise InvalidValueError("grasp count", (p.shape[0], q.shape[0], j.shape[0]),
                                "the same N rows in position, quaternion and joints")
    return np.concatenate([p, quat_to_sixd(q), j], axis=1)


def decode(features) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(position (N, 3) m, unit quaternion (N, 4) xyzw with w ≥ 0, joints (N, J) rad).

    The 6-D part need not be orthonormal (a sample is not): it is re-orthonormalised by
    Gram–Schmidt, so the nearest-by-construction rotation is returned.
    """
    f = np.asarray(features, dtype=float)
    if f.ndim == 1:
        f = f[None]
    f = _rows("features", f, None)
    if f.shape[1] < POSE_FEATURES:
        raise InvalidValueError("features", f"shape {f.shape}", f"(N, {POSE_FEATURES} + J)")
    quat = sixd_to_quat(f[:, ROTATION])
    return f[:, POSITION].copy(), quat, f[:, POSE_FEATURES:].copy()


@dataclass(frozen=True, eq=False)
class FeatureScaling:
    """Per-feature standardisation z = (x − mean) / scale; mean, scale (D,) in feature units.

    Positions (m), unit-vector components and angles (rad) differ in spread, and a mixture
    fitted on raw features would let the widest dominate distances and regularisation.
    """

    mean: np.ndarray
    scale: np.ndarray

    def __post_init__(self) -> None:
        mean = np.array(self.mean, dtype=float).ravel()
        scale = np.array(self.scale, dtype=float).ravel()
        if mean.shape != scale.shape or not np.all(np.isfinite(mean)):
            raise InvalidValueError("feature mean", mean.shape, f"finite, shape {scale.shape}")
        if not np.all(np.isfinite(scale)) or np.any(scale <= 0):
            raise InvalidValueError("feature scale", scale, "finite and > 0")
        mean.setflags(write=False), scale.setflags(write=False)
        object.__setattr__(self, "mean", mean)
        object.__setattr__(self, "scale", scale)

    @classmethod
    def fit(cls, features) -> FeatureScaling:
        """Mean and standard deviation of (N, D) features; a constant feature gets scale 1."""
        f = _rows("features", features, None)
        if f.shape[0] < 1:
            raise InvalidValueError("features", f"shape {f.shape}", "at least one row")
        std = f.std(axis=0)
        # a feature that never varies (a locked joint) must not divide by ~0
        return cls(f.mean(axis=0), np.where(std > 1e-9 * (1 + np.abs(f).max(axis=0)), std, 1.0))

    def transform(self, features) -> np.ndarray:
        """(N, D) standardised features of (N, D) raw ones."""
        return (_rows("features", features, self.mean.size) - self.mean) / self.scale

    def inverse_transform(self, z) -> np.ndarray:
        """(N, D) raw features of (N, D) standardised ones."""
        return _rows("standardised features", z, self.mean.size) * self.scale + self.mean
