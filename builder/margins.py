"""Safety margins of a stored grasp: how far inside friction and closure it must stay.

A grasp at the very edge of its friction cones, or with a Ferrari–Canny ε of 0.001, holds
only if the model is exact: a 1–3° error in a real contact normal breaks it. The program
keeps the forces inside the cone of μ·(1 − ``friction``) and every finger pushing with at
least ``min_normal_force_ratio`` × f_max; the verifier checks both with the real μ and
rejects grasps whose ε (unit primitive wrenches, the real cones) is below ``epsilon_min``.
It also works out the least grip that holds the weight along every axis (the verdict's
``all_loads_squeeze``); with ``all_loads`` a grasp without one is rejected.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from graspdb.errors import InvalidValueError
from graspdb.hands.sidecar import MAX_FRICTION_MARGIN

#: what ``all_loads`` asks a grasp to hold besides its designed load: its weight along +x, +y,
#: +z, −x, −y, −z of the object frame (unit directions, the program's and verifier's order)
AXIS_LOADS = np.vstack([np.eye(3), -np.eye(3)])


@dataclass(frozen=True)
class Margins:
    # m_μ: forces within μ(1 − m_μ); 0 = the Coulomb limit itself. A hand may have its own
    # (its sidecar's or its spec entry's ``friction_margin``: builder/jobs.margins_for); the
    # shipped Allegro sidecar says 0.3 (README "The friction margin")
    friction: float = 0.1
    epsilon_min: float = 0.002  # least Ferrari–Canny ε (torque length 0.05 m, L1 wrenches)
    # each finger pushes ≥ this × f_max (N / N). A finger at a token force lets go first
    # in MuJoCo (the Allegro's tray-like grasps: three tips under the object, the thumb at
    # 0.5 N on its side). 126 paper starts per object, Allegro on the YCB soup can and
    # mustard bottle, μ 0.5, ratio 0.22 (2026-12-18): at 0.05, 70 of 252 verify and 61 % of
    # those hold the designed load; at 0.3, 68 and 79 %
    min_normal_force_ratio: float = 0.3
    # m: the collision points of links that carry no contact stay this far outside the
    # object, so that the real link between them stays out too: the verifier rejects any of
    # it inside, since in MuJoCo such a link, touching, took 8–48 N of the load in 10 of the
    # 14 Allegro grasps that let go. Allegro, YCB soup can and mustard bottle, 126 starts
    # each (2026-12-21): neither rule 68 verified, 79 % hold the designed load; the
    # verifier's rule alone 39, 87 %; with this 1 mm margin too 60, 83 %. Barrett, default
    # build: 107 of 168 either way. A hand without real geometry (the iCub built-in) plans
    # without it (``for_hand``): nothing lies between its spheres, and at 1 mm the iCub
    # verified 28 instead of 71 of the default build's 168 trials
    link_clearance: float = 0.001
    # plan and check forces for the weight along ±x, ±y, ±z too (the program's β, the
    # verifier's certificate): a grasp that can hold its weight from any axis direction, and
    # the grip that does so. Barrett, cylinder, μ 0.5, ratio 0.22 (bench/physics.py,
    # 2026-12-18): 36 of 42 starts verify instead of 23; in MuJoCo 92 % hold the designed
    # load, 67 % all six (78 % / 4 % without).
    # Off by default: heavy objects and low μ cannot be held along every axis (the paper's
    # cylinder experiment: 456 instead of 1138 of 1890 Barrett trials verify); the default
    # build spec turns it on for the Barrett
    all_loads: bool = False

    def __post_init__(self):
        for name, value, lo, hi in (("friction", self.friction, 0.0, MAX_FRICTION_MARGIN),
                                    ("epsilon_min", self.epsilon_min, 0.0, 0.5),
                                    ("min_normal_force_ratio", self.min_normal_force_ratio,
                                     0.0, 0.5),
                                    ("link_clearance", self.link_clearance, 0.0, 0.02)):
            if not (np.isfinite(value) and lo <= value <= hi):
                raise InvalidValueError(f"margin {name}", value, f"{lo} <= {name} <= {hi}")

    def for_hand(self, real_geometry: bool) -> Margins:
        """These margins for a hand whose real geometry the verifier checks (or not: then
        without ``link_clearance``, which exists to keep that geometry out)."""
        return self if real_geometry else replace(self, link_clearance=0.0)

    def to_dict(self) -> dict:
        return {"friction": self.friction, "epsilon_min": self.epsilon_min,
                "min_normal_force_ratio": self.min_normal_force_ratio,
                "link_clearance": self.link_clearance, "all_loads": self.all_loads}
