"""Real grasp libraries for the service tests (session-scoped: the solves run once)."""

from __future__ import annotations

from pathlib import Path

import h5py
import pytest
from service_fixtures import copy_as, write_library


@pytest.fixture(scope="session")
def barrett_grasps(shared_data):
    """42 real Barrett trials on the cylinder (μ 0.5, ratio 0.22, the default margins), verified
    with the URDF's real geometry (../shared/data) as a build verifies them."""
    from graspdb.builder.program import TrialParams
    from graspdb.builder.starts import paper_starts
    from graspdb.builder.synth import run_trial
    from graspdb.hands import load_hand
    from graspdb.hands.real_geometry import BUILTIN_DESCRIPTIONS, hand_geometry
    from graspdb.objects.registry import load_object

    hand, obj = load_hand("barrett"), load_object("cylinder")
    trial = TrialParams(0.5, hand.weight_for_ratio(0.22))
    starts = paper_starts(obj.bounding_radius, palm_normal=hand.palm_normal, n=42)
    geometry = hand_geometry(hand, shared_data / BUILTIN_DESCRIPTIONS["barrett"][0])
    grasps = [run_trial(hand, obj, trial, s, geometry=geometry) for s in starts]
    # the service tests need a dozen grasps; 24 of these 42 starts verified here (2026-12-21;
    # the real geometry rejects most of the rest), so fewer than 12 is a real regression
    # (3.7 binomial standard errors below), not another CPU's rounding
    n = sum(g.verified for g in grasps)
    assert n >= 12, f"only {n} of 42 Barrett cylinder trials verified (μ 0.5, ratio 0.22)"
    return hand, obj, grasps


@pytest.fixture(scope="session")
def library_dir(tmp_path_factory, barrett_grasps) -> Path:
    """barrett/cylinder (density, clusters) and barrett/cylinder_b (same grasps, no density)."""
    folder = tmp_path_factory.mktemp("libraries")
    write_library(folder / "barrett_cylinder.h5", *barrett_grasps)
    b = copy_as(folder / "barrett_cylinder.h5", folder / "barrett_cylinder_b.h5", "cylinder_b")
    with h5py.File(b, "r+") as f:
        del f["density"]
    return folder


@pytest.fixture(scope="session")
def index(library_dir):
    from graspdb.runtime.library_index import load_folder

    return load_folder(library_dir)
