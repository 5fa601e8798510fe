"""Error norms against exact solutions given as UFL expressions of the spatial coordinate."""

from __future__ import annotations

import numpy as np
import ufl

from .._dolfinx import MPI, dolfinx

__all__ = ["l2_norm", "errornorm"]

fem = dolfinx.fem


def _integrate(expr, msh, degree: int) -> float:
    form = fem.form(expr * ufl.dx(domain=msh, metadata={"quadrature_degree": degree}))
    return msh.comm.allreduce(fem.assemble_scalar(form), op=MPI.SUM)


def l2_norm(expr, msh, degree: int = 6) -> float:
    """‖expr‖_{L²(Ω)}."""
    return float(np.sqrt(_integrate(ufl.inner(expr, expr), msh, degree)))


def errornorm(uh: fem.Function, exact, norm: str = "L2", degree: int = 6, subtract_mean: bool = False) -> float:
    """‖u_h - u‖ in L² or the H¹ seminorm, ``exact(x)`` a UFL expression of x = SpatialCoordinate.

    ``subtract_mean``: compare u_h - mean(u_h) with u - mean(u) (pressures in L²_0).
    """
    msh = uh.function_space.mesh
    x = ufl.SpatialCoordinate(msh)
    ue = exact(x)
    e = uh - ue
    if subtract_mean:
        vol = _integrate(ufl.as_ufl(1.0), msh, 1)
        e = e - _integrate(e, msh, degree) / vol
    if norm == "L2":
        return l2_norm(e, msh, degree)
    if norm == "H1":
        return l2_norm(ufl.grad(e), msh, degree)
    raise ValueError(f"norm {norm!r}: accepted are 'L2' and 'H1'")
