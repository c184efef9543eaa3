"""Watching IPOPT's iterates: a cap per solve and a stop for solves that stall infeasible.

On the mesh grids most of a build's time goes to solves that fail: of the Allegro's main
solves on the YCB soup can and mustard bottle, the failing ones took 782 of 845 s, about
half of them running to the 600-iteration cap far from feasible, and the smoothed first
stage (builder/presolve.py) ran to the cap in about half the trials although it only
serves as a start. IPOPT has no option for either, so a CasADi iteration callback looks at
the iterate every ``STEP`` iterations and asks IPOPT to stop (``User_Requested_Stop``):

- at ``max_iterations`` (a per-solve cap, e.g. for the first stage, below the program's
  own ``max_iter``);
- at the first look at or after iteration ``Stall.after`` where the smallest constraint
  violation seen so far (the largest over constraints, unscaled, from g and its bounds:
  mixed units, m and N) is still above ``Stall.violation``: the solve has never come near
  feasible. The best so far, not the current one: IPOPT's iterates of solves that end
  verified jump about (at iteration 200 some were 0.4–1.3 away after having been within
  0.01), while the failing ones mostly never get within 0.01.

The stall rule stops the real program's solves only: the grid's first stage runs its
course (builder/synth.run_trial), since its end is only the real program's start, and
stopping it cost verified trials whose first stage ran 460–510 iterations.

A stopped solve is a failed solve (IPOPT's status says so) and its point is verified like
any other, so the rule can cost yield but never admit a bad grasp.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

STEP = 10  # iterations between looks: the callback's cost stays ≪ an iteration's
# (the watch counts its looks, STEP iterations each; IPOPT may call it a little more often,
# so a stop "at 200" has come at IPOPT's iteration 190–200 in the Allegro runs)


@dataclass(frozen=True)
class Stall:
    """Stop a solve whose constraint violation has stayed above ``violation`` at every look
    up to iteration ``after`` or later; ``earlier`` adds checkpoints ((after, violation),
    ...) of the same kind, e.g. a looser bound sooner."""

    after: int
    violation: float
    earlier: tuple[tuple[int, float], ...] = ()

    def __post_init__(self) -> None:
        pairs = tuple((int(a), float(v)) for a, v in self.earlier)
        object.__setattr__(self, "earlier", pairs)  # from JSON lists too; hashable
        for a, v in self.checkpoints:
            if a < 1 or not (v > 0 and np.isfinite(v)):
                raise ValueError(f"Stall needs after ≥ 1 and a finite violation > 0, got "
                                 f"{self}")

    @property
    def checkpoints(self) -> tuple[tuple[int, float], ...]:
        """Every (after, violation), the earlier ones first."""
        return self.earlier + ((self.after, self.violation),)

    def to_doc(self) -> dict | list:
        """The build spec's form (builder/spec.py ``solver.stall``)."""
        docs = [{"after": a, "violation": v} for a, v in self.checkpoints]
        return docs[0] if len(docs) == 1 else docs

    def missed(self, iteration: int, best: float) -> tuple[int, float] | None:
        """The checkpoint (after, violation) that a solve at ``iteration`` whose smallest
        violation so far is ``best`` has missed, or None: the best only falls, so missing
        one at its first look is missing it at every later one."""
        for a, v in self.checkpoints:
            if iteration >= a and best > v:
                return a, v
        return None


def make_watch(nx: int, ng: int, excess):
    """The callback object for ``nlpsol``'s ``iteration_callback`` (with
    ``iteration_callback_step`` = STEP); ``excess(g (ng,)) -> (ng,)`` is how far each
    constraint lies outside its bounds (the program's own measure). Set
    ``watch.arm(max_iterations, stall)`` before each solve; ``watch.history`` then holds
    (iteration, violation) of every look, ``watch.best`` the smallest violation seen."""
    import casadi as ca

    class IterateWatch(ca.Callback):
        def __init__(self):
            ca.Callback.__init__(self)
            self.max_iterations: int | None = None
            self.stall: Stall | None = None
            self.history: list[tuple[int, float]] = []
            self.best = float("inf")
            self.stopped = ""
            self.construct("iterate_watch", {})

        def arm(self, max_iterations: int | None, stall: Stall | None) -> None:
            self.max_iterations, self.stall, self.history, self.stopped = \
                max_iterations, stall, [], ""
            self.best = float("inf")

        def get_n_in(self):
            return ca.nlpsol_n_out()

        def get_n_out(self):
            return 1

        def get_name_in(self, i):
            return ca.nlpsol_out(i)

        def get_name_out(self, i):
            return "stop"

        def get_sparsity_in(self, i):
            name = ca.nlpsol_out(i)
            if name == "f":
                return ca.Sparsity.scalar()
            if name in ("x", "lam_x"):
                return ca.Sparsity.dense(nx)
            if name in ("g", "lam_g"):
                return ca.Sparsity.dense(ng)
            return ca.Sparsity(0, 0)

        def eval(self, arg):
            it = STEP * len(self.history)
            v = float(np.max(excess(np.asarray(arg[2]).ravel()), initial=0.0))
            self.history.append((it, v))
            self.best = min(self.best, v)
            if self.max_iterations is not None and it >= self.max_iterations:
                self.stopped = f"cap of {self.max_iterations} iterations"
            elif self.stall is not None and (hit := self.stall.missed(it, self.best)):
                self.stopped = (f"stalled: violation never below {self.best:.3g} "
                                f"(> {hit[1]:g}) by iteration {it}")
            return [1 if self.stopped else 0]

    return IterateWatch()
