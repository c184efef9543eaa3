"""MJCF import: the shared Allegro against MuJoCo's own kinematics, couplings from
equalities and fixed tendons, and a URDF and its MuJoCo-made MJCF twin agreeing."""

import re
from pathlib import Path

import numpy as np
import pytest

from graspdb.hands.assemble import check_hand
from graspdb.hands.kinematics import hand_points
from graspdb.hands.mjcf_loader import load_mjcf
from graspdb.hands.sidecar import parse_sidecar
from graspdb.hands.urdf_loader import HandFileError, load_urdf

mujoco = pytest.importorskip("mujoco")
ALLEGRO = "hands/wonik_allegro_mjcf/right_hand.xml"


def _model(desc, palm, tips, explicit=True):
    """A HandModel of a description: contacts at the tip frames' origins (``explicit``, for
    descriptions without geometry) or placed from the geometry."""
    pad = {"point": [0, 0, 0], "normal": [1, 0, 0]} if explicit else {}
    doc = {"name": "t", "palm_link": palm, "torque_limits": {"all": 1.0},
           "fingers": [{"name": t, "link": t, **pad} for t in tips]}
    problems, hand = check_hand(desc, parse_sidecar(doc))
    assert not problems, problems
    return hand.model


def test_allegro_joints_and_class_defaults(shared_data):
    d = load_mjcf(shared_data / ALLEGRO)
    moving = {j.name: j for j in d.joints if j.revolute}
    assert len(moving) == 16 and d.root == "palm"
    # ranges and axes come from <default class> blocks: MuJoCo resolved them
    assert (moving["ffj1"].lower, moving["ffj1"].upper) == pytest.approx((-0.196, 1.61))
    np.testing.assert_allclose(moving["thj0"].axis, [-1, 0, 0])
    assert all(np.isinf(j.effort) for j in moving.values())  # no force ranges in the file
    kinds = {(g.link, g.kind) for g in d.geometry if g.collision}
    assert ("ff_tip", "capsule") in kinds and ("palm", "box") in kinds


def test_allegro_forward_kinematics_match_mujoco(shared_data):
    path = shared_data / ALLEGRO
    tips = ["ff_tip", "mf_tip", "rf_tip", "th_tip"]
    hand = _model(load_mjcf(path), "palm", tips, explicit=False)
    m = mujoco.MjModel.from_xml_path(str(path))
    data = mujoco.MjData(m)
    rng = np.random.default_rng(0)
    palm = m.body("palm").id
    for _ in range(10):
        q = rng.uniform(*hand.q_bounds)
        for name, value in zip(hand.dof_names, q):
            data.qpos[m.joint(name).qposadr[0]] = value
        mujoco.mj_kinematics(m, data)
        R0, p0 = data.xmat[palm].reshape(3, 3), data.xpos[palm]
        ours = hand_points(hand, hand.theta(q))
        for t in tips:
            R, p = ours.link_frames[t]
            b = m.body(t).id
            np.testing.assert_allclose(p, R0.T @ (data.xpos[b] - p0), atol=1e-9)
            np.testing.assert_allclose(R, R0.T @ data.xmat[b].reshape(3, 3), atol=1e-9)


def test_a_urdf_and_its_mjcf_twin_agree(shared_data, tmp_path):
    """MuJoCo converts the Barrett URDF (mimics become joint equalities, efforts joint
    actuator force ranges); both importers then give the same hand."""
    src = (shared_data / "hands/barrett_bh280_urdf/bh280.urdf").read_text()
    src = re.sub(r"<(visual|collision)>.*?</\1>", "", src, flags=re.S)
    src = src.replace('<robot name="bhand">', '<robot name="bhand"><mujoco><compiler '
                      'fusestatic="false"/></mujoco>', 1)
    urdf = tmp_path / "bh.urdf"
    urdf.write_text(src)
    mjcf = tmp_path / "bh.xml"
    mujoco.mj_saveLastXML(str(mjcf), mujoco.MjModel.from_xml_path(str(urdf)))
    tips = [f"bh_finger_{k}3_link" for k in (1, 2, 3)]
    a = _model(load_urdf(urdf), "bh_base_link", tips)
    b = _model(load_mjcf(mjcf), "bh_base_link", tips)
    assert a.dof_names == b.dof_names
    np.testing.assert_allclose(a.coupling[0], b.coupling[0], atol=1e-6)  # XML keeps 6 digits
    np.testing.assert_allclose(np.vstack(a.q_bounds), np.vstack(b.q_bounds), atol=1e-9)
    raw_a, raw_b = load_urdf(urdf), load_mjcf(mjcf)
    assert {j.name: j.effort for j in raw_a.joints if j.revolute} == \
        {j.name: j.effort for j in raw_b.joints if j.revolute}
    rng = np.random.default_rng(1)
    for _ in range(10):
        q = rng.uniform(*a.q_bounds)
        pa, pb = hand_points(a, a.theta(q)), hand_points(b, b.theta(q))
        for t in tips:
            np.testing.assert_allclose(pa.link_frames[t][1], pb.link_frames[t][1], atol=2e-6)
            np.testing.assert_allclose(pa.link_frames[t][0], pb.link_frames[t][0], atol=2e-6)


_MJCF = """<mujoco><worldbody><body name="base">
  <body name="l1" pos="0.01 0 0"><joint name="a" axis="0 1 0" range="-1 1"/>
    <geom type="capsule" size="0.005 0.01" fromto="0 0 0 0 0 0.02"/>
    <body name="l2" pos="0 0 0.02"><joint name="b" axis="0 1 0" range="-1 1" pos="0 0 0.005"/>
      <geom type="sphere" size="0.006" pos="0 0 0.01"/>
      <body name="tip" pos="0 0 0.02"/></body></body></body></worldbody>
  {extra}
</mujoco>"""


def test_joint_equality_becomes_a_coupling(tmp_path):
    f = tmp_path / "eq.xml"
    f.write_text(_MJCF.format(extra='<equality><joint joint1="b" joint2="a" '
                                    'polycoef="0.1 0.5 0 0 0"/></equality>'))
    b = load_mjcf(f).joint("b")
    assert (b.mimic.joint, b.mimic.multiplier, b.mimic.offset) == ("a", 0.5, 0.1)


def test_fixed_tendon_held_at_a_length_becomes_a_coupling(tmp_path):
    f = tmp_path / "tendon.xml"
    f.write_text(_MJCF.format(extra='<tendon><fixed name="t"><joint joint="a" coef="1"/>'
                                    '<joint joint="b" coef="-2"/></fixed></tendon>'
                                    '<equality><tendon tendon1="t" polycoef="0.2 0 0 0 0"/>'
                                    '</equality>'))
    b = load_mjcf(f).joint("b")  # a − 2b = 0.2  ⇒  b = 0.5 a − 0.1
    assert b.mimic.joint == "a"
    assert (b.mimic.multiplier, b.mimic.offset) == pytest.approx((0.5, -0.1))


def test_off_origin_hinge_keeps_body_frames(tmp_path):
    """Hinge b sits 5 mm above l2's origin: rotating it must swing l2's frame about that
    point, exactly as MuJoCo does."""
    f = tmp_path / "pos.xml"
    f.write_text(_MJCF.format(extra=""))
    d = load_mjcf(f)
    hand = _model(d, "base", ["l1", "tip"])
    m = mujoco.MjModel.from_xml_path(str(f))
    data = mujoco.MjData(m)
    for qa, qb in [(0.3, -0.7), (-0.5, 0.9)]:
        data.qpos[:] = [qa, qb]
        mujoco.mj_kinematics(m, data)
        frames = hand_points(hand, hand.theta([qa, qb])).link_frames
        for body in ("l2", "tip"):
            np.testing.assert_allclose(frames[body][1], data.xpos[m.body(body).id], atol=1e-12)
    assert {g.kind for g in d.geometry} == {"capsule", "sphere"}


def test_polynomial_coupling_and_broken_files_are_refused(tmp_path):
    f = tmp_path / "poly.xml"
    f.write_text(_MJCF.format(extra='<equality><joint joint1="b" joint2="a" '
                                    'polycoef="0 1 0.3 0 0"/></equality>'))
    with pytest.raises(HandFileError, match="polynomial"):
        load_mjcf(f)
    g = tmp_path / "broken.xml"
    g.write_text("<mujoco><worldbody><body></mujoco>")
    with pytest.raises(HandFileError, match="MuJoCo cannot compile it"):
        load_mjcf(g)
    with pytest.raises(HandFileError, match="no such MJCF"):
        load_mjcf(tmp_path / "none.xml")


def test_an_actuated_fixed_tendon_couples_its_two_joints(tmp_path):
    """One motor on a J0 = a + b tendon (no actuator on a or b): the pair is not two free
    coordinates. It imports as the equal split b = a, says so, and the tendon actuator's
    force range becomes both joints' torque limit (coef × F × gear)."""
    f = tmp_path / "tendon_motor.xml"
    f.write_text(_MJCF.format(extra='<tendon><fixed name="j0"><joint joint="a" coef="1"/>'
                                    '<joint joint="b" coef="1"/></fixed></tendon><actuator>'
                                    '<position tendon="j0" forcerange="-0.5 0.5" '
                                    'forcelimited="true"/></actuator>'))
    d = load_mjcf(f)
    b = d.joint("b")
    assert (b.mimic.joint, b.mimic.multiplier, b.mimic.offset) == ("a", 1.0, 0.0)
    assert d.joint("a").mimic is None
    assert d.joint("a").effort == pytest.approx(0.5) and b.effort == pytest.approx(0.5)
    assert any("one motor for two joints" in n and "equal split" in n for n in d.notes)
    hand = _model(d, "base", ["l1", "tip"])
    assert hand.dof_names == ("a",)  # one coordinate per motor
    # a joint with a motor of its own keeps the pair independent, and the note says why
    f.write_text(_MJCF.format(extra='<tendon><fixed name="j0"><joint joint="a" coef="1"/>'
                                    '<joint joint="b" coef="1"/></fixed></tendon><actuator>'
                                    '<position tendon="j0"/><position joint="b"/></actuator>'))
    d = load_mjcf(f)
    assert d.joint("b").mimic is None
    assert any("actuators or couplings of their own" in n for n in d.notes)


def _allegro_variant(shared_data, tmp_path, distal: str) -> Path:
    """The shared Allegro with its (non-thumb) distal joint class replaced by ``distal``."""
    src = shared_data / ALLEGRO
    text = src.read_text().replace('meshdir="assets"', f'meshdir="{src.parent / "assets"}"')
    old = '<default class="distal">\n        <joint range="-0.227 1.618"/>'
    assert old in text
    out = tmp_path / "allegro_variant.xml"
    out.write_text(text.replace(old, f'<default class="distal">\n        {distal}'))
    return out


@pytest.fixture(scope="module")
def shipped_allegro(shared_data):
    """The shared Allegro with its shipped sidecar, imported once (8 s: its mesh covers)."""
    from graspdb.hands.assemble import import_hand

    return import_hand(shared_data / ALLEGRO, "hands/sidecars/allegro_right.yaml").model


@pytest.mark.parametrize("distal", [
    '<joint axis="0 -1 0" range="-1.618 0.227"/>',  # the same hand, the axis written the other way
    '<joint range="-1.0 0.1"/>',  # a tip joint that mostly bends back: the finger still closes
])
def test_the_default_pad_faces_where_the_whole_finger_closes(shared_data, tmp_path, distal,
                                                             shipped_allegro):
    """The pad side comes from the finger's flexion range over all its parallel joints, not
    from the last joint's range alone (which put it on the back of a fingertip whose distal
    range was mostly negative)."""
    from graspdb.hands.assemble import import_hand

    sidecar = "hands/sidecars/allegro_right.yaml"
    ref = shipped_allegro
    var = import_hand(_allegro_variant(shared_data, tmp_path, distal), sidecar).model
    for a, b in zip(ref.contacts, var.contacts):
        np.testing.assert_allclose(b.normal, a.normal, atol=1e-9)
        np.testing.assert_allclose(b.point, a.point, atol=1e-9)
        assert a.normal @ [1, 0, 0] > 0.99  # out of the palm side of the tip (+x)


def test_a_coupling_that_narrows_a_range_is_noted(tmp_path):
    f = tmp_path / "narrow.xml"  # b = 2a: a can only use half of b's range
    f.write_text(_MJCF.format(extra='<equality><joint joint1="b" joint2="a" '
                                    'polycoef="0 2 0 0 0"/></equality>'))
    doc = {"name": "t", "palm_link": "base", "torque_limits": {"all": 1.0},
           "fingers": [{"name": t, "link": t, "point": [0, 0, 0], "normal": [1, 0, 0]}
                       for t in ("l1", "tip")]}
    d = load_mjcf(f)
    problems, hand = check_hand(d, parse_sidecar(doc))
    assert not problems
    b = d.joint("b").upper  # the file's ±1 (degrees: no angle="radian") in rad
    assert hand.model.q_bounds[1][0] == pytest.approx(b / 2)
    note = next(n for n in hand.notes if "narrowed" in n)
    assert "'a'" in note and f"[{-b / 2:+.4g}, {b / 2:+.4g}]" in note and "of b" in note


def test_hand_geometry_lists_a_links_shapes(shared_data, capsys):
    from graspdb.cli import main

    assert main(["hand", "geometry", str(shared_data / ALLEGRO), "--link", "ff_tip"]) == 0
    out = capsys.readouterr().out
    line = next(x for x in out.splitlines() if "capsule" in x)
    # the MJCF's fingertip capsule: r 12 mm, axis from z 9 to 29 mm in ff_tip's frame
    assert "collision" in line and "r 12.00" in line and "[0.0, 0.0, 9.0]" in line
    assert main(["hand", "geometry", str(shared_data / ALLEGRO), "--link", "nope"]) == 2
    err = capsys.readouterr().err
    assert "unknown link 'nope'" in err and "ff_tip" in err
