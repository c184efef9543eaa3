"""Gaussian-mixture density over grasp features, evaluated with numpy only.

The mixture (weights, means, covariances) lives in standardised space
z = (x − feature_mean) / feature_scale, where it was fitted (builder/density_fit.py). Every
public method takes or returns *raw* features x (runtime.features.encode), and
score_samples is the log density of x itself: the −Σ log(feature_scale) Jacobian is included.
Everything derived (Cholesky factors, log-normalisers, raw-space sampling factors) is
computed once at construction, so a query is a few vectorised numpy calls.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np

from graspdb.errors import InvalidValueError
from graspdb.runtime.features import POSE_FEATURES, decode, encode

FORMAT = "graspdb.density/1"
JSON_KEY = "attributes_json"  # to_arrays(): a 0-d bytes array, meant as the group's attribute
ARRAY_KEYS = ("weights", "means", "covariances", "feature_mean", "feature_scale")
LIMIT_KEYS = ("joint_lower", "joint_upper")


def _frozen(a, shape: tuple[int, ...], name: str) -> np.ndarray:
    a = np.array(a, dtype=np.float64)  # a private copy, made read-only below
    if a.shape != shape:
        raise InvalidValueError(name, f"shape {a.shape}", f"shape {shape}")
    if not np.all(np.isfinite(a)):
        raise InvalidValueError(name, "non-finite entries", "finite numbers")
    a.setflags(write=False)
    return a


def _rng(random_state) -> np.random.Generator:
    if isinstance(random_state, np.random.Generator):
        return random_state  # reuse: building a Generator costs more than a sample
    if random_state is None or isinstance(random_state, (int, np.integer)):
        return np.random.default_rng(random_state)
    raise InvalidValueError("random_state", random_state, "None, an int or a numpy Generator")


def _lower_inverse(L: np.ndarray) -> np.ndarray:
    """(K, D, D) inverses of lower-triangular L by forward substitution (exactly triangular)."""
    K, D, _ = L.shape
    inv = np.zeros_like(L)
    for i in range(D):
        rhs = -np.einsum("kj,kjm->km", L[:, i, :i], inv[:, :i, :])
        rhs[:, i] += 1.0
        inv[:, i, :] = rhs / L[:, i, i][:, None]
    return inv


@dataclass(frozen=True, eq=False)
class GraspDensity:
    """A K-component, D-feature Gaussian mixture over grasps (scikit-learn estimator style).

    weights (K,), means (K, D), covariances (K, D, D): the mixture in standardised space.
    feature_mean, feature_scale (D,): raw = standardised · scale + mean.
    joint_names (J = D − 9 names or none); joint_lower, joint_upper (J,) rad or None: sampled
    joints are clipped to them. metadata: JSON-able facts of the fit (criterion, scores, …).
    """

    weights: np.ndarray
    means: np.ndarray
    covariances: np.ndarray
    feature_mean: np.ndarray
    feature_scale: np.ndarray
    joint_names: tuple[str, ...] = ()
    joint_lower: np.ndarray | None = None
    joint_upper: np.ndarray | None = None
    metadata: Mapping = field(default_factory=dict)
    # derived at construction, standardised space unless said otherwise
    cholesky: np.ndarray = field(init=False, repr=False)  # (K, D, D) lower, L Lᵀ = Σ
    precision_cholesky: np.ndarray = field(init=False, repr=False)  # (K, D, D), U Uᵀ = Σ⁻¹
    # (K,) log wₖ − D/2 log 2π − ½ log|Σₖ| − Σ log s: the raw-space Gaussian's constant
    log_normalisers: np.ndarray = field(init=False, repr=False)
    _cum_weights: np.ndarray = field(init=False, repr=False)
    _prec_flat: np.ndarray = field(init=False, repr=False)  # (D, K·D): all U_k / s side by side
    _half_block_sum: np.ndarray = field(init=False, repr=False)  # (K·D, K): −½ per block
    _prec_shift: np.ndarray = field(init=False, repr=False)  # (K·D,): μ_k U_k
    _raw_means: np.ndarray = field(init=False, repr=False)  # (K, D) raw-space means
    _raw_chol: np.ndarray = field(init=False, repr=False)  # (K, D, D) raw-space L

    def __post_init__(self) -> None:
        w = np.asarray(self.weights, dtype=float)
        K = w.size
        means = np.asarray(self.means, dtype=float)
        if w.ndim != 1 or K < 1 or means.ndim != 2 or means.shape[0] != K or means.shape[1] < 1:
            raise InvalidValueError("means", f"shape {means.shape} with {K} weights",
                                    "(K, D), K ≥ 1")
        D = means.shape[1]
        put = lambda name, value: object.__setattr__(self, name, value)  # noqa: E731 (frozen)
        put("weights", _frozen(w, (K,), "weights"))
        if np.any(self.weights <= 0) or abs(self.weights.sum() - 1.0) > 1e-8:
            raise InvalidValueError("weights", self.weights, "> 0, summing to 1")
        put("means", _frozen(means, (K, D), "means"))
        put("covariances", _frozen(self.covariances, (K, D, D), "covariances"))
        put("feature_mean", _frozen(self.feature_mean, (D,), "feature_mean"))
        put("feature_scale", _frozen(self.feature_scale, (D,), "feature_scale"))
        if np.any(self.feature_scale <= 0):
            raise InvalidValueError("feature_scale", self.feature_scale, "> 0")
        self._set_joints(D)
        put("metadata", MappingProxyType(dict(self.metadata)))

        if not np.allclose(self.covariances, self.covariances.transpose(0, 2, 1), atol=1e-12):
            raise InvalidValueError("covariances", "non-symmetric", "symmetric positive definite")
        try:
            L = np.linalg.cholesky(self.covariances)
        except np.linalg.LinAlgError:
            raise InvalidValueError("covariances", "not positive definite",
                                    "symmetric positive definite") from None
        U = _lower_inverse(L).transpose(0, 2, 1)
        s = self.feature_scale
        log_norm = (np.log(self.weights) - 0.5 * D * np.log(2 * np.pi)
                    + np.log(np.diagonal(U, axis1=1, axis2=2)).sum(axis=1) - np.log(s).sum())
        cum = np.cumsum(self.weights)
        cum[-1] = 1.0  # a uniform draw in [0, 1) then always lands in a component
        derived = {"cholesky": L, "precision_cholesky": U, "log_normalisers": log_norm,
                   "_cum_weights": cum,
                   # 1/s folded in, applied after centring on feature_mean (no cancellation)
                   "_prec_flat": np.ascontiguousarray(U.transpose(1, 0, 2).reshape(D, K * D)
                                                      / s[:, None]),
                   "_half_block_sum": np.kron(np.eye(K), np.full((D, 1), -0.5)),
                   "_prec_shift": np.einsum("kd,kde->ke", self.means, U).reshape(K * D),
                   "_raw_means": self.means * s + self.feature_mean,
                   "_raw_chol": s[None, :, None] * L}
        for name, value in derived.items():
            value.setflags(write=False)
            put(name, value)

    def _set_joints(self, D: int) -> None:
        names = tuple(str(n) for n in self.joint_names)
        object.__setattr__(self, "joint_names", names)
        J = D - POSE_FEATURES
        if names and len(names) != J:
            raise InvalidValueError("joint_names", names, f"{J} names (D − 9 for D = {D})")
        if (self.joint_lower is None) != (self.joint_upper is None):
            raise InvalidValueError("joint limits", "only one of lower/upper", "both or neither")
        if self.joint_lower is not None:
            lo = _frozen(self.joint_lower, (J,), "joint_lower")
            hi = _frozen(self.joint_upper, (J,), "joint_upper")
            if np.any(lo > hi):
                raise InvalidValueError("joint limits", (lo, hi), "lower ≤ upper")
            object.__setattr__(self, "joint_lower", lo)
            object.__setattr__(self, "joint_upper", hi)

    @property
    def n_components(self) -> int:
        return self.weights.size

    @property
    def n_features(self) -> int:
        return self.means.shape[1]

    def _check(self, X) -> np.ndarray:
        X = np.asarray(X, dtype=float)
        if X.ndim == 1:
            X = X[None]
        if X.ndim != 2 or X.shape[1] != self.n_features:
            raise InvalidValueError("features", f"shape {X.shape}", f"(N, {self.n_features})")
        if not np.isfinite(X).all():
            raise InvalidValueError("features", "non-finite entries", "finite numbers")
        return X

    def score_samples(self, X) -> np.ndarray:
        """(N,) log density of (N, D) raw features (log per unit of feature volume)."""
        X = self._check(X)
        y = (X - self.feature_mean) @ self._prec_flat  # (N, K·D): z Uₖ for all k in one product
        y -= self._prec_shift  # − μₖ Uₖ  →  (z − μₖ) Uₖ
        y *= y
        a = y @ self._half_block_sum  # (N, K): −½ ‖(z − μₖ) Uₖ‖²
        a += self.log_normalisers
        if a.shape[1] == 1:
            return a[:, 0]
        top = a.max(axis=1)  # log-sum-exp, shifted so far points do not underflow to −inf
        a -= top[:, None]
        np.exp(a, out=a)
        out = a.sum(axis=1)
        np.log(out, out=out)
        out += top
        return out

    def score_grasps(self, position, quaternion_xyzw, joints) -> np.ndarray:
        """(N,) log density of N grasps given as (N, 3) m, (N, 4) xyzw, (N, J) rad."""
        return self.score_samples(encode(position, quaternion_xyzw, joints))

    def score(self, X) -> float:
        """Mean log density of (N, D) raw features (scikit-learn's ``score``)."""
        return float(np.mean(self.score_samples(X)))

    def sample(self, n_samples: int = 1, random_state=None) -> tuple[np.ndarray, np.ndarray]:
        """(X (n, D) raw features, labels (n,) their components) drawn from the mixture, as
        scikit-learn's GaussianMixture.sample; random_state: None, int or Generator."""
        n = n_samples
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise InvalidValueError("n_samples", n, "an integer ≥ 1")
        rng = _rng(random_state)
        K, D = self.means.shape
        if n == 1:  # the service's case: no masks, one mat-vec
            k = 0 if K == 1 else int(np.searchsorted(self._cum_weights, rng.random(), "right"))
            return ((self._raw_chol[k] @ rng.standard_normal(D) + self._raw_means[k])[None],
                    np.array([k]))
        comp = np.searchsorted(self._cum_weights, rng.random(n), "right")
        eps = rng.standard_normal((n, D))
        out = np.empty((n, D))
        for k in range(K):  # per component, not a (n, D, D) gather: memory stays O(n·D)
            rows = comp == k
            out[rows] = eps[rows] @ self._raw_chol[k].T + self._raw_means[k]
        return out, comp

    def sample_grasps(self, n: int = 1, random_state=None):
        """(position (n, 3) m, quaternion (n, 4) xyzw w ≥ 0, joints (n, J) rad) drawn.

        Joints are clipped to the stored limits (if any); grasps still need verifying.
        """
        if self.n_features < POSE_FEATURES:
            raise InvalidValueError("n_features", self.n_features,
                                    f"≥ {POSE_FEATURES} for grasps")
        position, quat, joints = decode(self.sample(n, random_state)[0])
        if self.joint_lower is not None:
            np.clip(joints, self.joint_lower, self.joint_upper, out=joints)
        return position, quat, joints

    def to_arrays(self) -> dict[str, np.ndarray]:
        """Float64 arrays by name, plus JSON_KEY: a 0-d UTF-8 bytes array (names, metadata).

        Stored as datasets plus one attribute of an HDF5 group, from_arrays rebuilds it exactly.
        """
        out = {k: np.array(getattr(self, k)) for k in ARRAY_KEYS}
        if self.joint_lower is not None:
            out.update({k: np.array(getattr(self, k)) for k in LIMIT_KEYS})
        attrs = {"format": FORMAT, "joint_names": list(self.joint_names),
                 "metadata": dict(self.metadata)}
        out[JSON_KEY] = np.array(json.dumps(attrs).encode("utf-8"))
        return out

    @classmethod
    def from_arrays(cls, arrays: Mapping) -> GraspDensity:
        """The density stored by to_arrays (any mapping of array-likes, e.g. an h5py group)."""
        missing = [k for k in (*ARRAY_KEYS, JSON_KEY) if k not in arrays]
        if missing:
            raise InvalidValueError("density arrays", sorted(arrays), f"also {missing}")
        raw = arrays[JSON_KEY]
        raw = raw.item() if isinstance(raw, np.ndarray) else raw
        attrs = json.loads(raw.decode("utf-8") if isinstance(raw, bytes) else raw)
        if attrs.get("format") != FORMAT:
            raise InvalidValueError("density format", attrs.get("format"), FORMAT)
        limits = {k: np.asarray(arrays[k]) if k in arrays else None for k in LIMIT_KEYS}
        return cls(*(np.asarray(arrays[k]) for k in ARRAY_KEYS),
                   joint_names=tuple(attrs["joint_names"]), metadata=attrs["metadata"], **limits)


#: where a grasp library keeps its density (builder/density_store.py writes it)
DENSITY_GROUP = "density"
DENSITY_SCHEMA = FORMAT


def read_density(lib) -> GraspDensity:
    """The density a grasp library (databases.GraspLibrary, any mode) stores in /density:
    the library's LibraryError when it has none, InvalidValueError when it is not one."""
    arrays, attrs = lib.read_group(DENSITY_GROUP)
    if attrs.get("schema") != DENSITY_SCHEMA:
        raise InvalidValueError("/density schema", attrs.get("schema"), DENSITY_SCHEMA)
    # the builder stores the JSON part as a group attribute (write_group takes no bytes)
    if JSON_KEY not in arrays and JSON_KEY in attrs:
        arrays = {**arrays, JSON_KEY: attrs[JSON_KEY]}
    return GraspDensity.from_arrays(arrays)
