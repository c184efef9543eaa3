"""Grasp types: K-means clusters of a library's verified grasps (paper §8.1).

Features: ``runtime.features.encode`` — palm position (m), the continuous 6-D rotation
(first two columns of R, identical for q and −q) and every joint angle (rad) — each
standardised to zero mean and unit variance (a constant feature, e.g. a held joint, keeps
scale 1), so metres, unit vectors and radians weigh alike.

k is chosen by the mean silhouette coefficient over k = 2 … min(20, N // 3) (at least three
grasps per cluster on average), the largest wins and ties (to 1e-9) go to the smaller k; with
N < 4, or no k in that range, all grasps form one cluster. The paper chose 11 (Barrett) and
20 (iCub) by eye. K-means: scikit-learn, k-means++ with 10 initialisations, random_state 0,
so a library's clusters are reproducible.

Clusters are numbered by size (largest first; ties: lower minimal torque first). The
representative is the member nearest its centroid (standardised space). Per cluster: size,
mean and minimal torque objective Σ|τ| (N·m), the representative's, mean Ferrari–Canny ε,
and the paper's normalised quality (Tables 2–3): the cluster's quality — its minimal joint
torque Σ|τ| to lift the object, lower is better — divided by the maximal joint torque the hand
can apply, F × τ_max (Barrett: 3 × 1.92 = 5.76 N·m, so the paper's 4.80 N·m is 0.83).

A library's rows are clustered as distinct grasps (``cluster_rows``): a start that holds in
several (μ, weight) cells is stored once per cell, often as the same grasp (builder/copies.py),
and K-means, the silhouette and the statistics count it once; its copies share its label.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from threadpoolctl import threadpool_limits

K_MAX = 20
RANDOM_STATE = 0
N_INIT = 10
#: cluster_features' columns (size: its grasps)
FEATURE_UNITS = {"size": "1", "mean_torque_objective": "N·m", "min_torque_objective": "N·m",
                 "representative_torque_objective": "N·m", "mean_epsilon": "1",
                 "normalised_quality": "1"}
#: a library's /clusters columns (cluster_rows: size counts rows, distinct the grasps)
UNITS = {"size": "1", "distinct": "1", **{k: v for k, v in FEATURE_UNITS.items() if k != "size"}}


@dataclass(frozen=True, eq=False)
class Clustering:
    labels: np.ndarray  # (N,) cluster of each grasp
    representatives: np.ndarray  # (K,) grasp row of each cluster's representative
    table: dict  # column → (K,) array (FEATURE_UNITS, or UNITS from cluster_rows)
    method: dict  # how (method_json)
    silhouette: dict  # k → mean silhouette

    @property
    def k(self) -> int:
        return len(self.representatives)


def hand_max_torque(hand) -> float:
    """F × τ_max (N·m): the paper's normaliser (per-finger limit; the largest joint limit)."""
    return float(len(hand.contacts) * np.max(hand.tau_max))


def _kmeans(Z: np.ndarray, k: int, random_state: int):
    from sklearn.cluster import KMeans

    return KMeans(n_clusters=k, n_init=N_INIT, random_state=random_state).fit(Z)


def choose_k(Z: np.ndarray, random_state: int = RANDOM_STATE) -> tuple[int, dict, object]:
    """(k, {k: silhouette}, fitted KMeans or None) by the criterion above."""
    from sklearn.metrics import silhouette_score

    N = len(Z)
    scores, fits = {}, {}
    distinct = len(np.unique(Z.round(12), axis=0))  # more clusters than points: pointless
    for k in range(2, min(K_MAX, N // 3, distinct) + 1):
        km = _kmeans(Z, k, random_state)
        n_labels = len(np.unique(km.labels_))
        if 2 <= n_labels < N:  # silhouette is defined (duplicate points can merge clusters)
            scores[k], fits[k] = float(silhouette_score(Z, km.labels_)), km
    if not scores:
        return 1, scores, None
    best = max(scores.values())
    k = min(k for k, s in scores.items() if s >= best - 1e-9)
    return k, scores, fits[k]


def cluster_features(features, torque_objective, epsilon, max_torque: float,
                     random_state: int = RANDOM_STATE) -> Clustering:
    """Clusters of N grasps' (N, D) raw features (see the module's criterion)."""
    from graspdb.runtime.features import FeatureScaling

    X = np.asarray(features, float)
    tau, eps = np.asarray(torque_objective, float), np.asarray(epsilon, float)
    N = len(X)
    method = {"algorithm": "k-means (scikit-learn, k-means++)", "n_init": N_INIT,
              "random_state": random_state,
              "features": "runtime.features.encode: palm position | 6-D rotation | joint "
                          "angles, each standardised",
              "k_criterion": f"max mean silhouette over k = 2..min({K_MAX}, N // 3), ties to "
                             "the smaller k; one cluster if N < 4",
              "representative": "member nearest its centroid (standardised)",
              "normalised_quality": "min torque objective / (F × τ_max)",
              "hand_max_torque_Nm": max_torque, "n_grasps": N}
    if N == 0:
        empty = {k: np.zeros(0, np.int64 if k == "size" else float) for k in FEATURE_UNITS}
        return Clustering(np.zeros(0, np.int64), np.zeros(0, np.int64), empty,
                          {**method, "k": 0, "silhouette": {}}, {})
    Z = FeatureScaling.fit(X).transform(X)
    with threadpool_limits(limits=1):
        k, scores, km = choose_k(Z, random_state) if N >= 4 else (1, {}, None)
    raw = km.labels_ if km is not None else np.zeros(N, np.int64)
    ids = np.unique(raw)
    order = sorted(ids, key=lambda c: (-np.sum(raw == c), tau[raw == c].min()))
    labels = np.empty(N, np.int64)
    for new, old in enumerate(order):
        labels[raw == old] = new
    reps, rows = [], {c: [] for c in FEATURE_UNITS}
    for c in range(len(order)):
        members = np.flatnonzero(labels == c)
        centre = Z[members].mean(axis=0)
        rep = int(members[np.argmin(((Z[members] - centre) ** 2).sum(axis=1))])
        reps.append(rep)
        t = tau[members]
        for name, v in (("size", len(members)), ("mean_torque_objective", t.mean()),
                        ("min_torque_objective", t.min()),
                        ("representative_torque_objective", tau[rep]),
                        ("mean_epsilon", eps[members].mean()),
                        ("normalised_quality", t.min() / max_torque)):
            rows[name].append(v)
    table = {n: np.asarray(v, np.int64 if n == "size" else float) for n, v in rows.items()}
    method.update(k=len(order), silhouette={str(a): b for a, b in scores.items()})
    return Clustering(labels, np.asarray(reps, np.int64), table, method, scores)


def cluster_rows(features, torque_objective, epsilon, max_torque: float, groups,
                 random_state: int = RANDOM_STATE) -> Clustering:
    """Clusters of a library's N rows, of which rows in one copy group (``groups``, (N,)
    int, builder/copies.py) are one grasp: K-means and its statistics see each distinct
    grasp once (a start that held in three cells must not weigh three times); every row
    gets its grasp's label; the representative is a row; ``size`` counts rows (so that the
    sizes add up to the labels) and ``distinct`` the distinct grasps."""
    from graspdb.builder.copies import first_of_groups

    groups = np.asarray(groups, int)
    X, tau = np.asarray(features, float), np.asarray(torque_objective, float)
    first = first_of_groups(groups)
    c = cluster_features(X[first], tau[first], np.asarray(epsilon, float)[first], max_torque,
                         random_state)
    labels = c.labels[groups]
    table = {"size": np.bincount(labels, minlength=c.k).astype(np.int64),
             "distinct": c.table["size"], **{k: v for k, v in c.table.items() if k != "size"}}
    method = {**c.method, "n_grasps": len(first), "n_rows": len(groups),
              "rows": "one per distinct grasp (builder/copies.py); copies take its label"}
    return Clustering(labels, first[c.representatives], table, method, c.silhouette)


def cluster_library(lib, hand) -> Clustering:
    """Cluster the verified grasps of an "a"-mode library and write /clusters."""
    from graspdb.builder.copies import table_groups
    from graspdb.runtime.features import encode

    g = lib.grasps()
    J = len(g.joint_names)
    feats = encode(g.palm_position.reshape(-1, 3), g.palm_quaternion_xyzw.reshape(-1, 4),
                   g.joint_positions.reshape(-1, J))
    c = cluster_rows(feats, g.torque_objective, g.epsilon, hand_max_torque(hand),
                     table_groups(g))
    lib.write_clusters(c.labels, c.representatives, c.table, c.method, UNITS)
    return c
