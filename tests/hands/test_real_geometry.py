"""hands/real_geometry.py on the Barrett's URDF meshes (../shared/data): its samples' groups
lie in their balls, and the refinement's neighbours found once are those the search finds
at every call."""

import numpy as np
import pytest


@pytest.fixture(scope="module")
def geometry(shared_data):
    from graspdb.hands.real_geometry import hand_geometry
    from graspdb.hands.registry import load_hand

    return hand_geometry(load_hand("barrett"))


def test_each_group_of_samples_lies_in_its_ball_and_cell(geometry):
    from graspdb.hands.real_geometry import CHUNK

    assert geometry.chunks.keys() == geometry.samples.keys()
    for k, (label, c, r) in geometry.chunks.items():
        v = geometry.samples[k]
        assert len(label) == len(v) and set(label) == set(range(len(c)))
        assert np.all(np.linalg.norm(v - c[label], axis=1) <= r[label] + 1e-12)
        assert np.all(r <= np.sqrt(3) * CHUNK / 2 + 1e-12)  # a cell's half diagonal


def test_the_neighbours_found_once_are_the_searchs(geometry):
    """For random seeds on every link with a mesh: the CSR rows' union (refine's path at
    REFINE_RADIUS) is exactly cKDTree.query_ball_point's at every call."""
    from graspdb.hands.real_geometry import REFINE_RADIUS, _dense_samples, _rows

    rng = np.random.default_rng(0)
    for k in geometry.meshes:
        v = geometry.samples[k]
        seeds = np.flatnonzero(rng.uniform(size=len(v)) < 0.02)
        dense, tree = _dense_samples(geometry._dense_keys[k], *geometry.meshes[k])
        want = np.unique(np.concatenate([np.asarray(x, int) for x in
                                         tree.query_ball_point(v[seeds], REFINE_RADIUS)]
                                        + [np.zeros(0, int)]))
        np.testing.assert_array_equal(_rows(geometry._neighbours(k), seeds, len(dense)), want)
        assert len(_rows(geometry._neighbours(k), np.zeros(0, int), len(dense))) == 0


def test_the_compiled_refinement_is_numpys(geometry):
    """hands/refine_kernel.py's near_points, where numba is installed: the same union of
    CSR rows as _rows and the same points as numpy's transform of them, for random seeds
    and link frames on every link with a mesh (none seeded too)."""
    pytest.importorskip("numba")
    from graspdb.hands.real_geometry import _dense_samples, _rows
    from graspdb.hands.refine_kernel import near_points

    rng = np.random.default_rng(1)
    for k in geometry.meshes:
        v = geometry.samples[k]
        dense, _ = _dense_samples(geometry._dense_keys[k], *geometry.meshes[k])
        indptr, indices = geometry._neighbours(k)
        R = np.linalg.qr(rng.normal(size=(3, 3)))[0]  # a random orthonormal frame
        o = rng.normal(size=3) * 0.1
        for share in (0.0, 0.02, 0.3):
            seeds = np.flatnonzero(rng.uniform(size=len(v)) < share)
            near, moved = near_points(indptr, indices, seeds, dense, R, o)
            want = _rows((indptr, indices), seeds, len(dense))
            np.testing.assert_array_equal(near, want)
            np.testing.assert_allclose(moved, dense[want] @ R.T + o, rtol=0, atol=1e-15)


def test_refine_at_another_radius_still_searches(geometry):
    from graspdb.hands.real_geometry import REFINE_RADIUS

    k = next(iter(geometry.meshes))
    frames = {k: (np.eye(3), np.zeros(3))}
    seeds = np.zeros(len(geometry.samples[k]), bool)
    seeds[:3] = True
    near, _, _ = geometry.refine(frames, seeds, radius=REFINE_RADIUS)
    wide, _, _ = geometry.refine(frames, seeds, radius=2 * REFINE_RADIUS)
    assert 0 < len(near) < len(wide)


def test_points_where_are_the_chosen_rows_of_every_point(geometry):
    """points(frames, where) is points(frames)[where], for frames of a subset of the links
    too, and an empty choice gives no points."""
    from graspdb.hands.registry import load_hand
    from graspdb.runtime.hand_chain import chain_points

    hand = load_hand("barrett")
    hp = chain_points(hand, np.array([0.0, 0.0, 0.1]), np.array([0.0, 0.0, 0.0, 1.0]),
                      np.full(len(hand.revolute_joints), 0.3))
    rng = np.random.default_rng(0)
    for frames in (hp.link_frames, dict(list(hp.link_frames.items())[::2])):
        every = geometry.points(frames)
        where = rng.uniform(size=len(every)) < 0.05
        np.testing.assert_array_equal(geometry.points(frames, where=where), every[where])
        assert geometry.points(frames, where=np.zeros(len(every), bool)).shape == (0, 3)
