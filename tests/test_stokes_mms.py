"""Steady manufactured solutions: P1-iso-P2 / P1 convergence rates (periodic seams, walls with data)."""

import numpy as np
import ufl

from rbc_fem.domain import box, rectangle
from rbc_fem.fluid import BodyForce, FlowConditions, FluidSystem, Wall
from rbc_fem.fluid.norms import errornorm
from rbc_fem.fluid.stokes import StokesSolver
from rbc_fem.params import FluidParameters

from conftest import rates

FLUID = FluidParameters()


def _solve(dom, flow, u_ex, p_ex):
    s = FluidSystem(dom, FLUID, flow)
    u, p = StokesSolver(s).solve(None)
    uf, pf = s.to_function(u), s.pressure_function(p)
    ue = lambda x: ufl.as_vector(u_ex(x, ufl))  # noqa: E731
    return (errornorm(uf, ue), errornorm(uf, ue, "H1"),
            errornorm(pf, lambda x: p_ex(x, ufl), subtract_mean=True), s.divergence_norm(u))


def _force(u_ex, p_ex):
    def f(x):
        u = ufl.as_vector(u_ex(x, ufl))
        return -FLUID.mu * ufl.div(ufl.grad(u)) + ufl.grad(p_ex(x, ufl))
    return f


def test_stokes_2d_periodic_x_rates():
    """ψ = sin(kx + 0.3) e^{y/W}: u ≠ 0 and ∂u/∂x ≠ 0 on the seam x = 0, non-zero wall data."""
    L, W, U0 = 2e-6, 1e-6, 1e-3
    k = 2 * np.pi / L

    def u_ex(x, m):
        return [U0 * m.sin(k * x[0] + 0.3) * m.exp(x[1] / W), -U0 * W * k * m.cos(k * x[0] + 0.3) * m.exp(x[1] / W)]

    def p_ex(x, m):
        return 1e3 * m.cos(k * x[0] + 0.5) * m.sin(np.pi * x[1] / W)

    hs, errs = [1 / 8, 1 / 16, 1 / 32, 1 / 64], []
    for h in hs:
        flow = FlowConditions(periodic=(0,), walls=[Wall(("ymin", "ymax"), lambda x: np.array(u_ex(x, np)))],
                              body_forces=[BodyForce(expression=_force(u_ex, p_ex))])
        *e, div = _solve(rectangle(2, 1, h), flow, u_ex, p_ex)
        assert div < 1e-12
        errs.append(e)
    r = rates(hs, np.array(errs)[:, 0]), rates(hs, np.array(errs)[:, 1]), rates(hs, np.array(errs)[:, 2])
    print("2D rates u L2, u H1, p L2:", r)
    assert r[0][-1] >= 1.9 and r[1][-1] >= 0.9 and r[2][-1] >= 1.0


def test_stokes_3d_periodic_x_z_rates():
    L, W, U0 = 1e-6, 1e-6, 1e-3
    k = 2 * np.pi / L

    def u_ex(x, m):  # curl of (0, 0, ψ) + a z-dependent x-velocity: divergence free, periodic in x and z
        e = m.exp(x[1] / W)
        return [U0 * m.sin(k * x[0] + 0.3) * e / W + U0 * m.sin(k * x[2] + 0.2) * m.sin(np.pi * x[1] / W),
                -U0 * k * m.cos(k * x[0] + 0.3) * e,
                U0 * m.cos(k * x[0] + 0.4) * (x[1] / W) ** 2]

    def p_ex(x, m):
        return 1e3 * m.cos(k * x[0]) * m.sin(k * x[2] + 0.1) * x[1] / W

    hs, errs = [1 / 4, 1 / 8, 1 / 12], []
    for h in hs:
        flow = FlowConditions(periodic=(0, 2), walls=[Wall(("ymin", "ymax"), lambda x: np.array(u_ex(x, np)))],
                              body_forces=[BodyForce(expression=_force(u_ex, p_ex))])
        *e, div = _solve(box((1, 1, 1), h), flow, u_ex, p_ex)
        assert div < 1e-12
        errs.append(e)
    r = rates(hs, np.array(errs)[:, 0])
    print("3D rates u L2:", r, "H1:", rates(hs, np.array(errs)[:, 1]))
    assert r[-1] >= 1.7
