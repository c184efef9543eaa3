"""URDF import: the shared Barrett and iCub files, and broken files with clear errors."""

import numpy as np
import pytest

from graspdb.hands.urdf_loader import HandFileError, load_urdf

BARRETT = "hands/barrett_bh280_urdf/bh280.urdf"
ICUB = "hands/icub_right_hand_urdf/icub_right_hand.urdf"


def test_barrett_tree_limits_and_mimics_are_carried_over(shared_data):
    d = load_urdf(shared_data / BARRETT)
    assert d.format == "urdf" and d.root == "base_link"
    moving = {j.name: j for j in d.joints if j.revolute}
    assert len(moving) == 8 and len(d.joints) == 13
    assert (moving["bh_j12_joint"].lower, moving["bh_j12_joint"].upper) == (0.0, 2.44)
    assert moving["bh_j12_joint"].effort == 30.0
    distal = moving["bh_j13_joint"].mimic
    assert distal.joint == "bh_j12_joint" and distal.multiplier == pytest.approx(0.84 / 2.44,
                                                                                abs=1e-9)
    assert moving["bh_j21_joint"].mimic.joint == "bh_j11_joint"
    np.testing.assert_allclose(moving["bh_j21_joint"].axis, [0, 0, 1])
    # the palm mesh was found, read and is in metres
    palm = d.link_mesh("bh_base_link")
    assert palm is not None and 0.05 < np.max(palm.extents) < 0.2


def test_icub_loads_with_every_phalanx(shared_data):
    d = load_urdf(shared_data / ICUB)
    assert d.root == "r_hand"
    assert sum(j.revolute for j in d.joints) == 20
    assert all(j.mimic is None for j in d.joints)  # the tendon couplings come from a sidecar
    assert d.link_mesh("r_hand_index_3") is not None


_URDF = """<robot name="t">
  <link name="a"/><link name="b"/>
  <joint name="j" type="{kind}"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/>
  {limit}</joint>
</robot>"""


def test_continuous_joint_becomes_revolute_over_pi_with_a_note(tmp_path):
    f = tmp_path / "c.urdf"
    f.write_text(_URDF.format(kind="continuous", limit=""))
    d = load_urdf(f)
    j = d.joint("j")
    assert (j.lower, j.upper) == (-np.pi, np.pi) and np.isinf(j.effort)
    assert any("continuous" in n for n in d.notes)


@pytest.mark.parametrize("kind, limit, needle", [
    ("prismatic", '<limit lower="0" upper="1" effort="1" velocity="1"/>', "prismatic"),
    ("revolute", "", "no <limit"),
])
def test_unrepresentable_joints_are_refused_by_name(tmp_path, kind, limit, needle):
    f = tmp_path / "bad.urdf"
    f.write_text(_URDF.format(kind=kind, limit=limit))
    with pytest.raises(HandFileError, match=needle):
        load_urdf(f)


def test_missing_file_malformed_xml_and_missing_mesh(tmp_path):
    with pytest.raises(HandFileError, match="no such URDF"):
        load_urdf(tmp_path / "none.urdf")
    f = tmp_path / "broken.urdf"
    f.write_text("<robot name='x'><link name='a'>")
    with pytest.raises(HandFileError, match="not a readable URDF"):
        load_urdf(f)
    g = tmp_path / "mesh.urdf"
    g.write_text("<robot name='m'><link name='a'><collision><geometry>"
                 "<mesh filename='package://pkg/meshes/gone.stl'/></geometry></collision>"
                 "</link></robot>")
    with pytest.raises(HandFileError, match="package 'pkg' not found"):
        load_urdf(g)
