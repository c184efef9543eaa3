"""MuJoCo hold test (builder/physics): known answers, then real Barrett grasps."""

from __future__ import annotations

import dataclasses
import json

import h5py
import mujoco as mj
import numpy as np
import pytest
import trimesh

from graspdb.builder.physics import (DIRECTIONS, GraspState, HoldSettings, NotSimulableError,
                             PhysicsError, hold_test, read_validation, validate_library)
from graspdb.builder.physics.control import ControlSettings, FingerController
from graspdb.builder.physics.object_mesh import (convex_parts, library_object_mesh,
                                                 object_geometry, pieces_excess,
                                                 superquadric_mesh)
from graspdb.builder.physics.scene import build_scene
from graspdb.builder.physics.sources import hand_source
from graspdb.builder.program import TrialParams
from graspdb.builder.starts import paper_starts
from graspdb.builder.synth import run_trial
from graspdb.databases import GraspLibrary
from graspdb.cli import main
from graspdb.errors import InvalidValueError
from graspdb.hands.barrett import DISTAL_RATIO
from graspdb.hands.real_geometry import hand_geometry
from graspdb.hands.registry import load_hand
from graspdb.objects.registry import load_object

SPEC = {"hand": {"name": "barrett", "builtin": "barrett"},
        "object": {"name": "cylinder", "kind": "builtin", "builtin": "cylinder"}}


def state(g, **change) -> GraspState:
    s = g.solution
    return dataclasses.replace(GraspState(s.position, s.quaternion, g.joint_positions,
                                          g.contact_normals, s.forces, g.trial.mu,
                                          g.trial.weight, np.asarray(g.trial.gravity),
                                          g.contact_points), **change)


@pytest.fixture(scope="module")
def cylinder_geometry():
    return object_geometry(SPEC, load_object("cylinder"))


@pytest.fixture(scope="module")
def barrett():
    """Real grasps: the Barrett on the built-in cylinder, μ 0.5, weight ratio 0.22."""
    hand, obj = load_hand("barrett"), load_object("cylinder")
    trial = TrialParams(0.5, hand.weight_for_ratio(0.22))
    starts = paper_starts(obj.bounding_radius, palm_normal=hand.palm_normal, n=12)
    geometry = hand_geometry(hand)  # verified against the URDF's own meshes, as a build does
    grasps = [g for g in (run_trial(hand, obj, trial, s, geometry=geometry) for s in starts)
              if g.verified]
    assert grasps, "no verified Barrett grasp from 12 starts"
    return hand, obj, grasps


@pytest.fixture(scope="module")
def scene(shared_data, barrett, cylinder_geometry):
    hand = barrett[0]
    return build_scene(hand, hand_source(hand.name, SPEC), cylinder_geometry)


def test_superquadric_mesh_is_the_surface():
    m = superquadric_mesh(0.03, 0.04, 0.05, 1.0, 1.0)  # an ellipsoid
    assert m.is_watertight and m.is_convex
    assert m.volume == pytest.approx(4 / 3 * np.pi * 0.03 * 0.04 * 0.05, rel=0.01)
    sq = load_object("cylinder")
    v = superquadric_mesh(sq.a, sq.b, sq.c, sq.eps1, sq.eps2).vertices
    assert np.abs(sq.g(v)).max() < 1e-9  # vertices on the surface


def test_convex_pieces_are_measured_against_the_mesh(tmp_path):
    """An L-shaped prism (two 1 cm cubes beside a third): its convex hull bridges the notch,
    at most 5 mm outside the L (the bridge's midpoint, half a cube from both arms); V-HACD's
    pieces follow the L to within 1 mm, and come back from the cache with their excess; a
    convex mesh is its own single piece, excess 0."""
    v2 = np.array([(0, 0), (2, 0), (2, 1), (1, 1), (1, 2), (0, 2)], float) * 0.01
    L = trimesh.creation.extrude_triangulation(v2, np.array([(0, 1, 2), (0, 2, 3), (0, 3, 4),
                                                            (0, 4, 5)]), 0.01)
    assert L.is_watertight and not L.is_convex
    hull = L.convex_hull
    worst, p99 = pieces_excess(L, [(hull.vertices, hull.faces)])
    assert worst == pytest.approx(0.005, rel=0.02) and 0 < p99 < worst
    parts, excess = convex_parts(L, tmp_path)
    assert len(parts) >= 2 and excess[0] < 1e-3
    again, excess_again = convex_parts(L, tmp_path)  # from the cache
    assert excess_again == pytest.approx(excess) and len(again) == len(parts)
    # a cache written before the excess was measured keeps its pieces and gains the excess
    (cached,) = tmp_path.glob("vhacd-*.npz")
    z = dict(np.load(cached))
    z.pop("excess")
    np.savez(cached, **z)
    kept, refilled = convex_parts(L, tmp_path)
    assert refilled == pytest.approx(excess, abs=1e-4) and "excess" in np.load(cached)
    assert all(np.array_equal(a[0], b[0]) for a, b in zip(kept, parts))
    box = trimesh.creation.box([0.02, 0.03, 0.04])
    assert convex_parts(box, tmp_path)[1] == (0.0, 0.0) and len(convex_parts(box)[0]) == 1


def test_free_fall_without_a_hand(cylinder_geometry):
    """No hand: the object falls g t²/2 in each direction (within 2 %) and nothing holds."""
    sc = build_scene(None, None, cylinder_geometry)
    z = np.zeros((3, 3))
    g = GraspState(np.zeros(3), np.array([0, 0, 0, 1.0]), np.zeros(0), z, z, 0.5, 2.0)
    r = hold_test(sc, g, HoldSettings(stop_displacement=None))
    assert r.directions == DIRECTIONS
    np.testing.assert_allclose(r.displacement, 9.81 / 2, rtol=0.02)
    assert np.all(r.rotation < 1e-6)
    assert not r.held.any()


def test_the_pin_holds_the_object_still(cylinder_geometry):
    """While the fingers settle the object is welded at its start pose: a 20 N push and a
    0.5 N·m twist on a 0.2 kg object move it by less than 0.05 mm and 0.3° over 0.3 s (an
    anchor off the body, MjSpec's default, let it creep by millimetres)."""
    sc = build_scene(None, None, cylinder_geometry)
    m, d = sc.model, mj.MjData(sc.model)
    sc.reset(d, np.zeros(3), np.array([0, 0, 0, 1.0]), np.zeros(0), 0.5, 0.2)
    d.eq_active[sc.pin] = 1
    d.xfrc_applied[sc.object_body] = [0.0, 12.0, 16.0, 0.3, 0.0, 0.4]
    start = d.xipos[sc.object_body].copy()
    moved = turned = 0.0
    for _ in range(300):
        mj.mj_step(m, d)
        moved = max(moved, float(np.linalg.norm(d.xipos[sc.object_body] - start)))
        turned = max(turned, 2 * float(np.arccos(min(1.0, abs(d.xquat[sc.object_body][0])))))
    assert moved < 5e-5 and turned < np.radians(0.3), (moved, turned)


def test_hand_geometry_and_couplings_from_the_urdf(scene, barrett):
    """MuJoCo's URDF import keeps the <mimic> couplings as joint equalities; the fingertip
    pads land on the stored contact points; a closing servo keeps distal = 0.3443 proximal."""
    m, hand = scene.model, barrett[0]
    coupled = {(mj.mj_id2name(m, mj.mjtObj.mjOBJ_JOINT, int(m.eq_obj1id[e])),
                mj.mj_id2name(m, mj.mjtObj.mjOBJ_JOINT, int(m.eq_obj2id[e]))): m.eq_data[e, 1]
               for e in range(m.neq) if m.eq_type[e] == mj.mjtEq.mjEQ_JOINT}
    for k in (1, 2, 3):
        assert coupled[(f"hand/bh_j{k}3_joint", f"hand/bh_j{k}2_joint")] == pytest.approx(
            DISTAL_RATIO, abs=1e-4)
    assert coupled[("hand/bh_j21_joint", "hand/bh_j11_joint")] == 1.0
    g = barrett[2][0]
    d = mj.MjData(m)
    scene.reset(d, g.solution.position, g.solution.quaternion, g.joint_positions, 0.5, 1.0)
    for c, b, p, n in zip(hand.contacts, scene.finger_bodies, g.contact_points,
                          g.contact_normals):
        # each stored contact is where the simulated finger's pad touches for the surface's
        # normal there (rolling contact); the URDF writes π/2 as 1.5708: < 1e-6 m
        # (tests/hands/test_reference_barrett.py), the solver's tolerance adds < 1e-6 m
        R = d.xmat[b].reshape(3, 3)
        np.testing.assert_allclose(d.xpos[b] + R @ c.pad.support(-(n @ R))[0], p, atol=2e-6)
    d.eq_active[scene.pin] = 0  # the settling weld would pull the object back
    d.qpos[scene.object_qpos:scene.object_qpos + 3] = 1.0  # object out of the way
    d.ctrl[scene.actuators] = hand.theta([0.3, 1.0, 1.0, 1.0])
    mj.mj_step(m, d, nstep=1500)  # 1.5 s: from wherever the fixture's grasp left the fingers
    th = d.qpos[scene.joint_qpos]
    for k in (1, 2, 3):
        i, j = hand.joint_names.index(f"bh_j{k}2_joint"), hand.joint_names.index(f"bh_j{k}3_joint")
        # the coupling is a (soft) equality constraint: within 0.3° of the ratio
        assert th[i] > 0.5 and th[j] == pytest.approx(DISTAL_RATIO * th[i], abs=5e-3)
    assert np.all(np.abs(d.actuator_force[scene.actuators]) <= hand.tau_max + 1e-9)


def settled(scene, g: GraspState, ctrl: FingerController, mu: float, seconds: float):
    """The grasp's MjData after ``ctrl`` closed the fingers for ``seconds`` on the object
    welded still (μ, 1 kg)."""
    d = mj.MjData(scene.model)
    scene.reset(d, g.palm_position, g.palm_quaternion_xyzw, g.joint_positions, mu, 1.0)
    ctrl.start(d)
    d.eq_active[scene.pin] = 1
    for _ in range(int(round(seconds / (2 * scene.model.opt.timestep)))):
        mj.mj_step(scene.model, d, nstep=2)
        ctrl.update(d)
    return d


def test_compliance_reaches_the_planned_normal_forces(scene, barrett):
    """Eq. 17 with the object welded still: after 0.6 s the fingers of the verified grasps
    touch (at least 80 % of them: a finger whose pad model is off the real mesh there may
    not), and the measured normal forces are near the planned ones (median error within 10 %
    of the fingertip limit, where half that limit suffices). Which grasps the fixture holds
    differs between CPUs, so the test takes all of them."""
    hand = barrett[0]
    errors, touching = [], []
    for grasp in barrett[2]:
        g = state(grasp)
        ctrl = FingerController(scene, g.joint_positions, g.contact_normals, g.contact_forces,
                                contact_points=g.contact_points)
        f = ctrl.normal_forces(settled(scene, g, ctrl, 2.0, 0.6))
        touching += list(f > 0)
        reachable = ctrl.f_d < 0.5 * hand.max_contact_force
        errors += list(np.abs(f - ctrl.f_d)[reachable])
    assert np.mean(touching) >= 0.8, touching
    assert np.median(errors) < 0.1 * hand.max_contact_force, errors


def test_the_force_loop_pushes_where_the_grasp_touches(scene, barrett):
    """Eq. 17 acts at the grasp's own contacts: fixed on the tip links at t = 0, they map
    back onto the stored points and inward normals; a small closing step moves each point
    into the object along its normal; and the same step brings the finger's real geometry
    (MuJoCo's collision of the URDF's meshes) nearer the object, or into it."""
    m = scene.model
    for grasp in barrett[2]:
        g = state(grasp)
        ctrl = FingerController(scene, g.joint_positions, g.contact_normals, g.contact_forces,
                                contact_points=g.contact_points)
        d = mj.MjData(m)
        scene.reset(d, g.palm_position, g.palm_quaternion_xyzw, g.joint_positions, 0.5, 1.0)
        ctrl.fix_contacts(d)
        V = ctrl.closing_directions(d)
        for i, (point, normal, b) in enumerate(zip(*ctrl.link_contacts, scene.finger_bodies)):
            R = d.xmat[b].reshape(3, 3)
            np.testing.assert_allclose(d.xpos[b] + R @ point, g.contact_points[i], atol=1e-9)
            np.testing.assert_allclose(R @ normal, -g.contact_normals[i], atol=1e-9)
            if not np.any(V[i]):
                continue
            gap0 = _finger_gap(scene, ctrl, d, i)
            e = mj.MjData(m)
            mj.mj_copyData(e, m, d)
            step = 0.01 * V[i] / np.abs(V[i]).max()  # 0.01 rad on its most effective joint
            e.qpos[scene.joint_qpos] = ctrl.C @ (ctrl.q0 + step) + ctrl.c
            mj.mj_forward(m, e)
            moved = e.xpos[b] + e.xmat[b].reshape(3, 3) @ point - g.contact_points[i]
            # inwards: to first order n·J C v = |v|² (a finger's own joints need not move
            # the point along n itself, only into the object)
            assert moved @ -g.contact_normals[i] > 0.1 * np.linalg.norm(moved) > 0
            assert _finger_gap(scene, ctrl, e, i) < gap0


def _finger_gap(scene, ctrl, d, finger: int) -> float:
    """m: the least signed distance between finger's tip geoms and the object (MuJoCo's
    collision geometry; < 0 inside)."""
    fromto = np.zeros(6)
    return min(mj.mj_geomDistance(scene.model, d, int(h), int(o), 0.05, fromto)
               for h in scene.finger_geoms[finger] for o in scene.object_geoms)


def test_finger_sensing_feels_every_link_of_the_finger_and_the_tip_sensing_only_its_tip(
        scene, barrett):
    """After the fingers settle on the welded object, the force a finger feels with
    ``sensing="finger"`` is its tip's plus that of its other own links, so never less; the
    two agree where only the tips touch. An unknown sensing names the valid ones."""
    g = state(barrett[2][0])
    tip = FingerController(scene, g.joint_positions, g.contact_normals, g.contact_forces)
    chain = FingerController(scene, g.joint_positions, g.contact_normals, g.contact_forces,
                             ControlSettings(sensing="finger"))
    d = settled(scene, g, tip, 0.5, 0.3)
    f_tip, f_chain = tip.normal_forces(d), chain.normal_forces(d)
    assert np.all(f_chain >= f_tip - 1e-12) and np.any(f_tip > 0)
    obj = set(scene.object_geoms)
    phalanx = [k for k in range(d.ncon) if set(d.contact[k].geom) & obj and any(
        chain._chain_of_geom[gm] >= 0 and tip._finger_of_geom[gm] < 0
        for gm in d.contact[k].geom)]
    if not phalanx:
        np.testing.assert_allclose(f_chain, f_tip)
    with pytest.raises(InvalidValueError, match="tip, finger"):
        ControlSettings(sensing="palm")


def test_friction_decides_the_hold(scene, barrett):
    """μ 2 on a light object (1/10 of the weight): some real grasp holds in all 7 directions;
    at μ 0.02 none of those holds in all of them, and fewer hold the designed way."""
    strong, weak = [], []
    for g in barrett[2]:
        s = state(g)
        strong.append(hold_test(scene, dataclasses.replace(s, mu=2.0, weight=s.weight / 10)))
        weak.append(hold_test(scene, dataclasses.replace(s, mu=0.02)))
    firm = [i for i, r in enumerate(strong) if r.held_all]
    assert firm, [r.held.astype(int).tolist() for r in strong]
    assert not any(weak[i].held_all for i in firm)
    assert sum(r.held_designed for r in weak) < sum(r.held_designed for r in strong)
    for r in strong + weak:
        assert r.initial_penetration >= 0 and r.initial_penetration < 0.02


def test_squeeze_closes_at_most_its_angle(scene, barrett):
    g = state(barrett[2][0])
    ctrl = FingerController(scene, g.joint_positions, g.contact_normals, g.contact_forces,
                            ControlSettings(mode="squeeze"))
    d = mj.MjData(scene.model)
    scene.reset(d, g.palm_position, g.palm_quaternion_xyzw, g.joint_positions, 0.5, 1.0)
    ctrl.start(d)
    step = ctrl.q - ctrl.q_seated
    assert np.abs(step).max() <= 0.1 + 1e-12
    assert step[barrett[0].dof_names.index("bh_j11_joint")] == 0.0  # the shared spread stays


def test_validate_library_writes_physics(tmp_path, shared_data, barrett, capsys):
    hand, obj, grasps = barrett
    path = tmp_path / "barrett_cylinder.h5"
    with GraspLibrary.create(path, hand, obj, SPEC, {}) as lib:
        for i, g in enumerate(grasps[:3]):
            lib.append_trial(g.to_record(), f"k{i}")
    r = validate_library(path)
    n = min(3, len(grasps))
    assert r.held.shape == (n, 7) and r.displacement.shape == (n, 7)
    arrays, attrs = read_validation(path)
    np.testing.assert_array_equal(arrays["held"], r.held)
    assert list(attrs["directions"]) == list(DIRECTIONS) and attrs["n_grasps"] == n
    np.testing.assert_allclose(arrays["load_direction"][:, 0], [g.trial.gravity for g in
                                                                grasps[:n]])
    with h5py.File(path) as f:  # the library stays a valid library
        assert f["physics/held"].shape == (n, 7)
    with GraspLibrary.open(path, "a") as lib:
        assert lib.n_grasps == n
        lib.append_trial(grasps[0].to_record(), "again")
    with pytest.raises(PhysicsError, match="written for"):
        read_validation(path)
    assert main(["validate", str(path), "--no-write"]) == 0
    out = capsys.readouterr().out
    assert f"{n + 1} grasps" in out and "designed" in out
    assert main(["validate", str(path), "--no-write", "--json", "--sensing", "finger"]) == 0
    assert json.loads(capsys.readouterr().out)["n_grasps"] == n + 1
    bad = tmp_path / "bad.h5"
    bad.write_text("not hdf5")
    assert main(["validate", str(bad)]) == 2
    assert "not an HDF5 file" in capsys.readouterr().err


def test_builtin_icub_is_not_simulable(tmp_path):
    with pytest.raises(NotSimulableError, match="iKin"):
        hand_source("icub", {"hand": {"builtin": "icub"}})
    path = tmp_path / "icub.h5"
    GraspLibrary.create(path, load_hand("icub"), load_object("cylinder"),
                        {"hand": {"builtin": "icub"}, "object": SPEC["object"]}, {}).close()
    r = validate_library(path)
    assert r.not_simulable and "iKin" in r.not_simulable and r.n_grasps == 0


def test_a_spec_that_only_names_the_hand_and_object_still_finds_them(shared_data):
    """A library made with GraspLibrary.create and a spec of names (``{"hand": "barrett"}``)
    is simulated from the hand model's name and the stored surface, not refused with an
    AttributeError."""
    spec = {"hand": "barrett", "object": "cylinder"}
    assert hand_source("barrett", spec).file == hand_source("barrett", SPEC).file
    mesh, source = library_object_mesh(spec, load_object("cylinder"))
    assert source.startswith("superquadric") and mesh.is_watertight
