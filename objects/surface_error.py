"""How far a learned zero level set lies from a true surface, in both directions.

Measuring only truth → model (project mesh samples onto g = 0) misses *extra* surface: a
lobe or phantom sheet that the model grows away from the object is near no mesh point, so
that figure stays small while the solver puts fingertips on the phantom. The model → truth
direction samples the model's own zero level set (points spread through the model's box,
projected onto g = 0) and measures their distance to the truth.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from graspdb.objects.base import ImplicitSurface


@dataclass(frozen=True)
class SurfaceError:
    """Distances in metres between a model's zero level set and the true surface."""

    truth_to_model_mean: float
    truth_to_model_max: float
    model_to_truth_mean: float
    model_to_truth_p95: float
    model_to_truth_max: float
    model_far_fraction: float  # share of model level-set samples farther than ``far`` m
    far: float
    n_model_samples: int

    def to_dict(self) -> dict:
        return dict(self.__dict__)


def level_set_samples(surface: ImplicitSurface, centre, half_extents, n: int = 3000,
                      seed: int = 0, margin: float = 1.3, tol: float = 1e-6) -> np.ndarray:
    """Points on the model's zero level set, (k ≤ n, 3): uniform samples of the box
    centre ± margin·half_extents (m), each projected onto g = 0; those that did not
    converge (|g| ≥ tol) are dropped. Any part of the level set inside the box, real or
    phantom, attracts the samples near it."""
    rng = np.random.default_rng(seed)
    box = np.asarray(centre, float) + rng.uniform(-margin, margin, (n, 3)) * half_extents
    q = surface.project(box, 60)
    return q[np.abs(surface.g(q)) < tol]


def surface_error(surface: ImplicitSurface, truth_points: np.ndarray, truth_distance,
                  centre, half_extents, n: int = 3000, far: float = 3e-3) -> SurfaceError:
    """Both directions: ``truth_points`` (N, 3) on the true surface against the model, and
    the model's level set against ``truth_distance`` (callable (k, 3) → (k,) m)."""
    t2m = np.abs(surface.signed_distance(truth_points))
    samples = level_set_samples(surface, centre, half_extents, n)
    m2t = np.abs(np.asarray(truth_distance(samples), float))
    if not len(m2t):
        m2t = np.array([np.inf])
    return SurfaceError(float(t2m.mean()), float(t2m.max()), float(m2t.mean()),
                        float(np.percentile(m2t, 95)), float(m2t.max()),
                        float(np.mean(m2t > far)), far, len(samples))
