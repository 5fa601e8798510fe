"""Forces on tagged boundaries and point values (:mod:`rbc_fem.fluid.forces`): the consistent residual
form against exact wall forces of plane Poiseuille and Couette flow (round-off), the surface integral's
first-order error, torques, u and p at arbitrary points, serial ≡ 2 ranks."""

import numpy as np
import pytest

from rbc_fem.domain import rectangle
from rbc_fem.fluid import BodyForce, FlowConditions, FluidSystem, Wall
from rbc_fem.fluid.forces import BoundaryForce, PointValues
from rbc_fem.fluid.steady import SteadyNavierStokes
from rbc_fem.params import FluidParameters

from conftest import rates, serial_and_two_ranks

UM = 1e-6
FLUID = FluidParameters()
L, W = 4e-6, 2e-6


def _poiseuille(h, G=1e4):
    s = FluidSystem(rectangle(4, 2, h), FLUID, FlowConditions(periodic=(0,), walls=[Wall(("ymin", "ymax"))],
                                                              body_forces=[BodyForce((G, 0.0))]))
    u, p, _ = SteadyNavierStokes(s).solve()
    return s, u, p


def test_poiseuille_wall_force_residual_exact_surface_first_order():
    """Body-force driven plane Poiseuille flow (periodic in x): the residual force on each wall is
    μ dU/dy × L = G W L / 2 along the flow to round-off; the surface integral of σ n on the P1
    fields is low by exactly h/W (measured 1/8, 1/16, 1/32): first order."""
    G = 1e4
    exact = G * W / 2 * L
    hs, err_surface = [1 / 4, 1 / 8, 1 / 16], []
    for h in hs:
        s, u, p = _poiseuille(h, G)
        for wall in ("ymin", "ymax"):
            bf = BoundaryForce(s, wall)
            res, surf = bf.residual(u, p), bf.surface(u, p)
            assert abs(res.force[0] - exact) < 1e-12 * exact and abs(res.force[1]) < 1e-12 * exact
            e = abs(surf.force[0] - exact) / exact
            assert e > 1e3 * abs(res.force[0] - exact) / exact + 1e-3
        err_surface.append(e)
    r = rates(hs, err_surface)
    print("Poiseuille surface-integral errors", err_surface, "rates", r)
    assert np.allclose(r, 1.0, atol=0.05)
    assert np.allclose(err_surface, np.array(hs) * UM / W, rtol=1e-6)


def test_couette_wall_forces_and_torque_about_a_point():
    """Plane Couette flow (top wall at U): the fluid drags the bottom wall forward and the top wall
    back by μ U / W × L, to round-off; the torque about (2, 1) µm of the bottom wall's force is the
    lever arm 1 µm times it (the sign of (x - x₀) × F)."""
    U = 1e-3
    s = FluidSystem(rectangle(4, 2, 1 / 4), FLUID,
                    FlowConditions(periodic=(0,), walls=[Wall(("ymin",)), Wall(("ymax",), (U, 0.0))]))
    u, p, info = SteadyNavierStokes(s).solve()
    exact = FLUID.mu * U / W * L
    bottom = BoundaryForce(s, "ymin", torque_about_um=(2.0, 1.0))
    top = BoundaryForce(s, ("ymax",))
    for form in ("residual", "surface"):  # P1 is exact for a linear profile: both forms are
        fb, ft = getattr(bottom, form)(u, p), getattr(top, form)(u, p)
        assert np.allclose(fb.force, [exact, 0.0], rtol=0, atol=1e-12 * exact)
        assert np.allclose(ft.force, [-exact, 0.0], rtol=0, atol=1e-12 * exact)
        assert abs(fb.torque - 1e-6 * exact) < 1e-12 * exact * 1e-6
    assert np.allclose(top.centre, [2e-6, 2e-6])  # the default centre: the centroid of Γ
    with pytest.raises(ValueError, match="'wall'.*it has"):
        BoundaryForce(s, "wall")


def test_couette_3d_wall_force_and_torque():
    """3D plane Couette flow in a box periodic in x and z: wall forces μ U / W × area by both forms
    to round-off; the torque's z component about (1, 2, 0.5) µm is the lever arm 2 µm × F_x. (Its y
    component is not checked: on a wall that crosses a periodic seam the residual form puts the
    seam's nodes at their reduced positions.)"""
    from rbc_fem.domain import box

    U = 1e-3
    s = FluidSystem(box((2, 1, 1), 0.25), FLUID,
                    FlowConditions(periodic=(0, 2), walls=[Wall(("ymin",)), Wall(("ymax",), (U, 0.0, 0.0))]))
    u, p, _ = SteadyNavierStokes(s).solve()
    exact = FLUID.mu * U / 1e-6 * 2e-12
    bf = BoundaryForce(s, "ymin", torque_about_um=(1.0, 2.0, 0.5))
    for f in (bf.residual(u, p), bf.surface(u, p)):
        assert np.allclose(f.force, [exact, 0.0, 0.0], rtol=0, atol=1e-11 * exact)
        assert f.torque.shape == (3,)
        assert abs(f.torque[2] - 2e-6 * exact) < 1e-11 * 2e-6 * exact and abs(f.torque[0]) < 1e-11 * 2e-6 * exact


def test_point_values_reproduce_linear_fields_velocity_and_pressure():
    """u and p linear in x are P1 on T_h and T_2h: exact at arbitrary points (in cells, on the
    seam, on walls); points outside the mesh are NaN."""
    s = FluidSystem(rectangle(4, 2, 0.5), FLUID, FlowConditions(periodic=(0,), walls=[Wall(("ymin", "ymax"))]))
    fu = lambda x: np.vstack([1.0 + 2e5 * x[1], -3.0 + 5e5 * x[1]])  # noqa: E731  (periodic in x)
    fp = lambda x: 7.0 - 3e6 * x[1]  # noqa: E731
    X = np.vstack([np.random.default_rng(4).uniform([0, 0], [4, 2], (100, 2)),
                   [[0.0, 1.0], [4.0, 0.3], [1.0, 0.0]], [[2.0, 2.5]]]) * UM
    pv = PointValues(s, X)
    u, p = pv(s.from_callable(fu), s.from_callable(fp, space="pressure"))
    inside = np.arange(len(X)) < len(X) - 1
    assert np.array_equal(pv.found, inside) and np.isnan(p[~inside]).all() and np.isnan(u[~inside]).all()
    assert np.abs(u[inside] - fu(X[inside].T).T).max() < 1e-12 * 4
    assert np.abs(p[inside] - fp(X[inside].T)).max() < 1e-12 * 7
    with pytest.raises(ValueError, match=r"expected \(n, 2\)"):
        PointValues(s, np.zeros((3, 3)))


SERIAL_VS_MPI = r"""
import json
import numpy as np
from mpi4py import MPI
from rbc_fem.domain import rectangle_gmsh
from rbc_fem.fluid import BodyForce, FlowConditions, FluidSystem, Wall
from rbc_fem.fluid.forces import BoundaryForce, PointValues
from rbc_fem.fluid.steady import SteadyNavierStokes
from rbc_fem.params import FluidParameters
# an unstructured periodic channel with a y-dependent body force: not nodally exact, so the
# partition-independence is a real check of the assembly, the reduction and the point location
fl = FluidParameters()
s = FluidSystem(rectangle_gmsh(4, 2, 0.25, periodic_axes=(0,)), fl,
                FlowConditions(periodic=(0,), walls=[Wall(("ymin",)), Wall(("ymax",), (1.0, 0.0))],
                               body_forces=[BodyForce(lambda x: np.vstack([3e5 * np.sin(2e6 * x[1]), 1e5 + 0 * x[0]]))]))
u, p, info = SteadyNavierStokes(s).solve()
out = []
for wall in ("ymin", "ymax"):
    bf = BoundaryForce(s, wall, torque_about_um=(1.0, 1.0))
    for f in (bf.residual(u, p), bf.surface(u, p)):
        out += (np.asarray(f.force) / fl.mu).tolist() + [f.torque / fl.mu / 1e-6]
X = np.random.default_rng(2).uniform([0, 0], [4e-6, 2e-6], (30, 2))
uv, pv = PointValues(s, X)(u, p)
out += uv.ravel().tolist() + (pv / 1e5).tolist()
if MPI.COMM_WORLD.rank == 0:
    json.dump(out, open(f"X_{MPI.COMM_WORLD.size}.json", "w"))
"""


def test_forces_and_point_values_serial_equal_two_ranks(tmp_path):
    one, two = serial_and_two_ranks(SERIAL_VS_MPI, tmp_path)
    assert np.abs(one).max() > 0.1
    assert np.abs(one - two).max() < 1e-9 * np.abs(one).max()


def test_unsteady_residual_of_a_monolithic_step_vanishes_off_the_walls():
    """One backward-Euler step of start-up Poiseuille flow (:class:`MonolithicStokes`): with the
    (ρ/Δt) m (u - uⁿ) term the momentum residual is zero at every free node (the force form matches
    the step's equations); the walls then hold part of the body force, the rest accelerates the fluid."""
    from rbc_fem.fluid.monolithic import MonolithicStokes
    from rbc_fem.fluid.steady import momentum_residual

    G, dt = 1e4, 1e-7
    s = FluidSystem(rectangle(4, 2, 0.25), FLUID, FlowConditions(periodic=(0,), walls=[Wall(("ymin", "ymax"))],
                                                                 body_forces=[BodyForce((G, 0.0))]))
    step = MonolithicStokes(s, dt)
    step.step()
    r = momentum_residual(s, step.u, step.p)
    w = step.u.copy()
    w.pointwiseMult(w, s.m)
    r.axpy(FLUID.rho / dt, w)  # uⁿ = 0
    ra = r.getArray(readonly=True)
    assert np.abs(ra[s.free_mask]).max() < 1e-10 * np.abs(ra).max()
    walls = BoundaryForce(s, ("ymin", "ymax"))
    f = walls.residual(step.u, step.p, convection=False, u_old=s.new_velocity(), dt=dt)
    assert np.allclose(f.force, walls.from_residual(r).force, rtol=1e-14, atol=0)
    assert 0.1 < f.force[0] / (G * L * W) < 0.9
    with pytest.raises(ValueError, match="u_old and dt go together"):
        walls.residual(step.u, step.p, u_old=step.u)
