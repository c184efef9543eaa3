"""Covers of a link's geometry: inscribed spheres stay inside it, a bounding cover holds it."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

trimesh = pytest.importorskip("trimesh")

from graspdb.hands.collision_points import bounding_cover, inscribed_cover  # noqa: E402

REPO = Path(__file__).resolve().parents[2]


def _inside_union(points, cover) -> np.ndarray:
    C = np.array([c for c, _ in cover])
    R = np.array([r for _, r in cover])
    return np.min(np.linalg.norm(points[:, None, :] - C[None], axis=2) - R[None], axis=1)


@pytest.mark.parametrize("n", [1, 3, 6])
def test_a_bounding_cover_holds_every_point_of_a_box(n):
    box = trimesh.creation.box(extents=(0.08, 0.025, 0.02))
    cover = bounding_cover(box, n, margin=5e-4)
    assert 1 <= len(cover) <= n
    # an independent, denser sample than the one the cover was made from, and the corners
    P, _ = trimesh.sample.sample_surface(box, 30000, seed=7)
    gap = _inside_union(np.vstack([P, box.vertices]), cover)
    assert gap.max() <= 1e-4  # inside, up to a tenth of the margin between samples
    # and not absurdly fat: no sphere is larger than the box's half diagonal plus the margin
    half_diagonal = np.linalg.norm([0.04, 0.0125, 0.01])
    assert max(r for _, r in cover) <= half_diagonal + 5e-4 + 1e-9


def test_more_spheres_bound_a_bar_more_tightly():
    bar = trimesh.creation.box(extents=(0.09, 0.025, 0.02))
    radii = [max(r for _, r in bounding_cover(bar, n)) for n in (1, 4, 8)]
    assert radii[0] > radii[1] > radii[2]
    # a bar's cross-section bounds any cover from below: half its diagonal
    assert radii[2] >= np.hypot(0.0125, 0.01)


def test_one_sphere_bounds_a_ball_as_the_ball_itself():
    ball = trimesh.creation.icosphere(subdivisions=4, radius=0.01)
    (c, r), = bounding_cover(ball, 1, margin=5e-4)
    assert np.linalg.norm(c) < 3e-4
    assert 0.01 + 5e-4 - 1e-9 <= r <= 0.01 + 8e-4


def test_inscribed_spheres_stay_inside_and_a_bounding_cover_outside():
    box = trimesh.creation.box(extents=(0.06, 0.02, 0.02))
    inner = inscribed_cover(box, 4)
    # every inscribed sphere lies inside the box (its surface never beyond the faces)
    for c, r in inner:
        assert np.all(np.abs(c) + r <= np.array([0.03, 0.01, 0.01]) + 1e-9)
    P, _ = trimesh.sample.sample_surface(box, 5000, seed=3)
    assert _inside_union(P, inner).max() > 1e-3  # the corners stay bare
    assert _inside_union(P, bounding_cover(box, 4)).max() <= 1e-4


def test_a_mesh_without_volume_is_refused():
    flat = trimesh.Trimesh(vertices=[[0, 0, 0], [1, 0, 0], [0, 1, 0]], faces=[[0, 1, 2]])
    with pytest.raises(ValueError, match="encloses"):
        bounding_cover(flat, 2)


def test_the_builtin_barrett_links_without_contacts_lie_inside_their_covers(shared_data):
    from graspdb.hands.real_geometry import hand_geometry
    from graspdb.hands.registry import load_hand

    hand = load_hand("barrett")
    geometry = hand_geometry(hand)
    for link in ("bh_finger_11_link", "bh_finger_21_link", "bh_finger_12_link",
                 "bh_finger_22_link", "bh_finger_32_link"):
        V, F = geometry.meshes[link]
        mesh = trimesh.Trimesh(V, F)
        P, _ = trimesh.sample.sample_surface(mesh, 40000, seed=11)
        cover = [(s.center, s.radius) for s in hand.spheres if s.link == link]
        assert len(cover) == 6, link
        gap = _inside_union(np.vstack([P, mesh.vertices]), cover)
        assert gap.max() <= 0.0, f"{link}: its mesh reaches {gap.max() * 1e3:.2f} mm beyond"


def test_a_capsule_is_bounded_without_a_waist_between_its_spheres():
    from graspdb.hands.collision_points import bounding_link_spheres
    from graspdb.hands.description import LinkGeometry

    a, b, r = np.zeros(3), np.array([0.0, 0.0, 0.05]), 0.01
    mesh = trimesh.creation.capsule(height=0.05, radius=r)  # axis z, centred on 0
    mesh.apply_translation([0, 0, 0.025])
    geom = LinkGeometry("tip", "capsule", mesh, True, capsule=(a, b, r))
    cover = bounding_link_spheres([geom], 4)
    assert len(cover) == 4
    P, _ = trimesh.sample.sample_surface(mesh, 20000, seed=5)
    assert _inside_union(P, cover).max() <= 1e-6
    # the exact spheres of the inscribed row leave the waist out
    inscribed = [(c, r) for c, _ in cover]
    assert _inside_union(P, inscribed).max() > 5e-4


def test_a_sidecar_can_bound_the_links_without_contacts(shared_data, tmp_path):
    from graspdb.hands.registry import load_hand_files
    from graspdb.hands.sidecar import SidecarError, load_sidecar

    urdf = shared_data / "hands/barrett_bh280_urdf/bh280.urdf"
    text = (REPO / "hands/sidecars/barrett_bh280.yaml").read_text()
    side = tmp_path / "bounded.yaml"
    side.write_text(text.rstrip() + "\n  bounding_spheres_per_link: 5\n")
    plain = load_hand_files(urdf, REPO / "hands/sidecars/barrett_bh280.yaml").model
    bounded = load_hand_files(urdf, side).model
    contact_links = set(bounded.contact_links)
    for link in ("bh_finger_12_link", "bh_finger_21_link"):
        got = [s for s in bounded.spheres if s.link == link]
        assert 1 <= len(got) <= 5
        # the union now holds the link's whole mesh, which the inscribed spheres did not
        from graspdb.hands.real_geometry import hand_geometry
        V, F = hand_geometry(bounded, urdf).meshes[link]
        mesh = trimesh.Trimesh(V, F)
        P = np.vstack([trimesh.sample.sample_surface(mesh, 20000, seed=2)[0], mesh.vertices])
        assert _inside_union(P, [(s.center, s.radius) for s in got]).max() <= 0.0
        inscribed = [(s.center, s.radius) for s in plain.spheres if s.link == link]
        assert _inside_union(P, inscribed).max() > 1e-3
    # the fingertips and the palm keep their inscribed spheres
    for link in contact_links | {"bh_base_link"}:
        assert ([s.radius for s in bounded.spheres if s.link == link]
                == [s.radius for s in plain.spheres if s.link == link])
    side.write_text(text.rstrip() + "\n  bounding_spheres_per_link: 40\n")
    with pytest.raises(SidecarError, match="bounding_spheres_per_link.*0..32"):
        load_sidecar(side)
