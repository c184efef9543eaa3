"""The grasp program: one nonlinear program per grasp, built once, solved many times.

Decision variables (object frame):
    d ∈ R³          palm position (m)
    quat ∈ R⁴       palm orientation, x y z w, ‖quat‖ = 1
    q ∈ R^nq        independent joint coordinates (rad), within limits and couplings
    p ∈ R^{3F}      the contact points (m), one per contact finger
    φ ∈ R^{F·m}     force-closure coefficients, φ ≥ φ_min, Σφ = 1          (paper eq. 11)
    ᾱ ∈ R^{F·m}     gravity-balance cone coefficients, in units of f_max  (paper eq. 15)
    β ∈ R^{6·F·m}   with margins.all_loads: the same for the weight along ±x, ±y, ±z

Parameters per solve: μ, weight (N), gravity direction (object frame), torque length L (m),
a collision-radius scale (1 = the hand's radii; smaller values serve a continuation), the
object's centre of mass c (m, object frame: where its weight acts) and its shape
parameters.  Constraints, all named in ``constraint_names``:
    g(p_j) = 0                       contacts on the object's surface           (8)
    p_j = T_j S_j(−R_jᵀ n(p_j))      ... and on the finger's pad, where the pad's normal
                                     opposes the object's (rolling contact, hands.pads)
    R_j a_j · n(p_j) ≤ −cos β_j      on the touching side of the pad, and within its face
    Σ φ_ij w_ij = 0, Σ φ = 1         force closure                             (11)
    Σ ᾱ_ij w_ij = −W_ext / f_max     gravity balance, W_ext = [w g; c × w g / L]  (15)
    ‖Σ_i ᾱ_ij l_ij‖² ≤ 1, Σ_i ᾱ_ij ≥ ᾱ_min   bounded finger force, a least normal force
    |τ_k| ≤ τ_max,k,  τ = Σ_j J_j(p_j)ᵀ f_j  joint torque limits              (13, 14)
    clearance(c_k) ≥ r_k             collision spheres outside the object      (16)
Objective: Σ_k (τ_k / τ_max,k)², the (normalised) joint torque norm              (12)
with primitive wrenches w_ij = [l_ij; p_j × l_ij / L] and friction-cone edges l_ij of an
m-sided pyramid around the inward surface normal with the margin's μ(1 − m_μ) (appendix
13.2, but about the surface normal rather than the fingertip frame, so the cone is the
physical one).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from graspdb.builder.compiled import compiled_nlp_library, compiler
from graspdb.builder.margins import Margins
from graspdb.builder.program_terms import (Rows, Symbols, add_axis_loads, add_closure_balance_torques,
                                          add_collisions, add_contacts)
from graspdb.builder.iterate_watch import STEP as WATCH_STEP, Stall, make_watch
from graspdb.errors import InvalidValueError, SolverError
from graspdb.hands.kinematics import (casadi_ops, hand_points, hand_points_in_object, quat_to_matrix,
                              to_object_frame)
from graspdb.hands.model import HandModel
from graspdb.objects.base import ImplicitSurface


HESSIANS = ("exact", "limited-memory")
# how IPOPT solves its steps with the limited-memory Hessian (its limited_memory_aug_solver):
# the low-rank update as rows and columns of one larger system, or by Sherman-Morrison with a
# multi-right-hand-side MUMPS solve per update, IPOPT's default. Paired on the nightly
# bench's 576 grid trials (bench/solver_options.py, 2026-12-24), "extended" took 0.77x the
# CPU for 218 against 227 verified (MUMPS's solves had been a quarter of an iteration).
LBFGS_SYSTEMS = ("extended", "sherman-morrison")


@dataclass(frozen=True)
class ProgramOptions:
    cone_sides: int = 8
    phi_min: float = 1e-3  # force-closure coefficients bounded away from 0 (Σφ = 1)
    margins: Margins = Margins()  # friction margin and least normal force (builder/margins)
    max_iter: int = 600  # ~10% of the starts that converge need 300–600 iterations
    objective_scaling: float = 10.0  # IPOPT obj_scaling_factor: fewer iterations (bench)
    tol: float = 1e-6
    constr_viol_tol: float = 1e-7
    linear_solver: str = "mumps"
    print_level: int = 0
    compile: bool = True  # generated C, cached on disk (see builder/compiled.py)
    # "exact" or "limited-memory" (IPOPT's L-BFGS); None = the surface kind's choice
    # (``ImplicitSurface.program_hessian``): a GP's exact Hessian needs third derivatives of
    # an m-term kernel sum at every point, about 70 % of an iteration (bench/gp_solver.py)
    hessian: str | None = None
    lbfgs_system: str = "extended"  # LBFGS_SYSTEMS; used by the limited-memory Hessian only
    ipopt_extra: tuple[tuple[str, object], ...] = ()  # further IPOPT options, (name, value)
    # on a grid: a first solve on the grid smoothed by this many nodes (0 = none), see
    # builder/presolve.py; other surfaces ignore it
    presolve_sigma: float = 1.0
    # whether a cell with no payload (weight 0: force closure alone, FRoGGeR's task) takes
    # that first stage too. Off: there the real program straight from the start verified a
    # quarter fewer trials for half the CPU, 0.57-0.81x the CPU per verified grasp (the
    # Allegro, Barrett and iCub; builder/presolve.py); a loaded cell always takes it
    presolve_unloaded: bool = False
    # a cap on the first stage's iterations (builder/presolve.py; None = max_iter) and a
    # stop for solves still far from feasible (builder/iterate_watch.py; None = none)
    presolve_max_iter: int | None = None
    stall: Stall | str | None = "auto"  # "auto": the surface kind's (``program_stall``)
    # with margins.all_loads: whether the grid's first stage plans the six axis loads too
    # ("all") or the designed load only ("designed"; the real program then adds them)
    presolve_loads: str = "all"
    # further IPOPT options for the grid's first stage alone, (name, value), after
    # ``ipopt_extra``: its end is only the real program's start
    presolve_ipopt: tuple[tuple[str, object], ...] = ()


@dataclass(frozen=True)
class TrialParams:
    """Per-solve physical parameters (SI, object frame)."""

    mu: float
    weight: float  # N
    gravity: tuple[float, float, float] = (0.0, 0.0, -1.0)  # unit direction, object frame
    torque_length: float = 0.05  # m: makes torques commensurate with forces in wrenches
    # m, object frame: where the weight acts (the object's centre of mass; the origin is the
    # centroid of its points, not of its volume: 8.5 mm away on the YCB mug scan)
    centre_of_mass: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self):
        if not (np.isfinite(self.mu) and 0.0 < self.mu <= 5.0):
            raise InvalidValueError("friction coefficient mu", self.mu, "0 < mu <= 5")
        if not (np.isfinite(self.weight) and self.weight >= 0.0):
            raise InvalidValueError("weight", self.weight, "a finite weight >= 0 N")
        g = np.asarray(self.gravity, dtype=float)
        if g.shape != (3,) or not np.all(np.isfinite(g)) or abs(np.linalg.norm(g) - 1) > 1e-6:
            raise InvalidValueError("gravity direction", self.gravity, "a unit 3-vector")
        if not (np.isfinite(self.torque_length) and self.torque_length > 0):
            raise InvalidValueError("torque_length", self.torque_length, "> 0 m")
        c = np.asarray(self.centre_of_mass, dtype=float)
        if c.shape != (3,) or not np.all(np.isfinite(c)) or np.linalg.norm(c) > 1.0:
            raise InvalidValueError("centre of mass", self.centre_of_mass,
                                    "a finite 3-vector within 1 m of the object origin (m)")


@dataclass(frozen=True, eq=False)
class RawSolution:
    """What IPOPT returned, unverified."""

    position: np.ndarray  # (3,) m, palm in object frame
    quaternion: np.ndarray  # (4,) x y z w, normalised
    q: np.ndarray  # (nq,) rad
    phi: np.ndarray  # (F, m)
    forces: np.ndarray  # (F, 3) N, object frame, applied by the fingers on the object
    contact_points: np.ndarray  # (F, 3) m, object frame, where each pad touches
    axis_forces: np.ndarray | None  # (6, F, 3) N for the weight along +x +y +z −x −y −z
    objective: float
    status: str
    success: bool
    iterations: int
    solve_time: float  # s, wall clock of the IPOPT call
    constraint_violation: float
    x: np.ndarray  # the full primal vector, for warm starts and ``violations``
    stopped: str = ""  # why the iterate watch stopped IPOPT (builder/iterate_watch.py)


@dataclass
class _Layout:
    sizes: dict = field(default_factory=dict)

    def add(self, name, n):
        start = sum(self.sizes.values())
        self.sizes[name] = n
        return slice(start, start + n)


class GraspProgram:
    """Build once per (hand, surface kind); ``solve`` many times with new parameters."""

    def __init__(self, hand: HandModel, surface_type: type[ImplicitSurface],
                 n_shape_params: int, options: ProgramOptions = ProgramOptions(),
                 surface: ImplicitSurface | None = None):
        """``surface``: the object itself, for a kind the program embeds (sdf_grid); the
        program then serves that object only (builder/program_surface.py)."""
        import casadi as ca

        from graspdb.builder.program_surface import SurfaceCalls

        self.hand, self.surface_type, self.options = hand, surface_type, options
        self.stall = options.stall  # checked before the build: a bad value costs nothing
        if self.stall == "auto":
            self.stall = None if surface_type.program_stall is None else \
                Stall(*surface_type.program_stall)
        elif self.stall is not None and not isinstance(self.stall, Stall):
            raise InvalidValueError("stall", self.stall, "'auto', None or a Stall")
        self.library = None  # path of the compiled program, when there is one
        t0 = time.perf_counter()
        F, m, nq = len(hand.contacts), options.cone_sides, len(hand.dof_names)
        self.F, self.m = F, m
        lay = _Layout()
        blocks = [("d", 3), ("quat", 4), ("q", nq), ("p", 3 * F), ("phi", F * m),
                  ("alpha", F * m)] + ([("beta", 6 * F * m)] if options.margins.all_loads else [])
        self.sl = {k: lay.add(k, n) for k, n in blocks}
        self.nx = sum(lay.sizes.values())
        x = ca.SX.sym("x", self.nx)
        P = ca.SX.sym("p", 10 + n_shape_params)
        mu, weight, grav, L, radius_scale = P[0], P[1], P[2:5], P[5], P[6]
        com, shape = P[7:10], P[10:]
        self.n_params = P.shape[0]

        d, quat, q = x[self.sl["d"]], x[self.sl["quat"]], x[self.sl["q"]]
        pts = ca.reshape(x[self.sl["p"]], 3, F)  # column j: contact of finger j
        phi = ca.reshape(x[self.sl["phi"]], m, F)  # column j: finger j
        alpha = ca.reshape(x[self.sl["alpha"]], m, F)
        C, c = hand.coupling
        theta = ca.mtimes(ca.DM(C), q) + ca.DM(c)
        ops = casadi_ops()
        hp = to_object_frame(hand_points(hand, theta, ops), quat_to_matrix(quat, ops), d, ops)
        # the surface at the kinematic expressions: fed as parameters or embedded
        cc = compiler() if options.compile else None
        calls = SurfaceCalls(surface_type, n_shape_params, surface, for_codegen=cc is not None)
        surf, clearance = calls.value_and_gradient, calls.clearance

        mu_in = mu * (1.0 - options.margins.friction)  # the cones the forces keep inside
        sym = Symbols(ca=ca, hand=hand, m=m, pts=pts, phi=phi, alpha=alpha, mu_in=mu_in, L=L,
                      hp=hp, ops=ops)
        rows = Rows()
        rows.add(ca.dot(quat, quat) - 1.0, "quat_norm", 0.0, 0.0)
        # Σ_i ᾱ_ij l_ij · n_in = Σ_i ᾱ_ij / √(1+μ²): the least normal force as a linear bound
        alpha_min = options.margins.min_normal_force_ratio * ca.sqrt(1 + mu_in ** 2)
        fingers = add_contacts(rows, sym, surf, shape, alpha_min)
        tau_scaled, loaded = add_closure_balance_torques(rows, sym, fingers, weight, grav, com)
        axis_forces = (add_axis_loads(rows, sym, fingers, ca.reshape(x[self.sl["beta"]], m, 6 * F),
                                      weight, loaded, com) if options.margins.all_loads else [])
        add_collisions(rows, sym, clearance, shape, radius_scale,
                       options.margins.link_clearance)
        g, names, lbg, ubg = rows.g, rows.names, rows.lbg, rows.ubg
        self._force_expr, edge_expr = fingers.forces, fingers.edge_rows

        self.constraint_names = tuple(names)
        self._lbg, self._ubg = np.array(lbg), np.array(ubg)
        self._watch = make_watch(self.nx, len(lbg), self._excess)
        objective = ca.sumsqr(tau_scaled)
        self._outputs = ca.Function("outputs", [x, P], [ca.horzcat(*self._force_expr)])
        self._axis_outputs = (ca.Function("axis_forces", [x, P], [ca.horzcat(*axis_forces)])
                              if axis_forces else None)
        self._g_fun = ca.Function("constraints", [x, P], [ca.vertcat(*g)])
        self._edges_fun = ca.Function("cone_edges", [x, P], [ca.vertcat(*edge_expr)])
        self.embedded, self._prepare = calls.embedded, calls.prepare
        self._surface_key = surface.program_key() if calls.embedded else None
        self.hessian = options.hessian or surface_type.program_hessian
        if self.hessian not in HESSIANS:
            raise InvalidValueError("Hessian", self.hessian, " or ".join(map(repr, HESSIANS)))
        if options.lbfgs_system not in LBFGS_SYSTEMS:
            raise InvalidValueError("limited-memory system", options.lbfgs_system,
                                    " or ".join(map(repr, LBFGS_SYSTEMS)))
        self._make_solver({"x": x, "p": P, "f": objective, "g": ca.vertcat(*g)}, calls, cc)
        self._lbx, self._ubx = self._bounds()
        self.build_time = time.perf_counter() - t0

    def _make_solver(self, nlp: dict, calls, cc) -> None:
        """IPOPT on ``nlp``: in CasADi's VM, or compiled to C (``cc``, cached on disk)."""
        import casadi as ca

        from graspdb.builder.sdf_external import SOURCE as SDF_SOURCE, program_loader

        options = self.options
        opts = {
            # expand would inline the surface calls, which have no SX form
            "expand": not calls.embedded, "print_time": False, "error_on_fail": False,
            "iteration_callback": self._watch, "iteration_callback_step": WATCH_STEP,
            "ipopt": {"print_level": options.print_level, "sb": "yes",
                      "max_iter": options.max_iter, "tol": options.tol,
                      "constr_viol_tol": options.constr_viol_tol,
                      "linear_solver": options.linear_solver,
                      "mu_strategy": "adaptive",
                      "obj_scaling_factor": options.objective_scaling,
                      "hessian_approximation": self.hessian,
                      **({"limited_memory_aug_solver": options.lbfgs_system}
                         if self.hessian == "limited-memory" else {}),
                      **dict(options.ipopt_extra)},
        }
        try:
            self._solver = ca.nlpsol("grasp", "ipopt", nlp, opts)
            if cc is not None:
                # a program calling the grid's tricubic functions gets their C compiled in,
                # with slots of its own that prepare() fills
                extra = (SDF_SOURCE.read_bytes(),) if calls.embedded else ()
                library = compiled_nlp_library(self._solver, cc, extra)
                if calls.embedded:
                    self._prepare = program_loader(library, calls.slot, calls.surface)
                compiled_opts = {k: v for k, v in opts.items() if k != "expand"}
                self._solver = ca.nlpsol("grasp", "ipopt", str(library), compiled_opts)
                self.library = library
        except RuntimeError as exc:  # e.g. an unavailable linear solver
            raise SolverError(f"could not build IPOPT program: {exc}") from exc

    def _bounds(self):
        lbx, ubx = np.full(self.nx, -np.inf), np.full(self.nx, np.inf)
        lbx[self.sl["quat"]], ubx[self.sl["quat"]] = -1.0, 1.0
        lo, hi = self.hand.q_bounds
        lbx[self.sl["q"]], ubx[self.sl["q"]] = lo, hi
        lbx[self.sl["phi"]], ubx[self.sl["phi"]] = self.options.phi_min, 1.0
        lbx[self.sl["alpha"]], ubx[self.sl["alpha"]] = 0.0, 2.0
        if "beta" in self.sl:
            lbx[self.sl["beta"]], ubx[self.sl["beta"]] = 0.0, 2.0
        return lbx, ubx

    # --- inspection -------------------------------------------------------------------
    def describe(self) -> dict:
        """Sizes and constraint names: the problem, without solving it."""
        return {"hand": self.hand.name, "surface": self.surface_type.kind,
                "variables": {k: s.stop - s.start for k, s in self.sl.items()},
                "n_variables": self.nx, "n_constraints": len(self.constraint_names),
                "n_parameters": self.n_params, "constraints": list(self.constraint_names),
                "hessian": self.hessian,
                **({"lbfgs_system": self.options.lbfgs_system}
                   if self.hessian == "limited-memory" else {}),
                "build_time_s": self.build_time}

    def parameter_vector(self, trial: TrialParams, surface: ImplicitSurface,
                         radius_scale: float = 1.0) -> np.ndarray:
        return np.concatenate([[trial.mu, trial.weight], trial.gravity, [trial.torque_length],
                               [radius_scale], trial.centre_of_mass, surface.params])

    def initial_guess(self, position, quaternion, q=None) -> np.ndarray:
        x0 = np.zeros(self.nx)
        x0[self.sl["d"]] = position
        x0[self.sl["quat"]] = np.asarray(quaternion) / np.linalg.norm(quaternion)
        x0[self.sl["q"]] = self.hand.mid_q() if q is None else q
        # contacts start at the pads' middles, where the start pose puts them
        hp = hand_points_in_object(self.hand, position, x0[self.sl["quat"]], x0[self.sl["q"]])
        x0[self.sl["p"]] = np.array(hp.contact_points).ravel()
        x0[self.sl["phi"]] = 1.0 / (self.F * self.m)
        x0[self.sl["alpha"]] = 0.1
        if "beta" in self.sl:
            x0[self.sl["beta"]] = 0.1
        return x0

    def guess_from(self, x: np.ndarray, other: "GraspProgram") -> np.ndarray:
        """``x``, a primal vector of ``other`` (the same hand), as a start for this program:
        the blocks both have are copied, one only this program has (β) starts as in
        ``initial_guess``."""
        x = np.asarray(x, dtype=float)
        if x.shape != (other.nx,):
            raise InvalidValueError("primal vector", x.shape, f"({other.nx},) of that program")
        out = np.zeros(self.nx)
        for name, sl in self.sl.items():
            if name in other.sl:
                out[sl] = x[other.sl[name]]
            elif name == "beta":
                out[sl] = 0.1
            else:
                raise InvalidValueError("program block", name, ", ".join(other.sl))
        return out

    def violations(self, x: np.ndarray, trial: TrialParams, surface: ImplicitSurface,
                   tol: float = 1e-6) -> dict[str, float]:
        """Named constraints violated by more than ``tol`` at x (for diagnosing a start)."""
        self._prepare()
        gval = np.asarray(self._g_fun(x, self.parameter_vector(trial, surface))).ravel()
        excess = self._excess(gval)
        return {n: float(e) for n, e in zip(self.constraint_names, excess) if e > tol}

    def _excess(self, gval: np.ndarray) -> np.ndarray:
        """How far each constraint value lies outside its bounds (0 inside)."""
        return np.maximum(self._lbg - gval, 0) + np.maximum(gval - self._ubg, 0)

    def cone_edges(self, x: np.ndarray, trial: TrialParams,
                   surface: ImplicitSurface) -> np.ndarray:
        """The program's own friction-cone edges at x, (F, m, 3), object frame."""
        self._prepare()
        e = np.asarray(self._edges_fun(x, self.parameter_vector(trial, surface)))
        return e.reshape(self.F, self.m, 3)

    # --- solving ----------------------------------------------------------------------
    def solve(self, x0: np.ndarray, trial: TrialParams, surface: ImplicitSurface,
              radius_scale: float = 1.0, max_iterations: int | None = None) -> RawSolution:
        """One IPOPT run from x0; ``radius_scale`` < 1 shrinks the collision spheres;
        ``max_iterations`` caps this run below the program's ``max_iter``."""
        if not isinstance(surface, self.surface_type):
            raise SolverError(f"program built for {self.surface_type.kind}, got {surface.kind}")
        if self._surface_key is not None and surface.program_key() != self._surface_key:
            raise SolverError(f"program built with the {self.surface_type.kind} surface "
                              f"{self._surface_key}, got {surface.program_key()}")
        p = self.parameter_vector(trial, surface, radius_scale)
        self._prepare()
        self._watch.arm(max_iterations, self.stall)
        t0 = time.perf_counter()
        res = self._solver(x0=x0, p=p, lbx=self._lbx, ubx=self._ubx, lbg=self._lbg,
                           ubg=self._ubg)
        elapsed = time.perf_counter() - t0
        stats = self._solver.stats()
        x = np.asarray(res["x"]).ravel()
        gval = np.asarray(res["g"]).ravel()
        viol = float(np.max(self._excess(gval)))
        quat = x[self.sl["quat"]]
        return RawSolution(
            position=x[self.sl["d"]].copy(), quaternion=quat / np.linalg.norm(quat),
            q=x[self.sl["q"]].copy(), phi=x[self.sl["phi"]].reshape(self.F, self.m),
            forces=np.asarray(self._outputs(x, p)).T.copy(),
            contact_points=x[self.sl["p"]].reshape(self.F, 3).copy(),
            axis_forces=None if self._axis_outputs is None else
            np.asarray(self._axis_outputs(x, p)).T.reshape(6, self.F, 3).copy(),
            objective=float(res["f"]), status=str(stats.get("return_status", "unknown")),
            success=bool(stats.get("success", False)), iterations=int(stats.get("iter_count", -1)),
            solve_time=elapsed, constraint_violation=viol, x=x, stopped=self._watch.stopped)
