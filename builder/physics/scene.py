"""The MuJoCo scene of a library: the hand from its description file, its palm link fixed
(a mocap body) at a grasp's palm pose, and the object as a free body.

World frame = object frame at t = 0: the object starts at the origin, unrotated, and the
palm is placed at the stored pose (palm frame → object frame). One compiled model serves
every grasp of a library: the palm pose (mocap), joint angles, object mass and friction are
set per grasp on the model and data (``Scene.reset``).

Contact model (the grasp program's is a point contact with Coulomb friction, no torsion):
``condim`` 3 (normal + 2 tangential, no torsional or rolling friction) in elliptic cones
(the true Coulomb cone; the program used an inscribed 8-sided pyramid), ``impratio`` 10 so
that friction is as stiff as the normal direction (less creep of soft friction). MuJoCo
combines two geoms' friction by their maximum, so μ is set on every hand geom and every
object geom (and the object's geoms have priority 1: theirs is used in any case). solref
(4 ms, damping ratio 1) is twice MuJoCo's minimum of 2 time steps; solimp (0.95, 0.99,
1 mm) lets a 10 N squeeze sink the geoms by a fraction of a millimetre.

Time step 1 ms: MuJoCo needs solref's time constant ≥ 2 steps, and the finger servos (see
``servo_gains``) resolve their 0.03 s force loop and their own dynamics with 30 steps per
period; halving it changed no hold verdict in our checks, doubling it makes light fingertips
(Allegro) chatter. Integrator ``implicitfast`` (the servos' damping implicit). MuJoCo 4 finds several contact
points between flat convex faces (multi-CCD) by default, which keeps flat pads from rocking. Hand geoms
collide only with the object (contype/conaffinity bits), not with each other.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco as mj
import numpy as np

from graspdb.builder.physics.object_mesh import ObjectGeometry
from graspdb.builder.physics.sources import HandSource, PhysicsError
from graspdb.hands.model import HandModel

PREFIX = "hand/"
HAND_BITS, OBJECT_BITS = 2, 1  # contype of the hand / object geoms; conaffinity: the other
# weld data: anchor (3, object frame), relative pose (position 3, quaternion w x y z), torque
# scale, and MuJoCo's unused last slot
PIN_DATA = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0]


@dataclass(frozen=True)
class SceneSettings:
    """Solver and contact parameters (SI); the module doc says why each is what it is."""

    timestep: float = 1e-3
    condim: int = 3
    impratio: float = 10.0
    solref: tuple[float, float] = (0.004, 1.0)
    solimp: tuple[float, ...] = (0.95, 0.99, 0.001, 0.5, 2.0)
    servo_saturation: float = 0.1  # rad of servo error at which a joint exerts τ_max
    servo_steps: float = 5.0  # armature such that ω·dt ≤ 1/servo_steps for every servo


@dataclass(eq=False)
class Scene:
    model: mj.MjModel
    geometry: ObjectGeometry
    settings: SceneSettings
    hand: HandModel | None = None
    source: HandSource | None = None
    object_body: int = 0
    object_qpos: int = 0  # address of the free joint's 7 qpos
    object_dof: int = 0
    object_geoms: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    hand_geoms: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    finger_geoms: tuple[np.ndarray, ...] = ()  # per contact finger: its tip link's geoms
    finger_bodies: tuple[int, ...] = ()  # per contact finger: the body of its contact link
    joint_qpos: np.ndarray = field(default_factory=lambda: np.zeros(0, int))  # per θ
    joint_dof: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    actuators: np.ndarray = field(default_factory=lambda: np.zeros(0, int))  # per θ
    mocap: int = -1
    pin: int = -1  # the weld that holds the object still while the fingers settle
    unit_inertia: np.ndarray = field(default_factory=lambda: np.zeros(3))  # body_inertia at 1 kg

    def reset(self, data: mj.MjData, palm_position, palm_quaternion_xyzw, theta, mu: float,
              mass: float) -> None:
        """Put one grasp in: palm pose (object frame), θ (rad), friction μ, object mass (kg);
        object at the origin at rest, servos holding θ. Runs mj_forward."""
        m = self.model
        m.body_mass[self.object_body] = mass
        m.body_inertia[self.object_body] = self.unit_inertia * mass
        m.geom_friction[self.object_geoms, 0] = mu
        m.geom_friction[self.hand_geoms, 0] = mu
        mj.mj_setConst(m, data)  # constraint scaling follows the new mass; resets data
        mj.mj_resetData(m, data)
        data.qpos[self.object_qpos:self.object_qpos + 7] = [0, 0, 0, 1, 0, 0, 0]
        if self.hand is not None:
            x, y, z, w = np.asarray(palm_quaternion_xyzw, float)
            data.mocap_pos[self.mocap] = np.asarray(palm_position, float)
            data.mocap_quat[self.mocap] = np.array([w, x, y, z]) / np.linalg.norm([w, x, y, z])
            data.qpos[self.joint_qpos] = np.asarray(theta, float)
            data.ctrl[self.actuators] = np.asarray(theta, float)
        mj.mj_forward(m, data)


def _hand_spec(source: HandSource, hand: HandModel, st: SceneSettings):
    """The description file as an MjSpec, palm body, with collision geoms filtered."""
    try:
        hs = mj.MjSpec.from_file(str(source.file))
    except Exception as exc:  # MuJoCo reports compile errors as ValueError et al.
        raise PhysicsError(f"{source.file}: MuJoCo cannot load it ({exc})") from exc
    for kind in ("actuators", "keys", "sensors"):
        for el in list(getattr(hs, kind)):
            hs.delete(el)
    palm = hs.body(hand.palm_link)
    if palm is None:
        raise PhysicsError(f"palm link {hand.palm_link!r} is not a body of {source.file}; "
                           f"bodies: {', '.join(b.name for b in hs.bodies if b.name)}")
    for g in hs.geoms:
        if g.contype or g.conaffinity:
            g.contype, g.conaffinity = HAND_BITS, OBJECT_BITS
            g.condim, g.solref, g.solimp = st.condim, list(st.solref), list(st.solimp)
    for j in hs.joints:  # the servo's kv replaces the file's damping (URDF: Gazebo values)
        j.damping, j.frictionloss = np.zeros_like(np.asarray(j.damping, float)), 0.0
    return hs, palm


def _add_object(w: mj.MjSpec, geo: ObjectGeometry, st: SceneSettings):
    body = w.worldbody.add_body(name="object")
    body.add_freejoint(name="object_free")
    for i, (v, f) in enumerate(geo.parts):
        w.add_mesh(name=f"object_part{i}", uservert=np.asarray(v, float).ravel().tolist(),
                   userface=np.asarray(f, int).ravel().tolist())
        body.add_geom(name=f"object_part{i}", type=mj.mjtGeom.mjGEOM_MESH,
                      meshname=f"object_part{i}", contype=OBJECT_BITS, conaffinity=HAND_BITS,
                      condim=st.condim, priority=1, solref=list(st.solref),
                      solimp=list(st.solimp), rgba=[0.8, 0.5, 0.2, 1])
    # holds the object at its start pose while the fingers close (active only then). The
    # weld's data are given in full: MjSpec's default puts the anchor 1 m off the body
    # (0, 1, 0), which turned the weld into a lever that let the object creep by
    # millimetres under the fingers' push. Anchor at the object's origin, relative pose
    # identity (the object starts at the world origin), torque scale 1.
    w.add_equality(type=mj.mjtEq.mjEQ_WELD, objtype=mj.mjtObj.mjOBJ_BODY, name="pin",
                   name1="object", name2="world", solref=[2 * st.timestep, 1.0],
                   data=PIN_DATA)
    I = geo.inertia_per_kg
    body.explicitinertial = True
    body.mass, body.ipos = 1.0, geo.com.tolist()
    body.fullinertia = [I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2]]


def servo_gains(hand: HandModel, st: SceneSettings) -> tuple[np.ndarray, np.ndarray]:
    """(kp N·m/rad, armature kg·m²) per θ: τ_max at ``servo_saturation`` of error; the
    armature (a geared motor's reflected inertia) keeps ω = √(kp/I) within the step."""
    kp = hand.tau_max / st.servo_saturation
    return kp, kp * (st.servo_steps * st.timestep) ** 2


def build_scene(hand: HandModel | None, source: HandSource | None, geo: ObjectGeometry,
                settings: SceneSettings = SceneSettings()) -> Scene:
    """Compile the scene; ``hand`` None gives the object alone (a known-answer case)."""
    st = settings
    w = mj.MjSpec()
    w.modelname = "graspdb_hold"
    o = w.option
    o.timestep, o.gravity = st.timestep, [0.0, 0.0, 0.0]  # the load is an applied force
    o.cone, o.impratio = mj.mjtCone.mjCONE_ELLIPTIC, st.impratio
    o.integrator = mj.mjtIntegrator.mjINT_IMPLICITFAST
    _add_object(w, geo, st)
    kp = arm = None
    if hand is not None:
        if source is None:
            raise PhysicsError("a hand needs its description file (HandSource)")
        hs, palm = _hand_spec(source, hand, st)
        kp, arm = servo_gains(hand, st)
        by_name = {j.name: j for j in hs.joints}
        for name, a in zip(hand.joint_names, arm):
            if name not in by_name:
                raise PhysicsError(f"joint {name!r} of the grasp model is not in {source.file}; "
                                   f"its joints: {', '.join(sorted(by_name))}")
            by_name[name].armature = max(float(by_name[name].armature), float(a))
        frame = w.worldbody.add_frame()
        root = frame.attach_body(palm, PREFIX, "")
        root.mocap = True
        for name, k, tau in zip(hand.joint_names, kp, hand.tau_max):
            act = w.add_actuator(name=f"servo/{name}", target=PREFIX + name,
                                 trntype=mj.mjtTrn.mjTRN_JOINT)
            act.set_to_position(kp=float(k), kv=0.0)
            act.forcelimited = True
            act.forcerange = [-float(tau), float(tau)]
    try:
        m = w.compile()
    except Exception as exc:
        raise PhysicsError(f"MuJoCo cannot compile the scene ({exc})") from exc
    ob = mj.mj_name2id(m, mj.mjtObj.mjOBJ_BODY, "object")
    jo = int(m.body_jntadr[ob])
    scene = Scene(m, geo, st, hand, source, ob, int(m.jnt_qposadr[jo]), int(m.jnt_dofadr[jo]),
                  np.flatnonzero(m.geom_bodyid == ob))
    scene.unit_inertia = m.body_inertia[ob].copy()
    scene.pin = mj.mj_name2id(m, mj.mjtObj.mjOBJ_EQUALITY, "pin")
    if hand is None:
        return scene
    jid = np.array([mj.mj_name2id(m, mj.mjtObj.mjOBJ_JOINT, PREFIX + n) for n in hand.joint_names])
    scene.joint_qpos, scene.joint_dof = m.jnt_qposadr[jid].copy(), m.jnt_dofadr[jid].copy()
    scene.actuators = np.array([mj.mj_name2id(m, mj.mjtObj.mjOBJ_ACTUATOR, f"servo/{n}")
                                for n in hand.joint_names])
    hand_bodies = np.flatnonzero(m.body_rootid == mj.mj_name2id(
        m, mj.mjtObj.mjOBJ_BODY, PREFIX + hand.palm_link))
    colliding = (m.geom_contype != 0) | (m.geom_conaffinity != 0)
    scene.hand_geoms = np.flatnonzero(np.isin(m.geom_bodyid, hand_bodies) & colliding)
    scene.mocap = int(m.body_mocapid[hand_bodies[0]])
    # servo damping: critical for each joint's own inertia at qpos0 (armature included)
    kv = 2.0 * np.sqrt(kp * m.dof_M0[scene.joint_dof])
    m.actuator_biasprm[scene.actuators, 2] = -kv
    fingers, bodies = [], []
    for c in hand.contacts:
        b = mj.mj_name2id(m, mj.mjtObj.mjOBJ_BODY, PREFIX + c.link.split("__")[0])
        if b < 0:
            raise PhysicsError(f"contact link {c.link!r} is not a body of {source.file}")
        rigid = {b} | {i for i in range(m.nbody) if _rigidly_below(m, i, b)}
        fingers.append(np.flatnonzero(np.isin(m.geom_bodyid, list(rigid)) & colliding))
        bodies.append(b)
    scene.finger_geoms, scene.finger_bodies = tuple(fingers), tuple(bodies)
    return scene



def _rigidly_below(m: mj.MjModel, i: int, b: int) -> bool:
    """Body i hangs from body b through jointless bodies only (moves rigidly with it)."""
    while i > b and m.body_jntnum[i] == 0:
        i = int(m.body_parentid[i])
        if i == b:
            return True
    return False
