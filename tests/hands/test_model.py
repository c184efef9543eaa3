"""HandModel validation: inconsistent descriptions fail early, with messages that say what is valid."""

from __future__ import annotations

import numpy as np
import pytest

from graspdb.errors import GraspdbError, HandModelError, UnknownNameError
from graspdb.hands.model import CollisionSphere, Contact, HandModel, Joint, Mimic
from graspdb.hands.registry import BUILTIN_HANDS, load_hand

E = np.eye(4)
Z = (0.0, 0.0, 1.0)


def _joints(**overrides):
    """palm -a-> l1 -b-> l2, palm -c-> l3 (revolute, 0..1 rad); override fields per joint."""
    spec = {"a": ("palm", "l1"), "b": ("l1", "l2"), "c": ("palm", "l3")}
    return [Joint(n, p, ch, E, Z, 0.0, 1.0, **overrides.get(n, {}))
            for n, (p, ch) in spec.items()]


def _contacts(link2="l3"):
    return [Contact("f1", "l2", (0.01, 0, 0), (1, 0, 0)),
            Contact("f2", link2, (0.01, 0, 0), (1, 0, 0))]


def _hand(joints=None, contacts=None, spheres=()):
    return HandModel("toy", "palm", joints if joints is not None else _joints(),
                     contacts if contacts is not None else _contacts(), spheres)


def test_the_toy_hand_is_valid():
    hand = _hand(spheres=[CollisionSphere("l1", (0, 0, 0), 0.01)])
    assert hand.links == ("palm", "l1", "l2", "l3")
    assert hand.dof_names == ("a", "b", "c")


def test_unknown_hand_lists_the_builtin_hands():
    with pytest.raises(UnknownNameError) as err:
        load_hand("nope")
    msg = str(err.value)
    assert "'nope'" in msg and "barrett" in msg and "icub" in msg
    assert err.value.valid == sorted(BUILTIN_HANDS)
    assert isinstance(err.value, KeyError) and isinstance(err.value, GraspdbError)
    assert not msg.startswith('"')  # KeyError's repr-quoting is undone


def test_mimic_loop_is_rejected():
    joints = _joints(a={"mimic": Mimic("b")}, b={"mimic": Mimic("a", 2.0)})
    with pytest.raises(HandModelError, match="loop") as err:
        _hand(joints)
    assert "a" in str(err.value) and "b" in str(err.value)


def test_self_mimic_is_a_loop():
    with pytest.raises(HandModelError, match="loop"):
        _hand(_joints(c={"mimic": Mimic("c")}))


def test_mimic_of_unknown_or_fixed_joint_lists_revolute_joints():
    with pytest.raises(UnknownNameError, match="mimic target") as err:
        _hand(_joints(b={"mimic": Mimic("zz")}))
    assert err.value.valid == ["a", "b", "c"]
    fixed = Joint("tip", "l2", "l2_tip", E)
    with pytest.raises(UnknownNameError) as err:
        _hand(_joints(b={"mimic": Mimic("tip")}) + [fixed])
    assert "tip" not in err.value.valid


def test_unknown_parent_link_lists_existing_links():
    joints = _joints()
    joints[2] = Joint("c", "wrist", "l3", E, Z, 0.0, 1.0)
    with pytest.raises(UnknownNameError, match="parent link") as err:
        _hand(joints)
    msg = str(err.value)
    assert "'wrist'" in msg
    for link in ("palm", "l1", "l2", "l3"):
        assert link in msg
    assert err.value.valid == ["l1", "l2", "l3", "palm"]


def test_contact_on_unknown_link_lists_links():
    with pytest.raises(UnknownNameError, match="contact") as err:
        _hand(contacts=_contacts(link2="l9"))
    assert "'l9'" in str(err.value) and err.value.valid == ["l1", "l2", "l3", "palm"]


def test_sphere_on_unknown_link():
    with pytest.raises(UnknownNameError, match="collision sphere"):
        _hand(spheres=[CollisionSphere("nowhere", (0, 0, 0), 0.01)])


@pytest.mark.parametrize("radius", [-0.001, 0.2, 5.0, np.nan, np.inf])
def test_bad_collision_radius(radius):
    with pytest.raises(HandModelError, match="radius") as err:
        CollisionSphere("l1", (0, 0, 0), radius)
    assert "0 <= r < 0.2" in str(err.value)


def test_lower_above_upper_limit_names_the_joint():
    with pytest.raises(HandModelError, match="lower limit 1.2 > upper limit 0.5") as err:
        Joint("knuckle", "palm", "l1", E, Z, 1.2, 0.5)
    assert "knuckle" in str(err.value)
    with pytest.raises(HandModelError, match="lower"):
        Joint("knuckle", "palm", "l1", E, Z, np.nan, 0.5)  # NaN limits are not silently kept


@pytest.mark.parametrize("bad, match", [
    ({"axis": (0, 0, 0)}, "zero length"),
    ({"axis": (0, 1)}, "axis"),
    ({"origin": np.eye(3)}, "4x4"),
    ({"effort": 0.0}, "effort"),
])
def test_bad_joint_fields(bad, match):
    kw = {"axis": Z, "origin": E} | bad
    with pytest.raises(HandModelError, match=match):
        Joint("j", "palm", "l1", kw.pop("origin"), kw.pop("axis"), 0.0, 1.0, **kw)


def test_tree_errors():
    two_parents = _joints()
    two_parents[2] = Joint("c", "palm", "l2", E, Z, 0.0, 1.0)
    with pytest.raises(HandModelError, match="two parent joints"):
        _hand(two_parents)
    with pytest.raises(HandModelError, match="palm link"):
        _hand(_joints() + [Joint("d", "l1", "palm", E, Z, 0.0, 1.0)])
    loop = [Joint("a", "l2", "l1", E, Z, 0, 1), Joint("b", "l1", "l2", E, Z, 0, 1),
            Joint("c", "palm", "l3", E, Z, 0, 1)]
    with pytest.raises(HandModelError, match="kinematic loop"):
        _hand(loop, contacts=[Contact("f1", "l3", (0, 0, 0), (1, 0, 0))] * 2)
    with pytest.raises(HandModelError, match="not unique"):
        _hand(_joints() + [Joint("a", "l3", "l4", E, Z, 0, 1)])


def test_contact_count_and_force():
    with pytest.raises(HandModelError, match="at least 2"):
        _hand(contacts=_contacts()[:1])
    with pytest.raises(HandModelError, match="max_contact_force"):
        HandModel("toy", "palm", _joints(), _contacts(), max_contact_force=0.0)
    with pytest.raises(HandModelError, match="zero length"):
        Contact("f", "l1", (0, 0, 0), (0, 0, 0))


def test_mimic_of_held_joint_has_bounds():
    hand = _hand(_joints(a={"held_at": 0.3}, b={"mimic": Mimic("a")}))
    assert hand.theta([0.5]) == pytest.approx([0.3, 0.3, 0.5])  # coupling itself is fine
    lo, hi = hand.q_bounds
    assert (lo[0], hi[0]) == (0.0, 1.0)


def test_mimic_of_held_joint_outside_its_own_limits_is_refused():
    hand = _hand(_joints(a={"held_at": 0.3}, b={"mimic": Mimic("a", 10.0)}))
    with pytest.raises(HandModelError, match="outside its limits"):
        hand.q_bounds
