"""How the grasp program evaluates the object's surface: fed as parameters, or embedded.

*Fed* (superquadric, GP): g is an SX expression of the point and the kind's parameter
vector, inlined into the program, so one program serves every object of the kind.

*Embedded* (sdf_grid, ``embedded = True``): g is a tricubic B-spline, evaluated by compiled
C (builder/sdf_tricubic.c, builder/sdf_external.py): the program calls it, one call node
per contact (g and ∇g) and per collision sphere (g), and CasADi takes its derivatives
through the library's own first, second and third derivatives. The grid sits in a slot of
that library rather than in the parameter vector (fed as parameters, every derivative call
would carry an n³ sensitivity), so such a program serves one object
(builder.synth.program_of keys it by the surface).
"""

from __future__ import annotations

import casadi as ca


class SurfaceCalls:
    """The program's two surface functions of an SX point: (g, ∇g) and the clearance."""

    def __init__(self, surface_type, n_shape_params: int, surface=None,
                 for_codegen: bool = False):
        self.embedded = bool(getattr(surface_type, "embedded", False))
        if self.embedded:
            if surface is None:
                raise ValueError(f"a {surface_type.kind} program embeds its surface: pass it")
            from graspdb.builder.sdf_external import surface_functions

            g, g_grad, self.slot, self.prepare = surface_functions(surface, for_codegen)
            self.surface = surface
            self._surf = lambda p, shape: g_grad(p)
            self._clear = lambda p, shape: g(p)
            return
        self.prepare = lambda: None
        pt, sh = ca.SX.sym("pt", 3), ca.SX.sym("shape", n_shape_params)
        expr = surface_type.casadi_g(pt, sh)
        self._surf = ca.Function("surface", [pt, sh], [expr, ca.gradient(expr, pt)])
        self._clear = ca.Function("clearance", [pt, sh],
                                  [surface_type.casadi_clearance(pt, sh)])

    def value_and_gradient(self, p, shape):
        """g and ∇g (3, 1) at the SX point expression p."""
        return self._surf(p, shape)

    def clearance(self, c, shape):
        """Distance-like clearance (m) of the SX point expression c."""
        return self._clear(c, shape)
