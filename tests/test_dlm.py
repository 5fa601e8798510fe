"""Fictitious-domain obstacles by point multipliers, §2.3.6, (2.79)-(2.82): geometry, Λ_h, C,
constraint satisfaction in the Lie scheme (both routes), no flow through blockages, DLM against
body-fitted gmsh meshes (2D and 3D constricted channel of §4.5, a disc's drag), serial ≡ 2 ranks.

Measured here (serial, this machine; printed by the tests):

* constraint violation after 10 Lie steps: 1.6e-14 of max|u| (saddle), 7.7e-13 (Uzawa);
* no flow: through a wall-to-wall band ≤ 1.1e-10 of the open channel's flux; the share of the flux
  inside the constriction's blockage (57 sections) 9.0e-3, 2.7e-3 at h = 0.5, 0.25 µm;
* 2D constricted channel, DLM lattice vs body-fitted at the same h = 0.5, 0.25, 0.125 µm: flux
  7.8e-2, 4.3e-2, 2.4e-2 (rates 0.86, 0.82); throat u_max 7.0e-2, 4.0e-2, 2.3e-2 (0.81, 0.80);
  profiles (relative L², worst of three sections) 7.8e-2, 4.3e-2, 2.7e-2 (0.85, 0.68);
* 3D channel, h = 1.25, 0.625 µm: flux 6.6e-2, 4.8e-2; throat u_max 1.6e-1, 5.6e-2; profiles
  7.9e-2, 5.0e-2;
* disc drag, DLM vs body-fitted: 2.6 %, 1.3 % at h = 0.25, 0.125 µm (rate 1.0; 5.5 % at 0.5,
  0.65 % at 0.0625 in a separate run);
* the Lie scheme's steady state tends to the monolithic DLM solution as Δt^(1/2) (0.87, 0.36,
  0.17 at Δt = 4, 1, 0.25 µs): the projection step ignores the obstacle and leaves a slip
  O(Δt ∇p/ρ) that the diffusion step removes in a layer √(νΔt);
* serial vs 2 ranks after 6 steps: ≤ 7.4e-14 (velocity), ≤ 2.2e-12 (multipliers).
"""

from __future__ import annotations

import functools
import json

import numpy as np
import pytest

from rbc_fem._dolfinx import MPI, PETSc, dolfinx
from rbc_fem.domain import (box, channel_wall_um, constricted_channel_2d, constricted_channel_3d, rectangle,
                            rectangle_gmsh, rectangle_with_disc_gmsh)
from rbc_fem.fluid import BodyForce, FlowConditions, FluidSystem, LieSplitting, Wall
from rbc_fem.fluid.dlm import (Ball, ConstrictedChannel, Cylinder, Disc, FunctionObstacle, PointConstraints,
                               PointEvaluator)
from rbc_fem.fluid.stokes import StokesSolver
from rbc_fem.params import FluidParameters

from conftest import rates, run_script

UM = 1e-6
FLUID = FluidParameters()
G = 1e5  # N/m³: body force along the channel (a pressure gradient of 0.1 Pa/µm)


def _channel_2d_lattice(h, walls=None, body=(G, 0.0)):
    walls = walls if walls is not None else [Wall(("ymin", "ymax"))]
    return FluidSystem(rectangle(50, 10, h, origin_um=(0, -5)), FLUID,
                       FlowConditions(periodic=(0,), walls=walls, body_forces=[BodyForce(body)]))


# ------------------------------------------------------------------------------------------------
# Geometry
# ------------------------------------------------------------------------------------------------


def _brute_distance_to_walls(sy_um):
    """Distance (µm) to the interface of eq. (4.4) by brute force on a 2e5-point sampling."""
    s = np.linspace(10, 40, 200001)
    y1 = channel_wall_um(np.clip(s, 10, 40))
    step = np.stack([np.full(20001, 40.0), np.linspace(channel_wall_um(40.0), -5, 20001)], axis=1)
    curve = np.vstack([np.stack([s, y1], axis=1), step])
    curve = np.vstack([curve, curve * [1, -1]])
    from scipy.spatial import cKDTree

    return cKDTree(curve).query(sy_um)[0]


def test_constriction_signed_distance_and_boundary_points():
    ob = ConstrictedChannel(2)
    ob.prepare(np.array([0, -5]) * UM, np.array([50, 5]) * UM, 0.25 * UM)
    rng = np.random.default_rng(1)
    x = np.column_stack([rng.uniform(0, 50, 4000), rng.uniform(-5, 5, 4000)])
    phi = ob.signed_distance(x * UM) / UM
    y1 = channel_wall_um(x[:, 0])
    inside = (x[:, 1] < y1) | (x[:, 1] > -y1)
    assert np.array_equal(phi < 0, inside)
    near = np.abs(phi) < 3  # the brute-force sampling is accurate near the interface
    err = np.abs(np.abs(phi[near]) - _brute_distance_to_walls(x[near])).max()
    print("signed distance error vs brute force (µm)", err)
    assert err < 2e-4
    P = ob.boundary_points(0.25 * UM) / UM
    assert np.abs(ob.signed_distance(P * UM)).max() < 1e-9 * UM  # on ∂ω
    gaps = np.linalg.norm(np.diff(P[: np.argmax(np.diff(P[:, 1]) > 3)], axis=0), axis=1)  # lower wall
    assert 0.2 < gaps.min() and gaps.max() < 0.3
    assert np.any(np.all(np.isclose(P, [40.0, channel_wall_um(40.0)]), axis=1))  # the corner of the step
    # 3D: the same interface, extruded along x
    ob3 = ConstrictedChannel(3)
    ob3.prepare(np.array([-5, -5, 0]) * UM, np.array([5, 5, 50]) * UM, 0.25 * UM)
    x3 = np.column_stack([rng.uniform(-5, 5, x.shape[0]), x[:, 1], x[:, 0]])
    assert np.allclose(ob3.signed_distance(x3 * UM), phi * UM, atol=1e-15)


@pytest.mark.parametrize("kind", ["signed_distance", "levelset", "indicator"])
def test_function_obstacle_kinds(kind):
    c, r = np.array([3.0, 1.0]) * UM, 1.3 * UM
    f = {"signed_distance": lambda x: np.hypot(x[0] - c[0], x[1] - c[1]) - r,
         "levelset": lambda x: ((x[0] - c[0]) ** 2 + (x[1] - c[1]) ** 2) / r**2 - 1.0,
         "indicator": lambda x: np.hypot(x[0] - c[0], x[1] - c[1]) < r}[kind]
    ob = FunctionObstacle(f, kind=kind)
    h = 0.25 * UM
    ob.prepare(np.array([0, -2]) * UM, np.array([6, 4]) * UM, h)
    P = ob.boundary_points(h)
    on = np.abs(np.linalg.norm(P - c, axis=1) - r)
    gaps = np.linalg.norm(P[:, None] - P[None], axis=2) + np.eye(len(P))
    assert on.max() < 1e-9 * UM and gaps.min() > 0.99 * h and len(P) >= 2 * np.pi * r / (2 * h)
    x = np.random.default_rng(0).uniform([0, -2], [6, 4], (3000, 2)) * UM
    exact = np.linalg.norm(x - c, axis=1) - r
    err = np.abs(ob.signed_distance(x) - exact)[np.abs(exact) < 2 * h].max()
    print(kind, "distance error / h", err / h)
    assert err < (1e-12 if kind == "signed_distance" else 0.08) * h  # 0.6 h / q, q = 8


def test_bad_parameters_raise_clear_errors():
    s = _channel_2d_lattice(1.0)
    cases = [
        (lambda: Disc((1, 2), -1.0), "radius_um"),
        (lambda: Disc((1, 2, 3), 1.0), "center_um"),
        (lambda: Cylinder((0, 0, 0), 1.0, axis=3), "axis"),
        (lambda: ConstrictedChannel(4), "dim"),
        (lambda: FunctionObstacle(lambda x: x[0], kind="mask"), "kind"),
        (lambda: PointConstraints(s, []), "obstacles"),
        (lambda: PointConstraints(s, Ball((0, 0, 0), 1.0)), "3D"),
        (lambda: PointConstraints(s, ConstrictedChannel(2), margin=-1e-7), "margin"),
        (lambda: PointConstraints(s, ConstrictedChannel(2), boundary_spacing=0.0), "boundary_spacing"),
        (lambda: PointConstraints(s, ConstrictedChannel(2), route="lu"), "route"),
        (lambda: PointConstraints(s, ConstrictedChannel(2), min_free_weight=1.5), "min_free_weight"),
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
from rbc_fem.fluid.dlm import ConstrictedChannel, Disc, PointConstraints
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
pc = PointConstraints(s, obs, route=route)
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
@pytest.mark.parametrize("case,route", [("2d", "saddle"), ("2d", "uzawa"), ("3d", "saddle")])
def test_serial_equals_two_ranks(tmp_path, case, route):
    run_script(MPI_SCRIPT, tmp_path, ranks=1, args=(case, route))
    run_script(MPI_SCRIPT, tmp_path, ranks=2, args=(case, route))
    a = json.loads((tmp_path / "out_1.json").read_text())
    b = json.loads((tmp_path / "out_2.json").read_text())
    assert a["n"] == b["n"]
    for key in ("u", "F", "T", "lam"):
        x, y = np.array(a[key]), np.array(b[key])
        rel = np.abs(x - y).max() / np.abs(x).max()
        print(case, route, key, "relative difference", rel)
        assert rel < 1e-10, (case, route, key, rel)


def test_obstacle_from_a_gmsh_mesh(tmp_path):
    """A disc meshed by gmsh gives the same constraint points (away from ∂ω) as the analytic Disc."""
    import gmsh

    from rbc_fem.fluid.dlm import Disc, PointConstraints, mesh_obstacle

    path = tmp_path / "disc.msh"
    gmsh.initialize()
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.model.add("disc")
        gmsh.model.occ.addDisk(0.0, 0.0, 0.0, 1.5, 1.5)
        gmsh.model.occ.synchronize()
        gmsh.model.addPhysicalGroup(2, [1], name="disc")
        gmsh.option.setNumber("Mesh.MeshSizeMax", 0.05)
        gmsh.model.mesh.generate(2)
        gmsh.write(str(path))
    finally:
        gmsh.finalize()
    ob = mesh_obstacle(path)
    x = np.zeros((3, 5))
    x[0] = [0.0, 1.4e-6, 1.6e-6, -1.0e-6, 0.0]
    x[1] = [0.0, 0.0, 0.0, -1.0e-6, 1.49e-6]
    assert ob.inside(x[:2].T).tolist() == [True, True, False, True, True]
    from rbc_fem.domain import rectangle
    from rbc_fem.fluid import FlowConditions, FluidSystem, Wall
    from rbc_fem.params import FluidParameters

    s = FluidSystem(rectangle(8, 6, 0.25, origin_um=(-4, -3)), FluidParameters(),
                    FlowConditions(periodic=(0,), walls=[Wall(("ymin", "ymax"))]))
    a = PointConstraints(s, [Disc((0, 0), 1.5)], boundary_points=False)
    b = PointConstraints(s, [ob], boundary_points=False)
    assert a.n_global == b.n_global > 0
    with pytest.raises(ValueError, match="accepted are 'um' and 'm'"):
        mesh_obstacle(path, unit="mm")
