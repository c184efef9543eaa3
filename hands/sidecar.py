"""The grasp sidecar: what a URDF or MJCF file lacks for grasp synthesis, in a short YAML.

    schema: graspdb.hand-sidecar/1
    name: allegro                 # the hand's name in graspdb
    description: right_hand.xml   # optional: the description file, relative to this file
    palm_link: palm               # the palm frame (a link / body of the file)
    palm_normal: [1, 0, 0]        # optional, palm frame: the side the hand grasps on, out of
                                  #   the palm face (default: from the palm origin towards the
                                  #   mean fingertip contact at mid-range; `hand check` prints it)
    max_contact_force: 10.0       # N per fingertip
    friction_margin: 0.3          # optional: the m_μ a build plans this hand with (forces
                                  #   within μ(1 − m_μ)) unless its spec names one
    all_loads: true               # optional: a build plans this hand to hold its weight along
                                  #   ±x, ±y, ±z too unless its spec names margins.all_loads
    torque_limits:                # N·m
      default: 0.7                #   for joints the file gives no effort
      all: null                   #   for every joint, replacing the file's efforts
      joints: {thj0: 0.5}         #   per joint, wins over both
    fingers:                      # the contact fingers (2 or more), in order
      - {name: index, link: ff_tip}                   # pad fitted to the tip geometry
      - {name: thumb, link: th_tip, normal: [1, 0, 0],  # the pad's axis, link frame
         pad: {half_angle_deg: 60, side_half_angle_deg: 30, edge_radius: 0.004}}
      - {name: little, link: lf_tip, point: [0, 0, 0.04], normal: [1, 0, 0],
         pad: {kind: point}}                          # a fixed point, 60° tilt bound
    held: {rfj0: 0.0}             # joints held still, rad
    couplings:                    # couplings the file lacks: follower: {follows, multiplier, offset}
      thj3: {follows: thj2, multiplier: 1.0, offset: 0.0}
    joint_limits: {ffj0: [-0.3, 0.3]}   # rad, overrides the file
    collision:
      exclude_links: []           # links without collision points
      max_spheres_per_link: 6
      radius_scale: 1.0
      extra_spheres: [{link: palm, center: [0, 0, 0.01], radius: 0.01}]
      outer_points_per_link: 0    # points on corners the inscribed spheres leave bare
      bounding_spheres_per_link: 0  # links without contacts (the palm aside): spheres holding
                                    # their whole mesh instead of inscribed ones; 0: inscribed

Only the structure is checked here; names are checked against the file by
``hands.assemble.check_hand``, which lists every problem at once.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from graspdb.errors import HandModelError

SCHEMA = "graspdb.hand-sidecar/1"
#: the largest friction margin m_μ a hand or a build may plan with (forces within μ(1 − m_μ));
#: one bound for sidecars, build specs and builder.margins.Margins
MAX_FRICTION_MARGIN = 0.9
_TOP = {"schema", "name", "description", "palm_link", "palm_normal", "max_contact_force",
        "friction_margin", "all_loads", "torque_limits", "fingers", "held", "couplings",
        "joint_limits", "collision"}
_COLLISION = {"exclude_links", "max_spheres_per_link", "radius_scale", "extra_spheres",
              "outer_points_per_link", "bounding_spheres_per_link"}


class SidecarError(HandModelError):
    """A sidecar file that is missing, malformed or inconsistent with its description."""


@dataclass(frozen=True)
class FingerSpec:
    name: str
    link: str
    point: tuple[float, float, float] | None = None  # m, link frame; None: from geometry
    normal: tuple[float, float, float] | None = None  # unit, link frame; None: from geometry
    pad: PadSpec | None = None  # None: a pad fitted to the tip geometry with the defaults


@dataclass(frozen=True)
class PadSpec:
    """How a finger's pad is made: ``point`` (a fixed point with a tilt bound, the model
    before rolling contact) or ``fit`` (hands.pad_fit, to the tip link's geometry)."""

    kind: str = "fit"
    half_angle_deg: float = 60.0
    side_half_angle_deg: float = 90.0
    edge_radius: float | None = None  # m; None: fitted too
    extent: tuple[float, float, float, float] | None = None  # m, pad frame; None: fitted


PAD_KEYS = {"kind", "half_angle_deg", "side_half_angle_deg", "edge_radius", "extent"}
PAD_KINDS = ("fit", "point")


def _pad_spec(doc, where: str) -> PadSpec:
    if not isinstance(doc, dict):
        raise SidecarError(f"{where}: expected a mapping with keys {sorted(PAD_KEYS)}, "
                           f"got {doc!r}")
    _unknown(doc, PAD_KEYS, where + ": ")
    kind = doc.get("kind", "fit")
    if kind not in PAD_KINDS:
        raise SidecarError(f"{where}.kind: {kind!r}; valid: {', '.join(PAD_KINDS)}")
    out = {"kind": kind}
    for key, hi in (("half_angle_deg", 90.0), ("side_half_angle_deg", 90.0)):
        if key in doc:
            v = _number(doc[key], f"{where}.{key}")
            if v > hi:
                raise SidecarError(f"{where}.{key}: {v}; valid: 0 < angle <= {hi} deg")
            out[key] = v
    if doc.get("edge_radius") is not None:
        v = _number(doc["edge_radius"], f"{where}.edge_radius")
        if v >= 0.05:
            raise SidecarError(f"{where}.edge_radius: {v} m; valid: 0 < r < 0.05 m")
        out["edge_radius"] = v
    if doc.get("extent") is not None:
        e = doc["extent"]
        if not isinstance(e, list) or len(e) != 4 or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) for v in e) \
                or not (e[0] < e[1] and e[2] < e[3]) or max(map(abs, e)) > 0.1:
            raise SidecarError(f"{where}.extent: {e!r}; valid: [y_min, y_max, z_min, z_max] "
                               "m in the pad frame about its centre, min < max, |v| <= 0.1")
        out["extent"] = tuple(float(v) for v in e)
    return PadSpec(**out)


@dataclass(frozen=True)
class CouplingSpec:
    follows: str
    multiplier: float = 1.0
    offset: float = 0.0


@dataclass(frozen=True)
class SphereSpec:
    link: str
    center: tuple[float, float, float]
    radius: float


@dataclass(frozen=True)
class Sidecar:
    name: str
    palm_link: str
    fingers: tuple[FingerSpec, ...]
    source: str = ""
    description: str | None = None  # absolute path, when the sidecar names its file
    palm_normal: tuple[float, float, float] | None = None
    max_contact_force: float = 10.0
    # the friction margin m_μ a build uses for this hand where its spec names none (how far
    # the hand's model is from the real contact: builder/margins.py); None: the build's
    friction_margin: float | None = None
    # whether a build plans this hand for its weight along every axis where its spec does
    # not say (builder/margins.py); None: the build's
    all_loads: bool | None = None
    torque_default: float | None = None
    torque_all: float | None = None
    torque_joints: dict = field(default_factory=dict)
    held: dict = field(default_factory=dict)
    couplings: dict = field(default_factory=dict)  # follower → CouplingSpec
    joint_limits: dict = field(default_factory=dict)  # joint → (lower, upper)
    exclude_links: tuple[str, ...] = ()
    max_spheres_per_link: int = 6
    radius_scale: float = 1.0
    extra_spheres: tuple[SphereSpec, ...] = ()
    outer_points_per_link: int = 0  # hands.collision_points.outer_points; 0: none
    bounding_spheres_per_link: int = 0  # hands.collision_points.bounding_cover; 0: inscribed


def _vec3(value, where: str, unit: bool = False):
    a = np.asarray(value, dtype=float) if isinstance(value, (list, tuple)) else None
    if a is None or a.shape != (3,) or not np.all(np.isfinite(a)):
        raise SidecarError(f"{where}: expected 3 numbers [x, y, z], got {value!r}")
    if unit and np.linalg.norm(a) < 1e-9:
        raise SidecarError(f"{where}: a direction of zero length")
    return tuple(float(x) for x in a)


def _number(value, where: str, positive: bool = True) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
        raise SidecarError(f"{where}: expected a number, got {value!r}")
    if positive and value <= 0:
        raise SidecarError(f"{where}: must be > 0, got {value}")
    return float(value)


def _mapping(doc, key: str, where: str) -> dict:
    value = doc.get(key) or {}
    if not isinstance(value, dict):
        raise SidecarError(f"{where}{key}: expected a mapping (name: value), got {value!r}")
    return value


def _unknown(keys, valid, where: str) -> None:
    extra = sorted(set(keys) - valid)
    if extra:
        raise SidecarError(f"{where}unknown key(s) {extra}; valid: {', '.join(sorted(valid))}")


def parse_sidecar(doc, source: str = "<sidecar>", base: Path | None = None) -> Sidecar:
    """A Sidecar from a parsed YAML document; every message names the field at fault."""
    w = f"{source}: "
    if not isinstance(doc, dict):
        raise SidecarError(f"{w}expected a mapping at the top level, got {type(doc).__name__}")
    _unknown(doc, _TOP, w)
    if doc.get("schema", SCHEMA) != SCHEMA:
        raise SidecarError(f"{w}schema {doc.get('schema')!r}; valid: {SCHEMA!r}")
    for key in ("name", "palm_link", "fingers"):
        if key not in doc:
            raise SidecarError(f"{w}missing required key {key!r}")
    fingers = []
    if not isinstance(doc["fingers"], list) or len(doc["fingers"]) < 2:
        raise SidecarError(f"{w}fingers: expected a list of at least 2 contact fingers")
    for k, f in enumerate(doc["fingers"]):
        fw = f"{w}fingers[{k}]"
        if not isinstance(f, dict) or "link" not in f:
            raise SidecarError(f"{fw}: expected {{name, link, [point], [normal], [pad]}}, "
                               f"got {f!r}")
        _unknown(f, {"name", "link", "point", "normal", "pad"}, fw + ": ")
        fingers.append(FingerSpec(str(f.get("name", f["link"])), str(f["link"]),
                                  None if f.get("point") is None else _vec3(f["point"], fw + ".point"),
                                  None if f.get("normal") is None else
                                  _vec3(f["normal"], fw + ".normal", unit=True),
                                  None if f.get("pad") is None else
                                  _pad_spec(f["pad"], fw + ".pad")))
    names = [f.name for f in fingers]
    if len(set(names)) != len(names):
        raise SidecarError(f"{w}fingers: names {names} are not unique")
    tl = _mapping(doc, "torque_limits", w)
    _unknown(tl, {"default", "all", "joints"}, w + "torque_limits: ")
    tj = _mapping(tl, "joints", w + "torque_limits.")
    couplings = {}
    for follower, c in _mapping(doc, "couplings", w).items():
        cw = f"{w}couplings.{follower}"
        if not isinstance(c, dict) or "follows" not in c:
            raise SidecarError(f"{cw}: expected {{follows, [multiplier], [offset]}}, got {c!r}")
        _unknown(c, {"follows", "multiplier", "offset"}, cw + ": ")
        couplings[str(follower)] = CouplingSpec(str(c["follows"]),
                                                _number(c.get("multiplier", 1.0), cw, False),
                                                _number(c.get("offset", 0.0), cw, False))
    limits = {}
    for j, lim in _mapping(doc, "joint_limits", w).items():
        if not (isinstance(lim, list) and len(lim) == 2):
            raise SidecarError(f"{w}joint_limits.{j}: expected [lower, upper] rad, got {lim!r}")
        lo, hi = (_number(x, f"{w}joint_limits.{j}", False) for x in lim)
        if lo > hi:
            raise SidecarError(f"{w}joint_limits.{j}: lower {lo} > upper {hi}")
        limits[str(j)] = (lo, hi)
    col = _mapping(doc, "collision", w)
    _unknown(col, _COLLISION, w + "collision: ")
    extra = []
    for k, s in enumerate(col.get("extra_spheres") or []):
        sw = f"{w}collision.extra_spheres[{k}]"
        if not isinstance(s, dict) or not {"link", "center", "radius"} <= set(s):
            raise SidecarError(f"{sw}: expected {{link, center, radius}}, got {s!r}")
        extra.append(SphereSpec(str(s["link"]), _vec3(s["center"], sw + ".center"),
                                _number(s["radius"], sw + ".radius")))
    desc = doc.get("description")
    if desc is not None and base is not None:
        desc = str((base / desc).resolve())
    outer = col.get("outer_points_per_link", 0)
    if not isinstance(outer, int) or isinstance(outer, bool) or not 0 <= outer <= 64:
        raise SidecarError(f"{w}collision.outer_points_per_link: {outer!r}; valid: an "
                           f"integer 0..64")
    bounding = col.get("bounding_spheres_per_link", 0)
    if not isinstance(bounding, int) or isinstance(bounding, bool) or not 0 <= bounding <= 32:
        raise SidecarError(f"{w}collision.bounding_spheres_per_link: {bounding!r}; valid: an "
                           f"integer 0..32 (0: inscribed spheres)")
    fm = doc.get("friction_margin")
    if fm is not None:
        fm = _number(fm, w + "friction_margin", False)
        if not 0 <= fm <= MAX_FRICTION_MARGIN:
            raise SidecarError(f"{w}friction_margin: {fm}; valid: 0 <= friction_margin <= "
                               f"{MAX_FRICTION_MARGIN} "
                               f"(forces within μ(1 − m_μ))")
    all_loads = doc.get("all_loads")
    if all_loads is not None and not isinstance(all_loads, bool):
        raise SidecarError(f"{w}all_loads: {all_loads!r}; valid: true or false (plan for the "
                           f"weight along ±x, ±y, ±z too, or for the designed load only)")
    max_spheres = col.get("max_spheres_per_link", 6)
    if not isinstance(max_spheres, int) or max_spheres < 0:
        raise SidecarError(f"{w}collision.max_spheres_per_link: expected an integer >= 0")
    return Sidecar(
        name=str(doc["name"]), palm_link=str(doc["palm_link"]), fingers=tuple(fingers),
        source=source, description=desc,
        palm_normal=None if doc.get("palm_normal") is None else _vec3(
            doc["palm_normal"], w + "palm_normal", unit=True),
        max_contact_force=_number(doc.get("max_contact_force", 10.0), w + "max_contact_force"),
        friction_margin=fm, all_loads=all_loads,
        torque_default=None if tl.get("default") is None else _number(
            tl["default"], w + "torque_limits.default"),
        torque_all=None if tl.get("all") is None else _number(tl["all"], w + "torque_limits.all"),
        torque_joints={str(k): _number(v, f"{w}torque_limits.joints.{k}") for k, v in tj.items()},
        held={str(k): _number(v, f"{w}held.{k}", False)
              for k, v in _mapping(doc, "held", w).items()},
        couplings=couplings, joint_limits=limits,
        exclude_links=tuple(str(x) for x in col.get("exclude_links") or ()),
        max_spheres_per_link=max_spheres,
        radius_scale=_number(col.get("radius_scale", 1.0), w + "collision.radius_scale"),
        extra_spheres=tuple(extra),
        outer_points_per_link=outer, bounding_spheres_per_link=bounding)


def sidecar_margins(path) -> tuple[float | None, bool | None]:
    """The ``friction_margin`` and ``all_loads`` the sidecar at ``path`` gives its hand
    (None for each it does not give, both None without a sidecar)."""
    if path is None:
        return None, None
    sc = load_sidecar(path)
    return sc.friction_margin, sc.all_loads


def load_sidecar(path) -> Sidecar:
    path = Path(path)
    if not path.is_file():
        raise SidecarError(f"{path}: no such sidecar file")
    try:
        doc = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise SidecarError(f"{path}: not valid YAML ({exc})") from exc
    return parse_sidecar(doc, str(path), path.parent)
