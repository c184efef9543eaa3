"""A proof that a hand cannot hold a weight along all six axes: cells a build need not solve.

With ``margins.all_loads`` a grasp must hold its weight W along each of ±x, ±y, ±z
(builder/margins.AXIS_LOADS), each with forces of its own inside the friction cones less
the margin, μ' = μ (1 − m_μ), and at most f_max per finger. Moment balance and the joint
torques only add to that, so a bound from forces alone is a necessary condition.

For a load along u the F contact forces must add up to W u, so W ≤ Σ_j max f_j · u over
finger j's cone. For a cone of half-angle a = atan μ' about the inward normal n_j, capped
at ‖f‖ ≤ f_max, that maximum is f_max c(∠(n_j, u) − a), with c(x) = 1 for x ≤ 0, cos x for
0 < x < π/2 and 0 beyond (the finger then pushes nothing). The six loads share the normals,
and the least of six numbers is at most their mean:

    W / f_max ≤ min_u Σ_j c(·) ≤ (1/6) Σ_j Σ_u c(∠(n_j, u) − a) ≤ F · H(μ') / 6,
    H(μ') = max over unit n of Σ_u c(∠(n, u) − a).

H is found on a grid over one face of the cube (every direction is a signed permutation of
a point there, and the six axes are invariant under those), and raised by the grid's
covering radius times the sum's Lipschitz constant (6 terms, each 1-Lipschitz in the
angle), so the bound is an upper bound, not an estimate. The verifier's own slack (friction
and force limits, balance residual: builder/verify.Tolerances) widens it further. The mean
loses little: a maximin search over four normals (tests/builder/test_strength_bound.py)
finds arrangements within 4 % of F·H/6, at μ' 0.35 and 0.63.

On the shared Allegro (4 fingers, 10 N, m_μ 0.3): at μ 0.5 no grasp holds more than 16.4 N
along all six axes, so the nightly's 17.6 N cell (weight ratio 0.44) is refused unsolved. In
the nightly bench of 2026-12-23 that cell's 48 trials had taken 363 of the Allegro's
1718 s, and none verified. At μ 0.9 the bound is 20.9 N: that cell is still solved.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

_GRID = 801  # nodes per side of the face grid: covering radius ≤ √2 / 800 rad


@lru_cache(maxsize=64)
def axis_sum_max(mu: float) -> float:
    """H(μ): an upper bound on max over unit n of Σ over ±x, ±y, ±z of c(∠(n, u) − atan μ)."""
    if not (np.isfinite(mu) and mu > 0):
        raise ValueError(f"friction coefficient must be finite and > 0, got {mu!r}")
    a = float(np.arctan(mu))
    s = np.linspace(-1.0, 1.0, _GRID)
    x, y = np.meshgrid(s, s)
    n = np.stack([x, y, np.ones_like(x)], axis=-1)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    total = np.zeros(x.shape)
    for k in range(3):
        for sign in (1.0, -1.0):
            excess = np.arccos(np.clip(sign * n[..., k], -1.0, 1.0)) - a
            total += np.where(excess < np.pi / 2, np.cos(np.maximum(excess, 0.0)), 0.0)
    # a direction lies within half a grid diagonal of a node on the face (gnomonic: an
    # angle is at most the distance on the face, which is ≥ 1 from the centre)
    spacing = 2.0 / (_GRID - 1)
    return float(total.max() + 6.0 * spacing / np.sqrt(2.0))


@dataclass(frozen=True)
class AxisLoadBound:
    """Why a (μ, weight) cell cannot be met: the most any grasp of the hand holds along all
    six axes (N), against the weight asked for (N)."""

    mu: float
    weight: float  # N
    bound: float  # N

    @property
    def reason(self) -> str:
        return (f"no grasp holds {self.weight:.3g} N along all six axes at μ {self.mu:g}: "
                f"with its fingers' force limit inside the cones less the friction margin, "
                f"at most {self.bound:.3g} N (builder/strength_bound.py)")

    def to_doc(self) -> dict:
        return {"mu": self.mu, "weight_N": self.weight, "bound_N": self.bound,
                "reason": self.reason}


def six_axis_bound(n_contacts: int, f_max: float, mu: float, friction_margin: float,
                   friction_tol: float = 1e-3, force_tol: float = 1e-3,
                   residual_tol: float = 1e-3) -> float:
    """The most weight (N) that ``n_contacts`` fingers of ``f_max`` N each can hold along
    each of ±x, ±y, ±z inside cones of μ (1 − ``friction_margin``), with the verifier's
    slack: cones (1 + ``friction_tol``) wider, forces (1 + ``force_tol``) larger, and a
    balance residual of ``residual_tol`` × max(W, f_max) allowed."""
    mu_eff = mu * (1.0 - friction_margin) * (1.0 + friction_tol)
    held = n_contacts * f_max * (1.0 + force_tol) * axis_sum_max(mu_eff) / 6.0
    # W − residual_tol · max(W, f_max) ≤ held  ⇒  W ≤ max(held + r f_max, held / (1 − r))
    return max(held + residual_tol * f_max, held / (1.0 - residual_tol))


def refused(n_contacts: int, f_max: float, mu: float, weight: float, margins,
            tol) -> AxisLoadBound | None:
    """The bound that rules the cell (μ, weight N) out, or None where it may be met (or
    ``margins`` does not ask for all six axes). ``tol``: builder/verify.Tolerances."""
    if not margins.all_loads or weight <= 0:
        return None
    bound = six_axis_bound(n_contacts, f_max, mu, margins.friction, tol.friction,
                           tol.force_limit, tol.force_residual)
    return AxisLoadBound(float(mu), float(weight), bound) if weight > bound else None
