"""Starts aimed at the object (builder/facing_starts.py): the paper's orientations, each
palm facing the object from beyond its outermost surface."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from graspdb.builder.facing_starts import (AIM_FRACTION, facing_starts, object_axes,
                                           outermost_crossing)
from graspdb.builder.starts import palm_directions
from graspdb.errors import InvalidValueError
from graspdb.objects.superquadric import Superquadric, cylinder

STEP = 0.002  # the crossing's search step (m)


def test_on_a_ball_every_palm_faces_the_centre_from_radius_plus_standoff():
    ball = Superquadric(0.04, 0.04, 0.04, 1.0, 1.0, name="ball")
    starts = facing_starts(ball, standoff=0.05, palm_normal=(0, 0, 1))
    assert len(starts) == 126 and len({s.label for s in starts}) == 126
    dirs = palm_directions()
    for s in starts:
        if not s.label.startswith("facing/centre/"):
            continue
        k = int(s.label.split("/o")[1])
        normal = Rotation.from_quat(s.quaternion).apply([0, 0, 1])
        np.testing.assert_allclose(normal, dirs[k], atol=1e-9)
        # the palm lies against its normal from the centre, 4 cm + 5 cm out
        p = np.asarray(s.position)
        np.testing.assert_allclose(p / np.linalg.norm(p), -dirs[k], atol=0.02)
        assert np.linalg.norm(p) == pytest.approx(0.09, abs=STEP + 1e-3)


def test_on_a_cylinder_the_aims_spread_along_its_axis_and_palms_clear_the_surface():
    can = cylinder(radius=0.03, height=0.12)
    centre, axes, half = object_axes(can)
    np.testing.assert_allclose(centre, 0.0, atol=2e-3)
    assert abs(axes[0] @ [0, 0, 1]) > 0.99  # the longest axis is the cylinder's
    assert half[0] == pytest.approx(0.06, abs=0.006) and half[1] == pytest.approx(0.03, abs=0.006)
    for s in facing_starts(can, standoff=0.03, palm_normal=(0, 0, 1)):
        p = np.asarray(s.position)
        assert can.g(p[None])[0] > 0  # outside the object
        u = Rotation.from_quat(s.quaternion).apply([0, 0, 1])
        # walking along the palm normal, the object is met standoff on (± the step)
        t = np.arange(0.0, 0.2, 5e-4)
        inside = np.nonzero(can.g(p[None] + t[:, None] * u[None]) <= 0)[0]
        assert len(inside) and t[inside[0]] == pytest.approx(0.03, abs=STEP + 1e-3)
        if "/axis_" in s.label and abs(u[2]) < 0.9:
            # the palm's line passes through a point half-way out along the axis
            a = axes[0] - (axes[0] @ u) * u
            sign = 1.0 if "axis_plus" in s.label else -1.0
            aim = centre + sign * AIM_FRACTION * half[0] * a / np.linalg.norm(a)
            off = (aim - p) - ((aim - p) @ u) * u
            assert np.linalg.norm(off) < 1e-9


def test_a_line_that_misses_the_object_is_aimed_at_its_nearest_point():
    ball = Superquadric(0.02, 0.02, 0.02, 1.0, 1.0, name="ball")
    aim, u = np.array([0.0, 0.05, 0.0]), np.array([1.0, 0.0, 0.0])  # passes 3 cm off
    t = outermost_crossing(ball, aim, u)
    assert abs(t) <= STEP  # the line's point nearest the ball is level with its centre


def test_a_spread_subset_and_bad_counts():
    can = cylinder()
    six = facing_starts(can, n=6)
    assert len(six) == 6 and six[0].index == 0 and six[-1].index == 125
    with pytest.raises(InvalidValueError, match="1..126"):
        facing_starts(can, n=0)


def test_a_surface_without_an_inside_is_refused():
    class Empty(Superquadric):
        def g(self, p):
            return np.ones(len(np.atleast_2d(p)))

    with pytest.raises(InvalidValueError, match="inside"):
        facing_starts(Empty(0.03, 0.03, 0.03, 1.0, 1.0, name="empty"))
