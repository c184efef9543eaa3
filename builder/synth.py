"""Grasp synthesis from many starts: solve, then verify every result independently."""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from graspdb.builder.presolve import first_stage
from graspdb.builder.program import GraspProgram, ProgramOptions, RawSolution, TrialParams
from graspdb.builder.starts import Start
from graspdb.builder.verify import Tolerances, Verdict, check_grasp
from graspdb.databases.records import NOT_ATTEMPTED, TrialRecord
from graspdb.databases.rows import grasp_dict
from graspdb.hands.model import HandModel
from graspdb.objects.base import ImplicitSurface


@dataclass(frozen=True, eq=False)
class TrialResult:
    """One trial, failures included: its start, the solver's answer and the independent
    verdict (``verified``: the verdict passed, and only then is it a grasp)."""

    hand: str
    start: Start
    trial: TrialParams
    solution: RawSolution
    verdict: Verdict
    joint_names: tuple[str, ...]
    joint_positions: np.ndarray  # (nθ,) rad, every revolute joint
    contact_points: np.ndarray  # (F, 3) m, object frame
    contact_normals: np.ndarray  # (F, 3) outward surface normals
    joint_torques: np.ndarray  # (nθ,) N·m, τ = Σ Jᵀ f
    fingers: tuple[str, ...]
    attempts_time: float = 0.0  # s: IPOPT time of earlier failed attempts at this trial
    attempts_iterations: int = 0  # their iterations

    @property
    def verified(self) -> bool:
        return self.verdict.ok

    @property
    def torque_objective(self) -> float:
        """Σ|τ| (N·m), the paper's quality (eq. 12), for the forces the solver chose."""
        return float(np.sum(np.abs(self.joint_torques)))

    def to_record(self) -> TrialRecord:
        """This trial as the grasp library stores it (its /grasps values if verified)."""
        return TrialRecord(self.hand, tuple(self.joint_names), tuple(self.fingers),
                           self._trial_values(), self._grasp_values() if self.verified else None)

    def to_dict(self) -> dict:
        """The trial's JSON document (the one a library gives back for a stored grasp)."""
        return grasp_dict({"key": "", **self._trial_values()}, self._grasp_values(),
                          self.joint_names, self.fingers)

    def _trial_values(self) -> dict:
        s, v = self.solution, self.verdict
        return {
            "start_index": int(self.start.index), "start_label": str(self.start.label),
            "initial_palm_position": _floats(self.start.position),
            "initial_palm_quaternion_xyzw": _floats(self.start.quaternion),
            "mu": float(self.trial.mu), "weight": float(self.trial.weight),
            "gravity": _floats(self.trial.gravity),
            "torque_length": float(self.trial.torque_length),
            "status": str(s.status), "success": bool(s.success), "iterations": int(s.iterations),
            "solve_time_s": float(s.solve_time), "attempts_time_s": float(self.attempts_time),
            "attempts_iterations": int(self.attempts_iterations),
            "constraint_violation": float(s.constraint_violation),
            "normalised_objective": float(s.objective),
            "palm_position": _floats(s.position), "palm_quaternion_xyzw": _floats(s.quaternion),
            "joint_positions": _floats(self.joint_positions),
            "verified": bool(self.verified), "failed_checks": ",".join(v.failed),
            "epsilon": float(v.epsilon), "verdict_json": json.dumps(v.to_dict()),
        }

    def _grasp_values(self) -> dict:
        s = self.solution
        return {
            "palm_position": _floats(s.position), "palm_quaternion_xyzw": _floats(s.quaternion),
            "joint_positions": _floats(self.joint_positions),
            "contact_points": _floats(self.contact_points),
            "contact_normals": _floats(self.contact_normals),
            "contact_forces": _floats(s.forces), "joint_torques": _floats(self.joint_torques),
            "torque_objective": self.torque_objective, "normalised_objective": float(s.objective),
            "epsilon": float(self.verdict.epsilon), "mu": float(self.trial.mu),
            "weight": float(self.trial.weight),
        }


def _floats(a) -> list:
    return np.asarray(a, dtype=float).tolist()


@lru_cache(maxsize=16)
def program_for(hand: HandModel, surface_type: type, n_params: int,
                options: ProgramOptions, surface: ImplicitSurface | None = None
                ) -> GraspProgram:
    """One compiled program per (hand, surface kind, options) and process; for a kind the
    program embeds (sdf_grid), one per surface object too (``surface``, by identity)."""
    return GraspProgram(hand, surface_type, n_params, options, surface)


def program_of(hand: HandModel, surface: ImplicitSurface,
               options: ProgramOptions) -> GraspProgram:
    """The program that solves on ``surface``."""
    embedded = surface if getattr(surface, "embedded", False) else None
    return program_for(hand, type(surface), len(surface.params), options, embedded)


def run_trial(hand: HandModel, surface: ImplicitSurface, trial: TrialParams, start: Start,
              options: ProgramOptions = ProgramOptions(),
              tol: Tolerances | None = None, x0: np.ndarray | None = None,
              truth=None, geometry=None, presolve: bool = True) -> TrialResult:
    """Solve from ``start`` (or from the primal guess ``x0``), then verify (against the
    true surface ``truth`` too, when the model is an approximation of it, and with the
    hand's real geometry ``geometry`` when given). ``tol`` defaults to the program's
    margins. ``presolve`` False: no first stage on a grid (for an ``x0`` that is already a
    grasp on the real surface); a cell with no payload takes none either unless
    ``options.presolve_unloaded`` (builder/presolve.py)."""
    prog = program_of(hand, surface, options)
    if tol is None:
        tol = Tolerances(margins=options.margins)
    if x0 is None:
        x0 = prog.initial_guess(start.position, start.quaternion)
    first = first_stage(hand, surface, options.presolve_sigma) \
        if presolve and (trial.weight > 0 or options.presolve_unloaded) else None
    if first is not None:  # on a grid: the smoothed object first (builder/presolve.py)
        hand1, surface1 = first
        # the first stage runs its course (or its own cap): stopped by the stall rule it
        # handed the real program worse starts (measured: 2 of 11 verified Allegro soup-can
        # trials lost, both after first stages of 460-510 iterations)
        first_options = dataclasses.replace(
            options, stall=None, ipopt_extra=options.ipopt_extra + options.presolve_ipopt)
        if options.margins.all_loads and options.presolve_loads == "designed":
            first_options = dataclasses.replace(
                first_options, margins=dataclasses.replace(options.margins, all_loads=False))
        prog1 = program_of(hand1, surface1, first_options)
        sol1 = prog1.solve(prog1.guess_from(x0, prog), trial, surface1,
                           max_iterations=options.presolve_max_iter)
        # the real program, from the first stage's answer, reports the grasp
        sol = prog.solve(prog.guess_from(sol1.x, prog1), trial, surface)
        return dataclasses.replace(
            _verified(hand, surface, trial, start, options, tol, sol, truth, geometry),
            attempts_time=sol1.solve_time, attempts_iterations=sol1.iterations)
    return _verified(hand, surface, trial, start, options, tol, prog.solve(x0, trial, surface),
                     truth, geometry)


def _verified(hand, surface, trial, start, options, tol, sol, truth, geometry) -> TrialResult:
    """The trial of solution ``sol``, with the verifier's verdict on it."""
    verdict, rec = check_grasp(
        hand, surface, sol.position, sol.quaternion, sol.q, sol.forces, trial.mu, trial.weight,
        gravity=trial.gravity, torque_length=trial.torque_length,
        cone_sides=options.cone_sides, tol=tol, truth=truth,
        contact_points=sol.contact_points, geometry=geometry, axis_forces=sol.axis_forces,
        centre_of_mass=trial.centre_of_mass)
    return TrialResult(
        hand=hand.name, start=start, trial=trial, solution=sol, verdict=verdict,
        joint_names=hand.joint_names, joint_positions=hand.theta(sol.q),
        contact_points=rec.contact_points, contact_normals=rec.contact_normals,
        joint_torques=rec.joint_torques, fingers=tuple(c.finger for c in hand.contacts))


def synthesize(hand: HandModel, surface: ImplicitSurface, trial: TrialParams,
               starts: list[Start], options: ProgramOptions = ProgramOptions(),
               tol: Tolerances | None = None, truth=None, geometry=None) -> list[TrialResult]:
    """Run every start; every returned TrialResult carries its verdict (verified or not)."""
    return [run_trial(hand, surface, trial, s, options, tol, truth=truth, geometry=geometry)
            for s in starts]


def dominated(trial: TrialParams, failed: list[TrialParams]) -> TrialParams | None:
    """A failed cell at least as easy as ``trial`` (μ no lower, weight no higher), or None."""
    return next((f for f in failed if f.mu >= trial.mu and f.weight <= trial.weight), None)


def not_attempted(hand: HandModel, start: Start, trial: TrialParams, x0: np.ndarray,
                  prog: GraspProgram, reason: str) -> TrialResult:
    """The record of a trial that was not solved: at its start pose, no figures, failed
    ``not_attempted`` with ``reason``."""
    q = x0[prog.sl["q"]]
    F = len(hand.contacts)
    nan3 = np.full((F, 3), np.nan)
    sol = RawSolution(position=np.asarray(start.position, float),
                      quaternion=np.asarray(start.quaternion, float), q=q,
                      phi=np.zeros((F, prog.m)), forces=nan3, contact_points=nan3,
                      axis_forces=None, objective=float("nan"), status=NOT_ATTEMPTED,
                      success=False, iterations=0, solve_time=0.0,
                      constraint_violation=float("nan"), x=x0)
    return TrialResult(hand=hand.name, start=start, trial=trial, solution=sol,
                       verdict=Verdict.not_attempted(reason), joint_names=hand.joint_names,
                       joint_positions=hand.theta(q), contact_points=nan3,
                       contact_normals=nan3, joint_torques=np.full(len(hand.joint_names),
                                                                    np.nan),
                       fingers=tuple(c.finger for c in hand.contacts))


def sweep_cells(hand: HandModel, surface: ImplicitSurface, trials: list[TrialParams],
                start: Start, continuation: bool = True, retry_cold: bool = False,
                options: ProgramOptions = ProgramOptions(),
                tol: Tolerances | None = None, truth=None, geometry=None,
                skip_dominated: bool = False) -> list[TrialResult]:
    """One start through many (μ, weight) cells, easiest first (μ down, weight up).

    With ``continuation`` each solve starts from the last verified grasp of this start
    (else from the start pose): on the Barrett cylinder experiment this took the median
    from 154 to 41 iterations and raised the verified share (bench/warm_start.py). Without
    it every cell is an independent trial from the start pose, as in the paper; with
    ``retry_cold`` a warm-started solve that fails is repeated from the start pose (the
    TrialResult then reports that second solve). With ``skip_dominated`` a cell is not
    solved once a cell at least as easy (μ no lower, weight no higher) has failed from this
    start: it is recorded ``not_attempted`` (measured on the Allegro, which plans every load
    and is strength-bound there: 0 of its verified grasps lost, README "Nightly builds").
    Results come back in the order of ``trials``.

    On a grid, a warm start skips the first stage (builder/presolve.py): it starts from a
    verified grasp, on the real surface already, which smoothing would move off it. Paired on
    the same starts (8-10 starts × the nightly's 4 cells on 3-4 YCB meshes per hand,
    2026-12-23, README "A warm start skips the first stage"): 122 against 116 of 376 trials
    verified for 0.83 × the CPU (the Allegro 18 against 16 of 96 for 0.78 ×);
    bench/nightly.py at 6 starts took as long after as before.
    """
    order = sorted(range(len(trials)), key=lambda i: (trials[i].weight, -trials[i].mu))
    prog = program_of(hand, surface, options)
    x_start = prog.initial_guess(start.position, start.quaternion)
    x0, out, failed = x_start, {}, []
    for i in order:
        easier = dominated(trials[i], failed) if skip_dominated else None
        if easier is not None:
            out[i] = not_attempted(hand, start, trials[i], x_start, prog,
                                   f"not solved: this start failed the easier cell μ "
                                   f"{easier.mu:g}, {easier.weight:.3g} N")
            continue
        g = run_trial(hand, surface, trials[i], start, options, tol, x0=x0, truth=truth,
                      geometry=geometry, presolve=x0 is x_start)
        if retry_cold and not g.verified and x0 is not x_start:
            first = g
            g = run_trial(hand, surface, trials[i], start, options, tol, x0=x_start,
                          truth=truth, geometry=geometry)
            g = dataclasses.replace(
                g, attempts_time=first.attempts_time + first.solution.solve_time + g.attempts_time,
                attempts_iterations=(first.attempts_iterations + first.solution.iterations
                                     + g.attempts_iterations))
        out[i] = g
        if not g.verified:
            failed.append(trials[i])
        if continuation and g.verified:
            x0 = g.solution.x
    return [out[i] for i in range(len(trials))]
