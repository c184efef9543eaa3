"""Implicit surfaces g(p): < 0 inside, 0 on the surface, > 0 outside (object frame, metres).

The object frame has its origin at the centre of mass and its axes along the principal axes.
A surface kind exposes its shape as a parameter vector, so one compiled grasp program serves
every object of that kind (the parameters are fed per solve).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any

import numpy as np



class ImplicitSurface(ABC):
    """An object's surface as the zero level set of g; numpy and CasADi evaluation."""

    kind: str = "abstract"
    # the grasp program's Hessian (builder.program.HESSIANS): exact where the expression is
    # small; a kind whose second derivatives dominate an iteration may choose limited-memory
    program_hessian: str = "exact"
    # the program's stop for solves that stay infeasible (builder/iterate_watch.py):
    # (iteration, violation) or None, where a kind's failing solves are worth cutting short
    program_stall: tuple[int, float] | None = None
    frame: str = "object"
    # a fit to a true surface (a mesh, a cloud) rather than the object itself: its normals
    # near sharp features are not the truth's (runtime/sample_check.py stays off them)
    approximates_truth: bool = False

    @property
    @abstractmethod
    def params(self) -> np.ndarray:
        """Shape parameters fed to the grasp program, (P,)."""

    @abstractmethod
    def g(self, p) -> np.ndarray:
        """g at points p (N, 3) → (N,)."""

    @abstractmethod
    def grad(self, p) -> np.ndarray:
        """∇g at points p (N, 3) → (N, 3)."""

    @staticmethod
    @abstractmethod
    def casadi_g(p: Any, params: Any) -> Any:
        """Symbolic g for a (3, 1) point and the kind's parameter vector."""

    @staticmethod
    @abstractmethod
    def casadi_clearance(p: Any, params: Any) -> Any:
        """Symbolic lower bound on the Euclidean distance from an outside point to the surface."""

    @abstractmethod
    def signed_distance(self, p) -> np.ndarray:
        """True signed Euclidean distance (m) to the surface, negative inside, (N,)."""

    @property
    @abstractmethod
    def bounding_radius(self) -> float:
        """Radius (m) of a sphere around the origin that encloses the object."""

    @abstractmethod
    def to_dict(self) -> dict:
        """Kind and parameters, JSON-able."""

    def distance_estimate(self, p) -> np.ndarray:
        """First-order signed distance g/‖∇g‖ (m), (N,): exact on a distance field, close
        to it near any surface; cheap, for iterations (runtime/repair.py)."""
        return self.g(p) / np.linalg.norm(self.grad(p), axis=1)

    def signed_distance_near(self, p) -> np.ndarray:
        """signed_distance for points within a few centimetres of the surface, where a kind
        may compute it with less work at the same accuracy."""
        return self.signed_distance(p)

    def normal(self, p) -> np.ndarray:
        """Outward unit normals at p, (N, 3)."""
        gr = self.grad(p)
        return gr / np.linalg.norm(gr, axis=1, keepdims=True)
