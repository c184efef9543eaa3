"""New grasps near the hand's palm pose, drawn, repaired and checked within a time budget.

For a query with a palm pose, the service draws candidates from the library's density near
that pose (runtime/conditional.py), brings each onto the object (runtime/repair.py), applies
the query's support plane and approach cone, and keeps those that pass its check
(runtime/sample_check.py); they are returned with ``"origin": "sampled-verified"``. Until
the budget runs out or enough are accepted. Object frame throughout; the service moves the
query into it and the answers out of it.

A library's sampler is built on its first sampled query (LibrarySampler.load: the hand model,
the object's surface and the spec's cells, then a warm-up that measures its costs), not at
service start: a service that never samples imports no scipy or numba.
"""

from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from graspdb.hands.kinematics import hand_points_in_object
from graspdb.hands.model import HandModel
from graspdb.lp import WarmStart
from graspdb.runtime.conditional import PalmConditioner
from graspdb.runtime.density import GraspDensity
from graspdb.runtime.query import DEFAULT_ROTATION_WEIGHT
from graspdb.runtime.repair import repair_many
from graspdb.runtime.sample_check import CheckSettings, SampleCheck, check_sample
from graspdb.runtime.truth_checks import TruthMesh

ORIGIN = "sampled-verified"
BATCH = 4  # draws made together from the density (one conditional draw of 4)
# stored grasps slid towards the palm pose before any draw. 6, not 3 (2026-12-24, bench/
# sampler.py, 200 held-out requests at 10 ms, three seeds): the default Barrett library
# (planned for all loads, its anchors tried least loaded first) answered 137–154 of 200
# instead of 113–129; the iCub's, the YCB soup cans' the same (157/158, 87/88, 43/41); 10
# answered more on the Barrett but with farther grasps first (the least loaded of 10)
ANCHORS = 6
# each stored grasp is tried twice: slid far (5 steps of ≤ 8 mm, 0.08 rad), then near (3 of
# ≤ 5 mm, 0.05 rad). Measured (bench/sampler.py --seed 3, 60 requests, the same in both):
# at held-out poses the reply is 6.7× (Barrett) and 8.3× (iCub) closer than the nearest
# stored grasp, against 2.1× and 2.1× with the near slide alone; off the grasps ("near"
# requests) about as many are answered (Barrett 21 against 24 of 60, iCub 31 against 33)
# The far slide's 5 steps are lengthened to the stored grasp's gap to the request, up to
# FAR_STEPS (LibrarySampler._reach): on YCB libraries, whose nearest stored grasp is 6-10 cm
# away, the reply went from 1.11x to 1.80x closer (Barrett, soup can; docs/service.md)
SLIDES = ((5, (0.008, 0.08)), (3, (0.005, 0.05)))  # (steps, pull per step (m, rad))
SETTLE = 6  # then steps without the pull, to converge
WARM_CHECKS = 3  # stored grasps a sampler's warm-up checks, for its first check costs
FAR_STEPS = 12  # the far slide's most steps, for a stored grasp beyond 5 steps' reach


def palm_gaps(positions, quaternions, position, quaternion_xyzw):
    """((N,) m, (N,) rad): how far palm poses (N, 3), (N, 4) are from one pose (3,), (4,),
    in position and in angle (object frame)."""
    dang = 2 * np.arccos(np.clip(np.abs(np.asarray(quaternions) @ np.asarray(quaternion_xyzw)),
                                 0, 1))
    return np.linalg.norm(np.asarray(positions) - np.asarray(position), axis=1), dang


@dataclass(frozen=True, eq=False)
class SampledGrasp:
    """One accepted sample, object frame: palm pose, every joint angle θ, the check's
    contacts, normals and forces."""

    position: np.ndarray  # (3,) m
    quaternion_xyzw: np.ndarray  # (4,) w ≥ 0
    theta: np.ndarray  # (nθ,) rad
    check: SampleCheck
    repair_iterations: int
    kind: str = "draw"  # "anchor": a stored grasp slid towards the palm pose; "draw"
    anchor_row: int = -1  # the stored grasp it started from (or is nearest to)


# s of the budget a check leaves at its end: it stops between its steps, and its longest
# step begun just before its deadline runs on (measured on the Barrett's 10 ms queries: the
# real geometry's dense samples up to 1.4 ms, the LP's stop 0.6 ms)
CHECK_RESERVE = 1e-3


def percentile(values, q: float) -> float:
    """numpy's default (linear) percentile ``q`` (0–100) of a few floats (0.0 of none), in
    plain Python: np.percentile costs some 60 µs a call in its argument handling, and the
    running costs take two after every repair (profiled: about 0.5 ms of a 10 ms query)."""
    x = sorted(values)
    if not x:
        return 0.0
    at = (len(x) - 1) * q / 100.0
    i = int(at)
    if i + 1 >= len(x):
        return float(x[-1])
    return float(x[i] + (x[i + 1] - x[i]) * (at - i))


class Costs:
    """Running estimates (s) of a repair on a library, for keeping to a budget: a repair of
    at most k steps costs ``overhead`` + (the 90th percentile of the last ``keep`` repairs'
    evaluations, at most k + 1) × (the 90th percentile of their time per evaluation) —
    most stop well before k (budgeting every repair for all k steps left the iCub's 10 ms
    queries a third as many checks); 0 before any (LibrarySampler.warm_up measures the
    first). An estimate above what a budget leaves would never be measured again (nothing
    is begun), so a few slow measurements (a busy machine during the warm-up) would stop
    every later query from repairing anything. So each time the budget turns a repair
    away, the estimate is brought down (``turned_away``) until one is begun and measured
    again.

    A check stops at the deadline (runtime/sample_check.py), so it needs no such estimate;
    but one begun with less time left than the quickest checks that passed
    (``check_s``: the 10th percentile of the last ``keep`` passing checks) would only be
    stopped: it is not begun (measured on the Barrett's 10 ms queries, such checks ran
    about 1 ms past the deadline before their first stop), and each time that turns one
    away the estimate comes down by a tenth, as the repair's does."""

    def __init__(self, keep: int = 64):
        self._step: deque = deque(maxlen=keep)
        self._evals: deque = deque(maxlen=keep)
        self._passed: deque = deque(maxlen=keep)
        self.overhead = 0.0  # s per repair call, whatever its steps
        self._est = [0.0, 0.0, 0.0]  # s per evaluation, evaluations, s per passing check

    def clear(self) -> None:
        self._step.clear()
        self._evals.clear()
        self._passed.clear()
        self.overhead = 0.0
        self._est = [0.0, 0.0, 0.0]

    def _refresh(self, *kinds: int) -> None:
        """The estimates of the windows ``kinds`` that changed: 0 step, 1 evaluations (their
        90th percentiles), 2 passing checks (its 10th). Kept, not computed per query."""
        windows = (self._step, self._evals, self._passed)
        for k in kinds:
            self._est[k] = percentile(windows[k], 10 if k == 2 else 90)

    def add_repair(self, seconds: float, evaluations: int) -> None:
        self._step.append(max(seconds - self.overhead, 0.0) / evaluations)
        self._evals.append(evaluations)
        self._refresh(0, 1)

    def add_passed_check(self, seconds: float) -> None:
        self._passed.append(seconds)
        self._refresh(2)

    def turned_away(self, what: str = "repair") -> None:
        """The budget turned a "repair" away: drop the longest measurement, or with three
        or fewer left (the warm-up's, which a process just started can make slow:
        measured, a sampling worker's froze every later query) shorten them all by a fifth,
        so that the estimate comes down until one is begun and measured again. A "check":
        every passing check's time shortened by a tenth."""
        if what == "check":
            _scale(self._passed, 0.9)
            self._refresh(2)
            return
        if len(self._step) > 3:
            self._step.remove(max(self._step))
        else:
            _scale(self._step, 0.8)
        self._refresh(0)

    def repair_s(self, iterations: int) -> float:
        """A repair of at most ``iterations`` steps (it evaluates one more than it steps)."""
        return self.overhead + self._est[0] * min(iterations + 1, max(self._est[1], 1.0))

    def steps_within(self, seconds: float) -> int:
        """The most steps a repair can take in ``seconds`` at the slowest time per
        evaluation of the last ``keep`` repairs (it evaluates one more than it steps; the
        90th percentile let repairs on a YCB grid, whose steps vary more, run 0.6 ms past a
        10 ms budget); a large number before any measurement."""
        slowest = max(self._step, default=0.0)
        if slowest <= 0.0:
            return 1 << 30
        return int((seconds - self.overhead) / slowest) - 1

    def check_s(self) -> float:
        """The least time a check that may pass needs (0 before any passed)."""
        return self._est[2]


def _scale(window: deque, factor: float) -> None:
    """Every measurement in ``window`` times ``factor``, in place."""
    kept = [factor * v for v in window]
    window.clear()
    window.extend(kept)


@dataclass
class SampleStats:
    drawn: int = 0
    repaired: int = 0
    rejected_by: dict | None = None
    accepted: int = 0
    elapsed_s: float = 0.0

    def reject(self, why: str, count: int = 1) -> None:
        if count:
            self.rejected_by = self.rejected_by or {}
            self.rejected_by[why] = self.rejected_by.get(why, 0) + count

    def to_dict(self) -> dict:
        return {"drawn": self.drawn, "repaired": self.repaired, "accepted": self.accepted,
                "rejected": dict(self.rejected_by or {}),
                "elapsed_ms": round(self.elapsed_s * 1e3, 3)}


def settings_from_spec(spec: dict, mu: float, weight: float,
                       centre_of_mass=(0.0, 0.0, 0.0)) -> CheckSettings:
    """The check of one cell (μ, weight N) of a library, with its spec's gravity and
    margins, the weight acting at ``centre_of_mass`` (3,) m, object frame."""
    m = spec.get("margins") or {}
    g = np.asarray(spec.get("gravity") or (0.0, 0.0, -1.0), float)
    return CheckSettings(mu=float(mu), weight=float(weight),
                         centre_of_mass=tuple(map(float, centre_of_mass)),
                         gravity=tuple(g / np.linalg.norm(g)),
                         friction_margin=float(m.get("friction", 0.1)),
                         epsilon_min=float(m.get("epsilon_min", 0.002)),
                         min_normal_force_ratio=float(m.get("min_normal_force_ratio", 0.05)),
                         all_loads=bool(m.get("all_loads", False)))


def anchor_loads(contact_forces, f_max: float, cells) -> np.ndarray | None:
    """(N,) each stored grasp's largest contact force (``contact_forces`` (N, F, 3) N) over
    the hand's limit ``f_max`` N, where some cell (CheckSettings) holds the weight along
    every axis (all_loads), else None: only there does the LP's force limit refuse most
    slid grasps, and the anchors are ordered by it (LibrarySampler.candidates)."""
    if not any(c.all_loads for c in cells):
        return None
    return np.linalg.norm(np.asarray(contact_forces, float), axis=-1).max(axis=1) / f_max


def _real_geometry(hand, spec: dict):
    """(the hand's real collision geometry or None, why not): from the library spec's hand
    file (an imported hand) or the built-in's description in ../shared/data; it needs the
    build extra's mesh loaders, which a service machine may lack."""
    try:
        from graspdb.hands.real_geometry import hand_geometry

        entry = spec.get("hand")
        geometry = hand_geometry(hand, entry.get("file") if isinstance(entry, dict) else None)
    except Exception as exc:  # noqa: BLE001 (ModuleNotFoundError, a missing file, …)
        return None, f"real geometry not checked ({type(exc).__name__}: {exc})"
    return geometry, "" if geometry is not None else "real geometry not checked (none known)"


@dataclass(frozen=True, eq=False)
class LibrarySampler:
    """What sampling one library needs: its hand, surface, density, stored grasps (the
    anchors) and the check of each of its cells.

    A sample is checked in the cell (μ, weight) of the stored grasp it was drawn from, or
    nearest to: a library holds grasps for several, and a grasp found for a light object
    on a rough one is no grasp for a heavy one on a slippery one."""

    hand: HandModel
    surface: object  # objects.base.ImplicitSurface, the library's stored model
    conditioner: PalmConditioner
    palm_position: np.ndarray  # (N, 3) m, the stored grasps'
    palm_quaternion: np.ndarray  # (N, 4)
    joints: np.ndarray  # (N, nθ) rad
    cell: np.ndarray  # (N,) int: each stored grasp's index into ``cells``
    cells: tuple[CheckSettings, ...]
    # the hand's real collision geometry (hands.real_geometry), when its description file
    # and the build extra's loaders are at hand; else None and ``geometry_note`` says why
    geometry: object | None = None
    geometry_note: str = ""
    # the mesh the verifier judged the stored grasps on (runtime.truth_checks.TruthMesh),
    # where the library stores one: samples are checked on it as the verifier checks
    truth: object | None = None
    # runtime.repair.ENGINES: "auto" repairs (and takes the check's exact distances)
    # compiled where numba is installed; "numpy" keeps both in numpy (the reference)
    engine: str = "auto"
    # (N,) each stored grasp's largest contact force over the hand's limit, for a library
    # whose grasps hold the weight along every axis (all_loads), else None: the anchors
    # near a palm pose are then slid the least loaded first (``candidates``)
    grip: np.ndarray | None = None
    # the repair's and the check's running costs, for keeping to a budget (fresh in a copy)
    costs: Costs = field(default_factory=Costs, init=False, repr=False)
    # per stored grasp (row), the force LP's last basis (graspdb.lp.WarmStart): the next
    # candidate from that grasp starts its LP there (fresh in a copy)
    lp_starts: dict = field(default_factory=dict, init=False, repr=False)

    @classmethod
    def load(cls, path, density: GraspDensity) -> LibrarySampler:
        from graspdb.databases import GraspLibrary

        with GraspLibrary.open(path, "r") as lib:
            G = lib.grasps()
            spec = lib.spec()
            pairs = np.stack([G.mu, G.weight], axis=1)
            keys, cell = np.unique(pairs, axis=0, return_inverse=True)
            q = G.palm_quaternion_xyzw / np.linalg.norm(G.palm_quaternion_xyzw, axis=1,
                                                        keepdims=True)
            hand = lib.hand_model()
            geometry, note = _real_geometry(hand, spec)
            com = lib.centre_of_mass()
            cells = tuple(settings_from_spec(spec, m, w, com) for m, w in keys)
            surface, mesh = lib.surface(), lib.truth_mesh()
            truth = None if mesh is None else TruthMesh.of(*mesh, surface)
            out = cls(hand, surface, PalmConditioner(density),
                      np.array(G.palm_position, float), q, np.array(G.joint_positions, float),
                      cell.ravel(), cells, geometry, note, truth,
                      grip=anchor_loads(G.contact_forces, hand.max_contact_force, cells))
        out.warm_up()
        return out

    @staticmethod
    def distance(positions, quaternions, position, quaternion_xyzw,
                 rotation_weight: float = DEFAULT_ROTATION_WEIGHT) -> np.ndarray:
        """(N,) the service's palm distance (m + rotation_weight m/rad × rad) from palm poses
        (N, 3), (N, 4) to one pose (3,), (4,)."""
        dpos, dang = palm_gaps(positions, quaternions, position, quaternion_xyzw)
        return dpos + rotation_weight * dang

    def nearest(self, position, quaternion_xyzw, k: int = 1,
                rotation_weight: float = DEFAULT_ROTATION_WEIGHT):
        """Indices (k,) of the stored grasps nearest a palm pose (the service's distance)."""
        d = self.distance(self.palm_position, self.palm_quaternion, position, quaternion_xyzw,
                          rotation_weight)
        return np.argsort(d, kind="stable")[:k]

    def _points(self, position, quat, theta, contacts) -> tuple[np.ndarray, np.ndarray]:
        hp = hand_points_in_object(self.hand, position, quat, self.hand.q_of(theta))
        centres = np.array(hp.sphere_centers, float).reshape(-1, 3)
        pts = np.vstack([np.asarray(position, float)[None], contacts, centres])
        radii = np.r_[np.zeros(1 + len(contacts)), [s.radius for s in self.hand.spheres]]
        return pts, radii

    def _reach(self, row: int, slide, position, quaternion_xyzw):
        """The far slide lengthened to cover the stored grasp's gap to the palm pose (up to
        FAR_STEPS steps); the near slide as it is."""
        if slide != SLIDES[0]:
            return slide
        steps, (dp, da) = slide
        gap_p, gap_a = (float(v[0]) for v in palm_gaps(self.palm_position[row][None],
                                                         self.palm_quaternion[row][None],
                                                         position, quaternion_xyzw))
        need = int(np.ceil(max(gap_p / dp, gap_a / da)))
        return (int(np.clip(need, steps, FAR_STEPS)), (dp, da))

    def candidates(self, position, quaternion_xyzw, rng: np.random.Generator,
                   anchors: int = ANCHORS):
        """Groups of starts for the repair, best first, each a list of (kind, stored row,
        palm (3,), (4,), θ, (slide steps, pull per step)): first the ``anchors`` stored
        grasps nearest the palm pose (the least loaded first where ``grip`` is known, else
        the nearest), each slid far and then near towards it (SLIDES), then groups of BATCH
        draws from the density near it (runtime/conditional.py), the first its likeliest
        component's mean, each with the nearest stored grasp's row (whose cell, μ and
        weight, it is checked in).

        Why the least loaded first, for grasps that hold the weight along every axis: a
        slid one most often fails the check's force LP (the weight along an axis beyond the
        fingers' limits), and one slid from a grasp whose forces were far from the limit
        less often. Measured on the default Barrett library's far slides (60 held-out
        requests, 60 ms): 21 % of those from grasps below the median largest force passed
        the check, 7 % of those above; at a 10 ms budget 22 of 60 requests answered instead
        of 18, the reply 3.6× nearer than the nearest stored grasp instead of 1.96×. On
        libraries without all_loads the same order made the iCub's replies 12–14× nearer
        instead of 32× (the nearest anchor, which passes there, tried later) and the
        Barrett's on the YCB soup can 1.15× instead of 1.36× at 25 ms: they keep the
        nearest first."""
        rows = self.nearest(position, quaternion_xyzw, anchors)
        if self.grip is not None:
            rows = rows[np.argsort(self.grip[rows], kind="stable")]
        yield [("anchor", int(row), self.palm_position[row], self.palm_quaternion[row],
                self.joints[row], self._reach(row, slide, position, quaternion_xyzw))
               for row in rows for slide in SLIDES]
        first = True
        while True:
            P, Q, TH = self.conditioner.sample(position, quaternion_xyzw, BATCH, rng,
                                               include_mode=first)
            first = False
            yield [("draw", int(self.nearest(p, q, 1)[0]), p, q, th, SLIDES[-1])
                   for p, q, th in zip(P, Q, TH)]

    def warm_up(self) -> None:
        """Repair and check stored grasps once untimed — loading (or, the first time on a
        machine, compiling) the repair kernel and importing the check's solvers outside
        any query's budget — then time them for ``costs``' first figures: a repair's cost
        per call from one of 1 and one of FAR_STEPS + SETTLE + 1 evaluations; and check up
        to WARM_CHECKS stored grasps slid a little (the check's own caches)."""
        if not len(self.joints):
            return
        if self.geometry is not None:  # its refinement's neighbours (0.5 s, the Barrett)
            self.geometry.prepare_refine()
        rows = np.linspace(0, len(self.joints) - 1, min(WARM_CHECKS, len(self.joints))
                           ).astype(int)
        starts = [next(self.candidates(self.palm_position[r], self.palm_quaternion[r],
                                       np.random.default_rng(0), 1))[0] for r in rows]
        _, row, p, q, th, (steps, pull) = starts[0]
        # untimed, and through every step whatever fails (the real geometry's group table,
        # the compiled distances, HiGHS): else a library whose warm-up checks all fail early
        # (the YCB soup can's, on its rim) pays them in its first query's budget, 43 ms
        self._check(self._repair(p, q, th, 0, 0, pull, None, None), row, stop_early=False)
        self.costs.clear()
        long = FAR_STEPS + SETTLE
        times = []
        for iters in (0, long):
            t = time.perf_counter()
            # θ turned, so that the repair has steps to take (a stored grasp has none)
            r = repair_many(self.hand, self.surface, np.asarray(p, float)[None],
                            np.asarray(q, float)[None], np.asarray(th, float)[None] + 0.2,
                            iterations=iters, tol=0.0, engine=self.engine)[0]
            times.append((time.perf_counter() - t, r.iterations + 1))
        (t0, n0), (t1, n1) = times
        step = max(t1 - t0, 0.0) / max(n1 - n0, 1)
        self.costs.overhead = max(t0 - step * n0, 0.0)
        self.costs.add_repair(t1, n1)
        for _, row, p, q, th, (steps, pull) in starts:  # stored grasps: checks that pass
            self._check(self._repair(p, q, th, steps + SETTLE, 0, pull, None, None), row)

    def _repair(self, p, q, th, steps: int, slide: int, pull, target, deadline):
        t = time.perf_counter()
        r = repair_many(self.hand, self.surface, np.asarray(p, float)[None],
                        np.asarray(q, float)[None], np.asarray(th, float)[None],
                        iterations=steps, target=target, slide=slide, deadline=deadline,
                        pull_step=pull, engine=self.engine)[0]
        if r.iterations or r.converged:  # a candidate the deadline did not skip
            self.costs.add_repair(time.perf_counter() - t, r.iterations + 1)
        return r

    def lp_start(self, row: int) -> WarmStart:
        """The force LP's kept basis for candidates from stored grasp ``row``."""
        warm = self.lp_starts.get(row)
        if warm is None:
            warm = self.lp_starts[row] = WarmStart()
        return warm

    def _check(self, r, row, deadline=None, stop_early: bool = True):
        t = time.perf_counter()
        chk = check_sample(self.hand, self.surface, r.position, r.quaternion_xyzw, r.theta,
                           r.contact_points, self.cells[self.cell[row]], stop_early=stop_early,
                           geometry=self.geometry, engine=self.engine, deadline=deadline,
                           warm=self.lp_start(row), truth=self.truth)
        if chk.ok:
            self.costs.add_passed_check(time.perf_counter() - t)
        return chk

    def sample(self, position, quaternion_xyzw, n: int, budget_s: float,
               rng: np.random.Generator, admissible=None,
               rotation_weight: float = DEFAULT_ROTATION_WEIGHT
               ) -> tuple[list[SampledGrasp], SampleStats]:
        """Up to ``n`` accepted grasps near the palm pose (object frame) within ``budget_s``.
        ``admissible(points (P, 3), radii (P,), palm quaternion (4,)) -> reason or None``
        applies the query's plane and cone to a repaired candidate.

        Candidates (``candidates``: the nearest stored grasps slid towards the pose, then
        draws) are repaired one at a time and each that converges is checked at once
        (``drawn`` counts the repaired, ``repaired`` those that converged). Once ``n`` are
        accepted, the rest of the stored grasps' slides are still repaired while the budget
        lasts and checked when nearer than the n-th (``distance`` with the query's
        ``rotation_weight``, m/rad, as the reply ranks them); draws are made only while
        fewer than ``n`` are found. Returned nearest first. The budget is kept, not
        overrun: a repair is begun only when its expected time (``costs``, this library's)
        fits in what is left of it, a check only when what is left is as long as the
        quickest that passed, and a check stops at the deadline (within one of its steps,
        the longest about 1 ms)."""
        t0 = time.perf_counter()
        deadline = t0 + budget_s
        stats, out = SampleStats(), []
        target = (np.asarray(position, float), np.asarray(quaternion_xyzw, float))

        def fits(seconds: float) -> bool:
            return time.perf_counter() + seconds <= deadline

        for group in self.candidates(position, quaternion_xyzw, rng):
            if len(out) >= n:
                break  # draws only until n are found
            for kind, row, p, q, th, (steps, pull) in group:
                # begun when its expected cost fits, and cut to the steps that fit: a repair
                # that runs to all its steps (measured: 2.1–2.5 ms begun with 1.2–1.9 ms left)
                # would overrun the budget, so it stops unconverged instead
                iters = min(steps + SETTLE,
                            self.costs.steps_within(deadline - time.perf_counter()))
                if iters < steps or not fits(self.costs.repair_s(steps + SETTLE)):
                    self.costs.turned_away("repair")
                    break
                r = self._repair(p, q, th, iters, steps, pull, target, deadline)
                stats.drawn += 1
                if not r.converged:
                    stats.reject("repair")
                    continue
                stats.repaired += 1
                gap = float(self.distance(r.position[None], r.quaternion_xyzw[None], *target,
                                          rotation_weight)[0])
                if len(out) >= n and gap >= out[-1][0]:
                    # n found: the rest of the stored grasps' slides are checked only when
                    # nearer (what is left of the budget buys a nearer grasp)
                    stats.reject("farther")
                    continue
                why = admissible(*self._points(r.position, r.quaternion_xyzw, r.theta,
                                               r.contact_points), r.quaternion_xyzw) \
                    if admissible else None
                if why:
                    stats.reject(why)
                    continue
                # a check stops at the deadline (runtime/sample_check.py), so the budget is
                # kept; one is begun unless less is left than the quickest that passed
                if not fits(self.costs.check_s()):
                    self.costs.turned_away("check")
                    stats.reject("budget")
                    break
                chk = self._check(r, row, deadline - CHECK_RESERVE)
                if not chk.ok:
                    stopped = "budget" in chk.failed  # the deadline passed: the query ends
                    stats.reject("budget" if stopped else chk.failed[0])
                    if stopped:
                        break
                    continue
                out.append((gap, len(out), SampledGrasp(r.position, r.quaternion_xyzw, r.theta,
                                                        chk, r.iterations, kind, row)))
                out = sorted(out)[:n]
            else:
                continue
            break  # the budget is spent
        out = [g for *_, g in out]  # nearest first
        stats.accepted = len(out)
        stats.elapsed_s = time.perf_counter() - t0
        return out, stats
