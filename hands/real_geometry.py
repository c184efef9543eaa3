"""The hand's real geometry, for checks that must not trust the program's own spheres.

The grasp program keeps a hand out of the object with a few collision spheres and touches it
with a pad model; both approximate the links. The verifier measures penetration with the
links' own collision meshes from the hand's description file: a dense sample of each link's
surface, carried through the forward kinematics, against the object's true surface.

Where a description is: an imported hand's own file; the built-in Barrett's published URDF
in the shared data folder (its link frames and joint names equal the built-in model's,
tests/hands/test_reference_barrett.py). The built-in iCub follows iKin, which no description
file matches, so it has none (``hand_geometry`` says so and returns None).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from functools import cached_property, lru_cache
from pathlib import Path

import numpy as np

from graspdb.errors import HandModelError

REPO = Path(__file__).resolve().parents[1]
DENSE_SPACING = 5e-4  # m: the dense samples of a link (``HandGeometry.refine``)
REFINE_RADIUS = 3e-3  # m around a coarse sample near the object: its ≈ 3 mm spacing
REFINE_MARGIN = 1e-3  # m: coarse samples up to this far outside the object seed a refinement
CHUNK = 0.01  # m: the cells a link's samples are grouped by (HandGeometry.chunks)

#: built-in hand → (description file under the shared data folder, why it matches)
BUILTIN_DESCRIPTIONS = {
    "barrett": ("hands/barrett_bh280_urdf/bh280.urdf",
                "the published BH8-280 URDF; the built-in model's link frames and joint names "
                "equal it (tests/hands/test_reference_barrett.py)"),
}
#: built-in hands without a matching description file, and why
NOT_DESCRIBED = {
    "icub": "the built-in iCub follows iKin's kinematics, which no description file matches "
            "(the iCub URDF has other joint limits and an extra middle-finger joint); import "
            "the URDF with its sidecar (hands/sidecars/icub_right_hand.yaml) instead",
}


class SharedDataError(HandModelError):
    """The shared data folder, or a file expected in it, is missing."""


def shared_data_root() -> Path:
    """$GRASPDB_SHARED_DATA, else ../shared/data next to the repository or the current
    directory; a SharedDataError naming every place looked at when none exists."""
    env = os.environ.get("GRASPDB_SHARED_DATA")
    candidates = [Path(env)] if env else []
    candidates += [REPO.parent / "shared" / "data", Path.cwd().parent / "shared" / "data"]
    for c in candidates:
        if c.is_dir():
            return c
    raise SharedDataError("shared data folder not found; looked at "
                          + ", ".join(str(c) for c in candidates)
                          + " (set GRASPDB_SHARED_DATA)")


def builtin_description(name: str) -> Path:
    """The description file of built-in hand ``name`` (SharedDataError if absent)."""
    if name not in BUILTIN_DESCRIPTIONS:
        why = NOT_DESCRIBED.get(name, f"described built-ins: {', '.join(BUILTIN_DESCRIPTIONS)}")
        raise SharedDataError(f"built-in hand {name!r} has no description file: {why}")
    path = shared_data_root() / BUILTIN_DESCRIPTIONS[name][0]
    if not path.is_file():
        raise SharedDataError(f"{path}: the {name} description file is missing")
    return path


@dataclass(frozen=True, eq=False)
class HandGeometry:
    """Surface samples of each link's collision geometry, in the link's frame (m), and the
    links' meshes (for distances to the real fingertips and the dense search)."""

    source: str  # the description file
    samples: dict  # link → (n, 3)
    meshes: dict = field(default_factory=dict)  # link → (vertices (V, 3), faces (T, 3))

    def distance_to_link(self, link: str, point) -> float:
        """Unsigned distance (m) of a link-frame point to ``link``'s real surface (nan when
        the link's mesh is not kept)."""
        if link not in self.meshes:
            return float("nan")
        import trimesh

        from graspdb.mesh_distance import MeshDistance

        tree = self._link_trees.get(link)
        if tree is None:  # built once per object and process (the arrays travel, not these)
            tree = self._link_trees[link] = MeshDistance(
                trimesh.Trimesh(*self.meshes[link], process=False))
        return float(tree.closest(np.asarray(point, float))[0][0])

    @cached_property
    def _link_trees(self) -> dict:
        return {}

    @cached_property
    def _dense_keys(self) -> dict:
        """link → its mesh's digest in _DENSE, hashed once per instance (not per check)."""
        return {k: _mesh_digest(*m) for k, m in self.meshes.items()}

    def _neighbours(self, link: str) -> tuple[np.ndarray, np.ndarray]:
        """(indptr, indices) CSR: the dense samples of ``link`` within REFINE_RADIUS of each
        of its coarse samples. Both sets are fixed in the link's frame, so the search is
        made once per link and process (the Barrett: 3.1 M pairs, 12 MB, 0.5 s for all its
        links) instead of at every check (2.6 of a passing service check's 4.3 ms)."""
        got = self._csr.get(link)
        if got is None:
            _, tree = _dense_samples(self._dense_keys[link], *self.meshes[link])
            lists = tree.query_ball_point(self.samples[link], REFINE_RADIUS)
            lengths = np.fromiter((len(x) for x in lists), np.int64, len(lists))
            indices = np.fromiter((i for x in lists for i in x), np.int32, int(lengths.sum()))
            got = self._csr[link] = (np.r_[0, np.cumsum(lengths)], indices)
        return got

    def prepare_refine(self) -> None:
        """Find every link's neighbours now (``_neighbours``), not at the first refine."""
        for k in self.samples:
            if k in self.meshes:
                self._neighbours(k)

    @cached_property
    def _csr(self) -> dict:
        return {}

    @cached_property
    def chunks(self) -> dict:
        """link → (label (n,) of each sample, centres (C, 3) m, radii (C,) m), link frame:
        the samples grouped by CHUNK-sized cells, each group inside its ball (a point
        farther than d + radius from the object has none of the group's samples within
        d of it)."""
        out = {}
        for k, v in self.samples.items():
            v = np.asarray(v, float).reshape(-1, 3)
            if not len(v):
                continue
            _, label = np.unique(np.floor(v / CHUNK).astype(np.int64), axis=0,
                                 return_inverse=True)
            label = label.ravel()
            lo = np.full((label.max() + 1, 3), np.inf)
            hi = np.full((label.max() + 1, 3), -np.inf)
            np.minimum.at(lo, label, v)
            np.maximum.at(hi, label, v)
            centres = (lo + hi) / 2
            radii = np.zeros(len(centres))
            np.maximum.at(radii, label, np.linalg.norm(v - centres[label], axis=1))
            out[k] = (label, centres, radii)
        return out

    @cached_property
    def chunk_table(self) -> tuple:
        """``chunks`` of every link at once: (links (L,), centres (C, 3), radii (C,), each
        group's link index (C,), each sample's group index (N,) in ``samples`` order)."""
        links = [k for k in self.samples if k in self.chunks]
        centres, radii, owner, label, start = [], [], [], [], 0
        for i, k in enumerate(links):
            lab, c, r = self.chunks[k]
            centres.append(c)
            radii.append(r)
            owner.append(np.full(len(r), i))
            label.append(lab + start)
            start += len(r)
        if not links:
            return (), np.zeros((0, 3)), np.zeros(0), np.zeros(0, int), np.zeros(0, int)
        return (tuple(links), np.vstack(centres), np.concatenate(radii), np.concatenate(owner),
                np.concatenate(label))

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        for made in ("_link_trees", "_dense_keys", "chunks", "chunk_table", "_csr"):
            # remade in the process that uses them
            state.pop(made, None)
        return state

    def refine(self, link_frames: dict, seeds: np.ndarray, links=(),
               radius: float = REFINE_RADIUS) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Dense samples (M, 3) of the kept links' meshes, in the frame of
        ``link_frames``, within ``radius`` m of the ``seeds`` (N,) bool over
        ``points(link_frames)`` of the same link; the link (M,) of each, and whether it is
        one of ``links`` (M,) bool: where a coarse sample came near the object, the dense
        ones around it.

        Why: the deepest point of a fingertip's rim lies between samples 3 mm apart
        (measured on Barrett grasps of the YCB mug: 0.43 mm deep by the coarse samples,
        1.31 mm by a 0.5 mm sample of the same fingertip), and so does a can's rim
        pressed into a flat phalanx (Allegro on the YCB soup can: 1.97 mm into a distal
        link whose coarse samples were at most 0.02 mm inside)."""
        out, owners, counts, start, links = [], [], [], 0, set(links)
        for k, v in self.samples.items():
            if k not in link_frames:
                continue
            s = seeds[start:start + len(v)]
            start += len(v)
            if k not in self.meshes or not np.any(s):
                continue
            dense, tree = _dense_samples(self._dense_keys[k], *self.meshes[k])
            R, o = (np.asarray(a, float) for a in link_frames[k])
            if radius != REFINE_RADIUS:
                near = np.unique(np.concatenate(tree.query_ball_point(v[s], radius))
                                 .astype(int))
                moved = dense[near] @ R.T + o.ravel()
            elif (kernel := _refine_kernel()) is not None:
                # compiled: the union of the neighbours found once and the transform, in
                # one pass
                indptr, indices = self._neighbours(k)
                near, moved = kernel.near_points(indptr, indices, np.flatnonzero(s), dense,
                                                 np.ascontiguousarray(R),
                                                 np.ascontiguousarray(o.ravel()))
            else:  # the neighbours of every coarse sample, found once
                near = _rows(self._neighbours(k), np.flatnonzero(s), len(dense))
                moved = dense[near] @ R.T + o.ravel()
            if not len(near):
                continue
            out.append(moved)
            owners.append(k)
            counts.append(len(near))
        if not out:
            return np.zeros((0, 3)), np.zeros(0, dtype=object), np.zeros(0, bool)
        # the links of the points by one repeat, not an object array filled per link (a
        # tenth of a service check's refinement)
        return (np.vstack(out), np.repeat(np.array(owners, dtype=object), counts),
                np.repeat(np.array([k in links for k in owners], bool), counts))

    @property
    def n_points(self) -> int:
        return sum(len(v) for v in self.samples.values())

    def points(self, link_frames: dict, where: np.ndarray | None = None) -> np.ndarray:
        """Every sample (N, 3) in the frame of ``link_frames`` (link → (R, p)), or only
        those ``where`` (N,) bool over them is True (the service's check moves the 3 % of
        the Barrett's 24k samples that can be near the object, not all)."""
        out, start = [], 0
        for k, v in self.samples.items():
            if k not in link_frames:
                continue
            if where is not None:
                v, start = v[where[start:start + len(v)]], start + len(v)
                if not len(v):
                    continue
            out.append(v @ np.asarray(link_frames[k][0]).T
                       + np.asarray(link_frames[k][1]).ravel())
        return np.vstack(out) if out else np.zeros((0, 3))

    def point_links(self, link_frames: dict) -> np.ndarray:
        """The link (N,) of each of ``points(link_frames)``, in the same order."""
        kept = [k for k in self.samples if k in link_frames]
        return np.repeat(np.array(kept, dtype=object), [len(self.samples[k]) for k in kept])

    def on_links(self, link_frames: dict, links) -> np.ndarray:
        """(N,) bool: whether each of ``points(link_frames)`` lies on one of ``links`` (one
        test per link, not per point: the Allegro has 15k samples)."""
        kept, links = [k for k in self.samples if k in link_frames], set(links)
        return np.repeat(np.array([k in links for k in kept], bool),
                         [len(self.samples[k]) for k in kept])


_DENSE: dict = {}  # mesh digest → (samples, their KD-tree): per process, not pickled


@lru_cache(maxsize=1)
def _refine_kernel():
    """hands/refine_kernel.py where numba is installed, else None: the numpy below."""
    try:
        from graspdb.hands import refine_kernel
    except ModuleNotFoundError:
        return None
    return refine_kernel


def _rows(csr: tuple[np.ndarray, np.ndarray], rows: np.ndarray, size: int) -> np.ndarray:
    """The sorted union of CSR ``rows``' column indices (columns < ``size``)."""
    indptr, indices = csr
    starts, ends = indptr[rows], indptr[rows + 1]
    lengths = ends - starts
    if not lengths.sum():
        return np.zeros(0, int)
    # every row's positions in ``indices``, without a loop over the rows; the union by a
    # mask over the columns (np.unique sorts: twice the time here)
    offsets = np.repeat(starts - np.r_[0, np.cumsum(lengths)[:-1]], lengths)
    mask = np.zeros(size, bool)
    mask[indices[offsets + np.arange(lengths.sum())]] = True
    return np.flatnonzero(mask)


def _mesh_digest(vertices: np.ndarray, faces: np.ndarray) -> str:
    import hashlib

    return hashlib.sha1(np.ascontiguousarray(vertices).tobytes()
                        + np.ascontiguousarray(faces).tobytes()).hexdigest()


def _dense_samples(key: str, vertices: np.ndarray, faces: np.ndarray):
    """(samples (n, 3), cKDTree) of a link mesh (``key`` its _mesh_digest): one random
    sample per DENSE_SPACING² (the largest gap between them about twice that on a
    fingertip, where a rim of 2 mm radius then bulges < 0.1 mm between samples; trimesh's
    evenly spread sampling costs 10× more) and every vertex. Made once per mesh and process
    (the geometry travels to the workers without them)."""
    import trimesh
    from scipy.spatial import cKDTree

    if key not in _DENSE:
        mesh = trimesh.Trimesh(vertices, faces, process=False)
        n = int(np.clip(mesh.area / DENSE_SPACING ** 2, 200, 100_000))
        pts, _ = trimesh.sample.sample_surface(mesh, n, seed=1)
        dense = np.vstack([np.asarray(pts, float), np.asarray(vertices, float)])
        _DENSE[key] = (dense, cKDTree(dense))
    return _DENSE[key]


def sample_links(meshes: dict, source: str, spacing: float = 0.003,
                 max_per_link: int = 5000, keep: tuple[str, ...] = ()) -> HandGeometry:
    """Samples about ``spacing`` m apart (by area) on each link mesh (link → trimesh); the
    meshes of the ``keep`` links are kept whole. The cap is high enough for a palm: at 800
    the Allegro's palm box (0.039 m²) got samples 7 mm apart, and a banana grasp whose palm
    MuJoCo found 1.3 mm inside the object (it pushed 55 N and dropped it) passed; at 5000
    (3 mm) it is refused, the other 72 Allegro grasps of the banana, cracker box and mustard
    bottle libraries still pass (the Allegro's samples 11,505 → 15,152)."""
    import trimesh

    samples = {}
    for link, mesh in meshes.items():
        if mesh is None or len(mesh.faces) == 0:
            continue
        n = int(np.clip(mesh.area / spacing ** 2, 50, max_per_link))
        pts, _ = trimesh.sample.sample_surface(mesh, n, seed=0)
        samples[link] = np.vstack([np.asarray(pts, float), np.asarray(mesh.vertices, float)
                                   [:: max(1, len(mesh.vertices) // n)]])
    kept = {k: (np.asarray(meshes[k].vertices, float), np.asarray(meshes[k].faces, np.int64))
            for k in keep if meshes.get(k) is not None}
    return HandGeometry(source, samples, kept)


@lru_cache(maxsize=8)
def _from_file(path: str, links: tuple[str, ...]) -> HandGeometry:
    from graspdb.hands.assemble import load_description

    desc = load_description(path)
    return sample_links({k: desc.link_mesh(k) for k in links}, path, keep=links)


def hand_geometry(hand, description: str | Path | None = None) -> HandGeometry | None:
    """The real geometry of ``hand`` (a HandModel): from ``description`` when given (an
    imported hand's file), else the built-in's description file; None for a built-in that
    has none (the iCub). Raises SharedDataError when a described built-in's file is missing.
    """
    if description is None:
        if hand.name in NOT_DESCRIBED:
            return None
        description = builtin_description(hand.name)
    return _from_file(str(Path(description).resolve()), tuple(hand.links))
