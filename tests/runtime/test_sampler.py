"""runtime/sampler.py on real Barrett grasps of the cylinder: how far its anchors slide."""

from __future__ import annotations

import numpy as np
import pytest

from graspdb.runtime.sampler import FAR_STEPS, SLIDES


@pytest.fixture(scope="module")
def sampler(library_dir):
    from graspdb.runtime.library_index import load_library
    from graspdb.runtime.sampler import LibrarySampler

    path = library_dir / "barrett_cylinder.h5"
    return LibrarySampler.load(path, load_library(path).density)


@pytest.mark.parametrize("gap_m, steps", [(0.0, 5), (0.03, 5), (0.06, 8), (0.5, FAR_STEPS)])
def test_the_far_slide_covers_the_gap_to_the_palm_pose_up_to_its_cap(sampler, gap_m, steps):
    far, near = SLIDES
    p, q = sampler.palm_position[0], sampler.palm_quaternion[0]
    target = p + np.array([gap_m, 0.0, 0.0])
    assert sampler._reach(0, far, target, q) == (steps, far[1])  # ceil(gap / 8 mm), 5..12
    assert sampler._reach(0, near, target, q) == near  # the near slide is never lengthened


def test_the_far_slide_covers_a_turn_too(sampler):
    from graspdb.runtime.hand_chain import quat_mul, rotvec_to_quat

    far = SLIDES[0]
    p, q = sampler.palm_position[0], sampler.palm_quaternion[0]
    turned = quat_mul(rotvec_to_quat(np.array([0.0, 0.0, 0.6])), q)  # 0.6 rad: 8 × 0.08
    assert sampler._reach(0, far, p, turned / np.linalg.norm(turned))[0] == 8
