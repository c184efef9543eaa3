"""Rows of the library: records (databases/records.py) into HDF5, tables and documents out.

A record is a dict column name → plain Python value (float, int, bool, str, nested lists).
The same record goes into the journal (JSON; Python floats round-trip exactly through their
repr) and into the HDF5 datasets, so a replayed journal writes bit-identical rows.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass

import h5py
import numpy as np

from graspdb.databases.schema import Column


def append_records(group: h5py.Group, columns: tuple[Column, ...], records: list[dict]) -> None:
    """Grow every column dataset of ``group`` by len(records) rows and fill them."""
    if not records:
        return
    for c in columns:
        ds = group[c.name]
        n = ds.shape[0]
        values = [r[c.name] for r in records]
        data = np.array(values, dtype=object) if c.kind == "str" else np.asarray(values, c.kind)
        ds.resize(n + len(records), axis=0)
        ds[n:] = data


def read_column(ds: h5py.Dataset) -> np.ndarray:
    if h5py.check_string_dtype(ds.dtype) is not None:
        return np.array(ds.asstr()[...].tolist(), dtype=str).reshape(ds.shape)
    return ds[...]


@dataclass(frozen=True, eq=False)
class TrialTable:
    """Every trial, failures too, one row each (units as in databases/README.md)."""

    key: np.ndarray  # (N,) str
    start_index: np.ndarray  # (N,) int
    start_label: np.ndarray  # (N,) str
    initial_palm_position: np.ndarray  # (N, 3) m, object frame
    initial_palm_quaternion_xyzw: np.ndarray  # (N, 4)
    mu: np.ndarray  # (N,)
    weight: np.ndarray  # (N,) N
    gravity: np.ndarray  # (N, 3) unit, object frame
    torque_length: np.ndarray  # (N,) m
    status: np.ndarray  # (N,) str
    success: np.ndarray  # (N,) bool
    iterations: np.ndarray  # (N,) int
    solve_time_s: np.ndarray  # (N,) s
    attempts_time_s: np.ndarray  # (N,) s
    attempts_iterations: np.ndarray  # (N,) int
    constraint_violation: np.ndarray  # (N,)
    normalised_objective: np.ndarray  # (N,)
    palm_position: np.ndarray  # (N, 3) m, the solver's answer, verified or not
    palm_quaternion_xyzw: np.ndarray  # (N, 4)
    joint_positions: np.ndarray  # (N, J) rad
    verified: np.ndarray  # (N,) bool
    failed_checks: np.ndarray  # (N,) str, comma-joined codes
    epsilon: np.ndarray  # (N,)
    verdict_json: np.ndarray  # (N,) str
    grasp: np.ndarray  # (N,) int, row in /grasps or -1

    def __len__(self) -> int:
        return len(self.key)


@dataclass(frozen=True, eq=False)
class GraspTable:
    """Every verified grasp, one row each, object frame."""

    joint_names: tuple[str, ...]  # J names of θ
    finger_names: tuple[str, ...]  # F contact fingers
    trial: np.ndarray  # (N,) row in /trials
    palm_position: np.ndarray  # (N, 3) m
    palm_quaternion_xyzw: np.ndarray  # (N, 4)
    joint_positions: np.ndarray  # (N, J) rad
    contact_points: np.ndarray  # (N, F, 3) m
    contact_normals: np.ndarray  # (N, F, 3)
    contact_forces: np.ndarray  # (N, F, 3) N
    joint_torques: np.ndarray  # (N, J) N·m
    torque_objective: np.ndarray  # (N,) N·m, Σ|τ|
    normalised_objective: np.ndarray  # (N,)
    epsilon: np.ndarray  # (N,)
    mu: np.ndarray  # (N,)
    weight: np.ndarray  # (N,) N
    cluster: np.ndarray  # (N,) int, -1 = not clustered

    def __len__(self) -> int:
        return len(self.trial)


def read_table(group: h5py.Group, columns: tuple[Column, ...], **extra) -> dict:
    return {**extra, **{c.name: read_column(group[c.name]) for c in columns}}


def grasp_dict(trial: Mapping, grasp: Mapping, joint_names, finger_names) -> dict:
    """One grasp's JSON document (what `graspdb synth --json` prints and the builder's
    trials give by to_dict()), from its /trials and /grasps values."""
    verdict = json.loads(trial["verdict_json"])
    return {
        "start": {"index": trial["start_index"], "label": trial["start_label"],
                  "position_m": trial["initial_palm_position"],
                  "quaternion_xyzw": trial["initial_palm_quaternion_xyzw"]},
        "trial": {"mu": trial["mu"], "weight_N": trial["weight"],
                  "gravity_object_frame": trial["gravity"]},
        "frame": "object",
        "palm_position_m": grasp["palm_position"],
        "palm_quaternion_xyzw": grasp["palm_quaternion_xyzw"],
        "joint_positions_rad": dict(zip(joint_names, grasp["joint_positions"])),
        "contacts": [{"finger": f, "point_m": p, "normal": n, "force_N": fo}
                     for f, p, n, fo in zip(finger_names, grasp["contact_points"],
                                            grasp["contact_normals"], grasp["contact_forces"])],
        "joint_torques_Nm": dict(zip(joint_names, grasp["joint_torques"])),
        "torque_objective_Nm": grasp["torque_objective"],
        "normalised_objective": grasp["normalised_objective"],
        "epsilon": grasp["epsilon"],
        "verified": trial["verified"],
        "verdict": verdict,
        "solver": {"status": trial["status"], "success": trial["success"],
                   "iterations": trial["iterations"], "solve_time_s": trial["solve_time_s"],
                   "constraint_violation": trial["constraint_violation"]},
    }


def row_of(group: h5py.Group, columns: tuple[Column, ...], i: int) -> dict:
    """One row as plain Python values (lists for arrays), as in a record."""
    out = {}
    for c in columns:
        ds = group[c.name]
        v = ds.asstr()[i] if c.kind == "str" else ds[i]
        out[c.name] = v.tolist() if isinstance(v, np.ndarray | np.generic) else v
    return out

