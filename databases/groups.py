"""Groups written after the build: /clusters and free slots such as /density.

Both are validated here, before anything touches the file, so that a bad argument leaves the
library as it was.
"""

from __future__ import annotations

import json
import re
from collections.abc import Mapping
from dataclasses import dataclass
from datetime import datetime, timezone

import h5py
import numpy as np

from graspdb.databases.schema import RESERVED_GROUPS, STR, LibraryError

_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*")


@dataclass(frozen=True, eq=False)
class ClusterTable:
    """Cluster labels of the grasps and one row per cluster."""

    labels: np.ndarray  # (N,) int, cluster of each /grasps row, -1 = none
    representative: np.ndarray  # (K,) int, /grasps row of each cluster's representative
    columns: dict  # name -> (K,) array, e.g. size, mean_torque_objective, normalised_quality
    method: dict  # how the clusters were made (method_json)
    n_grasps: int  # grasps in the library when the clusters were written

    def __len__(self) -> int:
        return len(self.representative)


def _dataset_array(name: str, value) -> np.ndarray:
    a = np.asarray(value)
    if a.dtype.kind == "U":
        return a.astype(object)
    if a.dtype.kind not in "biuf":
        raise LibraryError(f"array {name!r} has dtype {a.dtype}; valid: bool, integer, float "
                           "or str arrays")
    return a


def _store(group: h5py.Group, name: str, a: np.ndarray, units: str = "") -> None:
    ds = group.create_dataset(name, data=a, dtype=STR if a.dtype == object else a.dtype)
    if units:
        ds.attrs["units"] = units


def _attr_value(name: str, value):
    if isinstance(value, str | bool | int | float | np.generic):
        return value
    a = np.asarray(value) if isinstance(value, list | tuple | np.ndarray) else None
    if a is None or a.dtype.kind not in "biufU" or a.ndim > 2:
        raise LibraryError(f"attribute {name!r} = {value!r}; valid: str, bool, int, float or a "
                           "numeric array (JSON-encode anything else into a str)")
    return a.tolist() if a.dtype.kind == "U" else a  # h5py stores a list of str as strings


def cluster_writer(labels, representatives, table: Mapping, method: dict | None,
                   units: Mapping | None, n_grasps: int):
    """Check the clustering of ``n_grasps`` grasps; return the edit that writes it."""
    labels = np.asarray(labels)
    reps = np.asarray(representatives)
    if labels.shape != (n_grasps,) or (n_grasps and labels.dtype.kind not in "iu"):
        raise LibraryError(f"cluster labels: shape {labels.shape}, dtype {labels.dtype}; "
                           f"valid: ({n_grasps},) integers, one per grasp, -1 for none")
    if reps.ndim != 1 or (reps.size and reps.dtype.kind not in "iu"):
        raise LibraryError(f"representatives: shape {reps.shape}; valid: (K,) grasp rows")
    K = len(reps)
    if labels.size and (labels.min() < -1 or labels.max() >= K):
        raise LibraryError(f"cluster labels range {labels.min()}..{labels.max()}; valid: "
                           f"-1..{K - 1} for {K} representatives")
    if reps.size and (reps.min() < 0 or reps.max() >= n_grasps):
        raise LibraryError(f"representatives must be grasp rows 0..{n_grasps - 1}")
    if reps.size and np.any(labels[reps] != np.arange(K)):
        k = int(np.flatnonzero(labels[reps] != np.arange(K))[0])
        raise LibraryError(f"representative of cluster {k} (grasp {reps[k]}) is labelled "
                           f"{labels[reps[k]]}; a representative belongs to its cluster")
    columns = {}
    for name, col in table.items():
        a = _dataset_array(name, col)
        if a.shape != (K,) or name == "representative":
            raise LibraryError(f"cluster table column {name!r}: shape {a.shape}; valid: "
                               f"({K},), one value per cluster, any name but 'representative'")
        columns[name] = a
    units = dict(units or {})
    method_json = json.dumps(method or {})

    def edit(f: h5py.File) -> None:
        if "clusters" in f:
            del f["clusters"]  # re-clustering replaces the previous clusters
        g = f.create_group("clusters")
        g.attrs.update(method_json=method_json, n_grasps=n_grasps, n_clusters=K,
                       created_utc=datetime.now(timezone.utc).isoformat(timespec="seconds"))
        _store(g, "representative", reps.astype(np.int64))
        g["representative"].attrs["description"] = "row in /grasps"
        for name, a in columns.items():
            _store(g, name, a, units.get(name, ""))
        if n_grasps:
            f["grasps/cluster"][:] = labels.astype(np.int64)

    return edit


def read_clusters(f: h5py.File, path) -> ClusterTable:
    g = f.get("clusters")
    if g is None:
        raise LibraryError(f"{path}: no /clusters; write_clusters has not been called")
    columns = {k: (ds.asstr()[...].astype(str) if h5py.check_string_dtype(ds.dtype) else ds[...])
               for k, ds in g.items() if k != "representative"}
    return ClusterTable(f["grasps/cluster"][...], g["representative"][...], columns,
                        json.loads(g.attrs["method_json"]), int(g.attrs["n_grasps"]))


def group_writer(name: str, arrays: Mapping, attrs: Mapping | None):
    """Check a free group (e.g. 'density'); return the edit that writes (replaces) it."""
    if not isinstance(name, str) or not _NAME.fullmatch(name) \
            or name.split("/")[0] in RESERVED_GROUPS:
        raise LibraryError(f"group name {name!r}; valid: e.g. 'density' or 'density/kde' "
                           f"(letters, digits, _), not one of {', '.join(RESERVED_GROUPS)}")
    data = {k: _dataset_array(k, v) for k, v in arrays.items()}
    attributes = {k: _attr_value(k, v) for k, v in (attrs or {}).items()}

    def edit(f: h5py.File) -> None:
        if name in f:
            del f[name]
        g = f.create_group(name)
        for k, a in data.items():
            _store(g, k, a)
        g.attrs.update(attributes)

    return edit


def read_group(f: h5py.File, name: str, path) -> tuple[dict, dict]:
    g = f.get(name)
    if not isinstance(g, h5py.Group) or name.split("/")[0] in RESERVED_GROUPS:
        free = [k for k in f if k not in RESERVED_GROUPS]
        raise LibraryError(f"{path}: no group /{name}; written groups: "
                           f"{', '.join('/' + k for k in free) or '(none)'}")
    arrays = {k: (ds.asstr()[...].astype(str) if h5py.check_string_dtype(ds.dtype) else ds[...])
              for k, ds in g.items() if isinstance(ds, h5py.Dataset)}
    return arrays, dict(g.attrs)
