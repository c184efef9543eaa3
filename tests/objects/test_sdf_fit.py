"""objects/sdf_fit.py: a mesh's grid is made finer where the coarse one gets its normals wrong."""

from __future__ import annotations

import numpy as np
import trimesh

from graspdb.objects.mesh_truth import MeshTruth
from graspdb.objects.sdf_fit import (FINE_N, N, NORMAL_FAULT_SHARE, grid_for_mesh,
                                     grid_from_mesh, normal_fault_share)


def test_a_wall_thinner_than_the_grid_spacing_gets_the_fine_grid():
    """A tube with a 1.2 mm wall (the 48-node grid's spacing is about 2 mm): most of its
    surface gets a coarse grid normal more than 20° from the mesh's own; the fine grid
    follows the wall, and the choice and both shares are recorded."""
    tube = trimesh.creation.annulus(r_min=0.02, r_max=0.0212, height=0.03, sections=48)
    g = grid_for_mesh(tube, "tube")
    fault = g.error["normal_fault"]
    assert fault[f"share_n{N}"] > NORMAL_FAULT_SHARE
    assert g.n == fault["n"] == FINE_N
    assert fault[f"share_n{FINE_N}"] < fault[f"share_n{N}"] / 2
    # the share is what it says: recomputed on the chosen grid
    assert normal_fault_share(g, tube) == fault[f"share_n{FINE_N}"]
    assert g.error["max_m"] < grid_from_mesh(tube, "tube").error["max_m"]


def test_a_solid_object_keeps_the_coarse_grid_bit_for_bit():
    """A box: few normals wrong (its edges), so no fine grid is tried; the grid is
    grid_from_mesh's at N nodes, coefficient for coefficient."""
    box = trimesh.creation.box(extents=(0.05, 0.04, 0.06))
    g = grid_for_mesh(box, "box")
    assert g.n == N and set(g.error["normal_fault"]) == {"deg", "samples", f"share_n{N}", "n"}
    assert g.error["normal_fault"][f"share_n{N}"] <= NORMAL_FAULT_SHARE
    np.testing.assert_array_equal(g.coefficients, grid_from_mesh(box, "box").coefficients)


def test_the_share_counts_normals_beyond_the_angle():
    """On a sphere's grid every normal is right (0); against a mesh turned inside out every
    one is wrong (1)."""
    ball = trimesh.creation.icosphere(subdivisions=4, radius=0.04)
    g = grid_from_mesh(ball, "ball", n=32)
    assert normal_fault_share(g, ball) == 0.0
    flipped = ball.copy()
    flipped.invert()
    assert normal_fault_share(g, flipped, MeshTruth(flipped)) == 1.0
