"""The read half of GraspLibrary: tables, single rows, the models, summaries."""

from __future__ import annotations

import json
from collections import Counter
from contextlib import contextmanager
from pathlib import Path

import h5py
import numpy as np

from graspdb.databases import groups, models
from graspdb.databases.records import NOT_ATTEMPTED
from graspdb.databases.rows import (GraspTable, TrialTable, grasp_dict, read_table, row_of)
from graspdb.databases.schema import (GRASP_COLUMNS, RESERVED_GROUPS, SCHEMA, TRIAL_COLUMNS,
                              LibraryError, check_library)
from graspdb.hands.model import HandModel
from graspdb.objects.base import ImplicitSurface


def open_checked(path: Path) -> h5py.File:
    """The library at ``path`` opened read-only, or a LibraryError saying what is wrong."""
    if not path.is_file():
        raise LibraryError(f"{path}: no such grasp library file (GraspLibrary.create makes one)")
    if not h5py.is_hdf5(path):
        raise LibraryError(f"{path}: not an HDF5 file; valid: an HDF5 grasp library of schema "
                           f"{SCHEMA!r}")
    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        raise LibraryError(f"{path}: unreadable HDF5 file ({exc})") from exc
    try:
        check_library(f, path)
    except BaseException:
        f.close()
        raise
    return f


class LibraryReader:
    """Mixin of GraspLibrary. Mode "r" reads the file it holds open (a snapshot); mode "a"
    checkpoints the journaled rows first, so that a read sees every appended trial."""

    path: Path
    joint_names: tuple[str, ...]
    finger_names: tuple[str, ...]

    @contextmanager
    def _file(self):
        if self._closed:
            raise LibraryError(f"{self.path}: the library is closed")
        if self._h5 is not None:
            yield self._h5
        else:
            self.checkpoint()
            with open_checked(self.path) as f:
                yield f

    def __len__(self) -> int:
        """Number of trials."""
        return len(self._keys)

    @property
    def n_grasps(self) -> int:
        """Number of verified grasps."""
        return self._n_grasps + sum(r["grasp"] is not None for r in self._pending)

    def completed_keys(self) -> set[str]:
        """Keys of every recorded trial, failures included: what a resumed build skips."""
        return set(self._keys)

    def trials(self) -> TrialTable:
        with self._file() as f:
            return TrialTable(**read_table(f["trials"], TRIAL_COLUMNS))

    def grasps(self) -> GraspTable:
        with self._file() as f:
            return GraspTable(**read_table(f["grasps"], GRASP_COLUMNS,
                                           joint_names=self.joint_names,
                                           finger_names=self.finger_names))

    def _check_row(self, i: int, n: int, what: str) -> int:
        if not isinstance(i, int | np.integer) or not 0 <= i < n:
            raise LibraryError(f"{what} row {i!r}; valid: 0..{n - 1} ({n} rows)")
        return int(i)

    def trial(self, i: int) -> dict:
        """Row ``i`` of /trials as plain values."""
        with self._file() as f:
            return row_of(f["trials"], TRIAL_COLUMNS, self._check_row(i, len(self), "trial"))

    def grasp(self, i: int) -> dict:
        """Verified grasp ``i`` as its JSON document (databases.rows.grasp_dict)."""
        with self._file() as f:
            g = row_of(f["grasps"], GRASP_COLUMNS, self._check_row(i, self.n_grasps, "grasp"))
            t = row_of(f["trials"], TRIAL_COLUMNS, g["trial"])
        return grasp_dict(t, g, self.joint_names, self.finger_names)

    def verdict(self, i: int) -> dict:
        """The verifier's verdict on trial ``i``: the document its ``to_dict()`` gave
        (builder.verify.Verdict.from_dict rebuilds it)."""
        return json.loads(self.trial(i)["verdict_json"])

    def hand_model(self) -> HandModel:
        """The hand, rebuilt from /hand model_json (same kinematics, limits, couplings)."""
        with self._file() as f:
            return models.read_hand(f["hand"], self.path)

    def surface(self) -> ImplicitSurface:
        """The object's implicit surface, rebuilt from /object model_json (same g)."""
        with self._file() as f:
            return models.read_surface(f["object"], self.path)

    def truth_mesh(self) -> tuple[np.ndarray, np.ndarray] | None:
        """(vertices (V, 3) m, faces (T, 3)), object frame: the mesh the verifier checked
        the grasps against (/object/truth_mesh), or None where the library holds none."""
        with self._file() as f:
            return models.read_truth_mesh(f["object"], self.path)

    def has_truth_mesh(self) -> bool:
        """Whether the library holds /object/truth_mesh, without reading (or checking) it:
        an up-to-date build asks only this."""
        with self._file() as f:
            return models.TRUTH_MESH in f["object"]

    def centre_of_mass(self) -> np.ndarray:
        """(3,) m, object frame: where the object's weight acts (/object centre_of_mass_m;
        the origin for a library written before it was recorded)."""
        with self._file() as f:
            return models.read_centre_of_mass(f["object"], self.path)

    def attrs(self) -> dict:
        """The root attributes (schema, versions, times, state, names, counts)."""
        with self._file() as f:
            return dict(f.attrs)

    def spec(self) -> dict:
        """The build spec given to create."""
        return json.loads(self.attrs()["spec_json"])

    def input_hashes(self) -> dict[str, str]:
        """Input name -> sha256, as given to create."""
        return json.loads(self.attrs()["input_hashes_json"])

    def clusters(self) -> groups.ClusterTable:
        with self._file() as f:
            return groups.read_clusters(f, self.path)

    def read_group(self, name: str) -> tuple[dict, dict]:
        """(arrays, attributes) of a group written by write_group."""
        with self._file() as f:
            return groups.read_group(f, name, self.path)

    def summary(self) -> dict:
        """Counts for a report: trials and verified grasps per (μ, weight), failed checks."""
        t = self.trials()
        with self._file() as f:
            a = dict(f.attrs)
            kind = str(f["object"].attrs["kind"])
            n_clusters = int(f["clusters"].attrs["n_clusters"]) if "clusters" in f else None
            extra = sorted(k for k in f if k not in RESERVED_GROUPS)
        cells = Counter(zip(t.mu.tolist(), t.weight.tolist()))
        won = Counter(zip(t.mu[t.verified].tolist(), t.weight[t.verified].tolist()))
        failed = Counter(c for s in t.failed_checks for c in s.split(",") if c)
        solved = t.status != NOT_ATTEMPTED  # the medians leave out trials that took no time
        return {
            "path": str(self.path), "schema": a["schema"], "state": a["state"],
            "software_version": a["software_version"], "created_utc": a["created_utc"],
            "modified_utc": a["modified_utc"], "hand": a["hand"], "object": a["object"],
            "object_kind": kind, "n_trials": len(t), "n_grasps": int(t.verified.sum()),
            "cells": [{"mu": mu, "weight_N": w, "trials": n, "verified": won[(mu, w)]}
                      for (mu, w), n in sorted(cells.items())],
            "failed_checks": dict(failed.most_common()),
            "n_not_attempted": int(np.sum(~solved)),
            "solve_time_s_median": (float(np.median(t.solve_time_s[solved]))
                                    if solved.any() else None),
            "n_clusters": n_clusters, "groups": extra,
        }
