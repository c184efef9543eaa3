"""The hold test of one grasp in MuJoCo.

t = 0: the object at the origin of the object frame (= world), the palm at the stored pose,
the fingers at the stored joint angles, servos holding them. The initial penetration is
measured there (mj_forward's contacts between hand and object geoms, max of −dist): the
real hand geometry (MuJoCo collides each mesh as its convex hull) against the object's
convex pieces, where the grasp program saw collision spheres and a contact point.

Then the fingers close on the object (builder/physics/control.py: eq. 17 up to the planned
normal forces — for a grasp planned to hold its weight along every axis, the grip that does
so, the verdict's ``all_loads_squeeze`` — or the squeeze) for ``settle_s`` without any load, with the object welded at
its pose (an equality constraint, as if it stood on a table): the planned
forces balance the object's weight only together with it, so a free object would be pushed
out of the hand by them before any load came on. From that settled state (copied, so every
direction starts from the same state) the object is released and its weight m·g applied at
its centre of mass for ``hold_s`` along each test direction: the designed one (the trial's
gravity, object frame) and ±x, ±y, ±z of the object frame. While loaded the servos hold the
targets they settled at (the BH8-280's worm drives are not back-drivable), unless
``track_during_hold`` keeps the force controller running. Held = over that second the
object's centre of mass moves less than ``max_displacement`` and it turns less than
``max_rotation``, both relative to its pose after settling (the weld holds it within a
fraction of a millimetre of its pose at t = 0; the largest values over the second, sampled
every control period). A run
whose object is already ``stop_displacement`` away stops early: its displacement is then a
lower bound. Gravity is applied as a force on the object only (the model has no gravity):
the grasp program did not load the fingers with their own weight either.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import mujoco as mj
import numpy as np

from graspdb.builder.physics.control import ControlSettings, FingerController
from graspdb.builder.physics.scene import Scene

G = 9.81  # m/s²
DIRECTIONS = ("designed", "+x", "-x", "+y", "-y", "+z", "-z")
AXES = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], float)


@dataclass(frozen=True)
class HoldSettings:
    settle_s: float = 0.3
    hold_s: float = 1.0
    max_displacement: float = 0.02  # m
    max_rotation: float = np.radians(15.0)  # rad
    stop_displacement: float | None = 0.1  # m; None runs every second to its end
    track_during_hold: bool = False  # keep eq. 17 running while loaded
    control: ControlSettings = field(default_factory=ControlSettings)


@dataclass(frozen=True)
class GraspState:
    """What the hold test needs of one stored grasp (object frame, SI)."""

    palm_position: np.ndarray  # (3,) m
    palm_quaternion_xyzw: np.ndarray  # (4,)
    joint_positions: np.ndarray  # (J,) rad
    contact_normals: np.ndarray  # (F, 3) outward
    contact_forces: np.ndarray  # (F, 3) N, fingers on the object
    mu: float
    weight: float  # N
    gravity: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, -1.0]))
    # (F, 3) m: where each finger touches (the controller pushes there); None: at the pads'
    # middles, as a point pad touches
    contact_points: np.ndarray | None = None

    @classmethod
    def from_table(cls, grasps, i: int, gravity, grip=None) -> GraspState:
        """Row i of a GraspTable; ``grip`` (F,) N, when given, raises each finger's planned
        normal force to it (the verdict's ``all_loads_squeeze``: the grip that holds the
        weight along every axis), keeping the planned tangential forces."""
        return cls(grasps.palm_position[i], grasps.palm_quaternion_xyzw[i],
                   grasps.joint_positions[i], grasps.contact_normals[i],
                   gripped(grasps.contact_forces[i], grasps.contact_normals[i], grip),
                   float(grasps.mu[i]), float(grasps.weight[i]), np.asarray(gravity, float),
                   grasps.contact_points[i])


def gripped(forces, normals, grip=None) -> np.ndarray:
    """Finger forces (F, 3) N with each normal component raised to ``grip`` (F,) N where it is
    less (the tangential parts kept); the forces as they are without a grip."""
    forces = np.asarray(forces, float)
    if grip is None or not len(grip):
        return forces
    n = np.asarray(normals, float)
    fn = -np.sum(n * forces, axis=1)
    return forces - (np.maximum(np.asarray(grip, float), fn) - fn)[:, None] * n


@dataclass(frozen=True, eq=False)
class HoldResult:
    directions: tuple[str, ...]
    vectors: np.ndarray  # (D, 3) unit load directions, object frame
    held: np.ndarray  # (D,) bool
    displacement: np.ndarray  # (D,) m, largest over the second (a lower bound if stopped)
    rotation: np.ndarray  # (D,) rad, largest over the second
    initial_penetration: float  # m, ≥ 0
    backed_off: np.ndarray  # (F,) rad each finger was opened to seat it (control.seat)
    settled_normal_forces: np.ndarray  # (F,) N, measured at the end of settling
    planned_normal_forces: np.ndarray  # (F,) N
    wall_s: float  # s of wall clock for this grasp

    @property
    def held_designed(self) -> bool:
        return bool(self.held[0])

    @property
    def held_all(self) -> bool:
        return bool(self.held.all())


def initial_penetration(scene: Scene, d: mj.MjData) -> float:
    """Max depth (m) of hand geoms in object geoms in d's current contact list (0 if none)."""
    obj = np.zeros(scene.model.ngeom, bool)
    obj[scene.object_geoms] = True
    hand = np.zeros(scene.model.ngeom, bool)
    hand[scene.hand_geoms] = True
    depth = 0.0
    for k in range(d.ncon):
        g1, g2 = d.contact[k].geom
        if (obj[g1] and hand[g2]) or (obj[g2] and hand[g1]):
            depth = max(depth, -float(d.contact[k].dist))
    return depth


def _angle(q0, q1) -> float:
    """Angle (rad) between two unit quaternions (w x y z)."""
    return float(2.0 * np.arccos(min(1.0, abs(float(np.dot(q0, q1))))))


def hold_test(scene: Scene, grasp: GraspState, settings: HoldSettings = HoldSettings()
              ) -> HoldResult:
    t0 = time.perf_counter()
    m, st = scene.model, settings
    mass = grasp.weight / G
    d = mj.MjData(m)
    scene.reset(d, grasp.palm_position, grasp.palm_quaternion_xyzw, grasp.joint_positions,
                grasp.mu, mass)
    penetration = initial_penetration(scene, d) if scene.hand is not None else 0.0
    ctrl = None
    if scene.hand is not None:
        ctrl = FingerController(scene, grasp.joint_positions, grasp.contact_normals,
                                grasp.contact_forces, st.control, grasp.contact_points)
        ctrl.start(d)
    per = max(1, int(round(st.control.period / m.opt.timestep)))
    ob = scene.object_body

    def run(data, seconds, load=None, ref=None, control=True, pin=False):
        """Step ``seconds``; returns the largest displacement and rotation from ref."""
        data.xfrc_applied[ob, :3] = 0.0 if load is None else load
        data.eq_active[scene.pin] = pin
        worst_p, worst_r = 0.0, 0.0
        for _ in range(int(round(seconds / m.opt.timestep)) // per):
            mj.mj_step(m, data, nstep=per)
            if ctrl is not None and control:
                ctrl.update(data)
            if ref is not None:
                worst_p = max(worst_p, float(np.linalg.norm(data.xipos[ob] - ref[0])))
                worst_r = max(worst_r, _angle(ref[1], data.xquat[ob]))
                if st.stop_displacement is not None and worst_p > st.stop_displacement:
                    break
        return worst_p, worst_r

    run(d, st.settle_s, pin=True)
    mj.mj_forward(m, d)
    settled = (d.xipos[ob].copy(), d.xquat[ob].copy())
    forces = ctrl.normal_forces(d) if ctrl is not None else np.zeros(0)
    q_settled = ctrl.state() if ctrl is not None else None
    g = np.asarray(grasp.gravity, float)
    vectors = np.vstack([g / np.linalg.norm(g), AXES])
    work = mj.MjData(m)
    disp, rot = np.zeros(len(vectors)), np.zeros(len(vectors))
    for k, v in enumerate(vectors):
        mj.mj_copyData(work, m, d)
        if ctrl is not None:
            ctrl.set_state(q_settled)
        disp[k], rot[k] = run(work, st.hold_s, load=mass * G * v, ref=settled,
                              control=st.track_during_hold)
    held = (disp < st.max_displacement) & (rot < st.max_rotation)
    backed = ctrl.backed_off if ctrl is not None else np.zeros(0)
    return HoldResult(DIRECTIONS, vectors, held, disp, rot, penetration, backed, forces,
                      ctrl.f_d if ctrl is not None else np.zeros(0),
                      time.perf_counter() - t0)
