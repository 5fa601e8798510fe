"""The monolithic unsteady-Stokes step: exact flows, first order in Δt at any νΔt/h², the
symmetric mobility, and the semi-implicit coupling that converges in Δt on top of it (serial ≡ 2
ranks: ``tests/test_ib_implicit.py``)."""

import numpy as np
import pytest

from rbc_fem.domain import rectangle
from rbc_fem.fluid import BodyForce, FlowConditions, FluidSystem, LieSplitting, Wall
from rbc_fem.fluid.exact import poiseuille_startup
from rbc_fem.fluid.monolithic import MonolithicStokes
from rbc_fem.ib.coupling import LatticeCoupling
from rbc_fem.ib.implicit import SemiImplicitIB
from rbc_fem.membrane import Ring2DParameters, get_rest_shape
from rbc_fem.params import FluidParameters

from conftest import rates, run_script

FLUID = FluidParameters()
R0 = 2.8e-6
G = 2e4  # Pa/m


def _channel(h=0.25, W=4.0):
    return FluidSystem(rectangle(4, W, h), FLUID,
                       FlowConditions(periodic=(0,), walls=[Wall(("ymin", "ymax"))], body_forces=[BodyForce((G, 0.0))]))


def _ux_at_nodes(s, u):
    y = s.from_callable(lambda x: np.vstack([x[1], x[1]])).getArray(readonly=True)[0::2]
    return y, u.getArray(readonly=True)[0::2]


def test_steady_poiseuille_is_reproduced_at_the_nodes():
    """Backward Euler at Δt = 1 s (νΔt/h² ≈ 2e7) reaches the steady state in one step; the
    P1 nodal values of a profile that depends on y only are exact (1D nodal superconvergence)."""
    s = _channel()
    st = MonolithicStokes(s, 1.0)
    for _ in range(2):
        st.step()
    y, ux = _ux_at_nodes(s, st.u)
    exact = G * y * (4e-6 - y) / (2 * FLUID.mu)
    err = np.abs(ux - exact).max() / exact.max()
    print("steady Poiseuille, max nodal error / u_max", err)
    assert err < 1e-9
    assert np.abs(st.u.getArray()[1::2]).max() < 1e-9 * exact.max()


def test_moving_walls_follow_their_schedule():
    """Walls on a go-and-stop schedule: at Δt = 1 s (the steady state in one step) the flow is the
    exact Couette profile while they move, and nearly at rest one step after they stop (the
    lifting of the wall data, kept while the data are unchanged, is rebuilt when they change)."""
    from rbc_fem.fluid import GoAndStop

    U, stop = 5e-3, GoAndStop(2.5)
    s = FluidSystem(rectangle(4, 4, 0.25), FLUID,
                    FlowConditions(periodic=(0,), walls=[Wall(("ymin",), (-U, 0.0), stop), Wall(("ymax",), (U, 0.0), stop)]))
    st = MonolithicStokes(s, 1.0)
    for _ in range(2):
        st.step()
    y, ux = _ux_at_nodes(s, st.u)
    assert np.abs(ux - (-U + 2 * U * y / 4e-6)).max() < 1e-9 * U  # Couette, t = 2 s
    st.step()  # t = 3 s: the walls have stopped; one step keeps 1/(1 + νΔtπ²/W²) ≈ 1.4e-6 of the flow
    assert np.abs(st.u.getArray()).max() < 1e-5 * U  # (with the walls' old lifting: O(U))


def test_start_up_flow_first_order_in_time_at_large_nu_dt_over_h2():
    """The start-up of Poiseuille flow at t = W²/(20ν) with Δt from T/4 to T/32 (νΔt/h² from 20
    to 2.5, where the Lie splitting's error is of order one): first order against a Δt = T/512
    run on the same mesh (the time error alone), and that run within 1 % of the series solution."""
    W = 4e-6
    s = _channel()
    T = W**2 / (20 * FLUID.nu)

    def run(n):
        st = MonolithicStokes(s, T / n)
        for _ in range(n):
            st.step()
        return _ux_at_nodes(s, st.u)

    y, ref = run(512)
    exact = poiseuille_startup(y, T, 0.0, W, G, FLUID.mu, FLUID.rho)
    assert np.abs(ref - exact).max() < 0.01 * np.abs(exact).max()
    ns = [4, 8, 16, 32]
    errs = [np.abs(run(n)[1] - ref).max() / np.abs(ref).max() for n in ns]
    r = rates(1 / np.array(ns) - 1 / 512, errs)
    print("start-up errors", errs, "rates", r, "vs series", np.abs(ref - exact).max() / np.abs(exact).max())
    assert min(r) > 0.9 and errs[-1] < 0.02


def _shear_cell(h=0.25, gamma=500.0):
    dom = rectangle(24, 10, h, origin_um=(-12, -5))
    uw = gamma * 5e-6
    s = FluidSystem(dom, FLUID, FlowConditions(periodic=(0,), walls=[Wall(("ymax",), (uw, 0)), Wall(("ymin",), (-uw, 0))]))
    rest = get_rest_shape(Ring2DParameters(alpha=1.0), 0.481)
    c, sn = np.cos(np.pi / 4), np.sin(np.pi / 4)
    return s, rest.model(), rest.X @ np.array([[c, sn], [-sn, c]])


@pytest.mark.parametrize("route", ["schur", "slab"])
@pytest.mark.parametrize("case", ["2d", "3d", "duct"])
def test_lattice_saddle_solver_equals_the_factored_solve(case, route, monkeypatch):
    """The Fourier solvers of the monolithic step — fastsolve.LatticeStokesSchur (the pressure
    Schur complement B A⁻¹ Bᵀ by one dense block per wavenumber, A⁻¹ by FFT/DST; the default) and
    fastsolve.LatticeSaddle (one sparse system per wavenumber; where the Schur route declines) —
    give MUMPS's (u, p) and homogeneous responses to round-off, with moving walls, a body force and
    an old velocity; their set-up check would return None for a wrong shift structure, failing the
    first assertion."""
    from rbc_fem.domain import box
    from rbc_fem.fluid import fastsolve
    from rbc_fem.fluid.stokes import StokesSolver

    if route == "slab":
        monkeypatch.setattr(fastsolve, "lattice_stokes_schur", lambda stokes: None)
    expected = {"schur": fastsolve.LatticeStokesSchur, "slab": fastsolve.LatticeSaddle}[route]

    if case == "2d":
        s = FluidSystem(rectangle(12, 6, 0.25), FLUID, FlowConditions(
            periodic=(0,), walls=[Wall(("ymin",), (-1e-3, 0)), Wall(("ymax",), (1e-3, 0))],
            body_forces=[BodyForce((1e4, 0))]))
        u_old = lambda x: np.vstack([1e-3 * np.sin(2 * np.pi * x[0] / 12e-6), 0 * x[0]])
    elif case == "3d":
        s = FluidSystem(box((4, 2, 3), 0.5), FLUID, FlowConditions(
            periodic=(0, 2), walls=[Wall(("ymin",), (-1e-3, 0, 0)), Wall(("ymax",), (1e-3, 0, 0))],
            body_forces=[BodyForce((0, 0, 1e4))]))
        u_old = lambda x: np.vstack([0 * x[0], 1e-3 * np.sin(2 * np.pi * x[0] / 4e-6), 0 * x[0]])
    else:  # the duct of §4.4: one periodic axis, every other face a wall (S's blocks span the cross-section)
        s = FluidSystem(box((2, 3, 4), 0.5), FLUID, FlowConditions(
            periodic=(2,), walls=[Wall(("xmin", "xmax", "ymin", "ymax"))], body_forces=[BodyForce((0, 0, 1e4))]))
        u_old = lambda x: np.vstack([0 * x[0], 1e-3 * np.sin(2 * np.pi * x[2] / 4e-6), 0 * x[0]])
    F = s.new_velocity()
    F.array[:] = 1e-12 * np.random.default_rng(2).standard_normal(F.getLocalSize())
    uo = s.from_callable(u_old)
    out = {}
    for fast in (True, False):
        st = StokesSolver(s, 4e-5, fast=fast)
        assert isinstance(st.fast, expected) if fast else st.fast is None
        u, p = st.solve(F, 1e-4, u_old=uo)
        hu = s.new_velocity()
        st.homogeneous(F, hu)
        out[fast] = [u.array.copy(), p.array.copy(), hu.array.copy()]
    rel = [np.abs(a - b).max() / np.abs(b).max() for a, b in zip(out[True], out[False])]
    print(case, route, "fast vs MUMPS: u, p, homogeneous u", rel)
    assert rel[0] < 1e-11 and rel[1] < 1e-9 and rel[2] < 1e-11


@pytest.mark.parametrize("stencil", [True, False])
def test_saddle_solves_go_on_where_mumps_cannot_factor(stencil, monkeypatch):
    """With the lattice solver MUMPS factors only on first need; where it cannot (here: its working
    memory capped at 1 MB, ICNTL(23); in 3D, no memory for 830 k unknowns, INFOG(1) = -13) the
    selected-inverse block is None with the reason in ``factor_note``, and the many-right-hand-side
    solves go through the lattice solver — column by column in B's stencil layout, or, without the
    stencil, in chunks (11 columns: a full chunk of 8 and a partial one) — equal to MUMPS's to
    round-off."""
    from rbc_fem._dolfinx import PETSc
    from rbc_fem.fluid import lattice_divergence
    from rbc_fem.fluid.stokes import StokesSolver

    def no_kernel():
        raise RuntimeError("the stencil switched off")

    if not stencil:
        monkeypatch.setattr(lattice_divergence, "kernel_module", no_kernel)

    s = FluidSystem(rectangle(8, 4, 0.25), FLUID, FlowConditions(periodic=(0,), walls=[Wall(("ymin", "ymax"))]))
    loads = 1e-12 * np.random.default_rng(4).standard_normal((s.new_velocity().getLocalSize(), 11))
    reference = StokesSolver(s, 4e-5, fast=False).homogeneous_many(loads)
    opts = PETSc.Options()
    opts["rbc_stokes_mat_mumps_icntl_23"] = 1
    try:
        st = StokesSolver(s, 4e-5)
        assert st.fast is not None and (st.fast.stencil is not None) == stencil and not st._factored()
        assert "INFOG(1) = -19" in st.factor_note, st.factor_note  # -19: ICNTL(23) too small
        assert st.homogeneous_block(np.arange(10)) is None
        out = st.homogeneous_many(loads)
    finally:
        opts.delValue("rbc_stokes_mat_mumps_icntl_23")
    assert np.abs(out - reference).max() < 1e-11 * np.abs(reference).max()
    assert StokesSolver(s, 4e-5)._factored()  # the option gone: it factors


def test_3d_many_right_hand_sides_go_through_the_lattice_solver_without_factoring():
    """In 3D the Schur-route lattice solver does the many-right-hand-side solves (cheaper than
    MUMPS's there, and no factorisation): equal to MUMPS's to round-off, MUMPS never factored."""
    from rbc_fem.domain import box
    from rbc_fem.fluid.fastsolve import LatticeStokesSchur
    from rbc_fem.fluid.stokes import StokesSolver

    s = FluidSystem(box((4, 2, 3), 0.5), FLUID, FlowConditions(
        periodic=(0, 2), walls=[Wall(("ymin",), (-1e-3, 0, 0)), Wall(("ymax",), (1e-3, 0, 0))]))
    loads = 1e-12 * np.random.default_rng(5).standard_normal((s.new_velocity().getLocalSize(), 11))
    reference = StokesSolver(s, 4e-5, fast=False).homogeneous_many(loads)
    st = StokesSolver(s, 4e-5)
    assert isinstance(st.fast, LatticeStokesSchur) and st.lattice_columns_preferred
    out = st.homogeneous_many(loads)
    assert st._factor_ok is None  # MUMPS was not asked to factor
    assert np.abs(out - reference).max() < 1e-11 * np.abs(reference).max()


def test_saddle_solves_with_a_solver_chosen_by_options():
    """A user's Krylov solver for the monolithic step (``-rbc_stokes_ksp_type gmres`` on SuperLU_dist) replaces
    both MUMPS and the lattice solver: no selected inverse (the reason says which solver), the
    many-right-hand-side solves column by column through that KSP, equal to MUMPS's to its
    tolerance."""
    from rbc_fem._dolfinx import PETSc
    from rbc_fem.fluid.stokes import StokesSolver

    s = FluidSystem(rectangle(4, 2, 0.25), FLUID, FlowConditions(periodic=(0,), walls=[Wall(("ymin", "ymax"))]))
    loads = 1e-12 * np.random.default_rng(4).standard_normal((s.new_velocity().getLocalSize(), 2))
    reference = StokesSolver(s, 4e-5, fast=False).homogeneous_many(loads)
    opts = PETSc.Options()
    chosen = {"rbc_stokes_ksp_type": "gmres", "rbc_stokes_pc_type": "lu", "rbc_stokes_pc_factor_mat_solver_type": "superlu_dist",
              "rbc_stokes_ksp_rtol": 1e-12, "rbc_stokes_ksp_atol": 1e-300}
    for k, v in chosen.items():
        opts[k] = v
    try:
        st = StokesSolver(s, 4e-5)
        assert st.fast is None and not st._factored()
        assert "gmres/lu" in st.factor_note, st.factor_note
        assert st.homogeneous_block(np.arange(10)) is None
        out = st.homogeneous_many(loads)
    finally:
        for k in chosen:
            opts.delValue(k)
    assert np.abs(out - reference).max() < 1e-8 * np.abs(reference).max()


def test_lattice_saddle_solver_declines_what_it_cannot_solve():
    """Closed channels, an outflow (no constant pressure to pin), an unstructured gmsh mesh and an
    obstacle's Lagrange multipliers (not shift invariant) keep MUMPS."""
    from rbc_fem._dolfinx import MPI
    from rbc_fem.domain import rectangle_gmsh
    from rbc_fem.fluid import Outflow
    from rbc_fem.fluid.dlm import PointConstraints
    from rbc_fem.fluid.obstacles import Disc
    from rbc_fem.fluid.stokes import StokesSolver

    closed = FluidSystem(rectangle(4, 4, 0.25), FLUID, FlowConditions(walls=[Wall(("xmin", "xmax", "ymin", "ymax"))]))
    assert StokesSolver(closed, 4e-5).fast is None
    # periodic along x, so that only the outflow (no constants to pin) stands in the way
    outflow = FluidSystem(rectangle(8, 4, 0.5), FLUID, FlowConditions(
        periodic=(0,), walls=[Wall(("ymin",))], outflows=[Outflow(("ymax",))]))
    assert not outflow.pressure_has_nullspace and StokesSolver(outflow, 4e-5).fast is None
    flow = FlowConditions(periodic=(0,), walls=[Wall(("ymin", "ymax"))])
    gmsh_mesh = FluidSystem(rectangle_gmsh(8, 4, 0.5, periodic_axes=(0,), comm=MPI.COMM_SELF), FLUID, flow)
    assert StokesSolver(gmsh_mesh, 4e-5).fast is None
    periodic = FluidSystem(rectangle(8, 4, 0.25), FLUID, flow)
    assert StokesSolver(periodic, 4e-5).fast is not None
    with_disc = StokesSolver(periodic, 4e-5, constraints=PointConstraints(periodic, Disc((4.0, 2.0), 1.0)))
    assert with_disc.fast is None and with_disc._factored()


def test_homogeneous_response_is_symmetric_and_batched_equals_single():
    """The mobility's black box: ⟨a, S b⟩ = ⟨b, S a⟩, ⟨a, S a⟩ > 0 for loads spread from
    membrane forces, and the many-right-hand-side solve equals the single one."""
    s, _, X0 = _shear_cell()
    st = MonolithicStokes(s, 1e-5)
    cpl = LatticeCoupling(s)
    stencil = cpl.stencil(X0)
    rng = np.random.default_rng(1)
    loads = cpl.spread_columns(stencil, np.arange(0, X0.size, 7))
    mix = loads @ rng.standard_normal((loads.shape[1], 2))
    a, b, Sa, Sb = (s.new_velocity() for _ in range(4))
    a.array[:], b.array[:] = mix[:, 0], mix[:, 1]
    st.homogeneous_response(a, Sa)
    st.homogeneous_response(b, Sb)
    asym = abs(a.dot(Sb) - b.dot(Sa)) / abs(a.dot(Sa))
    print("asymmetry", asym)
    assert asym < 1e-10 and a.dot(Sa) > 0 and b.dot(Sb) > 0
    many = st.homogeneous_responses(mix)
    assert np.abs(many[:, 0] - Sa.getArray()).max() < 1e-12 * np.abs(Sa.getArray()).max()
    # the interpolated mobility of the batched route equals the column-by-column one
    M = cpl.interpolate_columns(st.homogeneous_responses(loads), stencil)
    one = s.new_velocity()
    one.array[:] = loads[:, 3]
    st.homogeneous_response(one, Sa)
    assert np.abs(M[:, 3] - cpl.interpolate(Sa, None, stencil).reshape(-1)).max() < 1e-12 * np.abs(M).max()


@pytest.mark.parametrize("shift_um", [0.0, 2.9])  # 2.9 µm up: the kernels reach the wall's Dirichlet nodes
def test_mobility_from_selected_inverse_entries_equals_the_solves(shift_um):
    """M = Lᵀ A⁻¹[S, S] L from MUMPS's selected inverse entries on the kernels' footprint S is
    the mobility of one homogeneous solve per membrane dof (J A⁻¹ Jᵀ e_k), Dirichlet dofs included."""
    s, _, X0 = _shear_cell()
    st = MonolithicStokes(s, 1e-5)
    cpl = LatticeCoupling(s)
    stencil = cpl.stencil(X0 + np.array([0.0, shift_um * 1e-6]))
    dofs, L = cpl.footprint(stencil)
    fixed = np.isin(dofs, s.dirichlet_local).sum()
    block = st.homogeneous_block(dofs)
    assert block is not None, "the selected-inverse route is not available"
    M_block = L.T @ block @ L
    M_solves = cpl.interpolate_columns(st.homogeneous_responses(cpl.spread_columns(stencil, np.arange(X0.size))), stencil)
    err = np.abs(M_block - M_solves).max() / np.abs(M_solves).max()
    print("footprint", dofs.size, "Dirichlet dofs in it", fixed, "rel. difference", err)
    assert err < 1e-12
    assert (fixed > 0) == (shift_um > 0)
    assert st.block_cost(dofs.size) >= 1.0


def _semi_implicit_positions(fluid_step, dt, T, rtol=1e-8):
    s, m, X0 = _shear_cell()
    g = 500.0
    fl = MonolithicStokes(s, dt) if fluid_step == "monolithic" else LieSplitting(s, dt, advection=False)
    fl.set_velocity(lambda x: np.vstack([g * x[1], 0 * x[0]]))
    ib = SemiImplicitIB(fl, m, X0, rtol=rtol, rtol_velocity=rtol)
    for _ in range(int(round(T / dt))):
        ib.step()
    return ib.X


def test_semi_implicit_on_the_monolithic_step_converges_at_first_order_in_dt():
    """The cell in shear (γ̇ = 500 1/s, Ca = 0.455, α = 1, h = 1/4 µm) over 1 ms, Δt = 4e-5 ...
    1e-5 s (νΔt/h² = 640 ... 160) against Δt = 2.5e-6 s: node positions converge at first order
    (the split step at these Δt does not: its observed order on the dissertation grid was 0.11)."""
    T, ref_dt = 1e-3, 2.5e-6
    ref = _semi_implicit_positions("monolithic", ref_dt, T)
    dts = [4e-5, 2e-5, 1e-5]
    errs = [np.abs(_semi_implicit_positions("monolithic", dt, T) - ref).max() / R0 for dt in dts]
    # first-order extrapolation removes the reference's own error from the rates
    r = rates(np.array(dts) - ref_dt, errs)
    print("monolithic: errors / R0", errs, "rates", r)
    assert min(r) > 0.8 and errs[-1] < 2e-3


def test_correction_from_gmres_products_equals_a_fresh_solve():
    """The monolithic step's correction A⁻¹ Jᵀ K U is combined from the fluid responses of
    GMRES's own products (U lies in the span of their inputs): the same step as one more solve,
    to round-off, in every step. Each step is compared from the same state (the fresh-solve run
    takes the reusing run's state first): over a whole run the two drift apart by more than
    round-off where GMRES runs 13-17 iterations (5e-9 R0 in 30 steps), since a GMRES iterate's
    sensitivity to its start grows with the Krylov basis' condition (~2e3 there)."""
    s, m, X0 = _shear_cell()
    ibs, fls = [], []
    for reuse in (True, False):
        fl = MonolithicStokes(s, 2e-5)
        fl.set_velocity(lambda x: np.vstack([500.0 * x[1], 0 * x[0]]))
        ib = SemiImplicitIB(fl, m, X0)
        if not reuse:
            ib.mobility._record = None
        ibs.append(ib)
        fls.append(fl)
    (ia, ib), (fa, fb) = ibs, fls
    worst = [0.0, 0.0]
    iterations = []
    for _ in range(30):
        fb.set_state(fa.state())
        ib.set_state(ia.state())
        pa, pb = ia.mobility_products, ib.mobility_products
        ia.step()
        ib.step()
        assert ib.mobility_products - pb == ia.mobility_products - pa + 1  # one solve fewer per step
        iterations.append(ia.iterations)
        worst[0] = max(worst[0], np.abs(ia.X - ib.X).max() / R0)
        worst[1] = max(worst[1], np.abs(fa.u.getArray() - fb.u.getArray()).max() / np.abs(fb.u.getArray()).max())
    print("worst dX/R0", worst[0], "du/|u|", worst[1], "GMRES iterations", iterations)
    assert ia.corrections_reused == 30 and ib.corrections_reused == 0
    assert ia.inverse_blocks > 0  # serial: the preconditioner from selected inverse entries
    assert max(iterations) >= 12  # the lag reaches long GMRES runs
    assert worst[0] == 0.0  # X moves with GMRES's U, before the correction
    assert worst[1] < 1e-9  # the correction: the fluid velocity (2.2e-12 measured)


def test_monolithic_refuses_advection():
    with pytest.raises(ValueError, match="no advection"):
        MonolithicStokes(_channel(h=0.5), 1e-5, advection=True)


@pytest.mark.parametrize("margin", [1.0, 0.05])
def test_direct_solve_with_the_held_block_equals_converged_gmres(margin):
    """``solve="direct"``: the mobility Lᵀ A⁻¹[S, S] L from the block held on the dilated
    footprint S⁺ is the exact J A⁻¹ Jᵀ, so the step equals GMRES converged to 1e-12, in every
    step, with the block held again whenever the footprint leaves S⁺ (a thin margin forces it)."""
    s, m, X0 = _shear_cell()
    runs = {}
    for solve in ("direct", "krylov"):
        fl = MonolithicStokes(s, 4e-5)
        fl.set_velocity(lambda x: np.vstack([500.0 * x[1], 0 * x[0]]))
        ib = SemiImplicitIB(fl, m, X0, solve=solve, margin=margin, rtol=1e-12, rtol_velocity=1e-12)
        for _ in range(25):
            ib.step()
        runs[solve] = (ib.X.copy(), fl.u.getArray().copy(), ib)
    (Xa, ua, ia), (Xb, ub, _) = runs["direct"], runs["krylov"]
    print("margin", margin, "blocks held", ia.blocks_held, "products", ia.mobility_products,
          "dX/R0", np.abs(Xa - Xb).max() / R0, "du/|u|", np.abs(ua - ub).max() / np.abs(ub).max())
    assert ia.solve == "direct" and ia.iterations == 0
    assert ia.mobility_products == 25  # the correction's solve only
    assert (ia.blocks_held <= 2) if margin == 1.0 else (ia.blocks_held >= 10)  # measured: 2 and 14
    assert np.abs(Xa - Xb).max() < 1e-10 * R0
    # u carries Δt A⁻¹Jᵀ K U: K's stiffness magnifies GMRES's 1e-12 (measured 2e-8)
    assert np.abs(ua - ub).max() < 2e-7 * np.abs(ub).max()


def test_direct_solve_follows_a_translating_cell_by_shifting_the_block():
    """A cell above the centre line of a shear flow (γ̇ = 2000 1/s, γ̇Δt = 0.08) drifts along the
    periodic axis by ≈ 0.2 µm per step; the lattice repeats every two nodes, so the held block
    serves the moved footprint by a translation: the same run as with a fresh block whenever the
    footprint moves (to round-off), and as GMRES converged to 1e-8 (which at its default
    tolerance loses this cell: the lagged preconditioner ages too fast)."""
    s, m, X0 = _shear_cell(gamma=2000.0)
    X0 = X0 + np.array([0.0, 1.5e-6])
    runs = {}
    for name, kw in (("shifted", dict(solve="direct")), ("fresh", dict(solve="direct", translate=False)),
                     ("krylov", dict(solve="krylov", rtol=1e-8, rtol_velocity=1e-8))):
        fl = MonolithicStokes(s, 4e-5)
        fl.set_velocity(lambda x: np.vstack([2000.0 * x[1], 0 * x[0]]))
        ib = SemiImplicitIB(fl, m, X0, **kw)
        for _ in range(25):
            ib.step()
        runs[name] = (ib.X.copy(), ib)
    (Xa, ia), (Xf, iff), (Xk, _) = runs["shifted"], runs["fresh"], runs["krylov"]
    drift = (Xa.mean(axis=0) - X0.mean(axis=0))[0]
    print("drift µm", drift * 1e6, "blocks held", ia.blocks_held, "shifted", ia.blocks_shifted,
          "without translation", iff.blocks_held, "dX/R0 vs fresh", np.abs(Xa - Xf).max() / R0,
          "vs GMRES 1e-8", np.abs(Xa - Xk).max() / R0)
    assert drift > 16 * 0.25e-6  # more than sixteen lattice nodes
    assert ia.blocks_shifted >= 3 and ia.blocks_held < iff.blocks_held  # measured: 7 shifts, 6 vs 13 blocks
    assert np.abs(Xa - Xf).max() < 1e-10 * R0
    assert np.abs(Xa - Xk).max() < 1e-5 * R0


def test_krylov_route_at_its_default_tolerance_tracks_the_exact_mobility_solve():
    """GMRES stops on the *true* residual (right preconditioning): a stale lagged preconditioner
    cannot make the test pass early. Cell in shear (γ̇ = 500 1/s, Δt = 4e-5 s, 100 steps): within
    1.3e-5 R0 of the direct solve measured; left preconditioning at the same tolerances, whose
    test reads the preconditioned residual, ends 1.4e-3 R0 away (as large as the Δt error)."""
    from rbc_fem._dolfinx import PETSc

    s, m, X0 = _shear_cell()
    X = {}
    for name in ("direct", "right", "left"):
        fl = MonolithicStokes(s, 4e-5)
        fl.set_velocity(lambda x: np.vstack([500.0 * x[1], 0 * x[0]]))
        ib = SemiImplicitIB(fl, m, X0, solve="direct" if name == "direct" else "krylov")
        if name == "left":
            ib.mobility.ksp.setNormType(PETSc.KSP.NormType.PRECONDITIONED)
            ib.mobility.ksp.setPCSide(PETSc.PC.Side.LEFT)
        for _ in range(100):
            ib.step()
        X[name] = ib.X.copy()
    err = {k: np.abs(X[k] - X["direct"]).max() / R0 for k in ("right", "left")}
    print("max |X - X_direct| / R0", err)
    assert err["right"] < 5e-5
    assert err["left"] > 10 * err["right"]


def test_direct_solve_falls_back_to_krylov_where_no_block_exists():
    """On the split step (no saddle inverse to take a block of) ``solve="direct"`` runs GMRES and says why."""
    s, m, X0 = _shear_cell()
    ib = SemiImplicitIB(LieSplitting(s, 2e-5, advection=False), m, X0, solve="direct")
    assert ib.solve == "krylov" and "not available" in ib.solve_note
    ib.step()
    assert ib.iterations > 0
    with pytest.raises(ValueError, match="accepted: 'krylov', 'direct'"):
        SemiImplicitIB(MonolithicStokes(s, 2e-5), m, X0, solve="dense")


TWO_RANKS_DIRECT = r'''
import numpy as np
from rbc_fem._dolfinx import MPI
from test_monolithic import _shear_cell
from rbc_fem.fluid.monolithic import MonolithicStokes
from rbc_fem.ib.implicit import SemiImplicitIB
s, m, X0 = _shear_cell()
runs = {}
for solve in ("direct", "krylov"):
    fl = MonolithicStokes(s, 2e-5)
    fl.set_velocity(lambda x: np.vstack([500.0 * x[1], 0 * x[0]]))
    ib = SemiImplicitIB(fl, m, X0, solve=solve)
    for _ in range(3):
        ib.step()
    runs[solve] = (ib.solve, ib.solve_note, ib.X.copy())
if MPI.COMM_WORLD.rank == 0:
    print("ROUTE", runs["direct"][0], "|", runs["direct"][1], "|", float(np.abs(runs["direct"][2] - runs["krylov"][2]).max()),
          "|", type(fl.stokes.fast).__name__)
'''


def test_direct_solve_falls_back_to_krylov_on_two_ranks(tmp_path):
    """Under mpiexec -n 2 (the block lives on one rank only) ``solve="direct"`` is the Krylov route."""
    import shutil
    from pathlib import Path

    shutil.copy(Path(__file__), tmp_path / "test_monolithic.py")
    shutil.copy(Path(__file__).parent / "conftest.py", tmp_path / "conftest.py")
    out = run_script(TWO_RANKS_DIRECT, tmp_path, ranks=2).stdout
    line = next(x for x in out.splitlines() if x.startswith("ROUTE"))
    route, note, diff, fast = (p.strip() for p in line[len("ROUTE"):].split("|"))
    # the same route: equal up to parallel MUMPS's run-to-run round-off (see test_scenes' restart test)
    assert route == "krylov" and "one rank" in note and float(diff) < 1e-12 * R0, line
    assert fast == "DistributedStokesSchur", line  # the saddle solves: the lattice transforms in slabs


@pytest.mark.parametrize("solve", ["direct", "krylov"])
def test_a_finished_coupling_is_freed(solve):
    """PETSc keeps the shell matrix's context and the KSP's convergence test in C, where Python's
    garbage collector cannot see a cycle: with strong references back to the coupling, every
    finished run kept its fluid solver alive (0.7 GiB per run on the 2D dissertation grid, so a
    task farm of cases grew by that much per case)."""
    import gc
    import weakref

    s, m, X0 = _shear_cell()
    fl = MonolithicStokes(s, 2e-5)
    fl.set_velocity(lambda x: np.vstack([500.0 * x[1], 0 * x[0]]))
    ib = SemiImplicitIB(fl, m, X0, solve=solve)
    for _ in range(2):
        ib.step()
    assert ib.solve == solve and (solve == "direct" or ib.iterations > 0)
    gone = weakref.ref(ib), weakref.ref(fl)
    del ib, fl
    gc.collect()
    assert all(r() is None for r in gone)


@pytest.mark.parametrize("solve", ["direct", "krylov"])
def test_state_round_trip_continues_bit_for_bit(solve):
    """MonolithicStokes and SemiImplicitIB on either route: their state() taken mid-run (the held
    block, or the lagged preconditioner and its schedule) and set on freshly built objects
    continues the run bit for bit, with the same solver costs from there; ``strict=False`` takes
    X, U, F only and the solver history is rebuilt (a new block, a new preconditioner)."""
    s, m, X0 = _shear_cell()

    def build():
        fl = MonolithicStokes(s, 4e-5)
        fl.set_velocity(lambda x: np.vstack([500.0 * x[1], 0 * x[0]]))
        return fl, SemiImplicitIB(fl, m, X0, solve=solve)

    fl, ib = build()
    for _ in range(6):
        ib.step()
    fluid_state, cell_state = fl.state(), ib.state()
    keys = {"X", "U", "F", "pc_inverse", "pc_counters", "pc_cost", "table_sources"}
    if solve == "direct":
        keys |= {"held_dofs", "held_block", "held_shift", "held_centroid"}
        assert cell_state["held_block"] is ib.mobility.held_block  # shared (the guard snapshots every step)
        assert cell_state["pc_inverse"].shape == (0, 0) and list(cell_state["pc_counters"]) == [-1, 0, -1]
    else:
        assert cell_state["pc_inverse"].shape == (2 * 76, 2 * 76) and cell_state["pc_counters"][0] >= 1
    assert set(cell_state) == keys and sorted(fluid_state) == ["n", "p", "t", "u"]
    costs = (ib.mobility_products, ib.inverse_blocks, ib.blocks_held)
    for _ in range(6):
        ib.step()
    fl2, ib2 = build()
    fl2.set_state(fluid_state)
    ib2.set_state(cell_state)
    for _ in range(6):
        ib2.step()
    print(solve, "costs of the second half", (ib.mobility_products - costs[0], ib.inverse_blocks - costs[1]),
          "after the restore", (ib2.mobility_products, ib2.inverse_blocks))
    assert ib2.solve == solve
    assert np.array_equal(ib2.X, ib.X) and np.array_equal(ib2.U, ib.U) and np.array_equal(ib2.F, ib.F)
    assert np.array_equal(fl2.u.getArray(), fl.u.getArray()) and fl2.n == fl.n == 12
    assert (ib2.mobility_products, ib2.inverse_blocks, ib2.blocks_held) == tuple(
        a - b for a, b in zip((ib.mobility_products, ib.inverse_blocks, ib.blocks_held), costs))
    fl3, ib3 = build()
    fl3.set_state(fluid_state, strict=False)
    ib3.set_state(cell_state, strict=False)
    ib3.step()
    assert ib3.inverse_blocks == 1  # the history rebuilt: a block (direct) or a preconditioner from one
    with pytest.raises(ValueError, match=r"state\['pc_inverse'\] has shape \(3, 3\)"):
        ib3.set_state({**cell_state, "pc_inverse": np.eye(3), "pc_counters": np.array([1, 0, 1])})
    if solve == "direct":
        with pytest.raises(ValueError, match=r"state\['held_block'\] has shape \(2, 2\), expected \(\d+, \d+\)"):
            ib3.set_state({**cell_state, "held_block": np.eye(2)})
