"""MJCF → HandDescription, compiled by the mujoco package (defaults, classes and
``autolimits`` resolved by MuJoCo itself, not re-implemented here).

Each body becomes a link. A hinge joint becomes a revolute joint into its body; a body with
several hinges gets one intermediate link per extra hinge, and a hinge placed off the body
origin (``pos``) gets a fixed joint back to the body frame, so link frames are always the
MJCF body frames. Couplings: joint equality constraints (θ₁ = c₀ + c₁θ₂); fixed tendons
held at a constant length by a tendon equality (two joints: θ_b = (L − a θ_a) / b); and
fixed tendons driven by an actuator of their own (the J0 = J1 + J2 kind, one motor for two
joints) whose joints have no actuator of their own: the pair is underactuated, and since the
hand model has one coordinate per motor it is imported as an equal split, a θ_a = b θ_b
(the split a free finger takes; in contact the real split depends on the load), with a
note. Torque limits: the joint's ``actuatorfrcrange``, else actuator ``forcerange`` × gear
(× the tendon coefficient for a tendon actuator). Geoms with ``contype`` or ``conaffinity``
set are collision geometry, the rest visual.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

from graspdb.hands.description import HandDescription, LinkGeometry, pose_matrix
from graspdb.hands.model import Joint, Mimic
from graspdb.hands.urdf_loader import HandFileError


def _name(mj, m, kind, i: int, fallback: str) -> str:
    return mj.mj_id2name(m, kind, i) or f"{fallback}{i}"


def _geom_mesh(mj, m, g: int) -> tuple[str, trimesh.Trimesh, dict]:
    """The geom's mesh in its body frame and, for spheres/capsules, their exact shape."""
    T = pose_matrix(m.geom_pos[g], m.geom_quat[g])
    t, size, extra = int(m.geom_type[g]), m.geom_size[g], {}
    G = mj.mjtGeom
    if t == G.mjGEOM_SPHERE:
        mesh, kind = trimesh.creation.icosphere(2, radius=size[0]), "sphere"
        extra["sphere"] = (tuple(T[:3, 3]), float(size[0]))
    elif t == G.mjGEOM_CAPSULE:
        mesh, kind = trimesh.creation.capsule(height=2 * size[1], radius=size[0]), "capsule"
        a, b = T[:3, :3] @ [0, 0, -size[1]] + T[:3, 3], T[:3, :3] @ [0, 0, size[1]] + T[:3, 3]
        extra["capsule"] = (a, b, float(size[0]))
    elif t == G.mjGEOM_CYLINDER:
        mesh, kind = trimesh.creation.cylinder(radius=size[0], height=2 * size[1]), "cylinder"
    elif t == G.mjGEOM_BOX:
        mesh, kind = trimesh.creation.box(extents=2 * size[:3]), "box"
    elif t == G.mjGEOM_ELLIPSOID:
        mesh = trimesh.creation.icosphere(2)
        mesh.apply_scale(size[:3])
        kind = "ellipsoid"
    elif t == G.mjGEOM_MESH:
        k = int(m.geom_dataid[g])
        v0, nv = int(m.mesh_vertadr[k]), int(m.mesh_vertnum[k])
        f0, nf = int(m.mesh_faceadr[k]), int(m.mesh_facenum[k])
        mesh = trimesh.Trimesh(m.mesh_vert[v0:v0 + nv].copy(), m.mesh_face[f0:f0 + nf].copy(),
                               process=False)
        kind = "mesh"
    else:
        return "", None, {}
    mesh.apply_transform(T)
    return kind, mesh, extra


def _efforts(mj, m) -> dict[int, float]:
    """Torque limit per joint id: the joint's own ``actuatorfrcrange``, else the largest
    ``forcerange`` × gear of the actuators that drive it."""
    out: dict[int, float] = {}
    for j in range(m.njnt):
        if m.jnt_actfrclimited[j]:
            out[j] = float(np.max(np.abs(m.jnt_actfrcrange[j])))
    for a in range(m.nu):
        if int(m.actuator_trntype[a]) != mj.mjtTrn.mjTRN_JOINT or not m.actuator_forcelimited[a]:
            continue
        j = int(m.actuator_trnid[a, 0])
        if m.jnt_actfrclimited[j]:
            continue
        tau = float(np.max(np.abs(m.actuator_forcerange[a])) * abs(m.actuator_gear[a, 0]))
        out[j] = max(out.get(j, 0.0), tau)
    for a in range(m.nu):  # a tendon actuator's force F gives joint torques coef · F
        if int(m.actuator_trntype[a]) != mj.mjtTrn.mjTRN_TENDON or not m.actuator_forcelimited[a]:
            continue
        F = float(np.max(np.abs(m.actuator_forcerange[a])) * abs(m.actuator_gear[a, 0]))
        for j, coef in _fixed_tendon_joints(mj, m, int(m.actuator_trnid[a, 0])) or ():
            if not m.jnt_actfrclimited[j]:
                out[j] = max(out.get(j, 0.0), F * abs(coef))
    return out


def _fixed_tendon_joints(mj, m, k: int) -> list[tuple[int, float]] | None:
    """(joint id, coefficient) of fixed tendon ``k``; None for a spatial tendon."""
    adr, num = int(m.tendon_adr[k]), int(m.tendon_num[k])
    if any(int(m.wrap_type[adr + i]) != mj.mjtWrap.mjWRAP_JOINT for i in range(num)):
        return None
    return [(int(m.wrap_objid[adr + i]), float(m.wrap_prm[adr + i])) for i in range(num)]


def _actuated_tendons(mj, m, jname, notes, out: dict[str, Mimic]) -> None:
    """Couplings of fixed tendons that a motor drives (see the module docstring)."""
    own = {int(m.actuator_trnid[a, 0]) for a in range(m.nu)
           if int(m.actuator_trntype[a]) == mj.mjtTrn.mjTRN_JOINT}
    for a in range(m.nu):
        if int(m.actuator_trntype[a]) != mj.mjtTrn.mjTRN_TENDON:
            continue
        k = int(m.actuator_trnid[a, 0])
        pairs = _fixed_tendon_joints(mj, m, k)
        tname = mj.mj_id2name(m, mj.mjtObj.mjOBJ_TENDON, k) or f"tendon{k}"
        if pairs is None:
            notes.append(f"actuated spatial tendon {tname!r} is not a joint coupling; its "
                         f"joints import as independent")
            continue
        names = [jname(j) for j, _ in pairs]
        if any(j in own for j, _ in pairs) or any(n in out for n in names):
            notes.append(f"actuated fixed tendon {tname!r} drives {names}, which also have "
                         f"actuators or couplings of their own: imported as independent")
            continue
        if len(pairs) != 2:
            notes.append(f"actuated fixed tendon {tname!r} drives {len(pairs)} joints {names}; "
                         f"graspdb couples two joints, so they import as independent (give "
                         f"couplings in the sidecar to tie them)")
            continue
        (ja, ca), (jb, cb) = pairs
        out[jname(jb)] = Mimic(jname(ja), ca / cb, 0.0)
        notes.append(f"actuated fixed tendon {tname!r} ({ca:g}·{jname(ja)} + {cb:g}·"
                     f"{jname(jb)}, one motor for two joints) imported as the equal split "
                     f"{jname(jb)} = {ca / cb:g}·{jname(ja)}; in contact the real split "
                     f"depends on the load")


def _couplings(mj, m, jname, notes) -> dict[str, Mimic]:
    """Equality constraints that tie one joint to another (linear), by follower name."""
    out: dict[str, Mimic] = {}
    E = mj.mjtEq
    for e in range(m.neq):
        if not m.eq_active0[e]:
            continue
        t, data = int(m.eq_type[e]), m.eq_data[e]
        if t == E.mjEQ_JOINT:
            a, b = int(m.eq_obj1id[e]), int(m.eq_obj2id[e])
            if b < 0:
                notes.append(f"joint {jname(a)!r} is held by an equality at {data[0]:.4g} rad")
                out[jname(a)] = Mimic("", 0.0, float(data[0]))  # resolved as held below
                continue
            if np.any(np.abs(data[2:5]) > 1e-12):
                raise HandFileError(f"joint equality {jname(a)!r}~{jname(b)!r} is polynomial "
                                    f"(coefficients {data[:5].tolist()}); only linear "
                                    f"couplings θ₁ = c₀ + c₁θ₂ can be represented")
            out[jname(a)] = Mimic(jname(b), float(data[1]), float(data[0]))
        elif t == E.mjEQ_TENDON and int(m.eq_obj2id[e]) < 0:
            k = int(m.eq_obj1id[e])
            pairs = _fixed_tendon_joints(mj, m, k)
            if pairs is None:
                continue  # a spatial tendon does not couple joint angles linearly
            if len(pairs) != 2:
                raise HandFileError(f"fixed tendon {k} couples {len(pairs)} joints; graspdb "
                                    f"represents couplings of two joints")
            (ja, ca), (jb, cb) = pairs
            out[jname(jb)] = Mimic(jname(ja), -ca / cb, float(data[0]) / cb)
            notes.append(f"fixed tendon couples {jname(jb)!r} to {jname(ja)!r}")
    _actuated_tendons(mj, m, jname, notes, out)
    return out


def load_mjcf(path) -> HandDescription:
    """Read an MJCF file (compiled by MuJoCo) into a HandDescription."""
    import mujoco as mj

    path = Path(path)
    if not path.is_file():
        raise HandFileError(f"{path}: no such MJCF file")
    try:
        m = mj.MjModel.from_xml_path(str(path))
    except Exception as exc:  # MuJoCo reports XML and compile errors as ValueError et al.
        raise HandFileError(f"{path}: MuJoCo cannot compile it ({exc})") from exc
    O = mj.mjtObj
    body = lambda i: _name(mj, m, O.mjOBJ_BODY, i, "body")  # noqa: E731
    jname = lambda i: _name(mj, m, O.mjOBJ_JOINT, i, "joint")  # noqa: E731
    notes: list[str] = []
    efforts, coupled = _efforts(mj, m), _couplings(mj, m, jname, notes)
    roots = [i for i in range(1, m.nbody) if int(m.body_parentid[i]) == 0]
    if len(roots) != 1:
        raise HandFileError(f"{path}: expected one body under the world, found "
                            f"{[body(i) for i in roots]}")
    joints: list[Joint] = []
    for i in range(1, m.nbody):
        if i == roots[0]:
            continue
        parent, name = body(int(m.body_parentid[i])), body(i)
        origin = pose_matrix(m.body_pos[i], m.body_quat[i])
        hinges = list(range(int(m.body_jntadr[i]), int(m.body_jntadr[i]) + int(m.body_jntnum[i])))
        if not hinges:
            joints.append(Joint(f"{name}_fixed", parent, name, origin))
            continue
        for n, j in enumerate(hinges):
            t = int(m.jnt_type[j])
            if t == mj.mjtJoint.mjJNT_FREE and i == roots[0]:
                continue
            if t != mj.mjtJoint.mjJNT_HINGE:
                raise HandFileError(f"{path}: joint {jname(j)!r} is not a hinge (type {t}); "
                                    f"the hand model supports hinge joints")
            pos = np.asarray(m.jnt_pos[j], float)
            last = n == len(hinges) - 1
            child = name if last and np.allclose(pos, 0) else f"{name}__{jname(j)}"
            if m.jnt_limited[j]:
                lo, hi = (float(x) for x in m.jnt_range[j])
            else:
                lo, hi = -np.pi, np.pi
                notes.append(f"unlimited hinge {jname(j)!r} limited to ±π")
            T = origin @ pose_matrix(pos)
            mimic = coupled.get(jname(j))
            held = None
            if mimic is not None and mimic.joint == "":
                mimic, held = None, mimic.offset
            joints.append(Joint(jname(j), parent, child, T, m.jnt_axis[j], lo, hi,
                                efforts.get(j, np.inf), mimic, held))
            origin, parent = pose_matrix(-pos), child
            if last and child != name:
                joints.append(Joint(f"{name}_frame", child, name, origin))
    geometry = []
    for g in range(m.ngeom):
        kind, mesh, extra = _geom_mesh(mj, m, g)
        if mesh is None:
            continue
        collision = bool(m.geom_contype[g] or m.geom_conaffinity[g])
        geometry.append(LinkGeometry(body(int(m.geom_bodyid[g])), kind, mesh, collision,
                                     **extra))
    model_name = path.stem
    return HandDescription(model_name, str(path), "mjcf", body(roots[0]), tuple(joints),
                           tuple(geometry), tuple(notes))
