"""The full Lie splitting: Taylor–Green decay, first order in time, advection alone, projection."""

import numpy as np
import pytest

from rbc_fem.domain import box, rectangle
from rbc_fem.fluid import FlowConditions, FluidSystem, Inflow, LieSplitting, Outflow, Wall, parabolic_profile
from rbc_fem.fluid.advection import AdvectionStep
from rbc_fem.fluid.diffusion import DiffusionStep
from rbc_fem.fluid.exact import taylor_green
from rbc_fem.fluid.projection import ProjectionStep
from rbc_fem.params import FluidParameters

from conftest import rates

FLUID = FluidParameters()
L_UM = 10.0
L = L_UM * 1e-6
K = 2 * np.pi / L
T_NU = 1 / (FLUID.nu * K**2)  # viscous time of the vortex


def _tg_system(h):
    return FluidSystem(rectangle(L_UM, L_UM, h), FLUID, FlowConditions(periodic=(0, 1)))


def test_taylor_green_energy_decay_rate():
    """KE ∝ exp(-4νk²t); advection on at Re = UL/ν ≈ 8 (balanced by the pressure)."""
    U = 1e-3
    errs = []
    for h in (0.5, 0.25, 0.125):
        s = _tg_system(h)
        dt = T_NU / 400
        ls = LieSplitting(s, dt)
        ls.set_velocity(lambda x: taylor_green(x, 0.0, L, U, FLUID.nu))
        ts, ke = [], []
        for n in range(200):
            ls.step()
            if n >= 20:
                ts.append(ls.t)
                ke.append(s.kinetic_energy(ls.u))
        rate = -np.polyfit(ts, np.log(ke), 1)[0]
        errs.append(abs(rate / (4 * FLUID.nu * K**2) - 1))
    print("TG decay-rate relative errors", errs)
    assert errs[-1] < 0.01 and errs[-1] < errs[0]


def test_first_order_in_time():
    """Taylor–Green at Re ≈ 80 (advection matters): errors against a fine-Δt run on the same mesh."""
    U = 1e-2
    s = _tg_system(0.25)
    T = 0.2 * T_NU

    def run(n):
        ls = LieSplitting(s, T / n)
        ls.set_velocity(lambda x: taylor_green(x, 0.0, L, U, FLUID.nu))
        for _ in range(n):
            ls.step()
        return ls.u.getArray().copy()

    ref = run(640)
    ns = [10, 20, 40, 80]
    errs = [np.abs(run(n) - ref).max() for n in ns]
    r = rates(1 / np.array(ns), errs)
    print("time errors", errs, "rates", r)
    assert r[-1] >= 0.9


def test_first_order_in_time_forced_with_walls():
    """Manufactured u = g(t) U(x) in a channel periodic in x with moving walls (data g(t) U on the
    walls): the forcing ρ g' U + g (-μΔU + ∇P) + g² (U·∇)U enters as three separable body forces.
    Errors against a fine-Δt run on the same mesh fall at first order."""
    import ufl

    from rbc_fem.fluid import BodyForce

    Lx, W, U0 = 8e-6, 4e-6, 5e-3
    k = 2 * np.pi / Lx
    T = 0.05 * W**2 / FLUID.nu
    om = np.pi / T

    def U_of(x, m):  # curl of ψ = sin(kx) exp(y/W) W: divergence free, non-zero on the walls
        return [U0 * m.sin(k * x[0] + 0.3) * m.exp(x[1] / W), -U0 * W * k * m.cos(k * x[0] + 0.3) * m.exp(x[1] / W)]

    def Uvec(x):
        return ufl.as_vector(U_of(x, ufl))

    P = lambda x: 1e2 * ufl.cos(k * x[0]) * x[1] / W  # noqa: E731
    g, dg = (lambda t: 1 + 0.5 * np.sin(om * t)), (lambda t: 0.5 * om * np.cos(om * t))
    forces = [BodyForce(expression=lambda x: FLUID.rho * Uvec(x), schedule=dg),
              BodyForce(expression=lambda x: -FLUID.mu * ufl.div(ufl.grad(Uvec(x))) + ufl.grad(P(x)), schedule=g),
              BodyForce(expression=lambda x: FLUID.rho * ufl.grad(Uvec(x)) * Uvec(x), schedule=lambda t: g(t) ** 2)]
    flow = FlowConditions(periodic=(0,), walls=[Wall(("ymin", "ymax"), lambda x: np.array(U_of(x, np)), g)],
                          body_forces=forces)
    s = FluidSystem(rectangle(8, 4, 0.25), FLUID, flow)

    def run(n):
        ls = LieSplitting(s, T / n)
        ls.set_velocity(lambda x: np.array(U_of(x, np)) * g(0.0))
        for _ in range(n):
            ls.step()
        return ls.u.getArray().copy()

    ref = run(1280)
    exact = s.from_callable(lambda x: np.array(U_of(x, np)) * g(T)).getArray()
    scale = np.abs(exact).max()
    ns = [10, 20, 40, 80]
    errs = [np.abs(run(n) - ref).max() / scale for n in ns]
    r = rates(1 / np.array(ns), errs)
    print("forced time errors", errs, "rates", r, "reference vs exact", np.abs(ref - exact).max() / scale)
    assert r[-1] >= 0.9
    # the reference converges to the manufactured solution: its own error ≈ 1.5e-3 in time (the
    # rate above extrapolated to 1280 steps) plus the spatial error
    assert np.abs(ref - exact).max() / scale < 5e-3


def _advect_translation(h, courant, T_frac=0.5):
    """Transport φ = (sin kx cos ky, cos kx) by U = (c, c/2) over T; exact φ(x - U T)."""
    s = _tg_system(h)
    c = 1e-2
    Tper = L / c
    n_steps = 8
    dt = T_frac * Tper / n_steps
    adv = AdvectionStep(s, dt, courant=courant)
    Uvec = s.from_callable(lambda x: np.vstack([c + 0 * x[0], 0.5 * c + 0 * x[0]]))
    f = lambda x, t: np.vstack([np.sin(K * (x[0] - c * t)) * np.cos(K * (x[1] - 0.5 * c * t)),  # noqa: E731
                                np.cos(K * (x[0] - c * t))])
    phi = s.from_callable(lambda x: f(x, 0.0))
    for _ in range(n_steps):
        adv.advect(phi, Uvec, 0.0)
    exact = s.from_callable(lambda x: f(x, n_steps * dt))
    return np.abs(phi.getArray() - exact.getArray()).max(), adv.substeps


def test_advection_translates_at_second_order():
    hs = [0.5, 0.25, 0.125]
    out = [_advect_translation(h, 0.5) for h in hs]
    errs = [e for e, _ in out]
    print("advection errors", errs, "Q", [q for _, q in out], "rates", rates(hs, errs))
    assert rates(hs, errs)[-1] >= 1.8
    assert all(q > 1 for _, q in out)  # Q really comes from the CFL bound


def test_advection_stable_over_long_times_at_chosen_Q():
    """Default courant 0.5: smooth data stay accurate over 4 periods, and lattice-scale noise stays
    bounded for 400 sub-steps in every direction (measured thresholds: 0.8-0.9 along the axes,
    0.7-0.8 across the triangle diagonals)."""
    e1, _ = _advect_translation(0.25, 0.5, T_frac=1.0)
    e4, _ = _advect_translation(0.25, 0.5, T_frac=4.0)
    assert e1 < 0.05 and e4 < 5 * e1  # phase error grows linearly in time, nothing grows exponentially
    s = _tg_system(0.25)
    rng = np.random.default_rng(0)
    c = 1e-2
    for direction in [(1, 0), (0, 1), (1, 1), (1, -1), (1, 0.5)]:
        dvec = np.array(direction) / np.linalg.norm(direction)
        adv = AdvectionStep(s, 0.5 * 0.25e-6 / c)  # Q = 1 at the default courant
        U = s.from_callable(lambda x: np.vstack([c * dvec[0] + 0 * x[0], c * dvec[1] + 0 * x[0]]))
        phi = s.new_velocity()
        phi.array[:] = rng.standard_normal(phi.getLocalSize())
        n0 = phi.norm()
        for _ in range(400):
            adv.advect(phi, U, 0.0)
        assert adv.substeps == 1 and phi.norm() <= n0, direction


def _channel_with_outflow(h=0.5):
    dom = rectangle(8, 4, h)
    prof = parabolic_profile(0, 1, 0.0, 4e-6, 1e-3, 2)
    flow = FlowConditions(walls=[Wall(("ymin", "ymax"))], inflows=[Inflow(("xmin",), prof)],
                          outflows=[Outflow(("xmax",))])
    return FluidSystem(dom, FLUID, flow), prof


@pytest.mark.parametrize("outflow", [False, True])
def test_projection_divergence_free_and_routes_agree(outflow):
    if outflow:
        s, _ = _channel_with_outflow()
    else:
        s = FluidSystem(rectangle(8, 4, 0.25), FLUID,
                        FlowConditions(periodic=(0,), walls=[Wall(("ymin",), (-1e-3, 0)), Wall(("ymax",), (1e-3, 0))]))
    rng = np.random.default_rng(3)
    ustar = s.new_velocity()
    ustar.array[:] = 1e-3 * rng.standard_normal(ustar.getLocalSize())
    out = {}
    for route in ("schur", "uzawa"):
        pr = ProjectionStep(s, 1e-7, route=route, eps=1e-26)
        u = ustar.copy()
        pr(u, 0.0)
        assert s.divergence_norm(u) < 1e-12, route
        out[route] = (u.getArray().copy(), pr.p.getArray().copy(), pr.iterations)
    du = np.abs(out["schur"][0] - out["uzawa"][0]).max() / np.abs(out["schur"][0]).max()
    dp = np.abs(out["schur"][1] - out["uzawa"][1]).max() / np.abs(out["schur"][1]).max()
    print("uzawa iterations", out["uzawa"][2], "differences u, p", du, dp)
    assert du < 1e-9 and dp < 1e-9


def test_inflow_outflow_channel_reaches_poiseuille():
    """Parabolic inflow, traction-free outflow: the steady Stokes solution is that parabola everywhere.

    The monolithic solve reproduces it; the Lie scheme's steady state differs from it by a splitting
    error O(Δt G/ρ) (the pressure gradient lives only in the projection step), which falls at first
    order in Δt. Body-force-driven periodic flow, as in the dissertation, has no such error.
    """
    from rbc_fem.fluid.stokes import StokesSolver

    s, prof = _channel_with_outflow()
    exact = s.from_callable(prof).getArray()
    u, _ = StokesSolver(s).solve(None)
    assert np.abs(u.getArray() - exact).max() / 1e-3 < 1e-8
    dts, errs = [2e-7, 1e-7, 5e-8], []
    for dt in dts:
        ls = LieSplitting(s, dt)
        for _ in range(int(round(8e-5 / dt))):
            ls.step()
        errs.append(np.abs(ls.u.getArray() - exact).max() / 1e-3)
    print("inflow/outflow steady splitting errors", errs, "rates", rates(dts, errs))
    assert rates(dts, errs)[-1] >= 0.9 and errs[-1] < 0.05


@pytest.mark.parametrize("route", ["schur", "uzawa"])
def test_force_response_is_the_step_applied_to_a_force(route):
    """force_response(F) is linear in F and equals a real step from rest (no-slip, no data) with
    the load F, followed by the next step's projection; the factorisations are reused."""
    s = FluidSystem(rectangle(8, 4, 0.25), FLUID, FlowConditions(periodic=(0,), walls=[Wall(("ymin", "ymax"))]))
    ls = LieSplitting(s, 1e-8, projection=route, uzawa_eps=1e-28)
    rng = np.random.default_rng(5)
    F1, F2 = s.new_velocity(), s.new_velocity()
    F1.array[:] = rng.standard_normal(F1.getLocalSize()) * 1e-12
    F2.array[:] = rng.standard_normal(F2.getLocalSize()) * 1e-12
    r1, r2, r12 = s.new_velocity(), s.new_velocity(), s.new_velocity()
    ksp_before = ls.diffusion.ksp
    ls.force_response(F1, r1)
    ls.force_response(F2, r2)
    F12 = F1.copy()
    F12.scale(2.0)
    F12.axpy(-3.0, F2)
    ls.force_response(F12, r12)
    comb = r1.copy()
    comb.scale(2.0)
    comb.axpy(-3.0, r2)
    scale = np.abs(r12.getArray()).max()
    assert np.abs(r12.getArray() - comb.getArray()).max() < 1e-9 * scale
    assert s.divergence_norm(r1) < 1e-12
    assert ls.diffusion.ksp is ksp_before
    # the same through the time stepper
    ls.u.zeroEntries()
    ls.step(extra_rhs=F1)
    ls.projection(ls.u, ls.t + ls.dt)
    assert np.abs(ls.u.getArray() - r1.getArray()).max() < 1e-9 * np.abs(r1.getArray()).max()


@pytest.mark.parametrize("case", ["2d-walls", "2d-periodic", "3d-walls", "3d-periodic"])
def test_lattice_schur_equals_the_factored_pressure_solve(case):
    """The Fourier solver of the projection's pressure equation (fastsolve.LatticeSchur) gives MUMPS's
    (u, p) to round-off, on lattices periodic along one or all axes, 2D and 3D; the shift
    invariance it rests on is checked in its set-up, so a wrong stencil would return None here."""
    walls = [Wall(("ymin",), (-1e-3, 0) + (0,) * (case[0] == "3")), Wall(("ymax",), (1e-3, 0) + (0,) * (case[0] == "3"))]
    if case == "2d-walls":
        s = FluidSystem(rectangle(8, 4, 0.25), FLUID, FlowConditions(periodic=(0,), walls=walls))
    elif case == "2d-periodic":
        s = FluidSystem(rectangle(6, 4, 0.25), FLUID, FlowConditions(periodic=(0, 1)))
    elif case == "3d-walls":
        s = FluidSystem(box((4, 2, 3), 0.5), FLUID, FlowConditions(periodic=(0, 2), walls=walls))
    else:
        s = FluidSystem(box((4, 2, 3), 0.5), FLUID, FlowConditions(periodic=(0, 1, 2)))
    rng = np.random.default_rng(5)
    ustar = s.new_velocity()
    ustar.array[:] = 1e-3 * rng.standard_normal(ustar.getLocalSize())
    out = {}
    for fast in (True, False):
        pr = ProjectionStep(s, 1e-7, fast=fast)
        assert (pr.fast is not None) == fast
        u = ustar.copy()
        pr(u, 0.0)
        assert s.divergence_norm(u) < 1e-12
        out[fast] = (u.getArray().copy(), pr.p.getArray().copy())
    du = np.abs(out[True][0] - out[False][0]).max() / np.abs(out[False][0]).max()
    dp = np.abs(out[True][1] - out[False][1]).max() / np.abs(out[False][1]).max()
    print(case, "fast vs MUMPS: u", du, "p", dp)
    assert du < 1e-11 and dp < 1e-10


def test_lattice_schur_declines_what_it_cannot_solve():
    """No periodic axis, or an outflow (no constant null space; here on a channel periodic along x,
    so that nothing else stands in the way): the projection keeps MUMPS."""
    walls = FlowConditions(walls=[Wall(("xmin", "xmax", "ymin", "ymax"))])
    assert ProjectionStep(FluidSystem(rectangle(4, 4, 0.25), FLUID, walls), 1e-7).fast is None
    s = FluidSystem(rectangle(8, 4, 0.5), FLUID, FlowConditions(periodic=(0,), walls=[Wall(("ymin",))],
                                                                outflows=[Outflow(("ymax",))]))
    assert not s.pressure_has_nullspace and ProjectionStep(s, 1e-7).fast is None


@pytest.mark.parametrize("case", ["2d-walls", "2d-periodic", "3d-walls"])
def test_lattice_diffusion_solves_every_component_at_once(case):
    """The transform solver of the diffusion step (fastsolve.LatticeHelmholtz) on several columns at
    once: each column solves the assembled scalar matrix to round-off and equals its one-column solve;
    the diffusion step, which hands it all d components in one call, equals the step through its
    PETSc KSP (2D: the factored fallback of fast=False)."""
    d = 3 if case[0] == "3" else 2
    walls = [Wall(("ymin",), (-1e-3,) + (0,) * (d - 1)), Wall(("ymax",), (1e-3,) + (0,) * (d - 1))]
    if case == "2d-walls":
        s = FluidSystem(rectangle(8, 4, 0.25), FLUID, FlowConditions(periodic=(0,), walls=walls))
    elif case == "2d-periodic":
        s = FluidSystem(rectangle(6, 4, 0.25), FLUID, FlowConditions(periodic=(0, 1)))
    else:
        s = FluidSystem(box((4, 2, 3), 0.5), FLUID, FlowConditions(periodic=(0, 2), walls=walls))
    dt = 1e-7
    step = DiffusionStep(s, dt)
    H = step.fast
    assert H is not None
    rng = np.random.default_rng(11)
    n = step.As.getSize()[0]
    B = rng.standard_normal((n, d))
    X = H.solve_array(B)
    x, b = step.As.createVecRight(), step.As.createVecLeft()
    for c in range(d):
        assert np.array_equal(X[:, c], H.solve_array(B[:, c]))
        x.array[:] = X[:, c]
        step.As.mult(x, b)
        assert np.abs(b.getArray() - B[:, c]).max() < 1e-12 * np.abs(B[:, c]).max()
    if d == 2:
        slow = DiffusionStep(s, dt, fast=False)
        assert slow.fast is None and slow.direct
        u0, load = s.new_velocity(), s.new_velocity()
        u0.array[:] = 1e-3 * rng.standard_normal(u0.getLocalSize())
        load.array[:] = 1e-9 * rng.standard_normal(load.getLocalSize())
        ua, ub = u0.copy(), u0.copy()
        step(ua, dt, load)
        slow(ub, dt, load)
        assert np.abs(ua.getArray() - ub.getArray()).max() < 1e-12 * np.abs(ub.getArray()).max()


def test_fluid_steps_declare_their_capabilities():
    """Both fluid steps are FluidSteps; only the monolithic one offers blocks of its homogeneous map
    (the semi-implicit direct solve) and a final response that is the mobility's; a coupling
    refuses what is not a fluid step, naming it."""
    from rbc_fem.fluid.base import FluidStep, HasBatchedResponses, HasHomogeneousBlock
    from rbc_fem.fluid.monolithic import MonolithicStokes
    from rbc_fem.ib.explicit import ExplicitIB
    from rbc_fem.ib.implicit import SemiImplicitIB

    s = FluidSystem(rectangle(4, 4, 0.5), FLUID, FlowConditions(periodic=(0,), walls=[Wall(("ymin", "ymax"))]))
    lie, mono = LieSplitting(s, 1e-6), MonolithicStokes(s, 1e-6)
    assert all(isinstance(f, (FluidStep, HasBatchedResponses)) for f in (lie, mono))
    assert isinstance(mono, HasHomogeneousBlock) and not isinstance(lie, HasHomogeneousBlock)
    assert mono.final_response_is_homogeneous and not lie.final_response_is_homogeneous
    X = np.zeros((8, 2))
    for cls in (ExplicitIB, SemiImplicitIB):
        with pytest.raises(TypeError, match="fluid = 'lie': expected a fluid step"):
            cls("lie", None, X)
