"""Hand model: a tree of revolute joints, couplings, contacts and collision spheres.

Frames: every quantity is expressed in the frame of the link it belongs to; the hand's root
is the *palm frame* (``HandModel.palm_link``). Angles rad, lengths m, torques N·m, forces N.

Joint coordinates θ (one per revolute joint, in declaration order) are an affine function of
the independent coordinates q (the optimiser's variables):  θ = C q + c.  A joint is
independent unless it *mimics* another (θ_d = k θ_m + b) or is *held* at a fixed angle.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from graspdb.errors import HandModelError, UnknownNameError
from graspdb.hands.pads import FingertipPad, point_pad


def _as_vec(x, n: int, what: str) -> np.ndarray:
    a = np.asarray(x, dtype=float).reshape(-1)
    if a.shape != (n,) or not np.all(np.isfinite(a)):
        raise HandModelError(f"{what} must be {n} finite numbers, got {x!r}")
    return a


@dataclass(frozen=True)
class Mimic:
    """θ_self = multiplier · θ_joint + offset (rad)."""

    joint: str
    multiplier: float = 1.0
    offset: float = 0.0


@dataclass(frozen=True, eq=False)
class Joint:
    """A revolute (or fixed) joint: child frame = parent frame · origin · Rot(axis, θ)."""

    name: str
    parent: str
    child: str
    origin: np.ndarray  # (4, 4) homogeneous transform parent link → joint frame at θ = 0
    axis: np.ndarray | None = None  # (3,) unit axis in the joint frame; None = fixed joint
    lower: float = 0.0  # rad
    upper: float = 0.0  # rad
    effort: float = np.inf  # torque limit, N·m
    mimic: Mimic | None = None
    held_at: float | None = None  # rad: not a variable, held still at this angle

    def __post_init__(self):
        origin = np.asarray(self.origin, dtype=float)
        if origin.shape != (4, 4) or not np.all(np.isfinite(origin)):
            raise HandModelError(f"joint {self.name!r}: origin must be a finite 4x4 transform")
        object.__setattr__(self, "origin", origin)
        if self.axis is not None:
            axis = _as_vec(self.axis, 3, f"joint {self.name!r} axis")
            norm = np.linalg.norm(axis)
            if norm < 1e-9:
                raise HandModelError(f"joint {self.name!r}: axis has zero length")
            object.__setattr__(self, "axis", axis / norm)
            if not self.lower <= self.upper:
                raise HandModelError(
                    f"joint {self.name!r}: lower limit {self.lower} > upper limit {self.upper}")
            if not self.effort > 0:
                raise HandModelError(f"joint {self.name!r}: effort (torque limit) must be > 0")

    @property
    def revolute(self) -> bool:
        return self.axis is not None


@dataclass(frozen=True, eq=False)
class Contact:
    """The fingertip contact of one contact finger, in the frame of ``link``.

    ``pad`` is the finger's contact surface (``hands.pads``): the contact point rolls over it
    to where the pad's normal opposes the object's. ``point`` and ``normal`` are the pad's
    middle and axis (outward, from the finger towards the object it touches). Without a
    pad, the contact is a fixed point with a 60° tilt bound (``hands.pads.point_pad``).
    """

    finger: str
    link: str
    point: np.ndarray  # (3,) m
    normal: np.ndarray  # (3,) unit
    pad: FingertipPad | None = None

    def __post_init__(self):
        object.__setattr__(self, "point", _as_vec(self.point, 3, f"contact {self.finger} point"))
        n = _as_vec(self.normal, 3, f"contact {self.finger} normal")
        if np.linalg.norm(n) < 1e-9:
            raise HandModelError(f"contact {self.finger}: pad normal has zero length")
        object.__setattr__(self, "normal", n / np.linalg.norm(n))
        if self.pad is None:
            object.__setattr__(self, "pad", point_pad(self.point, self.normal))
        elif (np.linalg.norm(self.pad.middle - self.point) > 1e-6
              or self.pad.axis @ self.normal < 1 - 1e-9):
            raise HandModelError(f"contact {self.finger}: point and normal must be the pad's "
                                 f"middle {self.pad.middle.tolist()} and axis "
                                 f"{self.pad.axis.tolist()} (use Contact.on_pad)")

    @classmethod
    def on_pad(cls, finger: str, link: str, pad: FingertipPad) -> Contact:
        """The contact of ``finger`` on ``pad`` (link frame of ``link``)."""
        return cls(finger, link, pad.middle, pad.axis, pad)


@dataclass(frozen=True, eq=False)
class CollisionSphere:
    """A sphere of ``radius`` m around ``center`` (link frame) that must stay outside the object."""

    link: str
    center: np.ndarray  # (3,) m
    radius: float  # m

    def __post_init__(self):
        object.__setattr__(self, "center", _as_vec(self.center, 3, f"sphere on {self.link}"))
        if not (np.isfinite(self.radius) and 0.0 <= self.radius < 0.2):
            raise HandModelError(
                f"collision sphere on {self.link!r}: radius {self.radius} m; valid: 0 <= r < 0.2")


@dataclass(frozen=True, eq=False)
class HandModel:
    """A complete hand: kinematic tree, couplings, contacts, collision spheres, force limit."""

    name: str
    palm_link: str
    joints: tuple[Joint, ...]
    contacts: tuple[Contact, ...]
    spheres: tuple[CollisionSphere, ...] = ()
    max_contact_force: float = 10.0  # N, per fingertip
    description: str = ""
    # palm frame: the side the hand grasps on (out of the palm face); starts aim it at the object
    palm_normal: tuple[float, float, float] = (0.0, 0.0, 1.0)

    def __post_init__(self):
        object.__setattr__(self, "joints", tuple(self.joints))
        object.__setattr__(self, "contacts", tuple(self.contacts))
        object.__setattr__(self, "spheres", tuple(self.spheres))
        self._validate()

    # --- structure -----------------------------------------------------------------------
    def _validate(self) -> None:
        children: dict[str, Joint] = {}
        for j in self.joints:
            if j.child in children:
                raise HandModelError(f"link {j.child!r} has two parent joints")
            if j.child == self.palm_link:
                raise HandModelError(f"palm link {self.palm_link!r} cannot be a joint's child")
            children[j.child] = j
        links = set(self.links)
        for j in self.joints:
            if j.parent not in links:
                raise UnknownNameError(f"parent link of joint {j.name!r}", j.parent, links)
        # every link must reach the palm without a cycle
        for link in links:
            seen, cur = set(), link
            while cur != self.palm_link:
                if cur in seen:
                    raise HandModelError(f"kinematic loop through link {cur!r}")
                seen.add(cur)
                cur = children[cur].parent
        names = [j.name for j in self.joints]
        if len(set(names)) != len(names):
            raise HandModelError("joint names are not unique")
        by_name = {j.name: j for j in self.joints}
        revolute = [n for n in names if by_name[n].revolute]
        for j in self.joints:
            if j.mimic is None:
                continue
            if j.mimic.joint not in by_name or not by_name[j.mimic.joint].revolute:
                raise UnknownNameError(f"mimic target of {j.name!r}", j.mimic.joint, revolute)
            # a chain of mimics must end at an independent joint
            seen, cur = {j.name}, by_name[j.mimic.joint]
            while cur.mimic is not None:
                if cur.name in seen:
                    raise HandModelError(f"coupling loop: {' -> '.join(sorted(seen))}")
                seen.add(cur.name)
                cur = by_name[cur.mimic.joint]
        for c in self.contacts:
            if c.link not in links:
                raise UnknownNameError(f"link of contact {c.finger!r}", c.link, links)
        for s in self.spheres:
            if s.link not in links:
                raise UnknownNameError("link of collision sphere", s.link, links)
        if len(self.contacts) < 2:
            raise HandModelError("a hand needs at least 2 contact fingers")
        if not self.max_contact_force > 0:
            raise HandModelError("max_contact_force must be > 0 N")

    @cached_property
    def links(self) -> tuple[str, ...]:
        return (self.palm_link,) + tuple(j.child for j in self.joints)

    @cached_property
    def contact_links(self) -> frozenset[str]:
        """The links that carry a contact (a fingertip's pad); every other link must stay
        clear of the object."""
        return frozenset(c.link for c in self.contacts)

    @cached_property
    def revolute_joints(self) -> tuple[Joint, ...]:
        return tuple(j for j in self.joints if j.revolute)

    @cached_property
    def joint_names(self) -> tuple[str, ...]:
        """Names of θ, the revolute joints, in order."""
        return tuple(j.name for j in self.revolute_joints)

    @cached_property
    def dof_names(self) -> tuple[str, ...]:
        """Names of q, the independent coordinates."""
        return tuple(j.name for j in self.revolute_joints if j.mimic is None and j.held_at is None)

    def joint(self, name: str) -> Joint:
        for j in self.joints:
            if j.name == name:
                return j
        raise UnknownNameError("joint", name, [j.name for j in self.joints])

    @cached_property
    def coupling(self) -> tuple[np.ndarray, np.ndarray]:
        """(C (nθ, nq), c (nθ,)) with θ = C q + c."""
        jn, dn = self.joint_names, self.dof_names
        C, c = np.zeros((len(jn), len(dn))), np.zeros(len(jn))
        by_name = {j.name: j for j in self.revolute_joints}

        def resolve(name: str) -> tuple[np.ndarray, float]:
            j = by_name[name]
            if j.held_at is not None:
                return np.zeros(len(dn)), float(j.held_at)
            if j.mimic is None:
                row = np.zeros(len(dn))
                row[dn.index(name)] = 1.0
                return row, 0.0
            row, off = resolve(j.mimic.joint)
            return j.mimic.multiplier * row, j.mimic.multiplier * off + j.mimic.offset

        for i, name in enumerate(jn):
            C[i], c[i] = resolve(name)
        return C, c

    def theta(self, q) -> np.ndarray:
        """Joint angles θ (nθ,) from independent coordinates q (nq,), rad."""
        C, c = self.coupling
        return C @ np.asarray(q, dtype=float) + c

    def q_of(self, theta) -> np.ndarray:
        """Independent coordinates q (nq,) of joint angles θ (nθ,), rad: theta's inverse
        (least squares: exact for angles that satisfy the couplings, as stored ones do)."""
        C, c = self.coupling
        return self._coupling_pinv @ (np.asarray(theta, dtype=float) - c)

    @cached_property
    def _coupling_pinv(self) -> np.ndarray:
        """C⁺ (nq, nθ), the least-squares inverse q_of applies: formed once, not solved per
        call (the Barrett: 3 against 27 µs a call, and the service's sampler asks q_of several
        times a candidate)."""
        return np.linalg.pinv(self.coupling[0])

    @cached_property
    def q_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Bounds on q such that every joint coupled to it stays within its own limits."""
        C, c = self.coupling
        lo = np.full(len(self.dof_names), -np.inf)
        hi = np.full(len(self.dof_names), np.inf)
        for i, j in enumerate(self.revolute_joints):
            if j.held_at is not None:
                continue
            nz = np.flatnonzero(C[i])
            if nz.size == 0:  # follows a held joint (or multiplier 0): a constant angle
                if not j.lower - 1e-9 <= c[i] <= j.upper + 1e-9:
                    raise HandModelError(f"joint {j.name!r} is coupled to a constant {c[i]} rad "
                                         f"outside its limits [{j.lower}, {j.upper}]")
                continue
            k = int(nz[0])
            a, b = C[i, k], c[i]
            # lower <= a q + b <= upper, a != 0
            l, u = sorted(((j.lower - b) / a, (j.upper - b) / a))
            lo[k], hi[k] = max(lo[k], l), min(hi[k], u)
        if np.any(lo > hi + 1e-12):
            bad = [self.dof_names[k] for k in np.flatnonzero(lo > hi)]
            raise HandModelError(f"couplings make joint limits empty for {bad}")
        return lo, hi

    @cached_property
    def tau_max(self) -> np.ndarray:
        """Torque limit per revolute joint (nθ,), N·m."""
        return np.array([j.effort for j in self.revolute_joints])

    def finger_joints(self, link: str) -> list[int]:
        """Indices into θ of the revolute joints between the palm and ``link``."""
        child_to_joint = {j.child: j for j in self.joints}
        idx, cur = [], link
        while cur != self.palm_link:
            j = child_to_joint[cur]
            if j.revolute:
                idx.append(self.joint_names.index(j.name))
            cur = j.parent
        return idx[::-1]

    def weight_for_ratio(self, ratio: float) -> float:
        """Object weight (N) for the paper's weight / maximal-force ratio (§8.1), where the
        maximal force is that of all contact fingers together."""
        return ratio * len(self.contacts) * self.max_contact_force

    def mid_q(self) -> np.ndarray:
        lo, hi = self.q_bounds
        return 0.5 * (lo + hi)

    def to_dict(self) -> dict:
        """A JSON-able description (for reports and library files)."""
        return {
            "name": self.name,
            "palm_link": self.palm_link,
            "palm_normal": list(self.palm_normal),
            "max_contact_force_N": self.max_contact_force,
            "joints": [{
                "name": j.name, "parent": j.parent, "child": j.child,
                "origin": j.origin.tolist(),
                "axis": None if j.axis is None else j.axis.tolist(),
                "lower": j.lower, "upper": j.upper,
                "effort": None if not np.isfinite(j.effort) else j.effort,
                "mimic": None if j.mimic is None else vars(j.mimic),
                "held_at": j.held_at,
            } for j in self.joints],
            "contacts": [{"finger": c.finger, "link": c.link, "point": c.point.tolist(),
                          "normal": c.normal.tolist(), "pad": c.pad.to_dict()}
                         for c in self.contacts],
            "spheres": [{"link": s.link, "center": s.center.tolist(), "radius": s.radius}
                        for s in self.spheres],
        }

    @classmethod
    def from_dict(cls, d: dict, description: str = "") -> HandModel:
        """The HandModel that ``to_dict()`` described."""
        joints = tuple(Joint(
            j["name"], j["parent"], j["child"], np.asarray(j["origin"], float),
            None if j["axis"] is None else np.asarray(j["axis"], float), j["lower"],
            j["upper"], np.inf if j["effort"] is None else j["effort"],
            None if j["mimic"] is None else Mimic(**j["mimic"]), j["held_at"])
            for j in d["joints"])
        # documents written before pads carry none: theirs was the point pad
        contacts = tuple(Contact(c["finger"], c["link"], c["point"], c["normal"],
                                 FingertipPad.from_dict(c["pad"]) if c.get("pad") else None)
                         for c in d["contacts"])
        spheres = tuple(CollisionSphere(s["link"], s["center"], s["radius"])
                        for s in d["spheres"])
        return cls(d["name"], d["palm_link"], joints, contacts, spheres,
                   d["max_contact_force_N"], description, tuple(d["palm_normal"]))
