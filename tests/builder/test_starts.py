"""The paper's start scheme: 42 uniform palm directions × 3 positions."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from graspdb.builder.starts import orientation_towards, palm_directions, paper_starts
from graspdb.errors import InvalidValueError


def test_42_directions_spread_uniformly():
    d = palm_directions()
    assert d.shape == (42, 3) and np.allclose(np.linalg.norm(d, axis=1), 1)
    assert np.allclose(d.mean(0), 0, atol=1e-12)  # balanced over the sphere
    gaps = np.sort(np.arccos(np.clip(d @ d.T, -1, 1)), axis=1)[:, 1]
    assert gaps.max() / gaps.min() < 1.2  # nearest-neighbour angles nearly equal


def test_126_starts_turn_the_palm_normal_onto_each_direction():
    starts = paper_starts(0.07, palm_normal=(0, 0, 1))
    assert len(starts) == 126
    assert {s.label.split("/")[0] for s in starts} == {"diagonal", "mid_height", "above"}
    dirs = palm_directions()
    for s in starts[::7]:
        k = int(s.label.split("/o")[1])
        normal = Rotation.from_quat(s.quaternion).apply([0, 0, 1])
        assert np.allclose(normal, dirs[k], atol=1e-9)
        assert np.linalg.norm(s.position) == pytest.approx(0.07 + 0.06)
    q = orientation_towards([1, 0, 0], (0, 0, 1))
    assert np.allclose(Rotation.from_quat(q).apply([0, 0, 1]), [1, 0, 0])


def test_a_subset_covers_all_three_positions_and_bad_counts_are_refused():
    sub = paper_starts(0.07, n=12)
    assert len(sub) == 12 and len({s.label.split("/")[0] for s in sub}) == 3
    with pytest.raises(InvalidValueError, match="1..126"):
        paper_starts(0.07, n=0)
