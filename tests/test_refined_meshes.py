"""The fluid core on gmsh meshes (T_h = T_2h refined once): rates and the constricted channel."""

import numpy as np
import ufl

from rbc_fem._dolfinx import MPI, dolfinx
from rbc_fem.domain import constricted_channel_2d, constricted_channel_3d, rectangle_gmsh
from rbc_fem.fluid import BodyForce, FlowConditions, FluidSystem, LieSplitting, Wall
from rbc_fem.fluid.norms import errornorm
from rbc_fem.fluid.stokes import StokesSolver
from rbc_fem.params import FluidParameters

from conftest import rates

FLUID = FluidParameters()


def test_stokes_rates_on_unstructured_periodic_mesh():
    L, W, U0 = 2e-6, 1e-6, 1e-3
    k = 2 * np.pi / L

    def u_ex(x, m):
        return [U0 * m.sin(k * x[0] + 0.3) * m.exp(x[1] / W), -U0 * W * k * m.cos(k * x[0] + 0.3) * m.exp(x[1] / W)]

    def f(x):
        u = ufl.as_vector(u_ex(x, ufl))
        return -FLUID.mu * ufl.div(ufl.grad(u)) + ufl.grad(ufl.cos(k * x[0]) * x[1] / W * 1e3)

    hs, eu, e1 = [1 / 8, 1 / 16, 1 / 32], [], []
    for h in hs:
        dom = rectangle_gmsh(2, 1, h, periodic_axes=(0,))
        flow = FlowConditions(periodic=(0,), walls=[Wall(("ymin", "ymax"), lambda x: np.array(u_ex(x, np)))],
                              body_forces=[BodyForce(expression=f)])
        s = FluidSystem(dom, FLUID, flow)
        u, _ = StokesSolver(s).solve(None)
        uf = s.to_function(u)
        eu.append(errornorm(uf, lambda x: ufl.as_vector(u_ex(x, ufl))))
        e1.append(errornorm(uf, lambda x: ufl.as_vector(u_ex(x, ufl)), "H1"))
        assert s.divergence_norm(u) < 1e-11
    print("unstructured rates L2", rates(hs, eu), "H1", rates(hs, e1))
    assert rates(hs, eu)[-1] >= 1.8 and rates(hs, e1)[-1] >= 0.9


def _flux(system, u_fn, x0, axis, lo, hi, n=400):
    """∫ u_axis across the section {x_axis = x0} by the midpoint rule on n points (2D)."""
    msh = system.domain.fine
    ys = lo + (np.arange(n) + 0.5) * (hi - lo) / n
    pts = np.zeros((n, 3))
    pts[:, axis] = x0
    pts[:, 1 - axis] = ys
    tree = dolfinx.geometry.bb_tree(msh, msh.topology.dim)
    cand = dolfinx.geometry.compute_collisions_points(tree, pts)
    cells = dolfinx.geometry.compute_colliding_cells(msh, cand, pts)
    vals = np.zeros(n)
    have = np.zeros(n)
    for i in range(n):
        c = cells.links(i)
        if c.size:
            vals[i] = u_fn.eval(pts[i], c[:1])[axis]
            have[i] = 1
    comm = msh.comm
    vals, have = comm.allreduce(vals, op=MPI.SUM), comm.allreduce(have, op=MPI.SUM)
    vals = np.where(have > 0, vals / np.maximum(have, 1), 0.0)
    return vals.sum() * (hi - lo) / n


def test_constricted_channel_2d_conserves_flux():
    """Body-force-driven steady flow through the body-fitted constriction (4.4): the flux is the
    same through the wide part, the throat and after the step, and the flow is divergence free."""
    dom = constricted_channel_2d(0.25)
    flow = FlowConditions(periodic=(0,), walls=[Wall(("wall",))], body_forces=[BodyForce((1e5, 0.0))])
    s = FluidSystem(dom, FLUID, flow)
    u, _ = StokesSolver(s).solve(None)
    assert s.divergence_norm(u) < 1e-11
    uf = s.to_function(u)
    Y1 = dom.meta["Y1_um"]
    fluxes = []
    for z_um in (5.0, 25.0, 39.0, 45.0):
        half = -Y1(np.array([z_um]))[0] * 1e-6
        fluxes.append(_flux(s, uf, z_um * 1e-6, 0, -half, half))
    fluxes = np.array(fluxes)
    print("fluxes", fluxes)
    assert np.abs(fluxes / fluxes.mean() - 1).max() < 5e-3


def test_constricted_channel_3d_lie_steps():
    """A few Lie steps (all sub-steps) in the 3D body-fitted channel, periodic in z."""
    dom = constricted_channel_3d(1.25)
    flow = FlowConditions(periodic=(2,), walls=[Wall(("wall",))], body_forces=[BodyForce((0.0, 0.0, 1e5))])
    s = FluidSystem(dom, FLUID, flow)
    ls = LieSplitting(s, 1e-6)
    for _ in range(3):
        ls.step()
    ls.projection(ls.u, ls.t)
    u = ls.u.getArray().reshape(-1, 3)
    assert np.all(np.isfinite(u)) and s.comm.allreduce(float(u[:, 2].max()), op=MPI.MAX) > 0
    assert s.divergence_norm(ls.u) < 1e-11
