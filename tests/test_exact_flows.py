"""The Lie scheme against exact flows: Couette, Poiseuille (2D), start-up Couette and Poiseuille
(the 3D duct: tests/test_flows.py)."""

import numpy as np
import ufl

from rbc_fem.domain import box, rectangle
from rbc_fem.fluid import BodyForce, FlowConditions, FluidSystem, LieSplitting, Wall
from rbc_fem.fluid.exact import couette, couette_startup, poiseuille, poiseuille_startup
from rbc_fem.fluid.norms import errornorm
from rbc_fem.fluid.spaces import owned_dof_coordinates
from rbc_fem.params import FluidParameters

from conftest import rates

FLUID = FluidParameters()


def _steady(dom, flow, steps=60, advection=True):
    """March to the steady state with a large time step (backward Euler is unconditionally stable)."""
    s = FluidSystem(dom, FLUID, flow)
    W = dom.lengths[1]
    ls = LieSplitting(s, 0.2 * W**2 / FLUID.nu, advection=advection)
    for _ in range(steps):
        ls.step()
    return s, ls


def test_couette_and_poiseuille_2d_steady():
    W, G, U = 10e-6, 1e5, 5e-3
    hs, ec, ep = [1 / 2, 1 / 4, 1 / 8], [], []
    for h in hs:
        dom = rectangle(4, 10, h)
        s, ls = _steady(dom, FlowConditions(periodic=(0,), walls=[Wall(("ymin",), (-U, 0)), Wall(("ymax",), (U, 0))]))
        ec.append(errornorm(s.to_function(ls.u), lambda x: ufl.as_vector([couette(x[1], 0, W, -U, U), 0 * x[0]])))
        s, ls = _steady(dom, FlowConditions(periodic=(0,), walls=[Wall(("ymin", "ymax"))], body_forces=[BodyForce((G, 0))]))
        uf = s.to_function(ls.u)
        ep.append(errornorm(uf, lambda x: ufl.as_vector([poiseuille(x[1], 0, W, G, FLUID.mu), 0 * x[0]])))
        # P1 is nodally exact for this 1D problem
        x = owned_dof_coordinates(s.V)
        ux = uf.x.array[: 2 * x.shape[0]].reshape(-1, 2)[:, 0]
        assert np.abs(ux - poiseuille(x[:, 1], 0, W, G, FLUID.mu)).max() < 1e-9 * G * W**2 / FLUID.mu
    scale = U * np.sqrt(4e-6 * W)
    print("Couette L2 errors / scale", np.array(ec) / scale, "Poiseuille rates", rates(hs, ep))
    assert max(ec) < 1e-10 * scale  # linear: reproduced exactly
    assert rates(hs, ep)[-1] >= 1.9


def test_couette_3d_steady():
    """Walls at y = 0, W moving in x and z; periodic in x and z: the linear profile, exactly."""
    W, U = 4e-6, 5e-3
    dom = box((2, 4, 2), 0.25)
    flow = FlowConditions(periodic=(0, 2), walls=[Wall(("ymin",), (-U, 0, 0.5 * U)), Wall(("ymax",), (U, 0, -0.5 * U))])
    s, ls = _steady(dom, flow, steps=60)
    exact = s.from_callable(lambda x: np.vstack([couette(x[1], 0, W, -U, U), 0 * x[0],
                                                 couette(x[1], 0, W, 0.5 * U, -0.5 * U)]))
    assert np.abs(ls.u.getArray() - exact.getArray()).max() < 1e-10 * U


def test_startup_poiseuille_against_series():
    """Flow from rest: error against the series solution at several times falls with (h, dt) together."""
    W, G = 10e-6, 1e5
    tw = W**2 / FLUID.nu
    errs, hs = [], [1 / 2, 1 / 4, 1 / 8]
    for h in hs:
        dom = rectangle(2, 10, h)
        flow = FlowConditions(periodic=(0,), walls=[Wall(("ymin", "ymax"))], body_forces=[BodyForce((G, 0))])
        s = FluidSystem(dom, FLUID, flow)
        dt = 2e-3 * tw * h  # dt ∝ h: first order in time, second in space => observed rate ~1
        ls = LieSplitting(s, dt)
        x = owned_dof_coordinates(s.V)
        worst = 0.0
        for t_check in (0.01 * tw, 0.05 * tw):
            while ls.t < t_check - 1e-9 * dt:
                ls.step()
            ux = s.to_function(ls.u).x.array[: 2 * x.shape[0]].reshape(-1, 2)[:, 0]
            ref = poiseuille_startup(x[:, 1], ls.t, 0, W, G, FLUID.mu, FLUID.rho)
            worst = max(worst, np.abs(ux - ref).max() / (G * W**2 / (8 * FLUID.mu)))
        errs.append(worst)
    print("start-up errors", errs, "rates", rates(hs, errs))
    assert errs[-1] < 5e-3 and rates(hs, errs)[-1] >= 0.9


def test_startup_couette_series_solves_the_heat_equation():
    """couette_startup: u_t = ν u_yy (centred differences), the wall speeds at the walls, rest at
    t → 0 away from the walls, Couette as t → ∞; for walls at ∓U the even modes 4U/(nπ) only."""
    W, U, nu = 10e-6, 5e-3, 1.2e-6
    tw = W**2 / nu
    u0, u1 = -U, 0.3 * U
    y = np.linspace(0.0, W, 201)
    t, dt, dy = 0.02 * tw, 1e-4 * 0.02 * tw, y[1] - y[0]
    u = couette_startup(y, t, 0.0, W, u0, u1, nu)
    u_t = (couette_startup(y, t + dt, 0.0, W, u0, u1, nu) - couette_startup(y, t - dt, 0.0, W, u0, u1, nu)) / (2 * dt)
    u_yy = (u[2:] - 2 * u[1:-1] + u[:-2]) / dy**2
    residual = np.abs(u_t[1:-1] - nu * u_yy).max() / np.abs(u_t).max()
    print("heat-equation residual (relative)", residual)
    assert residual < 2e-3                     # O(dy²) of the difference quotient
    assert abs(u[0] - u0) < 1e-12 and abs(u[-1] - u1) < 1e-12
    early = couette_startup(y, 1e-4 * tw, 0.0, W, u0, u1, nu)
    assert np.abs(early[(y > 0.2 * W) & (y < 0.8 * W)]).max() < 1e-6 * U     # diffusion length 0.01 W
    assert np.abs(couette_startup(y, 3 * tw, 0.0, W, u0, u1, nu) - couette(y, 0, W, u0, u1)).max() < 1e-12 * U
    n = np.arange(2, 800, 2)[:, None]
    even = couette(y, 0, W, -U, U) + (4 * U / (n * np.pi) * np.sin(n * np.pi * y / W)
                                      * np.exp(-(n**2) * np.pi**2 * t / tw)).sum(axis=0)
    assert np.abs(couette_startup(y, t, 0.0, W, -U, U, nu) - even).max() < 1e-12 * U


def test_startup_couette_against_series():
    """Walls set in motion at t = 0 (the bundled shear_2d scene): the Lie scheme's error against the
    series falls with (h, dt) together at the observed first order of the time step."""
    W, U = 10e-6, 5e-3
    tw = W**2 / FLUID.nu
    errs, hs = [], [1 / 2, 1 / 4, 1 / 8]
    for h in hs:
        dom = rectangle(2, 10, h)
        flow = FlowConditions(periodic=(0,), walls=[Wall(("ymin",), (-U, 0)), Wall(("ymax",), (U, 0))])
        s = FluidSystem(dom, FLUID, flow)
        ls = LieSplitting(s, 2e-3 * tw * h)
        x = owned_dof_coordinates(s.V)
        worst = 0.0
        for t_check in (0.01 * tw, 0.05 * tw):
            while ls.t < t_check - 1e-9 * ls.dt:
                ls.step()
            ux = s.to_function(ls.u).x.array[: 2 * x.shape[0]].reshape(-1, 2)[:, 0]
            ref = couette_startup(x[:, 1], ls.t, 0, W, -U, U, FLUID.nu)
            worst = max(worst, np.abs(ux - ref).max() / U)
        errs.append(worst)
    print("start-up Couette errors / U", errs, "rates", rates(hs, errs))
    assert errs[-1] < 1e-2 and rates(hs, errs)[-1] >= 0.9


def test_go_and_stop_walls_follow_the_schedule():
    """Steady Couette flow whose walls stop at t_stop (§3.1.2): afterwards only even sine modes
    decay, u = Σ_{n even} -4U/(nπ) sin(nπy/W) exp(-n²π²νt/W²)."""
    from rbc_fem.fluid import GoAndStop

    W, U = 10e-6, 5e-3
    tw = W**2 / FLUID.nu
    dom = rectangle(2, 10, 0.125)
    stop = GoAndStop(0.0)  # walls already stopped: start from the steady Couette profile
    flow = FlowConditions(periodic=(0,), walls=[Wall(("ymin",), (-U, 0), stop), Wall(("ymax",), (U, 0), stop)])
    s = FluidSystem(dom, FLUID, flow)
    ls = LieSplitting(s, 1e-4 * tw)
    ls.set_velocity(lambda x: np.vstack([couette(x[1], 0, W, -U, U), 0 * x[0]]))
    while ls.t < 0.02 * tw - 1e-12:
        ls.step()
    x = owned_dof_coordinates(s.V)
    ux = s.to_function(ls.u).x.array[: 2 * x.shape[0]].reshape(-1, 2)[:, 0]
    n = np.arange(2, 400, 2)[:, None]
    exact = (-4 * U / (n * np.pi) * np.sin(n * np.pi * x[:, 1][None, :] / W)
             * np.exp(-(n**2) * np.pi**2 * ls.t / tw)).sum(axis=0)
    err = np.abs(ux - exact).max() / U
    print("go-and-stop error / U", err)
    assert err < 5e-3
    # and before the stop the walls move: the same flow with t_stop later keeps its Couette profile
    flow2 = FlowConditions(periodic=(0,), walls=[Wall(("ymin",), (-U, 0), GoAndStop(1.0)),
                                                 Wall(("ymax",), (U, 0), GoAndStop(1.0))])
    s2 = FluidSystem(dom, FLUID, flow2)
    ls2 = LieSplitting(s2, 1e-4 * tw)
    ls2.set_velocity(lambda x: np.vstack([couette(x[1], 0, W, -U, U), 0 * x[0]]))
    for _ in range(20):
        ls2.step()
    ref = s2.from_callable(lambda x: np.vstack([couette(x[1], 0, W, -U, U), 0 * x[0]]))
    assert np.abs(ls2.u.getArray() - ref.getArray()).max() < 1e-9 * U


def test_boundary_data_follow_each_schedule_change():
    """The shared g(t) = Σ s_i(t) G_i is rebuilt whenever a schedule's value changes (and only
    then): walls on a go-and-stop schedule plus a ramped one, asked at times going back and forth."""
    from rbc_fem.fluid import GoAndStop, Ramp

    U = 5e-3
    dom = rectangle(2, 4, 0.5)
    flow = FlowConditions(periodic=(0,), walls=[Wall(("ymin",), (-U, 0), GoAndStop(1.0)),
                                                Wall(("ymax",), (U, 0), Ramp(2.0))])
    s = FluidSystem(dom, FLUID, flow)

    def fresh(t):  # the same values into a new vector (the unshared path)
        return s.dirichlet_values(t, out=s.new_velocity()).getArray().copy()

    seen = {}
    for t in [0.0, 0.5, 0.5, 1.5, 3.0, 4.0, 0.5, 0.0]:
        g = s.dirichlet_values(t).getArray().copy()
        assert np.array_equal(g, fresh(t)), t
        seen[t] = np.abs(g).max()
    assert seen[0.0] == U and seen[0.5] == U           # bottom wall moving, top ramping up
    assert seen[1.5] == 0.75 * U and seen[4.0] == U    # bottom stopped; top at 3/4, then full
    # rebuilt only when a factor changes: a mark written into the shared vector (a probe; callers
    # only read it) survives t = 3 -> 4 (both factors 0 and 1) and is gone at t = 0.5
    shared = s.dirichlet_values(3.0)
    shared.array[s.dirichlet_local[0]] = 123.0
    assert s.dirichlet_values(4.0).array[s.dirichlet_local[0]] == 123.0
    assert s.dirichlet_values(0.5).array[s.dirichlet_local[0]] != 123.0
