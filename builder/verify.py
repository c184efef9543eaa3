"""The independent verdict on a grasp: nothing here reads the program's constraint values.

From the palm pose, the joint coordinates and the contact forces alone, it recomputes the
kinematics in numpy, measures contacts and collision spheres against the true surface,
checks that each contact lies where its finger's pad touches for the surface's normal there
(rolling contact), measures the hand's real collision geometry against the object, checks
joint limits, tests force closure with qhull (Ferrari–Canny ε on the L1 grasp wrench space,
at least the margin's ε_min) and an LP, and checks that the reported forces hold the weight
within the Coulomb cones less the friction margin, each finger pushing at least the least
normal force, within the force limit and the joint torque limits. A second LP (conservative force
bound) gives the minimal Σ|τ| independently of the solver.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from graspdb.balance import Squeeze, gravity_balance, squeeze_for_all_loads
from graspdb.quality import (ferrari_canny_epsilon, friction_cone_edges, load_wrenches,
                             positively_spans, primitive_wrenches)
from graspdb.builder.margins import AXIS_LOADS, Margins
from graspdb.hands.kinematics import hand_points_in_object
from graspdb.hands.model import HandModel
from graspdb.hands.real_geometry import REFINE_MARGIN, HandGeometry
from graspdb.objects.base import ImplicitSurface


@dataclass(frozen=True)
class Tolerances:
    contact_distance: float = 1e-3  # m, |distance of a contact to the surface|
    pad_distance: float = 5e-4  # m, contact to where its pad touches for that normal
    pad_angle_slack_deg: float = 1.0  # beyond the pad's own half angle
    penetration: float = 5e-4  # m, a collision sphere may overlap the surface by this much
    joint_limit: float = 1e-6  # rad
    force_residual: float = 1e-3  # relative to max(weight, f_max): Σf + W = 0, Σp×f = 0
    torque_limit: float = 1e-3  # relative excess over τ_max
    force_limit: float = 1e-3  # relative excess over f_max
    friction: float = 1e-3  # |f_t| ≤ μ (1 − m_μ) f_n (1 + this)
    truth_contact_distance: float = 3e-3  # m, contact to the true surface (mesh), if known
    truth_penetration: float = 1e-3  # m, sphere overlap with the true surface, if known
    real_penetration: float = 1e-3  # m, the real hand geometry inside the object
    # m, the real geometry of a link that carries no contact inside the object: none. A
    # touching link takes load the plan gave a fingertip (MuJoCo: 8–48 N in 10 of 14 Allegro
    # grasps that let go); the program keeps its points Margins.link_clearance out
    real_penetration_free_link: float = 0.0
    real_contact_distance: float = 2e-3  # m, a contact off its real fingertip's surface
    truth_normal_angle_deg: float = 20.0  # model normal vs the true surface's (a mesh)
    # sides of the pyramid inscribed in each true cone for force closure and ε: its edges are
    # every second edge of the 32-sided one used before 2026-12-21, so its hull lies inside
    # that one's and ε is never larger (Barrett, 200 stored grasps: median 0.977×, least
    # 0.85×; none fell below ε_min); qhull's time in 6-D grows steeply with the points: 3
    # fingers × 16 edges 31 ms, × 32 edges 210 ms, half of a Barrett trial's whole time
    closure_sides: int = 16
    margins: Margins = Margins()  # friction margin, ε_min, least normal force


CHECKS = ("contact_distance", "pad_contact", "pad_angle", "penetration", "joint_limit",
          "force_closure", "epsilon_margin", "balance", "torque_limit", "force_limit",
          "friction", "normal_force", "truth_contact_distance", "truth_penetration",
          "real_penetration", "real_contact", "all_loads", "truth_normal",
          "truth_force_closure", "not_attempted")


@dataclass(frozen=True)
class Verdict:
    """Every figure of the check, and whether the grasp passes (``ok``)."""

    ok: bool
    reasons: tuple[str, ...]  # human-readable, one per failed check
    failed: tuple[str, ...]  # the failed checks' codes (see CHECKS)
    contact_distance: tuple[float, ...]  # m, signed, to the true surface
    contact_g: tuple[float, ...]  # g at the contacts
    pad_angle_deg: tuple[float, ...]  # between each pad's axis and −n (its tilt)
    min_clearance: float  # m: min over spheres of (distance to surface − radius)
    joint_limit_excess: float  # rad, max violation (0 if within)
    epsilon: float  # Ferrari–Canny Q1 of the unit primitive wrenches (torque length L)
    positively_spans: bool
    balance_lp_feasible: bool  # the (conservative) LP finds forces within the limits
    balance_torque_sum: float  # N·m, the LP's minimal Σ|τ| (paper eq. 12), nan if infeasible
    force_residual: float  # N, ‖Σ f + W‖ (+ torque residual / L) of the reported forces
    max_torque_ratio: float  # max |τ_k| / τ_max,k of the reported forces
    max_force_ratio: float  # max ‖f_j‖ / f_max
    max_friction_ratio: float  # max |f_t| / (μ f_n), Coulomb (not linearised)
    truth_contact_distance: tuple[float, ...] = ()  # m, to the true surface (when given)
    truth_min_clearance: float = float("nan")  # m, spheres vs the true surface
    pad_distance: tuple[float, ...] = ()  # m, each contact to where its pad touches
    min_normal_force: float = float("nan")  # N, the least finger's normal force
    real_penetration: float = float("nan")  # m, deepest real hand geometry (nan: none known)
    real_geometry: str = ""  # the description file the real geometry came from
    real_contact_distance: tuple[float, ...] = ()  # m, each contact to its real fingertip
    # the least grip (N per finger) that holds the weight along the designed direction and
    # ±x, ±y, ±z within the limits (graspdb.quality.squeeze_for_all_loads); () if none does
    all_loads_squeeze: tuple[float, ...] = ()
    truth_normal_angle_deg: tuple[float, ...] = ()  # model normal vs the true surface's
    truth_epsilon: float = float("nan")  # ε with the true surface's normals (a mesh)

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def not_attempted(cls, reason: str) -> Verdict:
        """The verdict of a trial that was not solved (``reason``: why): no figures."""
        nan = float("nan")
        return cls(ok=False, reasons=(reason,), failed=("not_attempted",), contact_distance=(),
                   contact_g=(), pad_angle_deg=(), min_clearance=nan, joint_limit_excess=nan,
                   epsilon=nan, positively_spans=False, balance_lp_feasible=False,
                   balance_torque_sum=nan, force_residual=nan, max_torque_ratio=nan,
                   max_force_ratio=nan, max_friction_ratio=nan)

    @classmethod
    def from_dict(cls, d: dict) -> Verdict:
        """The Verdict that ``to_dict()`` described (JSON's lists back into tuples)."""
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in d.items()})


@dataclass(frozen=True, eq=False)
class Recomputed:
    """The verifier's own kinematics and statics of a grasp (object frame)."""

    contact_points: np.ndarray  # (F, 3) m
    contact_normals: np.ndarray  # (F, 3) outward surface normals
    joint_torques: np.ndarray  # (nθ,) N·m, τ = Σ Jᵀ f of the reported forces


def verify_grasp(hand: HandModel, surface: ImplicitSurface, position, quaternion_xyzw, q,
                 forces, mu: float, weight: float, gravity=(0.0, 0.0, -1.0),
                 torque_length: float = 0.05, cone_sides: int = 8,
                 tol: Tolerances = Tolerances(), truth=None, contact_points=None,
                 geometry: HandGeometry | None = None, centre_of_mass=None) -> Verdict:
    """Check one grasp. ``forces`` (F, 3) N are applied by the fingers on the object at
    ``contact_points`` (F, 3) m (the pads' middles when None); the weight acts at
    ``centre_of_mass`` (3,) m, object frame (None: the origin).

    ``truth`` (anything with ``signed_distance``, e.g. objects.mesh_truth.MeshTruth) is the
    real surface when the model only approximates it (a GP fitted to a mesh): contacts and
    spheres are then also measured against it. ``geometry`` is the hand's real collision
    geometry (hands.real_geometry): its penetration into the object is measured too.
    """
    return check_grasp(hand, surface, position, quaternion_xyzw, q, forces, mu, weight,
                       gravity, torque_length, cone_sides, tol, truth, contact_points,
                       geometry, centre_of_mass=centre_of_mass)[0]


class _Failures:
    def __init__(self):
        self.codes, self.reasons = [], []

    def __call__(self, code: str, message: str) -> None:
        self.codes.append(code)
        self.reasons.append(message)


def _contacts(hand, hp, surface, pts, tol, fail) -> dict:
    """Contacts on the surface, on their pads where the normals oppose, on the pads' side."""
    dist = surface.signed_distance(pts)
    if np.max(np.abs(dist)) > tol.contact_distance:
        fail("contact_distance", f"contact off the surface by {np.max(np.abs(dist)) * 1e3:.2f} mm")
    n_out = surface.normal(pts)
    pad_dist, pad_angle, over, off_face, local = [], [], [], [], []
    for j, c in enumerate(hand.contacts):
        R, o = (np.asarray(v, float) for v in hp.link_frames[c.link])
        nu = -(n_out[j] @ R)  # the pad's outward normal there, link frame
        touch = c.pad.support(nu)[0]
        local.append((pts[j] - o.ravel()) @ R)
        pad_dist.append(float(np.linalg.norm(local[-1] - touch)))
        pad_angle.append(float(c.pad.tilt_deg(nu)[0][0]))
        over.append(float(c.pad.tilt_excess_deg(nu)[0]))
        off_face.append(not c.pad.on_face(touch, tol.pad_distance)[0])
    if max(pad_dist) > tol.pad_distance:
        fail("pad_contact", f"a contact is {max(pad_dist) * 1e3:.2f} mm from where its pad "
                            f"touches (the pad's normal does not oppose the surface's there)")
    if max(over) > tol.pad_angle_slack_deg or any(off_face):
        fail("pad_angle", f"a finger touches {max(over):.0f}° beyond its pad's side"
             if max(over) > tol.pad_angle_slack_deg else "a finger touches beyond its pad's face")
    return {"dist": dist, "n_out": n_out, "pad_dist": pad_dist, "pad_angle": pad_angle,
            "local": local}


def _clearances(hand, hp, surface, truth, geometry, local, tol, fail) -> dict:
    """Collision spheres, and the real hand geometry, outside the model and true surfaces;
    the contacts (``local``: each in its link's frame) on the real fingertips."""
    out = {"clearance": float("inf"), "truth_clear": float("nan"),
           "real": float("nan"), "source": "", "finger_off": ()}
    bound = truth_query_bound(surface, truth)
    if hand.spheres:
        centers = np.array(hp.sphere_centers)
        radii = np.array([s.radius for s in hand.spheres])
        model_clear = surface.signed_distance(centers) - radii
        out["clearance"] = float(np.min(model_clear))
        if truth is not None:
            # the true distance only of the spheres that can be the nearest: by the grid's
            # error bound the others are further out than the grid's nearest, and a far
            # point is the mesh query's slowest (most of the verifier's time on a mesh)
            ask = np.ones(len(radii), bool) if bound is None else \
                model_clear <= np.min(model_clear) + bound
            out["truth_clear"] = float(np.min(truth.signed_distance(centers[ask]) - radii[ask]))
            if out["truth_clear"] < -tol.truth_penetration:
                fail("truth_penetration",
                     f"hand penetrates the true surface by {-out['truth_clear'] * 1e3:.2f} mm")
    if out["clearance"] < -tol.penetration:
        fail("penetration", f"hand penetrates the object by {-out['clearance'] * 1e3:.2f} mm")
    if geometry is not None:
        body = truth if truth is not None else surface
        # one truth query over every link's samples (in geometry.points' order), then the
        # deepest point's link
        model = surface if truth is not None and bound is not None else None
        P = geometry.points(hp.link_frames)
        sd = _signed_near(body, P, model, bound, REFINE_MARGIN)
        owner = geometry.point_links(hp.link_frames)
        free = ~geometry.on_links(hp.link_frames, hand.contact_links)
        # around the samples within REFINE_MARGIN of the object, their links' dense samples
        # (hands/real_geometry.py: a fingertip's rim, or a can's rim poking into a
        # phalanx, lies between samples 3 mm apart)
        Q, q_owner, q_tip = geometry.refine(hp.link_frames, sd < REFINE_MARGIN,
                                            hand.contact_links)
        if len(Q):
            # these are all within a centimetre of the surface, where a mesh's grid is as
            # close to the mesh as measured (its error band): only the points it puts
            # within twice that error outside are asked of the mesh (else 3-4× the time)
            near = 2 * _mesh_grid_error(surface, truth) if model is not None else None
            sd = np.concatenate([sd, _signed_near(body, Q, model, near)])
            owner = np.concatenate([owner, q_owner])
            free = np.concatenate([free, ~q_tip])
        depth = np.maximum(-sd, 0.0)
        out["real_free"] = float(np.max(depth[free], initial=0.0))
        k = int(np.argmax(depth)) if len(depth) else -1
        deepest = owner[k] if k >= 0 and depth[k] > 0 else (owner[0] if len(owner) else "")
        out["real"], out["source"] = (float(depth[k]) if k >= 0 else 0.0), geometry.source
        # the pad model is a fit: each contact must also lie on its real fingertip
        off = [geometry.distance_to_link(c.link, p) for c, p in zip(hand.contacts, local)]
        out["finger_off"] = tuple(off)
        if np.nanmax(np.r_[off, 0.0]) > tol.real_contact_distance:
            fail("real_contact", f"a contact is {np.nanmax(off) * 1e3:.2f} mm off its real "
                                 f"fingertip (the pad model leaves the finger there)")
        if out["real"] > tol.real_penetration:
            fail("real_penetration", f"the real hand geometry is {out['real'] * 1e3:.2f} mm "
                                     f"inside the object (deepest: link {deepest})")
        elif out["real_free"] > tol.real_penetration_free_link:
            j = int(np.argmax(np.where(free, depth, -1.0)))
            fail("real_penetration", f"link {owner[j]}, which carries no contact, is "
                                     f"{out['real_free'] * 1e3:.2f} mm inside the object "
                                     f"(allowed: {tol.real_penetration_free_link * 1e3:g} mm)")
    return out


def _closure(pts, n_out, mu, torque_length, sides):
    """(cone edges (F, sides, 3), ε, positively spans) for contacts with outward normals
    n_out: force closure under the real Coulomb cones, by a pyramid of ``sides`` edges (its
    own tangent basis) inscribed in each true cone, so passing here is conservative."""
    edges = np.stack([friction_cone_edges(-n, mu, sides) for n in n_out])
    wrenches = primitive_wrenches(pts, edges, torque_length)
    return edges, ferrari_canny_epsilon(wrenches), positively_spans(wrenches)


def _true_normals(truth, pts, n_model, mu, torque_length, tol, fail):
    """The model's normals against the true surface's, and closure with the true ones: a
    model normal far from the truth (a GP across a thin wall) misplaces the friction cone."""
    n_true = truth.normal(pts)
    angle = np.degrees(np.arccos(np.clip(np.sum(n_true * n_model, axis=1), -1, 1)))
    if np.max(angle) > tol.truth_normal_angle_deg:
        fail("truth_normal", f"a contact's model normal is {np.max(angle):.0f}° from the true "
                             f"surface's (more than {tol.truth_normal_angle_deg:g}°)")
    _, eps, spans = _closure(pts, n_true, mu, torque_length, tol.closure_sides)
    if not (eps > 0 and spans):
        fail("truth_force_closure", f"not force closure with the true surface's normals "
                                    f"(epsilon {eps:.3g})")
    return tuple(map(float, angle)), float(eps)


def truth_query_bound(surface, truth) -> float | None:
    """m: how far the model surface's distance can be from the true one's, where the model is
    a grid fitted to the truth's mesh (twice its measured largest error against the mesh,
    plus two grid spacings for the nodes away from the band where that error was measured:
    beyond it the nodes' distances are coarser, and within two spacings of the surface they
    are exact); None where no such bound is known (a GP, a grid of a GP, no truth)."""
    err = _mesh_grid_error(surface, truth)
    return None if err is None else float(2 * err + 2 * np.max(surface.spacing))


def _mesh_grid_error(surface, truth) -> float | None:
    """m: the largest error measured of a grid fitted to the truth's mesh, within its band
    around the surface; None where the model is no such grid."""
    if truth is None or getattr(surface, "kind", None) != "sdf_grid":
        return None
    err = (getattr(surface, "error", None) or {}).get("max_m")
    if (getattr(surface, "source", None) or {}).get("built_from") != "mesh" or err is None \
            or not np.isfinite(err):
        return None
    return float(err)


def _signed_near(body, P: np.ndarray, model=None, bound: float | None = None,
                 margin: float = 0.0) -> np.ndarray:
    """Signed distance (m, < 0 inside) to ``body`` of each of the points P (N, 3) that can
    be inside it or within ``margin`` m of it, +inf for the others: a distance query only
    for those (for an implicit surface, where g/‖∇g‖ < margin — g < 0 is exact; for a mesh,
    those in its bounding box grown by the margin and, with a ``model`` surface whose
    distance is within ``bound`` m of the mesh's, those it puts less than bound + margin
    out)."""
    if hasattr(body, "g"):
        can = body.g(P) < 0
        if margin > 0:
            can |= body.distance_estimate(P) < margin
    else:
        lo, hi = body.mesh.bounds
        can = np.all((P >= lo - margin) & (P <= hi + margin), axis=1)
        if model is not None and np.any(can):
            can[can] = model.signed_distance(P[can]) < bound + margin
    sd = np.full(len(P), np.inf)
    if np.any(can):
        sd[can] = body.signed_distance(P[can])
    return sd



def _force_figures(hand, pts, n_out, jac, f, load, mu, torque_length) -> dict:
    """Balance residual, torques and the force, torque and Coulomb friction ratios of
    finger forces f (F, 3) N against a load wrench (6,): force N, torque N·m about the
    object origin (quality.load_wrenches: the weight at the centre of mass)."""
    load = np.asarray(load, float)
    res_t = np.sum(np.cross(pts, f), axis=0) + load[3:]
    residual = float(np.linalg.norm(np.sum(f, axis=0) + load[:3])
                     + np.linalg.norm(res_t) / torque_length)
    tau = np.einsum("fkn,fk->n", jac, f)
    fn = np.sum(f * -n_out, axis=1)
    ft = np.linalg.norm(f + fn[:, None] * n_out, axis=1)
    # a finger that pushes with (numerically) nothing carries no friction to check
    loaded = np.linalg.norm(f, axis=1) > 1e-6 * hand.max_contact_force
    friction_ratio = float(np.max(np.where(loaded, ft / (mu * np.maximum(fn, 1e-300)), 0.0)))
    if np.any(loaded & (fn <= 0)):
        friction_ratio = float("inf")  # a loaded finger pulling on the object
    return {"residual": residual, "tau": tau, "fn": fn, "friction_ratio": friction_ratio,
            "torque_ratio": float(np.max(np.abs(tau) / hand.tau_max)),
            "force_ratio": float(np.max(np.linalg.norm(f, axis=1)) / hand.max_contact_force)}


def _force_failures(fig: dict, hand, weight: float, tol: Tolerances) -> list[tuple[str, str]]:
    """(code, message) of each limit the forces of ``_force_figures`` break."""
    out, m = [], tol.margins
    if fig["residual"] > tol.force_residual * max(weight, hand.max_contact_force):
        out.append(("balance", f"reported forces leave {fig['residual']:.3g} N unbalanced"))
    if fig["torque_ratio"] > 1 + tol.torque_limit:
        out.append(("torque_limit", f"joint torque at {fig['torque_ratio']:.2f} × its limit"))
    if fig["force_ratio"] > 1 + tol.force_limit:
        out.append(("force_limit", f"finger force at {fig['force_ratio']:.2f} × the limit"))
    if fig["friction_ratio"] > (1 - m.friction) * (1 + tol.friction):
        out.append(("friction", f"a reported force uses {fig['friction_ratio']:.2f} × μ of "
                                f"friction (margin: at most {1 - m.friction:.2f} × μ)"))
    return out


def _statics(hand, hp, pts, n_out, forces, mu, weight, gravity, torque_length, cone_sides,
             tol, fail, axis_forces=None, com=None) -> dict:
    """Closure with its margin, balance, and the forces within cones and limits."""
    m = tol.margins
    edges, eps, spans = _closure(pts, n_out, mu, torque_length, tol.closure_sides)
    if not (eps > 0 and spans):
        fail("force_closure", f"not force closure (epsilon {eps:.3g})")
    elif eps < m.epsilon_min:
        fail("epsilon_margin", f"epsilon {eps:.3g} below the margin {m.epsilon_min:g}")
    jac = np.array([hp.point_jacobian(hand, c.link, p) for c, p in zip(hand.contacts, pts)])
    w_ext = load_wrenches(weight, gravity, com)[0]
    lp = gravity_balance(pts, edges, jac, hand.tau_max, hand.max_contact_force, w_ext,
                         torque_length)
    # The LP's force bound (Σ cone coefficients ≤ f_max) is a conservative inner bound of
    # ‖f‖ ≤ f_max, so an infeasible LP does not reject a grasp whose reported forces pass
    # the exact checks below; those forces are themselves the certificate of balance.
    f = np.asarray(forces, dtype=float).reshape(len(hand.contacts), 3)
    fig = _force_figures(hand, pts, n_out, jac, f, w_ext, mu, torque_length)
    for code, message in _force_failures(fig, hand, weight, tol):
        fail(code, message)
    fn = fig["fn"]
    f_min = m.min_normal_force_ratio * hand.max_contact_force
    if float(np.min(fn)) < f_min * (1 - tol.force_limit):
        fail("normal_force", f"a finger pushes with {np.min(fn):.3g} N, less than the "
                             f"least normal force {f_min:.3g} N")
    return {"eps": eps, "spans": spans, "lp": lp, "residual": fig["residual"],
            "tau": fig["tau"], "torque_ratio": fig["torque_ratio"],
            "force_ratio": fig["force_ratio"], "friction_ratio": fig["friction_ratio"],
            "min_fn": float(np.min(fn)),
            "squeeze": _squeeze(hand, pts, n_out, jac, mu, weight, gravity, torque_length,
                                cone_sides, tol, fail, axis_forces, com)}


def _axis_certificate(hand, pts, n_out, jac, mu, weight, axis_forces, torque_length, tol,
                      com=None):
    """Whether the program's own forces for the weight along each axis (6, F, 3) N pass the
    exact checks the designed forces pass: balance, cones less the margin, limits."""
    return not any(_force_failures(_force_figures(hand, pts, n_out, jac, f, load, mu,
                                                  torque_length), hand, weight, tol)
                   for load, f in zip(load_wrenches(weight, AXIS_LOADS, com),
                                      np.asarray(axis_forces, float)))


def _squeeze(hand, pts, n_out, jac, mu, weight, gravity, torque_length, cone_sides, tol,
             fail, axis_forces=None, com=None):
    """The least grip (normal force per finger) with which the grasp holds its weight along
    the designed direction and all six axes, inside the cones less the friction margin. With
    the program's forces for the axis loads (``axis_forces``) those are checked exactly
    instead: the LP's force bound is conservative and may refuse what they show."""
    m = tol.margins
    if weight <= 0:
        return None
    if axis_forces is not None and m.all_loads:
        if not _axis_certificate(hand, pts, n_out, jac, mu, weight, axis_forces,
                                 torque_length, tol, com):
            fail("all_loads", "the forces planned for the weight along an axis fail the check")
        f = np.asarray(axis_forces, float)
        N = np.max(np.sum(f * -n_out[None], axis=2), axis=0)
        return Squeeze(True, N, f, "the program's forces for the axis loads")
    edges = np.stack([friction_cone_edges(-n, mu * (1 - m.friction), 4 * cone_sides)
                      for n in n_out])
    loads = load_wrenches(weight, np.vstack([np.asarray(gravity, float), AXIS_LOADS]), com)
    sq = squeeze_for_all_loads(pts, edges, jac, hand.tau_max, hand.max_contact_force, loads,
                               torque_length)
    if m.all_loads and not sq.feasible:
        fail("all_loads", "no grip within the limits holds the weight along every axis")
    return sq


def check_grasp(hand: HandModel, surface: ImplicitSurface, position, quaternion_xyzw, q,
                forces, mu: float, weight: float, gravity=(0.0, 0.0, -1.0),
                torque_length: float = 0.05, cone_sides: int = 8,
                tol: Tolerances = Tolerances(), truth=None, contact_points=None,
                geometry: HandGeometry | None = None,
                axis_forces=None, centre_of_mass=None) -> tuple[Verdict, Recomputed]:
    """``verify_grasp`` that also returns what it recomputed, for reporting the grasp.
    ``centre_of_mass`` (3,) m, object frame: where the weight acts (None: the origin)."""
    fail = _Failures()
    hp = hand_points_in_object(hand, position, quaternion_xyzw, q)
    pts = np.array(hp.contact_points if contact_points is None else contact_points, float)
    pts = pts.reshape(len(hand.contacts), 3)
    theta = hand.theta(q)

    ct = _contacts(hand, hp, surface, pts, tol, fail)
    cl = _clearances(hand, hp, surface, truth, geometry, ct["local"], tol, fail)

    lo = np.array([j.lower for j in hand.revolute_joints])
    hi = np.array([j.upper for j in hand.revolute_joints])
    free = np.array([j.held_at is None for j in hand.revolute_joints])
    excess = float(np.max(np.where(free, np.maximum(lo - theta, theta - hi), 0.0), initial=0.0))
    if excess > tol.joint_limit:
        fail("joint_limit", f"joint limit exceeded by {excess:.2e} rad")

    st = _statics(hand, hp, pts, ct["n_out"], forces, mu, weight, gravity, torque_length,
                  cone_sides, tol, fail, axis_forces, centre_of_mass)

    truth_dist, truth_angle, truth_eps = (), (), float("nan")
    if truth is not None:
        td = truth.signed_distance(pts)
        truth_dist = tuple(map(float, td))
        if np.max(np.abs(td)) > tol.truth_contact_distance:
            fail("truth_contact_distance",
                 f"contact {np.max(np.abs(td)) * 1e3:.2f} mm off the true surface")
        if hasattr(truth, "normal"):
            truth_angle, truth_eps = _true_normals(truth, pts, ct["n_out"], mu, torque_length,
                                                   tol, fail)

    verdict = Verdict(
        ok=not fail.codes, reasons=tuple(fail.reasons), failed=tuple(fail.codes),
        contact_distance=tuple(map(float, ct["dist"])),
        contact_g=tuple(map(float, surface.g(pts))), pad_angle_deg=tuple(ct["pad_angle"]),
        min_clearance=cl["clearance"], joint_limit_excess=excess, epsilon=float(st["eps"]),
        positively_spans=bool(st["spans"]), balance_lp_feasible=st["lp"].feasible,
        balance_torque_sum=float(st["lp"].torque_sum), force_residual=st["residual"],
        max_torque_ratio=st["torque_ratio"], max_force_ratio=st["force_ratio"],
        max_friction_ratio=st["friction_ratio"], truth_contact_distance=truth_dist,
        truth_min_clearance=cl["truth_clear"], pad_distance=tuple(ct["pad_dist"]),
        min_normal_force=st["min_fn"], real_penetration=cl["real"],
        real_geometry=cl["source"], real_contact_distance=cl["finger_off"],
        all_loads_squeeze=() if st["squeeze"] is None or not st["squeeze"].feasible
        else tuple(map(float, st["squeeze"].normal_forces)),
        truth_normal_angle_deg=truth_angle, truth_epsilon=truth_eps)
    return verdict, Recomputed(pts, ct["n_out"], st["tau"])
