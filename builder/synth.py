"""Grasp synthesis from many starts: solve, then verify every result independently."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from builder.program import GraspProgram, ProgramOptions, RawSolution, TrialParams
from builder.starts import Start
from builder.verify import Tolerances, Verdict, check_grasp
from hands.model import HandModel
from objects.base import ImplicitSurface


@dataclass(frozen=True, eq=False)
class Grasp:
    """One trial: its start, the solver's answer and the independent verdict."""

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

    def to_dict(self) -> dict:
        s = self.solution
        return {
            "start": {"index": self.start.index, "label": self.start.label,
                      "position_m": list(self.start.position),
                      "quaternion_xyzw": list(self.start.quaternion)},
            "trial": {"mu": self.trial.mu, "weight_N": self.trial.weight,
                      "gravity_object_frame": list(self.trial.gravity)},
            "frame": "object",
            "palm_position_m": s.position.tolist(),
            "palm_quaternion_xyzw": s.quaternion.tolist(),
            "joint_positions_rad": dict(zip(self.joint_names, self.joint_positions.tolist())),
            "contacts": [{"finger": f, "point_m": p.tolist(), "normal": n.tolist(),
                          "force_N": fo.tolist()}
                         for f, p, n, fo in zip(self.fingers, self.contact_points,
                                                self.contact_normals, s.forces)],
            "joint_torques_Nm": dict(zip(self.joint_names, self.joint_torques.tolist())),
            "torque_objective_Nm": self.torque_objective,
            "normalised_objective": s.objective,
            "epsilon": self.verdict.epsilon,
            "verified": self.verified,
            "verdict": self.verdict.to_dict(),
            "solver": {"status": s.status, "success": s.success, "iterations": s.iterations,
                       "solve_time_s": s.solve_time,
                       "constraint_violation": s.constraint_violation},
        }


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
              truth=None, geometry=None) -> Grasp:
    """Solve from ``start`` (or from the primal guess ``x0``), then verify (against the
    true surface ``truth`` too, when the model is an approximation of it, and with the
    hand's real geometry ``geometry`` when given). ``tol`` defaults to the program's
    margins."""
    prog = program_of(hand, surface, options)
    if tol is None:
        tol = Tolerances(margins=options.margins)
    if x0 is None:
        x0 = prog.initial_guess(start.position, start.quaternion)
    sol = prog.solve(x0, trial, surface)
    verdict, rec = check_grasp(hand, surface, sol.position, sol.quaternion, sol.q, sol.forces,
                               trial.mu, trial.weight, trial.gravity, trial.torque_length,
                               options.cone_sides, tol, truth, sol.contact_points, geometry,
                               sol.axis_forces)
    return Grasp(hand.name, start, trial, sol, verdict, hand.joint_names, hand.theta(sol.q),
                 rec.contact_points, rec.contact_normals, rec.joint_torques,
                 tuple(c.finger for c in hand.contacts))


def synthesize(hand: HandModel, surface: ImplicitSurface, trial: TrialParams,
               starts: list[Start], options: ProgramOptions = ProgramOptions(),
               tol: Tolerances | None = None, truth=None, geometry=None) -> list[Grasp]:
    """Run every start; every returned Grasp carries its verdict (verified or not)."""
    return [run_trial(hand, surface, trial, s, options, tol, truth=truth, geometry=geometry)
            for s in starts]


def sweep_cells(hand: HandModel, surface: ImplicitSurface, trials: list[TrialParams],
                start: Start, continuation: bool = True, retry_cold: bool = False,
                options: ProgramOptions = ProgramOptions(),
                tol: Tolerances | None = None, truth=None, geometry=None) -> list[Grasp]:
    """One start through many (μ, weight) cells, easiest first (μ down, weight up).

    With ``continuation`` each solve starts from the last verified grasp of this start
    (else from the start pose): on the Barrett cylinder experiment this took the median
    from 154 to 41 iterations and raised the verified share (bench/warm_start.py). Without
    it every cell is an independent trial from the start pose, as in the paper; with
    ``retry_cold`` a warm-started solve that fails is repeated from the start pose (the
    Grasp then reports that second solve). Grasps come back in the order of ``trials``.
    """
    order = sorted(range(len(trials)), key=lambda i: (trials[i].weight, -trials[i].mu))
    prog = program_of(hand, surface, options)
    x_start = prog.initial_guess(start.position, start.quaternion)
    x0, out = x_start, {}
    for i in order:
        g = run_trial(hand, surface, trials[i], start, options, tol, x0=x0, truth=truth,
                      geometry=geometry)
        if retry_cold and not g.verified and x0 is not x_start:
            first = g.solution
            g = run_trial(hand, surface, trials[i], start, options, tol, x0=x_start,
                          truth=truth, geometry=geometry)
            g = dataclasses.replace(g, attempts_time=first.solve_time,
                                    attempts_iterations=first.iterations)
        out[i] = g
        if continuation and g.verified:
            x0 = g.solution.x
    return [out[i] for i in range(len(trials))]
