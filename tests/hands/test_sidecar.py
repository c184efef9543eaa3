"""Sidecar validation: every problem gets a message naming the field and the valid choices,
and ``check_hand`` lists all problems at once."""

import pytest
import yaml

from graspdb.hands.assemble import check_hand, import_hand, load_description
from graspdb.hands.sidecar import SidecarError, load_sidecar, parse_sidecar

ALLEGRO = "hands/wonik_allegro_mjcf/right_hand.xml"
BASE = {"name": "a", "palm_link": "palm", "torque_limits": {"default": 0.7},
        "fingers": [{"name": "index", "link": "ff_tip"}, {"name": "thumb", "link": "th_tip"}]}


@pytest.fixture(scope="module")
def allegro(shared_data):
    return load_description(shared_data / ALLEGRO)


def _problems(desc, **changes):
    problems, hand = check_hand(desc, parse_sidecar({**BASE, **changes}))
    assert (hand is None) == bool(problems)
    return problems


def test_the_base_sidecar_is_clean(allegro):
    assert _problems(allegro) == []


def test_unknown_palm_link_lists_the_links(allegro):
    (p,) = _problems(allegro, palm_link="hand")
    assert "palm_link 'hand' is not a link" in p and "ff_tip" in p and "th_base" in p


def test_unknown_finger_link_lists_the_links(allegro):
    (p,) = _problems(allegro, fingers=[{"name": "i", "link": "ff_tipp"},
                                       {"name": "t", "link": "th_tip"}])
    assert "link 'ff_tipp' is not under the palm" in p and "ff_tip," in p


def test_a_fingertip_far_from_its_link_is_reported(allegro):
    (p,) = _problems(allegro, fingers=[{"name": "i", "link": "ff_tip", "point": [0, 0, 0.2],
                                        "normal": [1, 0, 0]}, {"name": "t", "link": "th_tip"}])
    assert "mm from the geometry of 'ff_tip'" in p and "wrong link or units" in p


def test_an_absurd_radius_is_reported(allegro):
    (p,) = _problems(allegro, collision={"extra_spheres": [
        {"link": "palm", "center": [0, 0, 0], "radius": 0.5}]})
    assert "radius 0.5 m is absurd" in p


def test_a_coupling_loop_is_reported(allegro):
    problems = _problems(allegro, couplings={"ffj1": {"follows": "ffj2"},
                                             "ffj2": {"follows": "ffj1"}})
    assert any("coupling loop" in p and "ffj1" in p and "ffj2" in p for p in problems)


def test_unknown_joint_names_list_the_moving_joints(allegro):
    (p,) = _problems(allegro, held={"ffj9": 0.0})
    assert "held: 'ffj9' is not a moving joint" in p and "thj3" in p


def test_missing_torque_limits_and_placeholder_efforts(allegro, shared_data):
    problems = _problems(allegro, torque_limits={})
    assert len(problems) == 16 and "torque_limits.default" in problems[0]
    icub = load_description(shared_data / "hands/icub_right_hand_urdf/icub_right_hand.urdf")
    sc = {"name": "i", "palm_link": "r_hand", "fingers": [
        {"name": "t", "link": "r_hand_thumb_tip", "point": [0, 0, 0], "normal": [0, 0, 1]},
        {"name": "i", "link": "r_hand_index_tip", "point": [0, 0, 0], "normal": [0, 0, 1]}]}
    problems, _ = check_hand(icub, parse_sidecar(sc))
    assert problems and all("50000 N·m is a placeholder" in p for p in problems)


def test_held_outside_limits(allegro):
    (p,) = _problems(allegro, held={"ffj1": 3.0})
    assert "held.ffj1: 3.0 rad is outside its limits" in p


def test_several_problems_are_listed_together(allegro, shared_data, tmp_path):
    doc = {**BASE, "palm_link": "palm", "held": {"nope": 0.0},
           "fingers": [{"name": "i", "link": "ff_tipp"}, {"name": "t", "link": "th_tip"}]}
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(doc))
    with pytest.raises(SidecarError) as err:
        import_hand(shared_data / ALLEGRO, path)
    assert "2 problem(s)" in str(err.value) and "nope" in str(err.value) \
        and "ff_tipp" in str(err.value)


@pytest.mark.parametrize("doc, needle", [
    ({**BASE, "palm": "x"}, "unknown key(s) ['palm']; valid:"),
    ({k: v for k, v in BASE.items() if k != "palm_link"}, "missing required key 'palm_link'"),
    ({**BASE, "schema": "graspdb.hand-sidecar/9"}, "valid: 'graspdb.hand-sidecar/1'"),
    ({**BASE, "fingers": [{"link": "ff_tip"}]}, "at least 2 contact fingers"),
    ({**BASE, "fingers": [{"link": "ff_tip", "point": [0, 0]}, {"link": "th_tip"}]},
     "fingers[0].point: expected 3 numbers"),
    ({**BASE, "fingers": [{"link": "a", "normal": [0, 0, 0]}, {"link": "b"}]},
     "a direction of zero length"),
    ({**BASE, "max_contact_force": -1}, "max_contact_force: must be > 0"),
    ({**BASE, "friction_margin": 1.2}, "friction_margin: 1.2; valid: 0 <= friction_margin"),
    ({**BASE, "friction_margin": "high"}, "friction_margin: expected a number"),
    ({**BASE, "joint_limits": {"ffj0": [1, 0]}}, "lower 1.0 > upper 0.0"),
    ({**BASE, "couplings": {"ffj1": {"multiplier": 2}}}, "expected {follows"),
    ({**BASE, "collision": {"radius": 1}}, "collision: unknown key(s) ['radius']"),
    ({**BASE, "collision": {"outer_points_per_link": -1}}, "valid: an integer 0..64"),
])
def test_malformed_sidecars(doc, needle):
    with pytest.raises(SidecarError) as err:
        parse_sidecar(doc, "s.yaml")
    assert needle in str(err.value)


def test_a_friction_margin_is_read_and_absent_by_default():
    assert parse_sidecar(BASE).friction_margin is None
    assert parse_sidecar({**BASE, "friction_margin": 0.3}).friction_margin == 0.3


def test_all_loads_is_read_absent_by_default_and_must_be_a_boolean():
    assert parse_sidecar(BASE).all_loads is None
    assert parse_sidecar({**BASE, "all_loads": True}).all_loads is True
    assert parse_sidecar({**BASE, "all_loads": False}).all_loads is False
    with pytest.raises(SidecarError, match=r"all_loads: 'yes'; valid: true or false"):
        parse_sidecar({**BASE, "all_loads": "yes"})


def test_unreadable_sidecar_files(tmp_path):
    with pytest.raises(SidecarError, match="no such sidecar"):
        load_sidecar(tmp_path / "none.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: [unclosed")
    with pytest.raises(SidecarError, match="not valid YAML"):
        load_sidecar(bad)


def test_outer_points_cover_the_box_corners_the_inscribed_spheres_leave(allegro):
    import numpy as np
    import trimesh

    from graspdb.hands.collision_points import inscribed_cover, outer_points

    plain = check_hand(allegro, parse_sidecar(BASE))[1].model
    doc = {**BASE, "collision": {"outer_points_per_link": 8}}
    outer = check_hand(allegro, parse_sidecar(doc))[1].model
    points = [s for s in outer.spheres if s.radius == 0.0]
    assert points and len(outer.spheres) - len(points) == len(plain.spheres)  # spheres kept
    # on a fingertip only off its pad: none on (or within 1 mm of) the part of the pad
    # that may touch, where it would sit on the contact itself
    rng = np.random.default_rng(0)
    nu = rng.normal(size=(20000, 3))
    nu = nu / np.linalg.norm(nu, axis=1, keepdims=True)
    for c in outer.contacts:
        on_tip = np.array([s.center for s in points if s.link == c.link])
        assert len(on_tip), f"no outer point on fingertip {c.link}"
        touching = c.pad.support(nu[c.pad.allows(nu)])
        gap = np.linalg.norm(on_tip[:, None] - touching[None], axis=2).min()
        assert gap > 1e-3, (c.link, gap)
    per_link = {}
    for s in points:
        per_link[s.link] = per_link.get(s.link, 0) + 1
    assert max(per_link.values()) <= 8
    # on a box: the points lie on its surface, outside every inscribed sphere, and the
    # corners (which no inscribed sphere reaches) get a point each
    box = trimesh.creation.box(extents=(0.02, 0.028, 0.016))
    from graspdb.hands.description import LinkGeometry

    spheres = inscribed_cover(box, 4)
    pts = np.array([c for c, _ in outer_points([LinkGeometry("l", "box", box, True)],
                                               spheres, 8)])
    assert np.abs(trimesh.proximity.signed_distance(box, pts)).max() < 1e-9
    for c, r in spheres:
        assert np.all(np.linalg.norm(pts - c, axis=1) > r)
    corners = np.array(box.vertices)
    assert np.min(np.linalg.norm(pts[:, None] - corners[None], axis=2), axis=0).max() < 1e-9  # on them
