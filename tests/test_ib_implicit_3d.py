"""The semi-implicit coupling in 3D: the same code with a triangulated membrane (issue 5, item 1:
"dimension-generic, so the 3D membrane plugs in unchanged").

The membrane is the test double of ``spring_sphere.py`` (edge springs on a subdivided
icosahedron) until the 3D membrane of Chapter 4 exists. Its stiffness k = 0.3 N/m (30x the
dissertation's local-area k_a = 1e-2 N/m of (2.19)) puts the explicit limit on the 8 µm box at
h = 1/2 µm at ≈ 4e-8 s (:func:`rbc_fem.ib.stability.explicit_dt_estimate`, calibrated in 3D with
this double: ``tests/test_ib_stability.py``).

The coupling needs K, the positive semi-definite Hessian it linearises the forces with, to vanish
on rigid motions: the Gauss–Newton part JᵀWJ of rotation-invariant quantities (lengths, angles,
areas) does, as in :meth:`rbc_fem.membrane.SpringRing2D.hessian`. A first version of the double
kept the geometric term of stretched edges, k(1 - L/l)(I - ttᵀ) where l > L: under tension it
resists rotation, and the sphere in shear (below, γ̇ = 2000 1/s) rotated 8.5 % slower at
Δt = 1.05e-5 s than at 1.05e-6 s (0.857 against 0.937 of γ̇/2); without it, 0.9463 against
0.9461."""

import numpy as np
import pytest

from rbc_fem.fluid.monolithic import MonolithicStokes
from rbc_fem.ib.implicit import SemiImplicitIB
from rbc_fem.ib.stability import explicit_dt_estimate, membrane_stiffness
from rbc_fem.params import FluidParameters

from conftest import rates, semi_implicit_vs_explicit, serial_and_two_ranks
from spring_sphere import RADIUS as R, EdgeSprings, enclosed_volume, icosphere, shear_box


def _cell(level=2, k=0.3):
    S, T = icosphere(level, R)
    model = EdgeSprings.on_sphere(S, T, k)
    a = 1.15  # a volume-preserving stretch along x: relaxes back to the sphere
    return S * np.array([a, a**-0.5, a**-0.5]), model, T


def _explicit_estimate(model, X, s):
    fp = FluidParameters()
    return explicit_dt_estimate(membrane_stiffness(model, X), s.domain.h, fp.rho, fp.mu, s.d)


def test_the_test_membrane_forces_and_hessian_are_derivatives():
    """F = -∇E and H = -∂F/∂X by central differences (the double must be right for the tests below
    to mean anything); the psd Hessian is positive semi-definite."""
    X, m, _ = _cell(level=1)
    rng = np.random.default_rng(3)
    X = X + 0.05 * R * rng.standard_normal(X.shape)
    eps = 1e-6 * R
    dX = rng.standard_normal(X.shape)
    dE = (m.energy(X + eps * dX) - m.energy(X - eps * dX)) / (2 * eps)
    assert abs(dE + np.sum(m.forces(X) * dX)) < 1e-7 * abs(dE)
    dF = (m.forces(X + eps * dX) - m.forces(X - eps * dX)) / (2 * eps)
    HdX = (m.hessian(X) @ dX.ravel()).reshape(X.shape)
    assert np.abs(dF + HdX).max() < 1e-6 * np.abs(HdX).max()
    lam = np.linalg.eigvalsh(m.hessian(X, psd=True).toarray())
    assert lam.min() > -1e-9 * lam.max()


def _rigid_motions(X):
    """Translations and (linearised) rotations about the centroid at X, (n·d, r) columns."""
    n, d = X.shape
    Y = X - X.mean(axis=0)
    cols = [np.tile(np.eye(d)[a], n) for a in range(d)]
    axes = [(0, 1)] if d == 2 else [(0, 1), (1, 2), (2, 0)]
    for a, b in axes:
        U = np.zeros_like(X)
        U[:, a], U[:, b] = -Y[:, b], Y[:, a]
        cols.append(U.reshape(-1))
    return np.stack(cols, axis=1)


def test_the_linearised_forces_leave_rigid_motions_alone():
    """K U = 0 for translations and rotations, for the 2D ring (all its terms) and the 3D double, at
    deformed, pre-stressed shapes: the implicit term -Δt K U must not brake a cell that rotates."""
    from rbc_fem.membrane import Ring2DParameters, get_rest_shape

    rng = np.random.default_rng(5)
    rest = get_rest_shape(Ring2DParameters(alpha=1.0), 0.481)
    X2 = rest.X * np.array([1.1, 0.9]) + 0.01 * 2.8e-6 * rng.standard_normal(rest.X.shape)
    X3, m3, _ = _cell()
    X3 = X3 + 0.01 * R * rng.standard_normal(X3.shape)
    for model, X, terms in [(rest.model(), X2, ("stretch", "bend", "area")), (m3, X3, ("stretch",))]:
        K = model.hessian(X, terms=terms, psd=True)
        Q = _rigid_motions(X)
        scale = abs(K).max() * np.abs(Q).max(axis=0)
        worst = (np.abs(K @ Q).max(axis=0) / scale).max()
        print(f"{X.shape[1]}D: max |K U| / (max|K| max|U|) over rigid motions {worst:.1e}")
        assert worst < 1e-12


@pytest.mark.heavy  # 22 s; the 2D convergence onto the explicit scheme stays in the default run
def test_semi_implicit_3d_reproduces_the_explicit_scheme_as_dt_goes_to_zero():
    """Node positions after T = 2 µs of a stretched sphere relaxing (k = 0.05 N/m), against the
    explicit scheme at Δt = 1.25e-9 s: first order in Δt (the 2D test's counterpart, Lie step,
    h = 1/2 µm; measured errors 1.0 %, 0.53 %, 0.28 % of the displacement, rates 0.94, 0.93)."""
    s = shear_box()
    X0, m, _ = _cell(k=0.05)
    dts = [5e-8, 2.5e-8, 1.25e-8]
    errs = semi_implicit_vs_explicit(s, m, X0, 2e-6, 1.25e-9, dts, rtol=1e-8, rtol_velocity=1e-8)
    print("3D semi-implicit vs explicit, relative position errors", errs, "rates", rates(dts, errs))
    assert rates(dts, errs)[-1] >= 0.9 and errs[-1] < 0.005


@pytest.mark.heavy  # 17 s; 250x in 3D also by the sphere in shear, which stays in the default run
def test_semi_implicit_3d_relaxes_stably_at_250x_the_explicit_limit():
    """The semi-implicit coupling (monolithic step, both solves) at 250x the explicit estimate (which
    is stable, and twice it is not: tests/test_ib_stability.py) relaxes the stretched sphere: energy
    down 100-fold, volume kept to 0.1 % (§4.2.1's bound for its level-2 cell), the two solves agreeing."""
    s = shear_box()
    X0, m, T = _cell()
    dt = 250 * _explicit_estimate(m, X0, s)
    X, E0 = {}, m.energy(X0)
    for solve in ("direct", "krylov"):
        ib = SemiImplicitIB(MonolithicStokes(s, dt), m, X0, solve=solve)
        for _ in range(30):
            ib.step()
        assert ib.solve == solve, ib.solve_note  # the route that ran, not only the one asked for
        X[solve] = ib.X
        vol = enclosed_volume(ib.X, T) / enclosed_volume(X0, T) - 1
        print(f"{solve}: dt = {dt:.2e} s, E/E0 {m.energy(ib.X) / E0:.2e}, volume {vol:.2e}, "
              f"blocks {ib.blocks_held}, products/step {ib.mobility_products / 30:.1f}")
        assert np.all(np.isfinite(ib.X)) and m.energy(ib.X) < 0.01 * E0 and abs(vol) < 1e-3
    assert np.abs(X["direct"] - X["krylov"]).max() < 1e-3 * R


@pytest.mark.parametrize("runs", [
    pytest.param(((250, "direct"), (250, "krylov")), id="250x"),
    pytest.param(((250, "direct"), (250, "krylov"), (50, "direct")), id="250x-and-50x", marks=pytest.mark.heavy)])
def test_semi_implicit_3d_sphere_in_shear_at_250x_the_explicit_limit(runs):
    """The stiff sphere in shear (γ̇ = 2000 1/s, 0.5 strain) spins like a rigid sphere: at 250x the
    explicit estimate (γ̇Δt = 0.02) with both solves, and (heavy tier: 5x the steps) at 50x, its
    rotation rate agrees to 0.1 % (measured: 0.9463, 0.9460 and 0.9457 of γ̇/2) and is that of a
    confined sphere, below γ̇/2 (walls 2.7 R from the centre, periodic images 5.3 R apart); volume
    within 0.1 %, edges within 0.2 % (measured 8e-4: Ca = μγ̇R/k = 1.2e-5), the centroid stays put."""
    g = 2000.0
    s = shear_box(shear_rate=g)
    S, T = icosphere(2, R)
    m = EdgeSprings.on_sphere(S, T, 0.3)
    est = _explicit_estimate(m, S, s)
    omega = {}
    for factor, solve in runs:
        dt = factor * est
        fl = MonolithicStokes(s, dt)
        fl.set_velocity(lambda x: np.vstack([g * x[1], 0 * x[0], 0 * x[0]]))
        ib = SemiImplicitIB(fl, m, S, solve=solve)
        for _ in range(int(np.ceil(0.5 / g / dt))):
            ib.step()
        assert ib.solve == solve, ib.solve_note
        Y = ib.X - ib.X.mean(axis=0)
        w = -np.sum(Y[:, 0] * ib.U[:, 1] - Y[:, 1] * ib.U[:, 0]) / np.sum(Y[:, 0] ** 2 + Y[:, 1] ** 2) / (g / 2)
        omega[factor, solve] = w
        vol = enclosed_volume(ib.X, T) / enclosed_volume(S, T) - 1
        strain = np.abs(np.linalg.norm(ib.X[m.edges[:, 1]] - ib.X[m.edges[:, 0]], axis=1) / m.L - 1).max()
        print(f"{factor}x {solve}: γ̇Δt = {g * dt:.3f}, ω / (γ̇/2) = {w:.4f}, volume {vol:.1e}, "
              f"edge strain {strain:.1e}, centroid {np.abs(ib.X.mean(axis=0)).max() / R:.1e} R")
        assert np.all(np.isfinite(ib.X)) and abs(vol) < 1e-3 and strain < 2e-3
        assert np.abs(ib.X.mean(axis=0)).max() < 1e-6 * R
    assert abs(omega[250, "direct"] - omega[250, "krylov"]) < 1e-3
    if (50, "direct") in omega:
        assert abs(omega[250, "direct"] / omega[50, "direct"] - 1) < 1e-3
    assert 0.9 < omega[runs[-1]] < 1.0


SCRIPT = r'''
import json, sys, numpy as np
sys.path.insert(0, sys.argv[1])
from rbc_fem._dolfinx import MPI
from rbc_fem.fluid.monolithic import MonolithicStokes
from rbc_fem.ib.implicit import SemiImplicitIB
from spring_sphere import RADIUS as R, EdgeSprings, icosphere, shear_box
S, T = icosphere(2, R)
m = EdgeSprings.on_sphere(S, T, 0.3)
g = 2000.0
fl = MonolithicStokes(shear_box(shear_rate=g), 1e-5)
fl.set_velocity(lambda x: np.vstack([g * x[1], 0 * x[0], 0 * x[0]]))
ib = SemiImplicitIB(fl, m, S * np.array([1.1, 1 / 1.1, 1.0]) + np.array([0.3e-6, 0.2e-6, -0.1e-6]),
                    rtol=1e-10, rtol_velocity=1e-10, preconditioner="columns")
for _ in range(4):
    ib.step()
if MPI.COMM_WORLD.rank == 0:
    json.dump(ib.X.tolist(), open(f"X_{MPI.COMM_WORLD.size}.json", "w"))
'''


@pytest.mark.mpi
@pytest.mark.heavy  # 25 s; serial = 2 ranks of the coupling stays in the default run in 2D
def test_semi_implicit_3d_serial_equals_two_ranks(tmp_path):
    """The 3D coupling (monolithic step; GMRES, the route on several ranks) on 2 ranks: an
    off-centre deformed sphere in shear, node positions after 4 steps equal to the serial run's
    (measured 2.7e-12 R, moved 0.25 R). With the exact columns as the preconditioner: with the
    tabulated one (3D's default, whose 2-rank run tests/test_cell3d_flow.py checks on the §4.1 cell
    to 2.8e-15) this membrane's runs differed by 1.1e-8 R at rtol 1e-10 — not explained yet."""
    from pathlib import Path

    a, b = serial_and_two_ranks(SCRIPT, tmp_path, args=(str(Path(__file__).parent),))
    d = np.abs(a - b).max() / R
    print("3D: max position difference / R", d, "displacement / R", np.abs(a - icosphere(2, R)[0]).max() / R)
    assert d < 1e-9


@pytest.mark.parametrize("solves", [pytest.param(("krylov",), id="krylov"),
                                    pytest.param(("direct", "krylov"), id="both", marks=pytest.mark.heavy)])
def test_semi_implicit_3d_next_to_a_dlm_ball(solves):
    """The sphere in shear (γ̇ = 2000 1/s, 250x the explicit estimate, 0.5 strain) one mesh size
    from a DLM ball (r = 0.8 µm, centred 2.8 µm above the sphere's centre), both solves: stable,
    volume within 0.1 %, the fluid held at the ball's points, the membrane kept out of the ball,
    the two solves agreeing (heavy tier: the default run takes GMRES, the route on several ranks, with the tabulated preconditioner); the ball deflects the cell (it moves against the flow above it)."""
    from rbc_fem.fluid.dlm import PointConstraints
    from rbc_fem.fluid.obstacles import Ball

    g, c = 2000.0, np.array([0.0, 2.8e-6, 0.0])
    s = shear_box(shear_rate=g)
    cons = PointConstraints(s, [Ball(c * 1e6, 0.8)])
    S, T = icosphere(2, R)
    m = EdgeSprings.on_sphere(S, T, 0.3)
    dt = 250 * _explicit_estimate(m, S, s)
    X = {}
    for solve in solves:
        fl = MonolithicStokes(s, dt, constraints=cons)
        fl.set_velocity(lambda x: np.vstack([g * x[1], 0 * x[0], 0 * x[0]]))
        ib = SemiImplicitIB(fl, m, S, solve=solve)
        for _ in range(int(np.ceil(0.5 / g / dt))):
            ib.step()
        assert ib.solve == solve, ib.solve_note
        X[solve] = ib.X
        vol = enclosed_volume(ib.X, T) / enclosed_volume(S, T) - 1
        held = cons.max_violation(fl.u) / (g * 4e-6)
        gap = np.linalg.norm(ib.X - c, axis=1).min() - 0.8e-6
        xc = ib.X.mean(axis=0)
        print(f"{solve}: volume {vol:.1e}, max |u| at the ball's points {held:.1e} of the wall speed, "
              f"gap {gap * 1e6:.3f} µm, centroid {xc * 1e6} µm")
        assert np.all(np.isfinite(ib.X)) and abs(vol) < 1e-3
        assert held < 1e-8 and gap > 0.25e-6
        assert xc[0] < -0.1e-6  # held back by the ball (pushed along -x by the flow below it)
    if len(X) == 2:
        assert np.abs(X["direct"] - X["krylov"]).max() < 1e-3 * R
