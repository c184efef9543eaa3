"""Every grasp library of a folder, loaded once into compact in-memory numpy arrays.

The service answers from memory: each ``*.h5`` file is opened with databases' reader, its
verified grasps and (optional) density are copied into a LoadedLibrary, and the file is
closed again. Whatever the query constraints need per grasp is precomputed here, once: the
hand's collision-sphere centres (numpy forward kinematics of hand_model(); the library stores
contacts, not spheres), the palm normal in the object frame, each grasp's log likelihood under
the density (features are object-frame, so they do not depend on the object's pose).

A file that cannot be served (not HDF5, truncated, another schema, not finalised, no verified
grasps, a (hand, object) already loaded) is skipped with its reason, never fatal.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType

import numpy as np

from graspdb.errors import GraspdbError, InvalidValueError
from graspdb.runtime.density import GraspDensity, read_density
from graspdb.runtime.features import POSE_FEATURES
from graspdb.runtime.rotations import quat_to_matrix
from graspdb.runtime.session import check_name

ORIGIN = "stored-verified"  # every grasp the service returns is a verified grasp of a library
log = logging.getLogger("graspdb.service")


def _frozen(a, dtype=float) -> np.ndarray:
    a = np.ascontiguousarray(a, dtype=dtype)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class LoadedLibrary:
    """One library's verified grasps, object frame (N grasps, J joints, F fingers, P points).

    hand_columns (4, P, N) m: x, y, z and −radius of every hand point of every grasp, the
    points being the palm origin, the F contact points (radius 0), then the hand's collision
    sphere centres. Stored coordinate-major, so that a plane's clearances are one row-vector
    product and a minimum over P contiguous rows (runtime/selection.py); grasp-major, the
    same takes 4× longer. palm_columns (3, N) m: palm positions, the same way round.
    approach (N, 3): the palm normal (palm frame, out of the palm) rotated into the object
    frame. log_likelihood (N,) density score of each grasp, or None without a density.
    order (N,): rows best first when the query gives no palm pose (likelihood, else ε).
    static_json (N,): each grasp's pose-independent reply fields (row, origin, cluster,
    joints, torque objective, ε, likelihood) as JSON text without braces, encoded once here
    because float formatting is a large part of a reply's cost.
    """

    hand: str
    object: str
    path: str
    library_id: str
    joint_names: tuple[str, ...]
    finger_names: tuple[str, ...]
    palm_position: np.ndarray  # (N, 3) m
    palm_quaternion: np.ndarray  # (N, 4) x y z w, unit, w ≥ 0
    palm_rotation: np.ndarray  # (N, 3, 3) palm → object
    joint_positions: np.ndarray  # (N, J) rad
    contact_points: np.ndarray  # (N, F, 3) m
    contact_normals: np.ndarray  # (N, F, 3) outward unit
    contact_forces: np.ndarray  # (N, F, 3) N, by the fingers on the object
    torque_objective: np.ndarray  # (N,) N·m, Σ|τ|
    epsilon: np.ndarray  # (N,) Ferrari–Canny ε
    cluster: np.ndarray  # (N,) int, -1 = not clustered
    hand_columns: np.ndarray  # (4, P, N) m
    palm_columns: np.ndarray  # (3, N) m
    approach: np.ndarray  # (N, 3) unit
    log_likelihood: np.ndarray | None
    density: GraspDensity | None
    order: np.ndarray  # (N,) int
    static_json: tuple[str, ...]
    notes: tuple[str, ...] = ()
    # (N,) bool: held in MuJoCo against the designed load and along all six axes
    # (`graspdb validate`, /physics); None when the library was not validated
    sim_held: np.ndarray | None = None

    @property
    def n_grasps(self) -> int:
        return len(self.palm_position)

    @property
    def hand_points(self) -> np.ndarray:
        """(N, P, 3) m, object frame (a view)."""
        return self.hand_columns[:3].transpose(2, 1, 0)

    @property
    def hand_radii(self) -> np.ndarray:
        """(P,) m."""
        return -self.hand_columns[3, :, 0]

    @property
    def ranking(self) -> str:
        """What ``order`` ranks by: "likelihood" (with a density) or "epsilon"."""
        return "epsilon" if self.log_likelihood is None else "likelihood"


def _density(lib, joint_names: tuple[str, ...], notes: list[str]) -> GraspDensity | None:
    from graspdb.databases import LibraryError

    try:
        density = read_density(lib)
    except LibraryError:
        return None  # no /density group: serve without likelihoods
    except (GraspdbError, KeyError, TypeError, ValueError) as exc:
        notes.append(f"density ignored ({exc})")
        return None
    try:
        if density.n_features != POSE_FEATURES + len(joint_names) or (
                density.joint_names and density.joint_names != joint_names):
            raise InvalidValueError("/density features", density.joint_names or
                                    density.n_features, f"9 + the library's joints {joint_names}")
        return density
    except (GraspdbError, KeyError, TypeError, ValueError) as exc:
        notes.append(f"density ignored ({exc})")
        return None


def _sim_held(lib, n: int, notes: list[str]) -> np.ndarray | None:
    """Row i: grasp i held in every direction of the physics test, from /physics."""
    from graspdb.databases import LibraryError

    try:
        arrays, attrs = lib.read_group("physics")
    except LibraryError:
        return None  # not validated
    held = np.asarray(arrays.get("held", np.zeros((0, 0))))
    if int(attrs.get("n_grasps", -1)) != n or held.dtype != bool or held.ndim != 2 \
            or held.shape[0] != n:
        notes.append(f"/physics ignored (written for {attrs.get('n_grasps')} grasps, "
                     f"held {held.shape}; the library has {n}): run graspdb validate again")
        return None
    return held.all(axis=1)


def _finite(v) -> float | None:
    v = float(v)
    return v if np.isfinite(v) else None  # JSON has no NaN


def _static_json(i: int, G, loglik: np.ndarray | None) -> str:
    return json.dumps({
        "row": i, "origin": ORIGIN, "cluster": int(G.cluster[i]),
        "joint_positions_rad": dict(zip(G.joint_names, G.joint_positions[i].tolist())),
        "torque_objective_Nm": _finite(G.torque_objective[i]),
        "epsilon": _finite(G.epsilon[i]),
        "log_likelihood": None if loglik is None else _finite(loglik[i])})[1:-1]


def load_library(path) -> LoadedLibrary:
    """The library at ``path`` in memory (file closed on return); LibraryError if unservable."""
    from graspdb.databases import GraspLibrary, LibraryError
    from graspdb.hands.kinematics import hand_points

    path = Path(path)
    with GraspLibrary.open(path, "r") as lib:
        attrs = lib.attrs()
        if attrs.get("state") != "final":
            raise LibraryError(f"{path}: state {attrs.get('state')!r}; the service loads only "
                               "finished libraries (state 'final', set by finalise())")
        try:
            hand, obj = check_name("hand", str(attrs["hand"])), check_name(
                "object", str(attrs["object"]))
        except InvalidValueError as exc:
            raise LibraryError(f"{path}: {exc}") from None
        G = lib.grasps()
        if len(G) == 0:
            raise LibraryError(f"{path}: no verified grasps")
        model = lib.hand_model()
        if tuple(model.joint_names) != tuple(G.joint_names):
            raise LibraryError(f"{path}: /hand joints {model.joint_names} differ from the "
                               f"grasps' {G.joint_names}")
        notes: list[str] = []
        density = _density(lib, tuple(G.joint_names), notes)
        sim_held = _sim_held(lib, len(G), notes)
        library_id = str(attrs["library_id"])
    q = G.palm_quaternion_xyzw / np.linalg.norm(G.palm_quaternion_xyzw, axis=1, keepdims=True)
    q = np.where(q[:, 3:4] < 0, -q, q)  # one sign per rotation, as matrix_to_quat returns
    R = quat_to_matrix(q)
    p = G.palm_position
    # sphere centres from numpy forward kinematics, once per grasp (the file stores none)
    centres = np.array([[c for c in hand_points(model, th).sphere_centers]
                        for th in G.joint_positions]).reshape(len(G), len(model.spheres), 3)
    centres = np.einsum("nij,nkj->nki", R, centres) + p[:, None, :]
    points = np.concatenate([p[:, None, :], G.contact_points, centres], axis=1)
    radii = np.concatenate([np.zeros(1 + len(G.finger_names)),
                            [s.radius for s in model.spheres]])
    columns = np.concatenate([points.transpose(2, 1, 0),
                              np.broadcast_to(-radii[None, :, None], (1, len(radii), len(G)))])
    normal = np.asarray(model.palm_normal, float)
    approach = R @ (normal / np.linalg.norm(normal))
    loglik = None if density is None else density.score_grasps(p, q, G.joint_positions)
    # best first: likelihood (or ε) descending, then the smaller torque objective
    primary = G.epsilon if loglik is None else loglik
    order = np.lexsort((G.torque_objective, -np.nan_to_num(primary, nan=-np.inf)))
    static = tuple(_static_json(i, G, loglik) for i in range(len(G)))
    return LoadedLibrary(
        hand, obj, str(path), library_id, tuple(G.joint_names), tuple(G.finger_names),
        _frozen(p), _frozen(q), _frozen(R), _frozen(G.joint_positions),
        _frozen(G.contact_points), _frozen(G.contact_normals), _frozen(G.contact_forces),
        _frozen(G.torque_objective), _frozen(G.epsilon), _frozen(G.cluster, np.int64),
        _frozen(columns), _frozen(p.T), _frozen(approach),
        None if loglik is None else _frozen(loglik), density, _frozen(order, np.int64),
        static, tuple(notes), None if sim_held is None else _frozen(sim_held, bool))


@dataclass(frozen=True)
class LibraryIndex:
    """Loaded libraries by (hand, object), and the files skipped with their reasons."""

    libraries: Mapping[tuple[str, str], LoadedLibrary]
    skipped: tuple[tuple[str, str], ...] = ()  # (path, reason)

    def __post_init__(self) -> None:
        object.__setattr__(self, "libraries", MappingProxyType(dict(self.libraries)))

    def known(self) -> list[str]:
        """"hand/object" of every loaded library, sorted."""
        return sorted(f"{h}/{o}" for h, o in self.libraries)

    def __len__(self) -> int:
        return len(self.libraries)


def load_folder(folder, logger: logging.Logger = log) -> LibraryIndex:
    """Every ``*.h5`` library in ``folder`` (sorted by name: the first of a duplicate wins)."""
    folder = Path(folder)
    if not folder.is_dir():
        raise InvalidValueError("libraries folder", str(folder), "an existing folder of *.h5 "
                                "grasp libraries")
    loaded: dict[tuple[str, str], LoadedLibrary] = {}
    skipped: list[tuple[str, str]] = []
    for path in sorted(folder.glob("*.h5")):
        try:
            lib = load_library(path)
            key = (lib.hand, lib.object)
            if key in loaded:
                raise GraspdbError(f"{path}: hand {lib.hand!r}, object {lib.object!r} is "
                                   f"already served from {loaded[key].path}")
        except Exception as exc:  # noqa: BLE001 (a bad file is reported, never fatal)
            reason = str(exc) if isinstance(exc, GraspdbError) else \
                f"{path}: unreadable ({type(exc).__name__}: {exc})"
            skipped.append((str(path), reason))
            logger.warning("skipped library %s", reason)
            continue
        loaded[key] = lib
        logger.info("loaded %s/%s: %d grasps, %s, %s from %s%s", lib.hand, lib.object,
                    lib.n_grasps, f"density K={lib.density.n_components}" if lib.density
                    else "no density", f"{len(set(lib.cluster.tolist()) - {-1})} clusters",
                    path, "".join(f"; {n}" for n in lib.notes))
    return LibraryIndex(loaded, tuple(skipped))
