"""K-means grasp types (paper §8.1): k recovered on synthetic features, the table, edge cases."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.metrics import adjusted_rand_score

from graspdb.builder.clustering import (FEATURE_UNITS, UNITS, cluster_features, cluster_rows,
                                        hand_max_torque)
from graspdb.hands import load_hand


def blobs(sizes, D=17, spread=0.05, seed=0):
    rng = np.random.default_rng(seed)
    centres = rng.normal(0.0, 1.0, (len(sizes), D))
    X = np.concatenate([c + spread * rng.normal(size=(n, D)) for c, n in zip(centres, sizes)])
    truth = np.repeat(np.arange(len(sizes)), sizes)
    return X, truth


@pytest.mark.parametrize("sizes", [(40, 30, 20, 10), (25, 25), (12, 12, 12, 12, 12, 12, 12)])
def test_known_clusters_are_recovered(sizes):
    X, truth = blobs(sizes)
    tau = np.linspace(1.0, 2.0, len(X))
    c = cluster_features(X, tau, np.full(len(X), 0.1), max_torque=5.76)
    assert c.k == len(sizes)
    assert adjusted_rand_score(truth, c.labels) == 1.0
    assert max(c.silhouette, key=c.silhouette.get) == len(sizes)
    sizes_out = c.table["size"]
    assert sizes_out.sum() == len(X) and list(sizes_out) == sorted(sizes_out, reverse=True)
    assert set(c.table) == set(FEATURE_UNITS)
    for k, rep in enumerate(c.representatives):
        members = c.labels == k
        assert c.labels[rep] == k
        assert c.table["min_torque_objective"][k] == tau[members].min()
        assert c.table["mean_torque_objective"][k] == pytest.approx(tau[members].mean())
        assert c.table["normalised_quality"][k] == pytest.approx(tau[members].min() / 5.76)
    assert c.method["k"] == len(sizes) and "silhouette" in c.method["k_criterion"]


def test_reproducible_and_scale_free():
    X, _ = blobs((20, 20, 20), seed=3)
    a = cluster_features(X, np.ones(60), np.ones(60), 1.0)
    b = cluster_features(X * [1e-3] * 17 + 5.0, np.ones(60), np.ones(60), 1.0)  # standardised
    np.testing.assert_array_equal(a.labels, b.labels)
    np.testing.assert_array_equal(a.representatives, b.representatives)


def test_few_grasps_form_one_cluster():
    for n in (1, 3, 5):
        X, _ = blobs((n,))
        c = cluster_features(X, np.arange(n) + 1.0, np.ones(n), 2.0)
        assert c.k == 1 and (c.labels == 0).all() and c.table["size"][0] == n
        assert c.table["normalised_quality"][0] == pytest.approx(0.5)
    c = cluster_features(np.zeros((0, 17)), [], [], 1.0)
    assert c.k == 0 and len(c.labels) == 0 and c.table["size"].shape == (0,)
    same = cluster_features(np.ones((9, 17)), np.ones(9), np.ones(9), 1.0)  # identical grasps
    assert same.k == 1


def test_copies_count_once_and_share_their_grasps_label():
    # three blobs of 12 distinct grasps; the first blob's grasps are each stored 6 times
    # more, as a start that held in many cells is: counted per row, the first blob would
    # weigh 84 against 12 and 12
    X, truth = blobs((12, 12, 12), seed=5)
    tau = np.linspace(1.0, 2.0, 36)
    groups = np.arange(36)
    extra = np.repeat(np.arange(12), 6)  # rows of the copies
    rows = np.concatenate([np.arange(36), extra])
    rng = np.random.default_rng(1)
    order = rng.permutation(len(rows))  # copies anywhere among the rows
    rows, X_rows = rows[order], X[rows[order]]
    _, groups = np.unique(rows, return_inverse=True)
    c = cluster_rows(X_rows, tau[rows], np.full(len(rows), 0.1), 5.76, groups)
    distinct = cluster_features(X, tau, np.full(36, 0.1), 5.76)
    assert c.k == distinct.k == 3 and set(c.table) == set(UNITS)
    assert adjusted_rand_score(truth[rows], c.labels) == 1.0
    for g in np.unique(groups):  # every copy carries its grasp's label
        assert len(set(c.labels[groups == g])) == 1
    assert sorted(c.table["distinct"]) == [12, 12, 12]
    assert c.table["size"].sum() == len(rows) and sorted(c.table["size"]) == [12, 12, 84]
    for k, rep in enumerate(c.representatives):
        assert c.labels[rep] == k
        members = np.unique(rows[c.labels == k])  # statistics over distinct grasps
        assert c.table["mean_torque_objective"][k] == pytest.approx(tau[members].mean())
        assert c.table["min_torque_objective"][k] == tau[members].min()
    assert c.method["n_grasps"] == 36 and c.method["n_rows"] == len(rows)
    empty = cluster_rows(np.zeros((0, 17)), [], [], 1.0, np.zeros(0, int))
    assert empty.k == 0 and len(empty.labels) == 0 and empty.table["size"].shape == (0,)


def test_the_papers_normaliser():
    assert hand_max_torque(load_hand("barrett")) == pytest.approx(5.76)  # 3 × 1.92 N·m
    assert hand_max_torque(load_hand("icub")) == pytest.approx(3 * 0.0215)
