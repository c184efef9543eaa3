"""Single-view clouds: detection, viewing direction, completion behind the visible side."""

import numpy as np
import pytest

from graspdb.objects.gp import fibonacci_sphere
from graspdb.objects.gp_fit import fit_gp_surface
from graspdb.objects.loading import load_object_file
from graspdb.objects.single_view import (SINGLE_VIEW_COVERAGE, complete_single_view,
                                 direction_coverage, estimate_view_direction)

R = 0.035  # cylinder radius, m
H = 0.14


def _cylinder_shell(view=np.array([0.0, 0.0, 1.0]), n=1500, seed=0):
    """The half of a cylinder (axis x) that a camera looking along ``view`` sees."""
    rng = np.random.default_rng(seed)
    th = rng.uniform(0, 2 * np.pi, 4 * n)
    x = rng.uniform(-H / 2, H / 2, 4 * n)
    p = np.stack([x, R * np.cos(th), R * np.sin(th)], 1)
    normals = p * [0, 1, 1] / R
    return p[normals @ view < -0.05][:n]


def test_a_closed_scan_is_not_single_view():
    pts = 0.04 * fibonacci_sphere(800)
    assert direction_coverage(pts) > 0.95
    assert complete_single_view(pts) is None


@pytest.mark.parametrize("view", [[0, 0, 1.0], [0, 0, -1.0], [0, 1.0, 0]])
def test_a_half_cylinder_is_single_view_and_its_view_is_found(view):
    v = np.array(view)
    shell = _cylinder_shell(v)
    assert direction_coverage(shell) < SINGLE_VIEW_COVERAGE
    est = estimate_view_direction(shell)
    assert est @ v > 0.95  # axis and sign, from the rim alone


def test_completion_puts_the_back_where_a_cylinder_has_it():
    """Seen from -z, the back of the cylinder is at z = +R: the completed GP puts its zero
    crossing there within 20 % of R, while the bounding-box prior flattens it to ~R/2."""
    v = np.array([0.0, 0.0, 1.0])
    shell = _cylinder_shell(v)
    sv = complete_single_view(shell)
    assert sv.prior_centre[2] == pytest.approx(0.0, abs=0.2 * R)
    completed = fit_gp_surface(shell, prior=(sv.prior_centre, sv.prior_axes),
                               interior=(sv.interior, sv.interior_labels))
    naive = fit_gp_surface(shell)

    def back(gp):
        z = np.linspace(-R / 2, 3 * R, 600)
        g = gp.g(np.stack([np.zeros_like(z), np.zeros_like(z), z], 1))
        assert g[0] < 0  # the line starts inside the object
        return z[np.argmax(g > 0)]

    assert back(completed) == pytest.approx(R, rel=0.2)
    assert back(naive) < 0.8 * R
    # and the visible side stays where it was seen
    front = completed.g(shell[::10])
    assert np.max(np.abs(front)) < 0.05


def test_a_viewpoint_overrides_the_estimate():
    shell = _cylinder_shell(np.array([0.0, 0.0, 1.0]))
    sv = complete_single_view(shell, viewpoint=np.array([0.0, 0.0, -0.5]))
    assert sv.source.startswith("from the viewpoint")
    assert sv.view_direction @ [0, 0, 1] > 0.99


@pytest.mark.parametrize("rel", ["pointclouds/find-superquadric/cylinder.xyzrgb.txt",
                                 "pointclouds/find-superquadric/box.xyzrgb.txt",
                                 "pointclouds/superquadric-lib/example-bottle.xyzrgb.txt"])
def test_real_single_view_clouds_are_completed_behind(shared_data, rel):
    """The iCub looked at these from its own side (the objects lie at x ≈ −0.4…−0.6 m in
    its root frame, the cameras near x = 0): the view runs towards −x, and the completed
    surface is closed, deeper behind the visible points than in front of them."""
    obj = load_object_file(shared_data / "objects" / rel)
    sv = obj.single_view
    assert sv is not None and any(r.startswith("single-view") for r in obj.repairs)
    v_file = obj.file_to_object[:3, :3].T @ sv.view_direction
    assert v_file[0] < -0.6
    gp = fit_gp_surface(obj.points, prior=(sv.prior_centre, sv.prior_axes),
                        interior=(sv.interior, sv.interior_labels))
    c = obj.points.mean(0)
    depth = lambda s: _crossing(gp, c, s * sv.view_direction)  # noqa: E731
    assert depth(+1) > depth(-1)  # more object behind the centroid than in front
    assert np.all(gp.g(c + 0.3 * fibonacci_sphere(50)) > 0)  # closed: positive far out


def _crossing(gp, origin, direction, reach=0.15):
    t = np.linspace(0, reach, 800)
    g = gp.g(origin + t[:, None] * direction)
    outside = np.flatnonzero(g > 0)
    assert outside.size, "no zero crossing: the surface is open in this direction"
    return t[outside[0]]
