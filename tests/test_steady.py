"""The steady Navier–Stokes solve (:mod:`rbc_fem.fluid.steady`): manufactured solution rates, Kovasznay
flow at Re = 40 with inflow and a traction outflow, Newton against Picard, serial ≡ 2 ranks."""

import numpy as np
import pytest
import ufl

from rbc_fem._dolfinx import PETSc, dolfinx
from rbc_fem.domain import rectangle
from rbc_fem.fluid import BodyForce, FlowConditions, FluidSystem, Inflow, Outflow, Wall
from rbc_fem.fluid.norms import errornorm
from rbc_fem.fluid.steady import SteadyNavierStokes
from rbc_fem.params import FluidParameters

from conftest import rates, serial_and_two_ranks

UM = 1e-6


# ------------------------------------------------------------------------------------------------
# A manufactured solution, periodic in x with wall data (as tests/test_stokes_mms.py, plus ρ(u·∇)u)
# ------------------------------------------------------------------------------------------------

MMS_FLUID = FluidParameters()  # ρ = 1000 kg/m³, μ = 1.2e-3 Pa·s
L, W, U0 = 2e-6, 1e-6, 10.0  # Re = ρ U0 W / μ ≈ 8
K_X = 2 * np.pi / L


def mms_u(x, m):
    """Divergence free, periodic in x, u ≠ 0 and ∂u/∂x ≠ 0 on the seam; the shear part U0 (y/W)²
    makes ρ(u·∇)u more than a gradient (without it the flow solves Euler's equations: the
    convective term would go into the pressure and leave the velocity as Stokes's)."""
    e = m.exp(x[1] / W)
    return [U0 * m.sin(K_X * x[0] + 0.3) * e + U0 * (x[1] / W) ** 2, -U0 * W * K_X * m.cos(K_X * x[0] + 0.3) * e]


def mms_p(x, m):
    return MMS_FLUID.rho * U0**2 * m.cos(K_X * x[0] + 0.5) * m.sin(np.pi * x[1] / W)


def _mms_force(convection: bool):
    def f(x):
        u = ufl.as_vector(mms_u(x, ufl))
        out = -MMS_FLUID.mu * ufl.div(ufl.grad(u)) + ufl.grad(mms_p(x, ufl))
        return out + MMS_FLUID.rho * ufl.grad(u) * u if convection else out
    return f


def _mms_errors(h, method="newton", **options):
    flow = FlowConditions(periodic=(0,), walls=[Wall(("ymin", "ymax"), lambda x: np.array(mms_u(x, np)))],
                          body_forces=[BodyForce(expression=_mms_force(True))])
    s = FluidSystem(rectangle(2, 1, h), MMS_FLUID, flow)
    u, p, info = SteadyNavierStokes(s, method=method, **options).solve()
    uf, pf = s.to_function(u), s.pressure_function(p)
    eu = errornorm(uf, lambda x: ufl.as_vector(mms_u(x, ufl)))
    ep = errornorm(pf, lambda x: mms_p(x, ufl), subtract_mean=True)
    return eu, ep, info


def test_manufactured_navier_stokes_rates_and_newton_convergence():
    """Velocity L² rate 2 and pressure rate ≥ 1.4 (the Stokes MMS shows ~1.55), divergence at
    round-off, Newton converging quadratically; the convective term matters (a Stokes solve of the
    same data is 100× further off)."""
    hs = [1 / 8, 1 / 16, 1 / 32, 1 / 64]
    out = [_mms_errors(h) for h in hs]
    eu, ep = np.array([o[0] for o in out]), np.array([o[1] for o in out])
    ru, rp = rates(hs, eu), rates(hs, ep)
    print("NS MMS: e_u", eu, "rates", ru, "e_p", ep, "rates", rp)
    assert ru.min() >= 1.9 and rp[-1] >= 1.4
    for *_, info in out:
        assert info.converged and info.divergence < 1e-12 and info.iterations <= 6
        e = np.array(info.residuals) / info.residuals[0]
        assert e[-1] < 1e-10 and e[-1] <= max(10 * e[-2] ** 2, 1e-13)  # quadratic at the end
    # without the convective term (same data): the error is the neglected ρ(u·∇)u, not the mesh's
    flow = FlowConditions(periodic=(0,), walls=[Wall(("ymin", "ymax"), lambda x: np.array(mms_u(x, np)))],
                          body_forces=[BodyForce(expression=_mms_force(True))])
    s = FluidSystem(rectangle(2, 1, hs[-1]), MMS_FLUID, flow)
    u, _, _ = SteadyNavierStokes(s, method="stokes").solve()
    assert errornorm(s.to_function(u), lambda x: ufl.as_vector(mms_u(x, ufl))) > 100 * eu[-1]


def test_picard_converges_to_the_newton_solution_linearly():
    """Picard (the Oseen linearisation) reaches the Newton solution, linearly (residual ratio
    roughly constant, ~0.7 here at Re ≈ 8), Newton in a handful of steps."""
    eu_n, ep_n, newton = _mms_errors(1 / 8, "newton")
    eu_p, ep_p, picard = _mms_errors(1 / 8, "picard", rtol=1e-9, max_it=150)
    assert picard.converged and picard.iterations > 3 * newton.iterations
    ratios = np.array(picard.residuals[1:]) / np.array(picard.residuals[:-1])
    assert 0.3 < np.median(ratios) < 0.95
    assert abs(eu_p - eu_n) < 1e-5 * eu_n and abs(ep_p - ep_n) < 1e-5 * ep_n


def test_manufactured_navier_stokes_3d_periodic_x_z():
    """3D, periodic in x and z, walls with data (Re = ρ U0 L / μ = 2.5): velocity L² rate ≥ 1.8
    (measured 1.91, 1.99 over h = 1/4, 1/8, 1/16; 1/12 here for time)."""
    from rbc_fem.domain import box

    u0 = 3.0
    k = 2 * np.pi / 1e-6

    def u_ex(x, m):
        e = m.exp(x[1] / 1e-6)
        return [u0 * m.sin(k * x[0] + 0.3) * e + u0 * m.sin(k * x[2] + 0.2) * m.sin(np.pi * x[1] / 1e-6),
                -u0 * k * 1e-6 * m.cos(k * x[0] + 0.3) * e, u0 * m.cos(k * x[0] + 0.4) * (x[1] / 1e-6) ** 2]

    def p_ex(x, m):
        return MMS_FLUID.rho * u0**2 * m.cos(k * x[0]) * m.sin(k * x[2] + 0.1) * x[1] / 1e-6

    def force(x):
        u = ufl.as_vector(u_ex(x, ufl))
        return -MMS_FLUID.mu * ufl.div(ufl.grad(u)) + MMS_FLUID.rho * ufl.grad(u) * u + ufl.grad(p_ex(x, ufl))

    hs, errs = [1 / 4, 1 / 8, 1 / 12], []
    for h in hs:
        flow = FlowConditions(periodic=(0, 2), walls=[Wall(("ymin", "ymax"), lambda x: np.array(u_ex(x, np)))],
                              body_forces=[BodyForce(expression=force)])
        s = FluidSystem(box((1, 1, 1), h), MMS_FLUID, flow)
        u, p, info = SteadyNavierStokes(s).solve()
        assert info.converged and info.iterations <= 6 and info.divergence < 1e-12
        errs.append(errornorm(s.to_function(u), lambda x: ufl.as_vector(u_ex(x, ufl))))
    r = rates(hs, errs)
    print("3D NS MMS rates", r)
    assert r[-1] >= 1.8


# ------------------------------------------------------------------------------------------------
# Kovasznay flow at Re = 40: inflow (exact data) at x = -0.5, walls with exact data at y = -0.5, 1.5,
# the outflow x = 1 with the exact solution's traction μ ∂u/∂n - p n as a load
# ------------------------------------------------------------------------------------------------

KOV_RE, KOV_L, KOV_U = 40.0, 1e-6, 1.0
KOV_LAMBDA = KOV_RE / 2 - np.sqrt(KOV_RE**2 / 4 + 4 * np.pi**2)
KOV_FLUID = FluidParameters(rho=1.0, mu=KOV_U * KOV_L / KOV_RE)


def kov_u(x, m):
    e = m.exp(KOV_LAMBDA * x[0] / KOV_L)
    return [KOV_U * (1 - e * m.cos(2 * np.pi * x[1] / KOV_L)),
            KOV_U * KOV_LAMBDA / (2 * np.pi) * e * m.sin(2 * np.pi * x[1] / KOV_L)]


def kov_p(x, m):
    return 0.5 * KOV_FLUID.rho * KOV_U**2 * (1 - m.exp(2 * KOV_LAMBDA * x[0] / KOV_L))


def kovasznay_system(h, comm=None):
    """The Kovasznay problem on [-0.5, 1] × [-0.5, 1.5] (×1 µm): the system and its outflow load."""
    kw = {} if comm is None else {"comm": comm}
    dom = rectangle(1.5, 2.0, h, origin_um=(-0.5, -0.5), **kw)
    data = lambda x: np.array(kov_u(x, np))  # noqa: E731
    flow = FlowConditions(walls=[Wall(("ymin", "ymax"), data)], inflows=[Inflow(("xmin",), data)],
                          outflows=[Outflow(("xmax",))])
    s = FluidSystem(dom, KOV_FLUID, flow)
    fem = dolfinx.fem
    v = ufl.TestFunction(s.V)
    x, n = ufl.SpatialCoordinate(dom.fine), ufl.FacetNormal(dom.fine)
    ds = ufl.Measure("ds", domain=dom.fine, subdomain_data=dom.facet_tags)
    traction = KOV_FLUID.mu * ufl.grad(ufl.as_vector(kov_u(x, ufl))) * n - kov_p(x, ufl) * n
    b = fem.petsc.assemble_vector(fem.form(ufl.inner(traction, v) * ds(dom.boundary_ids["xmax"])))
    b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
    return s, s.reduce(b)


def test_kovasznay_re40_rates():
    """Newton from rest (u = 0 inside) in ≤ 7 iterations; velocity L² rate ≥ 1.9, pressure ≥ 1.4
    (measured 1.99 / 1.98 at h = 1/32 -> 1/64)."""
    hs = [1 / 8, 1 / 16, 1 / 32]
    errs = []
    for h in hs:
        s, load = kovasznay_system(h)
        u, p, info = SteadyNavierStokes(s).solve(load=load)
        assert info.converged and info.iterations <= 7 and info.divergence < 1e-12
        errs.append((errornorm(s.to_function(u), lambda x: ufl.as_vector(kov_u(x, ufl))),
                     errornorm(s.pressure_function(p), lambda x: kov_p(x, ufl))))
    errs = np.array(errs)
    ru, rp = rates(hs, errs[:, 0]), rates(hs, errs[:, 1])
    print("Kovasznay Re = 40: errors", errs, "rates u", ru, "p", rp)
    assert ru[-1] >= 1.9 and rp[-1] >= 1.4
    # the error relative to the solution's size: small and shrinking
    assert errs[-1, 0] / (KOV_U * np.sqrt(3.0) * KOV_L) < 5e-3


def test_bad_method_is_refused_with_the_accepted_values():
    s, _ = kovasznay_system(1 / 4)
    with pytest.raises(ValueError, match="method = 'newtonn'.*accepted"):
        SteadyNavierStokes(s, method="newtonn")


SERIAL_VS_MPI = r"""
import json, sys
import numpy as np
sys.path.insert(0, {tests!r})
from mpi4py import MPI
from test_steady import KOV_FLUID, kovasznay_system
from rbc_fem.fluid.steady import SteadyNavierStokes
from rbc_fem.fluid.forces import BoundaryForce, PointValues
s, load = kovasznay_system(1 / 16)
u, p, info = SteadyNavierStokes(s).solve(load=load)
X = np.random.default_rng(1).uniform([-0.5e-6, -0.5e-6], [1e-6, 1.5e-6], (40, 2))
uv, pv = PointValues(s, X)(u, p)
F = [BoundaryForce(s, b).residual(u, p, load=load).force.tolist() for b in ("ymin", "ymax")]
out = [info.iterations, *uv.ravel().tolist(), *pv.tolist(), *(np.ravel(F) / KOV_FLUID.mu).tolist()]  # (F/μ ~ 1)
if MPI.COMM_WORLD.rank == 0:
    json.dump(out, open(f"X_{{MPI.COMM_WORLD.size}}.json", "w"))
"""


def test_serial_equals_two_ranks(tmp_path):
    """The Kovasznay solve: Newton iterations, u and p at 40 points and the wall forces, serial ≡ 2 ranks."""
    from pathlib import Path

    one, two = serial_and_two_ranks(SERIAL_VS_MPI.format(tests=str(Path(__file__).parent)), tmp_path)
    assert one[0] == two[0]
    scale = np.abs(one[1:]).max()
    assert np.abs(one - two).max() < 1e-9 * scale


def test_obstacle_multipliers_hold_the_disc_and_match_the_stokes_solver():
    """A DLM disc (:class:`PointConstraints`) in a periodic channel: the Stokes route equals
    :class:`StokesSolver` with the same constraints; at Re ≈ 20 Newton converges and the fluid is
    held at the constraint points to round-off (the multipliers are a third block of the Jacobian)."""
    from rbc_fem.fluid.dlm import PointConstraints
    from rbc_fem.fluid.obstacles import Disc
    from rbc_fem.fluid.stokes import StokesSolver

    fl = FluidParameters(rho=1000.0, mu=1e-5)

    def build(G):
        s = FluidSystem(rectangle(8, 4, 0.25), fl, FlowConditions(periodic=(0,), walls=[Wall(("ymin", "ymax"))],
                                                                 body_forces=[BodyForce((G, 0.0))]))
        return s, PointConstraints(s, Disc((3.0, 2.2), 0.8))
    s, pc = build(1e6)
    u, p, info = SteadyNavierStokes(s, method="stokes", constraints=pc).solve()
    lam = pc.force_on_fluid().copy()
    u2, _ = StokesSolver(s, constraints=pc).solve(None)
    assert np.abs(u.array - u2.array).max() < 1e-10 * s.max_speed(u2)
    assert np.allclose(lam, pc.force_on_fluid(), rtol=1e-9, atol=0)
    s, pc = build(1e6)
    u, p, info = SteadyNavierStokes(s, constraints=pc).solve()
    re = fl.rho * s.max_speed(u) * 1.6e-6 / fl.mu  # the disc's diameter, the fastest speed
    assert info.converged and 5 < re < 40
    assert pc.max_violation(u) < 1e-12 * s.max_speed(u)
    # inertia: the drag differs from the Stokes flow's at the same body force
    assert abs(pc.force_on_fluid()[0, 0] - lam[0, 0]) > 1e-3 * abs(lam[0, 0])


def test_fieldsplit_schur_through_the_options_prefix_gives_the_mumps_solution():
    """``-rbc_steady_pc_type fieldsplit`` (Schur, full factorisation, selfp) with the fields u and p set
    by the solver: the same Kovasznay solution as the default MUMPS route, a few FGMRES iterations per
    Newton step."""
    fieldsplit = {"ksp_type": "fgmres", "ksp_rtol": 1e-11, "pc_type": "fieldsplit", "pc_fieldsplit_type": "schur",
                  "pc_fieldsplit_schur_fact_type": "full", "pc_fieldsplit_schur_precondition": "selfp",
                  "fieldsplit_u_ksp_type": "preonly", "fieldsplit_u_pc_type": "lu",
                  "fieldsplit_p_ksp_type": "gmres", "fieldsplit_p_ksp_rtol": 1e-11, "fieldsplit_p_pc_type": "jacobi"}
    s, load = kovasznay_system(1 / 8)
    u0, p0, _ = SteadyNavierStokes(s).solve(load=load)
    opts = PETSc.Options()
    for k, v in fieldsplit.items():
        opts[f"rbc_steady_{k}"] = v
    try:
        st = SteadyNavierStokes(s)
    finally:
        for k in fieldsplit:
            opts.delValue(f"rbc_steady_{k}")
    assert st.snes.getKSP().getPC().getType() == "fieldsplit"
    u, p, info = st.solve(load=load)
    assert info.converged and 0 < max(info.linear_iterations) <= 10
    assert np.abs(u.array - u0.array).max() < 1e-9 * KOV_U and np.abs(p.array - p0.array).max() < 1e-9
