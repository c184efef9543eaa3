"""Helpers for the service tests: real libraries written from real trials, free ports.

(A module of its own, not conftest.py, so that test modules can import it.)
"""

from __future__ import annotations

import shutil
import socket
from pathlib import Path

import h5py
import numpy as np

# the margins the trials were planned and verified with (builder.margins.Margins())
SPEC = {"hand": "barrett", "object": "cylinder", "mu": [0.5], "weight_ratio": [0.22],
        "margins": {"friction": 0.1, "epsilon_min": 0.002, "min_normal_force_ratio": 0.3,
                    "all_loads": False}}
HASHES = {"hand": "a" * 64, "object": "b" * 64}


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def endpoint() -> str:
    return f"tcp/127.0.0.1:{free_port()}"


def write_library(path: Path, hand, obj, grasps, density: bool = True) -> None:
    """A final library of real trials, 3 clusters by start index, and a fitted density."""
    from graspdb.builder.density_fit import fit_grasp_density
    from graspdb.databases import GraspLibrary
    from graspdb.runtime.density import JSON_KEY
    from graspdb.runtime.features import encode
    from graspdb.runtime.density import DENSITY_SCHEMA

    lib = GraspLibrary.create(path, hand, obj, SPEC, HASHES, fsync=False)
    for g in grasps:
        lib.append_trial(g.to_record(), f"mu={g.trial.mu}|w={g.trial.weight:.4f}|start={g.start.index}")
    G = lib.grasps()
    labels = np.arange(len(G)) % 3
    lib.write_clusters(labels, np.arange(3), {"size": np.bincount(labels)},
                       {"method": "start index mod 3 (test)"})
    if density:
        d = fit_grasp_density(encode(G.palm_position, G.palm_quaternion_xyzw,
                                     G.joint_positions), joint_names=G.joint_names)
        arrays = d.to_arrays()
        text = arrays.pop(JSON_KEY).item().decode()  # write_group takes no bytes arrays
        lib.write_group("density", arrays, {"schema": DENSITY_SCHEMA, JSON_KEY: text})
    lib.finalise()


def copy_as(src: Path, dst: Path, obj: str) -> Path:
    """A copy of a library served under another object name (root attribute ``object``)."""
    shutil.copyfile(src, dst)
    with h5py.File(dst, "r+") as f:
        f.attrs["object"] = obj
    return dst
