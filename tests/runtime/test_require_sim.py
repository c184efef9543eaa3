"""``"require_sim": true``: only grasps that held in the physics test in every direction;
a library without (or with a stale) /physics says so instead of answering."""

from __future__ import annotations

import json

import numpy as np
import pytest
from service_fixtures import copy_as

from graspdb.databases import GraspLibrary
from graspdb.runtime.library_index import load_library
from graspdb.runtime.service import GraspService

POSE = {"position_m": [0.4, 0.0, 0.8], "quaternion_xyzw": [0, 0, 0, 1]}


def with_physics(src, dst, held) -> None:
    """A copy of ``src`` whose /physics says which grasps held (7 directions, as written by
    builder.physics.validate)."""
    copy_as(src, dst, "cylinder")
    with GraspLibrary.open(dst, "a") as lib:
        lib.write_group("physics", {"held": held}, {"n_grasps": len(held)})


def ask(lib_path, service_requires=False, **fields) -> tuple[bool, dict]:
    from graspdb.runtime.library_index import LibraryIndex

    lib = load_library(lib_path)
    service = GraspService(LibraryIndex({(lib.hand, lib.object): lib}), summary_interval_s=0,
                           require_sim=service_requires)
    ok, text = service.handle("graspdb/grasp/barrett/cylinder", json.dumps(
        {"schema": "graspdb.query/1", "object_pose": POSE, "n": 64, **fields}))
    return ok, json.loads(text)


def test_only_grasps_held_in_every_direction_are_served(library_dir, tmp_path):
    src = library_dir / "barrett_cylinder.h5"
    with GraspLibrary.open(src) as lib:
        n = lib.n_grasps
    held = np.ones((n, 7), bool)
    held[::3, 2] = False  # every third grasp slipped along one axis
    path = tmp_path / "barrett_cylinder.h5"
    with_physics(src, path, held)
    ok, doc = ask(path, require_sim=True)
    assert ok and sorted(g["row"] for g in doc["grasps"]) == np.flatnonzero(
        held.all(axis=1)).tolist()
    assert doc["removed"]["require_sim"] == len(range(0, n, 3))
    ok, doc = ask(path)  # without it, every grasp
    assert ok and len(doc["grasps"]) == min(n, 64)
    ok, doc = ask(path, service_requires=True)  # `graspdb serve --require-sim`
    assert ok and doc["removed"]["require_sim"] == len(range(0, n, 3))
    ok, doc = ask(path, require_sim="yes")
    assert not ok and doc["error"]["code"] == "invalid_value" and "true or false" in \
        doc["error"]["message"]


def test_an_unvalidated_or_stale_library_says_what_to_run(library_dir, tmp_path):
    src = library_dir / "barrett_cylinder.h5"
    ok, doc = ask(src, require_sim=True)
    assert not ok and doc["error"]["code"] == "not_validated"
    assert "graspdb validate" in doc["error"]["message"]
    with GraspLibrary.open(src) as lib:
        n = lib.n_grasps
    stale = tmp_path / "barrett_cylinder.h5"
    with_physics(src, stale, np.ones((n - 1, 7), bool))  # written before a grasp was added
    lib = load_library(stale)
    assert lib.sim_held is None and any("/physics ignored" in note for note in lib.notes)
    ok, doc = ask(stale, require_sim=True)
    assert not ok and doc["error"]["code"] == "not_validated"


@pytest.mark.parametrize("value", [True, False])
def test_the_client_sends_require_sim(value):
    from graspdb.runtime.client import query_document

    doc = query_document(([0, 0, 1], [0, 0, 0, 1]), require_sim=value)
    assert doc.get("require_sim", False) is value
