"""The fictitious-domain constraints, §2.3.6 (2.79)-(2.82): the points of Λ_h, C, constraint
satisfaction in the Lie scheme (both routes), no flow through blockages, DLM against body-fitted
gmsh meshes (2D and 3D constricted channel of §4.5, a disc's drag), the multipliers' state, serial
≡ 2 ranks. The numbers these tests print are recorded in docs/dlm.md."""

from __future__ import annotations

import functools
import json

import numpy as np
import pytest

from rbc_fem._dolfinx import MPI, PETSc, dolfinx
from rbc_fem.domain import (box, constricted_channel_2d, constricted_channel_3d, rectangle, rectangle_gmsh,
                            rectangle_with_disc_gmsh)
from rbc_fem.fluid import BodyForce, FlowConditions, FluidSystem, LieSplitting, Wall
from rbc_fem.fluid.dlm import PointConstraints
from rbc_fem.fluid.obstacles import Ball, ConstrictedChannel, Cylinder, Disc, FunctionObstacle
from rbc_fem.fluid.points import PointEvaluator
from rbc_fem.fluid.stokes import StokesSolver
from rbc_fem.geometry.constriction import channel_wall_um
from rbc_fem.params import FluidParameters

from conftest import rates, run_script

UM = 1e-6
FLUID = FluidParameters()
G = 1e5  # N/m³: body force along the channel (a pressure gradient of 0.1 Pa/µm)


def _channel_2d_lattice(h, walls=None, body=(G, 0.0)):
    walls = walls if walls is not None else [Wall(("ymin", "ymax"))]
    return FluidSystem(rectangle(50, 10, h, origin_um=(0, -5)), FLUID,
                       FlowConditions(periodic=(0,), walls=walls, body_forces=[BodyForce(body)]))


def test_bad_parameters_raise_clear_errors():
    s = _channel_2d_lattice(1.0)
    cases = [
        (lambda: PointConstraints(s, []), "obstacles"),
        (lambda: PointConstraints(s, Ball((0, 0, 0), 1.0)), "3D"),
        (lambda: PointConstraints(s, ConstrictedChannel(2), margin=-1e-7), "margin"),
        (lambda: PointConstraints(s, ConstrictedChannel(2), boundary_spacing=0.0), "boundary_spacing"),
        (lambda: PointConstraints(s, ConstrictedChannel(2), route="lu"), "route"),
        (lambda: PointConstraints(s, ConstrictedChannel(2), min_free_weight=1.5), "min_free_weight"),
        (lambda: PointConstraints(s, ConstrictedChannel(2), boundary_weights="q2"), "boundary_weights"),
        (lambda: PointConstraints(s, ConstrictedChannel(2), boundary_inset=1.0 * UM), "boundary_inset"),
        (lambda: PointConstraints(s, ConstrictedChannel(2), boundary_inset=-0.1 * UM), "boundary_inset"),
        (lambda: PointConstraints(s, Disc((25, 0), 0.1), margin=0.5 * UM, boundary_points=False),
         "no constraint point"),
        (lambda: LieSplitting(s, 1e-7, constraints="disc"), "constraints"),
    ]
    for make, word in cases:
        with pytest.raises(ValueError, match=word):
            make()


# ------------------------------------------------------------------------------------------------
# The point set Λ_h and the constraint matrix C
# ------------------------------------------------------------------------------------------------


def test_points_follow_section_2_3_6_and_are_written(tmp_path):
    s = _channel_2d_lattice(0.5)
    pc = PointConstraints(s, [ConstrictedChannel(2), Disc((5.0, 0.3), 1.2)])
    h = s.domain.h
    phi = pc.signed_distances(pc.points).min(axis=0)
    nodes, bnd = pc.kind == 0, pc.kind == 1
    assert np.all(phi[nodes] < -0.5 * h)  # nodes deeper than the margin h/2
    assert np.abs(phi[bnd]).max() < 1e-9 * h  # points of ∂ω
    assert np.all(np.abs(np.abs(pc.points[:, 1]) - 5 * UM) > 1e-3 * h)  # none on the walls y = ±5
    assert set(np.unique(pc.obstacle_index)) == {0, 1}
    print(pc.summary())
    # C: unit rows at nodes, P1 weights elsewhere; reproduces linear functions exactly at the points
    f = lambda x: np.vstack([3.0 + 2e6 * x[0] - 1e6 * x[1], -1.0 + 5e5 * x[1]])  # noqa: E731
    u = s.from_callable(f)
    vals = pc.evaluate(u)
    assert np.abs(vals - f(pc.points.T).T).max() < 1e-12 * 100
    one = pc.C.createVecRight()
    one.set(1.0)
    rs = pc.C.createVecLeft()
    pc.C.mult(one, rs)
    assert np.allclose(rs.getArray(), 1.0, atol=1e-13)  # partition of unity: no weight on walls here
    pc.write_csv(tmp_path / "points.csv")
    pc.write_vtk(tmp_path / "points.vtk")
    table = np.loadtxt(tmp_path / "points.csv", delimiter=",", skiprows=1)
    assert table.shape == (pc.n_global, 2 + 2 + 2)
    assert np.array_equal(np.sort(table[:, 2]), np.sort(pc.kind.astype(float)))
    vtk = (tmp_path / "points.vtk").read_text()
    assert f"POINTS {pc.n_global} double" in vtk and f"VERTICES {pc.n_global}" in vtk


def test_point_evaluation_on_gmsh_mesh_across_the_periodic_seam():
    """C from located cells on an unstructured periodic mesh: a disc crossing the seam x = 0 = 8 µm
    is wrapped, its rows are P1 weights mapped through R and reproduce linear functions."""
    dom = rectangle_gmsh(8, 4, 0.25, periodic_axes=(0,), comm=MPI.COMM_SELF)
    s = FluidSystem(dom, FLUID, FlowConditions(periodic=(0,), walls=[Wall(("ymin", "ymax"))]))
    pc = PointConstraints(s, Disc((0.2, 2.0), 1.0))
    wrapped = pc.points[:, 0] > 6 * UM
    assert wrapped.any() and (pc.points[:, 0] < 2 * UM).any()
    assert pc.n_unlocated == 0
    # y-linear data are periodic in x: reproduced exactly at every point (also across the seam)
    f = lambda x: np.vstack([1.0 + 3e5 * x[1], 2.0 - 1e5 * x[1]])  # noqa: E731
    vals = pc.evaluate(s.from_callable(f))
    assert np.abs(vals - f(pc.points.T).T).max() < 1e-12


# ------------------------------------------------------------------------------------------------
# The Lie scheme with multipliers in the diffusion step (2.40)
# ------------------------------------------------------------------------------------------------


@functools.lru_cache(maxsize=None)
def _lie_run(route):
    """Moving top wall, body force, periodic x, advection on, a disc and the constriction."""
    walls = [Wall(("ymin",)), Wall(("ymax",), (1e-3, 0.0))]
    s = _channel_2d_lattice(0.25, walls=walls)
    pc = PointConstraints(s, [ConstrictedChannel(2), Disc((5.0, 0.3), 1.2)], route=route)
    ls = LieSplitting(s, 1e-7, constraints=pc)
    for _ in range(10):
        ls.step()
    return s, pc, ls


@pytest.mark.parametrize("route", ["saddle", "uzawa"])
def test_constraints_hold_after_lie_steps(route, tmp_path):
    s, pc, ls = _lie_run(route)
    umax = ls.u.norm(PETSc.NormType.INFINITY)
    viol = pc.max_violation(ls.u) / umax
    print(route, "max |u(x_i)| / max |u| =", viol, "iterations", ls.diffusion.dlm_iterations)
    assert viol <= 1e-8
    H = ls.obstacle_forces.arrays()
    assert H["force_on_fluid"].shape == (10, 2, 2) and H["torque_on_fluid"].shape == (10, 2, 1)
    assert np.all(np.isfinite(H["hydrodynamic_force"]))
    ls.obstacle_forces.write_csv(tmp_path / "forces.csv")
    table = np.loadtxt(tmp_path / "forces.csv", delimiter=",", skiprows=1)
    assert table.shape == (10, 1 + 2 * (2 + 1)) and np.allclose(table[:, 0], H["t"])


def test_routes_agree():
    a, b = _lie_run("saddle")[2], _lie_run("uzawa")[2]
    du = np.abs(a.u.getArray() - b.u.getArray()).max() / np.abs(a.u.getArray()).max()
    Fa, Fb = a.obstacle_forces.arrays()["force_on_fluid"], b.obstacle_forces.arrays()["force_on_fluid"]
    dF = np.abs(Fa - Fb).max() / np.abs(Fa).max()
    print("saddle vs uzawa: velocity", du, "forces", dF)
    assert du < 1e-8 and dF < 1e-7


def test_immersed_boundary_load_coexists():
    """An extra load (the IB's route into the diffusion step) passes through, the constraint still
    holds, and force_response stays the step's linear map (with the multipliers)."""
    s = _channel_2d_lattice(0.5)
    pc = PointConstraints(s, Disc((25.0, 0.0), 2.0))
    ls = LieSplitting(s, 1e-7, constraints=pc, advection=False)
    rng = np.random.default_rng(4)
    F1, F2 = s.new_velocity(), s.new_velocity()
    F1.array[:] = 1e-13 * rng.standard_normal(F1.getLocalSize())
    F2.array[:] = 1e-13 * rng.standard_normal(F2.getLocalSize())
    r1, r2, r12 = s.new_velocity(), s.new_velocity(), s.new_velocity()
    ls.force_response(F1, r1, project=False)
    assert pc.max_violation(r1) <= 1e-10 * r1.norm(PETSc.NormType.INFINITY)
    ls.force_response(F2, r2, project=False)
    F12 = F1.copy()
    F12.scale(2.0)
    F12.axpy(-3.0, F2)
    ls.force_response(F12, r12, project=False)
    comb = r1.copy()
    comb.scale(2.0)
    comb.axpy(-3.0, r2)
    assert np.abs(r12.getArray() - comb.getArray()).max() < 1e-9 * np.abs(r12.getArray()).max()
    ls.step(extra_rhs=F1)
    assert pc.max_violation(ls.u) <= 1e-10 * ls.u.norm(PETSc.NormType.INFINITY)


def test_lie_steady_state_tends_to_the_monolithic_dlm_solution():
    """The Lie fixed point differs from the constrained Stokes solution by a splitting error that
    falls like Δt^(1/2) here (the projection ignores ω; the slip it leaves is removed by the
    diffusion step in a layer of width √(νΔt)). Started from the Stokes solution, marched 1e-4 s."""
    s = _channel_2d_lattice(0.5)
    pc = PointConstraints(s, ConstrictedChannel(2))
    u_st, _ = StokesSolver(s, constraints=pc).solve(None)
    ref = u_st.getArray().copy()
    dts, errs = [4e-6, 1e-6, 2.5e-7], []
    for dt in dts:
        ls = LieSplitting(s, dt, constraints=pc, advection=False)
        u_st.copy(ls.u)
        for _ in range(int(round(1e-4 / dt))):
            ls.step()
        errs.append(np.abs(ls.u.getArray() - ref).max() / np.abs(ref).max())
    r = rates(dts, errs)
    print("Lie vs monolithic DLM steady state: errors", errs, "rates", r)
    assert errs[-1] < errs[1] < errs[0] and r[-1] > 0.35


def test_multiplier_state_round_trip_reproduces_the_next_step_bit_for_bit():
    """state()/set_state() carry the multipliers, which the Uzawa route warm-starts from: restoring
    them with the fluid's (u, p, t, n) repeats the next step bit for bit (u and λ); a step from other
    multipliers (here λ = 0) differs, so the test sees a state that is not restored."""
    s = _channel_2d_lattice(0.5, walls=[Wall(("ymin",)), Wall(("ymax",), (1e-3, 0.0))])
    pc = PointConstraints(s, Disc((25.0, 0.0), 2.0), route="uzawa")
    ls = LieSplitting(s, 1e-7, constraints=pc, advection=False)
    for _ in range(3):
        ls.step()
    saved = {"u": ls.u.getArray().copy(), "p": ls.p.getArray().copy(), "t": ls.t, "n": ls.n, **pc.state()}
    assert set(pc.state()) == {"lam"} and pc.state()["lam"] is not pc.lam and np.abs(saved["lam"]).max() > 0

    def next_step(lam):
        ls.u.array[:], ls.p.array[:], ls.t, ls.n = saved["u"], saved["p"], saved["t"], saved["n"]
        pc.set_state({"lam": lam})
        ls.step()
        return ls.u.getArray().copy(), pc.lam.copy(), pc.force_on_fluid()

    u1, lam1, F1 = next_step(saved["lam"])
    u2, lam2, F2 = next_step(saved["lam"])
    assert np.array_equal(u1, u2) and np.array_equal(lam1, lam2) and np.array_equal(F1, F2)
    u0, lam0, _ = next_step(np.zeros_like(saved["lam"]))
    assert not np.array_equal(u0, u1) and not np.array_equal(lam0, lam1)
    with pytest.raises(ValueError, match="key 'lam' missing"):
        pc.set_state({"lambda": saved["lam"]})
    with pytest.raises(ValueError, match=r"lam of shape \(3, 2\)"):
        pc.set_state({"lam": np.zeros((3, 2))})


# ------------------------------------------------------------------------------------------------
# No flow through blockages
# ------------------------------------------------------------------------------------------------


def _flux_x(s, u, x_um, ylo=-5.0, yhi=5.0, n=401):
    y = np.linspace(ylo, yhi, n)
    v = PointEvaluator(s, np.column_stack([np.full(n, x_um), y]) * UM).values(u)[:, 0]
    return np.trapezoid(np.nan_to_num(v), y * UM)


def test_no_flow_through_a_full_blockage_and_little_into_the_constriction():
    s = _channel_2d_lattice(0.25)
    open_flux = G * (10 * UM) ** 3 / (12 * FLUID.mu)  # plane Poiseuille without obstacle
    band = FunctionObstacle(lambda x: np.abs(x[0] - 20 * UM) - 1.5 * UM, name="band")
    pc = PointConstraints(s, band)
    u, _ = StokesSolver(s, constraints=pc).solve(None)
    fluxes = [abs(_flux_x(s, u, x0)) / open_flux for x0 in (5.0, 20.0, 35.0)]
    print("flux through a full blockage / open flux", fluxes, "max |u|", u.norm(PETSc.NormType.INFINITY))
    assert max(fluxes) < 1e-3
    # the constriction: the part of a cross-section inside ω carries a vanishing share of the flux
    leaks = []
    for h in (0.5, 0.25):
        s = _channel_2d_lattice(h)
        pc = PointConstraints(s, ConstrictedChannel(2))
        u, _ = StokesSolver(s, constraints=pc).solve(None)
        xs, y = np.linspace(11.0, 39.0, 57), np.linspace(-5, 5, 801)
        X, Y = np.meshgrid(xs, y, indexing="ij")
        v = PointEvaluator(s, np.column_stack([X.ravel(), Y.ravel()]) * UM).values(u)[:, 0].reshape(X.shape)
        y1 = channel_wall_um(xs)[:, None]
        in_omega = (Y < y1) | (Y > -y1)
        share = np.trapezoid(np.where(in_omega, v, 0.0), y * UM, axis=1) / np.trapezoid(v, y * UM, axis=1)
        leaks.append(np.abs(share).max())
    print("largest flux share inside the blockage over 57 sections, h = 0.5, 0.25:", leaks)
    assert leaks[-1] < leaks[0] and leaks[-1] < 5e-3


# ------------------------------------------------------------------------------------------------
# DLM on the lattice vs the body-fitted gmsh mesh (2D, §4.5 analogue)
# ------------------------------------------------------------------------------------------------

SECTIONS = (5.0, 25.0, 45.0)  # wide part, constriction, after the step (µm)


def _channel_measures(s, u, axis, n=201):
    """Flux through the section at s = 25, centre-line max in the throat, profiles at SECTIONS."""
    d = s.d
    y = np.linspace(-5, 5, n)

    def at(sv, yv):
        P = np.zeros((np.size(yv), d))
        P[:, axis], P[:, 1] = sv, yv
        return P * UM

    prof = {x0: PointEvaluator(s, at(x0, y)).values(u)[:, axis] for x0 in SECTIONS}
    if d == 2:
        flux = np.trapezoid(np.nan_to_num(prof[25.0]), y * UM)
    else:
        m = 41
        xx, yy = np.meshgrid(np.linspace(-5, 5, m), np.linspace(-5, 5, m), indexing="ij")
        P = np.column_stack([xx.ravel(), yy.ravel(), np.full(m * m, 25.0)]) * UM
        v = np.nan_to_num(PointEvaluator(s, P).values(u)[:, 2]).reshape(m, m)
        flux = np.trapezoid(np.trapezoid(v, dx=10 / (m - 1) * UM, axis=1), dx=10 / (m - 1) * UM)
    z = np.linspace(10, 40, 301)
    throat = np.nanmax(PointEvaluator(s, at(z, 0 * z)).values(u)[:, axis])
    return flux, throat, prof


def _compare(dlm, bf):
    """Relative differences: flux, throat maximum, profiles (relative L² over the fluid part of
    each section, the largest of the three; pointwise maxima sit at the wall, where the DLM's
    effective wall, shifted by a fraction of h that varies with the cut position, dominates)."""
    (Qd, ud, pd), (Qb, ub, pb) = dlm, bf
    fluid = {x0: ~np.isnan(pb[x0]) for x0 in SECTIONS}
    dprof = max(np.linalg.norm(pd[x0][fluid[x0]] - pb[x0][fluid[x0]]) / np.linalg.norm(pb[x0][fluid[x0]])
                for x0 in SECTIONS)
    return abs(Qd - Qb) / Qb, abs(ud - ub) / ub, dprof


@functools.lru_cache(maxsize=None)
def _channel_2d(h):
    s = _channel_2d_lattice(h)
    pc = PointConstraints(s, ConstrictedChannel(2))
    u, _ = StokesSolver(s, constraints=pc).solve(None)
    dlm = _channel_measures(s, u, 0)
    sb = FluidSystem(constricted_channel_2d(h, comm=MPI.COMM_SELF), FLUID,
                     FlowConditions(periodic=(0,), walls=[Wall(("wall",))], body_forces=[BodyForce((G, 0))]))
    ub, _ = StokesSolver(sb).solve(None)
    return _compare(dlm, _channel_measures(sb, ub, 0))


def test_constricted_channel_2d_dlm_agrees_with_body_fitted():
    hs = [0.5, 0.25, 0.125]
    d = np.array([_channel_2d(h) for h in hs])  # (h, [flux, throat max, profiles])
    for k, name in enumerate(("flux", "throat u_max", "profiles")):
        print(f"2D DLM vs body-fitted, {name}: {d[:, k]} rates {rates(hs, d[:, k])}")
    assert np.all(np.diff(d[:, 0]) < 0) and np.all(np.diff(d[:, 1]) < 0)
    assert rates(hs, d[:, 0])[-1] > 0.6 and rates(hs, d[:, 1])[-1] > 0.6
    assert np.all(np.diff(d[:, 2]) < 0) and rates(hs, d[:, 2])[-1] > 0.5
    assert d[-1, 0] < 0.03 and d[-1, 1] < 0.03 and d[-1, 2] < 0.03


# ------------------------------------------------------------------------------------------------
# 3D constricted channel (§4.5) at coarse resolutions
# ------------------------------------------------------------------------------------------------


@functools.lru_cache(maxsize=None)
def _channel_3d(h):
    flow_dlm = FlowConditions(periodic=(2,), walls=[Wall(("xmin", "xmax", "ymin", "ymax"))],
                              body_forces=[BodyForce((0, 0, G))])
    s = FluidSystem(box((10, 10, 50), h, origin_um=(-5, -5, 0)), FLUID, flow_dlm)
    pc = PointConstraints(s, ConstrictedChannel(3))
    u, _ = StokesSolver(s, constraints=pc).solve(None)
    viol = pc.max_violation(u) / u.norm(PETSc.NormType.INFINITY)
    dlm = _channel_measures(s, u, 2, n=101)
    sb = FluidSystem(constricted_channel_3d(h, comm=MPI.COMM_SELF), FLUID,
                     FlowConditions(periodic=(2,), walls=[Wall(("wall",))], body_forces=[BodyForce((0, 0, G))]))
    ub, _ = StokesSolver(sb).solve(None)
    return viol, _compare(dlm, _channel_measures(sb, ub, 2, n=101))


def test_constricted_channel_3d_coarse():
    viol, (dq, du, dp) = _channel_3d(1.25)
    print("3D h = 1.25 µm: violation", viol, "flux", dq, "throat", du, "profiles", dp)
    assert viol < 1e-10 and dq < 0.1 and du < 0.2 and dp < 0.15


@pytest.mark.heavy  # the h = 1.25 µm comparison (test_constricted_channel_3d_coarse) stays in the default run
def test_constricted_channel_3d_agreement_shrinks_with_h():
    """h = 0.625 µm: ~15 s and ~1.7 GB (the monolithic DLM Stokes factorisation in 3D)."""
    hs = [1.25, 0.625]
    d = np.array([_channel_3d(h)[1] for h in hs])
    for k, name in enumerate(("flux", "throat u_max", "profiles")):
        print(f"3D DLM vs body-fitted, {name}: {d[:, k]} rates {rates(hs, d[:, k])}")
    assert np.all(d[1] < d[0]) and d[1, 0] < 0.06 and d[1, 1] < 0.08


# ------------------------------------------------------------------------------------------------
# Drag on a disc: DLM multipliers vs body-fitted reaction forces
# ------------------------------------------------------------------------------------------------

DISC = dict(L=20.0, W=10.0, c=(10.0, 0.0), r=2.0)


def _bodyfitted_drag(h):
    """-(K u - Bᵀ p - F)·e on the disc's nodes: the reaction of the test function 1 on the disc
    boundary (0 at every other node), i.e. -(force of the disc on the fluid)."""
    dom = rectangle_with_disc_gmsh(DISC["L"], DISC["W"], h, DISC["c"], DISC["r"], origin_um=(0, -5),
                                   comm=MPI.COMM_SELF)
    s = FluidSystem(dom, FLUID, FlowConditions(periodic=(0,), walls=[Wall(("ymin", "ymax", "disc"))],
                                               body_forces=[BodyForce((G, 0))]))
    u, p = StokesSolver(s).solve(None)
    r, w, F = s.new_velocity(), s.new_velocity(), s.new_velocity()
    s.K.mult(u, r)
    s.B.multTranspose(p, w)
    r.axpy(-1.0, w)
    F.zeroEntries()
    s.body_force(0.0, F)
    r.axpy(-1.0, F)
    nodes = dolfinx.fem.locate_dofs_topological(s.V, 1, dom.facets("disc"))
    e = s.Ru.create_full_vec()
    e.set(0.0)
    e.array.reshape(-1, 2)[nodes[nodes < s.V.dofmap.index_map.size_local]] = 1.0
    er = s.reduce(e)
    return -(r.getArray().reshape(-1, 2) * er.getArray().reshape(-1, 2)).sum(axis=0)


def _dlm_drag(h):
    s = FluidSystem(rectangle(DISC["L"], DISC["W"], h, origin_um=(0, -5)), FLUID,
                    FlowConditions(periodic=(0,), walls=[Wall(("ymin", "ymax"))], body_forces=[BodyForce((G, 0))]))
    pc = PointConstraints(s, Disc(DISC["c"], DISC["r"]))
    StokesSolver(s, constraints=pc).solve(None)
    F, T = pc.hydrodynamic(0.0)
    return F[0], T[0, 0], pc.force_on_fluid()[0]


def test_disc_drag_within_two_percent_of_body_fitted():
    hs, errs = [0.25, 0.125], []
    for h in hs:
        Db = _bodyfitted_drag(h)
        Dd, Td, on_fluid = _dlm_drag(h)
        errs.append(abs(Dd[0] / Db[0] - 1))
        print(f"h = {h}: drag body-fitted {Db} N/m, DLM {Dd} N/m (Σλ = {on_fluid}), relative {errs[-1]:.4f}, "
              f"torque {Td:.3e} N")
        # Σλ alone misses the body force held inside the disc (π r² G): the hydrodynamic force adds it
        assert np.isclose(-on_fluid[0] - Dd[0], G * np.pi * (DISC["r"] * UM) ** 2, rtol=0.03)
        assert abs(Td) < 1e-2 * abs(Dd[0]) * DISC["r"] * UM  # no torque on a centred disc (lattice asymmetry)
    print("disc drag relative errors", errs, "rate", rates(hs, errs))
    assert errs[-1] < 0.02 and errs[-1] < errs[0]


# ------------------------------------------------------------------------------------------------
# 3D shapes and MPI
# ------------------------------------------------------------------------------------------------


def test_cylinder_and_ball_in_a_box():
    s = FluidSystem(box((4, 4, 4), 0.25), FLUID,
                    FlowConditions(periodic=(2,), walls=[Wall(("xmin", "xmax", "ymin", "ymax"))],
                                   body_forces=[BodyForce((0, 0, G))]))
    pc = PointConstraints(s, [Cylinder((1.2, 2.0, 0.0), 0.6, axis=2), Ball((2.9, 2.0, 2.0), 0.7)])
    print(pc.summary())
    f = lambda x: np.vstack([1 + 1e6 * x[0], 2 - 3e5 * x[1], 0.5 + 2e5 * x[0]])  # noqa: E731
    assert np.abs(pc.evaluate(s.from_callable(f)) - f(pc.points.T).T).max() < 1e-12
    ls = LieSplitting(s, 1e-7, constraints=pc, advection=False)
    for _ in range(3):
        ls.step()
    assert pc.max_violation(ls.u) <= 1e-8 * ls.u.norm(PETSc.NormType.INFINITY)
    F = ls.obstacle_forces.arrays()["hydrodynamic_force"][-1]
    assert F.shape == (2, 3) and np.all(F[:, 2] > 0)  # both dragged along the flow


MPI_SCRIPT = r'''
import json, sys
import numpy as np
from rbc_fem._dolfinx import MPI, PETSc
opts = PETSc.Options()
route = sys.argv[2]
opts["rbc_diffusion_ksp_rtol"] = 1e-14
if route == "uzawa":
    opts["rbc_dlm_inner_ksp_rtol"] = 1e-14
    opts["rbc_dlm_uzawa_ksp_rtol"] = 1e-14
from rbc_fem.domain import box, rectangle
from rbc_fem.fluid import BodyForce, FlowConditions, FluidSystem, LieSplitting, Wall
from rbc_fem.fluid.dlm import PointConstraints
from rbc_fem.fluid.obstacles import ConstrictedChannel, Disc
from rbc_fem.fluid.spaces import owned_dof_coordinates
comm = MPI.COMM_WORLD
if sys.argv[1] == "2d":
    dom = rectangle(50, 10, 0.5, origin_um=(0, -5))
    flow = FlowConditions(periodic=(0,), walls=[Wall(("ymin",)), Wall(("ymax",), (1e-3, 0))],
                          body_forces=[BodyForce((1e5, 0))])
    obs = [ConstrictedChannel(2), Disc((5.0, 0.3), 1.2)]
else:
    dom = box((10, 10, 50), 1.25, origin_um=(-5, -5, 0))
    flow = FlowConditions(periodic=(2,), walls=[Wall(("xmin", "xmax", "ymin")), Wall(("ymax",), (0, 0, 1e-3))],
                          body_forces=[BodyForce((0, 0, 1e5))])
    obs = [ConstrictedChannel(3)]
s = FluidSystem(dom, flow=flow)
pc = PointConstraints(s, obs, route=route, layout=sys.argv[3])
ls = LieSplitting(s, 1e-7, constraints=pc)
for _ in range(6):
    ls.step()
x = owned_dof_coordinates(s.V)
d = dom.gdim
U = s.to_function(ls.u).x.array[: x.shape[0] * d].reshape(-1, d)
X = np.concatenate(comm.allgather(x)); U = np.concatenate(comm.allgather(U))
H = ls.obstacle_forces.arrays()
pts = pc.gather()
if comm.rank == 0:
    o = np.lexsort(np.round(X / 1e-9).T[::-1])
    op = np.lexsort(np.round(pts[0] / 1e-12).T[::-1])
    json.dump({"u": U[o].tolist(), "F": H["force_on_fluid"].tolist(), "T": H["torque_on_fluid"].tolist(),
               "lam": pts[3][op].tolist(), "n": pc.n_global}, open(f"out_{comm.size}.json", "w"))
'''


@pytest.mark.mpi
# (3D "hat-inset" at h = 1.25 µm, where no node lies deeper than h, differed by 1.4e-6 in u between 1 and
# 2 ranks, 4.6e-7 on the monolithic step: not resolved, docs/dlm.md)
@pytest.mark.parametrize("case,route,layout", [("2d", "saddle", "dissertation"), ("2d", "uzawa", "dissertation"),
                                               ("3d", "saddle", "dissertation"), ("2d", "saddle", "hat-inset")])
def test_serial_equals_two_ranks(tmp_path, case, route, layout):
    run_script(MPI_SCRIPT, tmp_path, ranks=1, args=(case, route, layout))
    run_script(MPI_SCRIPT, tmp_path, ranks=2, args=(case, route, layout))
    a = json.loads((tmp_path / "out_1.json").read_text())
    b = json.loads((tmp_path / "out_2.json").read_text())
    assert a["n"] == b["n"]
    for key in ("u", "F", "T", "lam"):
        x, y = np.array(a[key]), np.array(b[key])
        rel = np.abs(x - y).max() / np.abs(x).max()
        print(case, route, key, "relative difference", rel)
        assert rel < 1e-10, (case, route, key, rel)


# ------------------------------------------------------------------------------------------------
# The monolithic step with obstacles at the semi-implicit coupling's time steps (issue 26, item 2)
# ------------------------------------------------------------------------------------------------


@functools.lru_cache(maxsize=None)
def _constricted_lattice(d, h, weights):
    if d == 2:
        s = _channel_2d_lattice(h)
    else:
        s = FluidSystem(box((10, 10, 50), h, origin_um=(-5, -5, 0)), FLUID,
                        FlowConditions(periodic=(2,), walls=[Wall(("xmin", "xmax", "ymin", "ymax"))],
                                       body_forces=[BodyForce((0, 0, G))]))
    return s, PointConstraints(s, ConstrictedChannel(d), boundary_weights=weights)


@pytest.mark.parametrize("d,h,weights", [(2, 0.5, "p1"), (3, 1.25, "p1"), (2, 0.5, "tensor"),
                                         pytest.param(3, 1.25, "tensor", marks=pytest.mark.heavy)])  # (18 s at load 10)
def test_monolithic_step_holds_the_obstacle_at_large_dt(d, h, weights):
    """Backward-Euler saddle points with the multipliers (MonolithicStokes) at Δt = 1e-5 and
    1e-4 s, 10²-10⁴ times the viscous time ρh²/μ: the velocity at the points of Λ_h is zero to the
    direct solver's round-off after every step, and the constrained steady Stokes solution is the
    step's fixed point (started there, three steps stay on it)."""
    from rbc_fem.fluid.monolithic import MonolithicStokes

    s, pc = _constricted_lattice(d, h, weights)
    u_st, _ = StokesSolver(s, constraints=pc).solve(None)
    ref = np.abs(u_st.getArray()).max()
    for dt in (1e-5, 1e-4):
        fl = MonolithicStokes(s, dt, constraints=pc)
        u_st.copy(fl.u)
        worst = 0.0
        for _ in range(3):
            fl.step()
            worst = max(worst, pc.max_violation(fl.u) / fl.u.norm(PETSc.NormType.INFINITY))
        gap = np.abs(fl.u.getArray() - u_st.getArray()).max() / ref
        print(f"{d}D h = {h} µm, {weights}, Δt = {dt:g} s: max |u(x_i)| / max |u| = {worst:.1e}, "
              f"|u - u_Stokes| / max |u_Stokes| = {gap:.1e}")
        assert worst < 1e-11
        assert gap < 1e-8  # (3D: 1.3e-9, the saddle point's conditioning)


@pytest.mark.parametrize("solve", ["direct", "krylov"])
def test_semi_implicit_2d_on_the_monolithic_step_next_to_a_dlm_disc(solve):
    """The 2D twin of tests/test_ib_implicit_3d.py::test_semi_implicit_3d_next_to_a_dlm_ball: the
    biconcave cell beside a disc obstacle in shear, semi-implicit on the monolithic step at
    Δt = 1e-5 s (300x the explicit limit 3.3e-8 s): area within 0.1 %, the fluid held at the disc's
    points to round-off after every step, the membrane kept out of the disc; both solves of the
    coupling (MUMPS's selected inverse block, GMRES on the mobility)."""
    from rbc_fem.fluid.monolithic import MonolithicStokes
    from rbc_fem.ib.implicit import SemiImplicitIB
    from rbc_fem.membrane import Ring2DParameters, get_rest_shape

    uw = 3e-3
    s = FluidSystem(rectangle(24, 12, 0.25, origin_um=(-12, -6)), FLUID,
                    FlowConditions(periodic=(0,), walls=[Wall(("ymax",), (uw, 0)), Wall(("ymin",), (-uw, 0))]))
    cons = PointConstraints(s, [Disc((6.5, 0.0), 1.5)], boundary_weights="tensor")
    rest = get_rest_shape(Ring2DParameters(alpha=1.0), 0.481)
    m = rest.model()
    fl = MonolithicStokes(s, 1e-5, constraints=cons)
    fl.set_velocity(lambda x: np.vstack([uw / 6e-6 * x[1], 0 * x[0]]))
    ib = SemiImplicitIB(fl, m, rest.X, solve=solve)
    held = 0.0
    for _ in range(8):
        ib.step()
        held = max(held, cons.max_violation(fl.u) / uw)
    area = m.area(ib.X) / m.area(rest.X) - 1
    gap = np.min(np.hypot(ib.X[:, 0] - 6.5e-6, ib.X[:, 1])) - 1.5e-6
    print(f"solve {ib.solve}: area {area:.2e}, max |u(x_i)| / wall speed {held:.1e}, gap {gap * 1e6:.3f} µm, "
          f"centroid {ib.X.mean(axis=0) * 1e6} µm")
    assert ib.solve == solve, ib.solve_note
    assert np.all(np.isfinite(ib.X)) and abs(area) < 1e-3
    assert held < 1e-10 and gap > 0.25e-6


# ------------------------------------------------------------------------------------------------
# The hat rows of the points of ∂ω and the "hat-inset" layout (issue 26, item 2: the DLM's drag and lift)
# ------------------------------------------------------------------------------------------------


def test_tensor_rows_reproduce_bilinear_fields_and_inset_moves_the_points():
    """boundary_weights = "tensor": each row of a point of ∂ω holds the 2^d bilinear hat weights
    of its lattice square (sum 1; C u = u(x_i) exactly for u bilinear on every lattice square, as
    a + b x + c y + e x y); boundary_inset moves the points h/2 into ω; on a gmsh mesh "tensor" is
    refused with the reason."""
    s = _channel_2d_lattice(0.5)
    pc = PointConstraints(s, Disc((25.0, 0.3), 2.1), boundary_weights="tensor")
    rows, cols, vals = pc._triplets
    bnd = pc.kind == 1
    per_row = np.bincount(rows - pc.offset, minlength=pc.n_local)
    assert np.all(per_row[bnd] <= 4) and np.all(per_row[bnd] >= 1)
    assert np.allclose(np.bincount(rows - pc.offset, weights=vals, minlength=pc.n_local), 1.0, atol=1e-13)
    f = lambda x: np.vstack([1 + 2e5 * x[0] - 3e5 * x[1] + 4e10 * x[0] * x[1], 0.5 - 1e11 * x[0] * x[1]])  # noqa: E731
    assert np.abs(pc.evaluate(s.from_callable(f)) - f(pc.points.T).T).max() < 1e-9
    pi = PointConstraints(s, Disc((25.0, 0.3), 2.1), layout="hat-inset")
    r = np.hypot(pi.points[pi.kind == 1, 0] - 25e-6, pi.points[pi.kind == 1, 1] - 0.3e-6)
    assert np.allclose(r, 2.1e-6 - 0.25e-6, rtol=0, atol=1e-12)
    assert pi.margin == pytest.approx(0.5e-6) and pi.boundary_weights == "tensor"
    sg = FluidSystem(rectangle_gmsh(20, 10, 1.0, origin_um=(0, -5), periodic_axes=(0,), comm=MPI.COMM_SELF), FLUID,
                     FlowConditions(periodic=(0,), walls=[Wall(("ymin", "ymax"))]))
    with pytest.raises(ValueError, match="uniform lattice"):
        PointConstraints(sg, Disc((10.0, 0.0), 2.0), layout="hat-inset")
    with pytest.raises(ValueError, match="layout"):
        PointConstraints(s, Disc((25.0, 0.3), 2.1), layout="best")


def test_hat_inset_layout_disc_drag_within_one_percent_and_no_spurious_lift():
    """The centred disc in the periodic channel (Stokes, D/h = 16; the lift is 0 by symmetry):
    layout "hat-inset" gives the drag within 1 % of the body-fitted answer (measured -0.66 %; the
    dissertation layout +2.6 %) and a spurious lift below 3e-3 of the drag (measured 1.8e-3;
    the dissertation layout's P1 rows 1.5e-2). docs/dlm.md has D/h = 32 and the cylinder channel."""
    h = 0.25
    Db = _bodyfitted_drag(h)
    out = {}
    for layout in ("dissertation", "hat-inset"):
        s = FluidSystem(rectangle(DISC["L"], DISC["W"], h, origin_um=(0, -5)), FLUID,
                        FlowConditions(periodic=(0,), walls=[Wall(("ymin", "ymax"))], body_forces=[BodyForce((G, 0))]))
        pc = PointConstraints(s, Disc(DISC["c"], DISC["r"]), layout=layout)
        u, _ = StokesSolver(s, constraints=pc).solve(None)
        F = pc.hydrodynamic(0.0)[0][0]
        out[layout] = (F[0] / Db[0] - 1, abs(F[1] / F[0]), pc.max_violation(u) / u.norm(PETSc.NormType.INFINITY))
        print(f"{layout}: drag error {out[layout][0]:+.4f}, |lift / drag| {out[layout][1]:.1e}, "
              f"slip {out[layout][2]:.1e}")
    assert abs(out["hat-inset"][0]) < 0.01 and out["hat-inset"][1] < 3e-3 and out["hat-inset"][2] < 1e-11
    assert out["dissertation"][0] > 0.02 and out["dissertation"][1] > 1e-2  # what the layout fixes


def test_a_scene_chooses_the_dlm_layout():
    """``numerics.dlm_layout`` reaches PointConstraints: the hat-inset layout holds fewer lattice
    nodes (only those deeper than h) than the dissertation's for the same disc."""
    from rbc_fem.scene import validate
    from rbc_fem.simulation import Simulation

    def points(layout):
        doc = {"domain": {"size_um": [8.0, 4.0], "h_um": 0.25}, "flow": {"kind": "poiseuille", "u_max": 1e-3},
               "obstacles": [{"kind": "disc", "center_um": [4.0, 2.0], "radius_um": 1.0}],
               "numerics": {"dlm_layout": layout}, "time": {"dt": 1e-6, "t_end": 1e-5}}
        sim = Simulation(validate(doc, "layout"))
        return sim.constraints.layout, sim.constraints.n_nodes_global
    (a, na), (b, nb) = points("dissertation"), points("hat-inset")
    assert (a, b) == ("dissertation", "hat-inset") and nb < na
