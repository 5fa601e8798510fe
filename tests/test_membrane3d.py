"""The 3D spring network of §2.2 (2.17)-(2.22), its rest shape (§4.1) and the stretching test
(§4.2.1): derivatives against finite differences, invariances, the Gauss–Newton Hessian, the
rest shape's volume/area and stress-freeness, and the stretching test's trends."""

import math

import numpy as np
import pytest

from rbc_fem.membrane.base import Membrane
from rbc_fem.membrane.network3d import (TERMS_3D, Network3DParameters, SpringNetwork3D,
                                        orient_hinges)
from rbc_fem.membrane.rest_shape3d import get_rest_shape_3d, shape_measures
from rbc_fem.membrane.sphere import hinges, sphere_mesh
from rbc_fem.membrane.stretching import (diameters, end_nodes, stretch, stretch_dynamic,
                                         stretch_load, stretching_curve)

ALPHAS = (0.0, 0.3, 1.0)


@pytest.fixture(scope="module")
def mesh1():
    return sphere_mesh(1)


@pytest.fixture(scope="module")
def deformed(mesh1):
    """A level-1 network whose memory is an oblate random shape, and a state X off it (every
    term of (2.17)-(2.21) is stressed there: lengths, angles, areas and the volume differ)."""
    rng = np.random.default_rng(7)
    net = SpringNetwork3D(mesh1.X, mesh1.triangles)
    Xs = net.X_sphere
    memory = Xs * np.array([1.0, 1.0, 0.7]) + 0.05e-6 * rng.standard_normal(Xs.shape)
    X = memory + 0.1e-6 * rng.standard_normal(Xs.shape)
    return net.with_memory(memory), X


def rigid_motions(X):
    n = len(X)
    out = []
    for a in range(3):
        u = np.zeros((n, 3))
        u[:, a] = 1.0
        w = np.zeros(3)
        w[a] = 1.0
        out += [u.ravel() / math.sqrt(n), (np.cross(w, X) / np.linalg.norm(np.cross(w, X))).ravel()]
    return out


def test_parameters_defaults_and_validation():
    p = Network3DParameters()
    assert (p.k_l, p.k_b, p.k_A, p.k_a, p.k_V, p.V_t, p.sphere_area) == \
        (7.5e-6, 6e-18, 5e-3, 1e-2, 50.0, 94e-18, 135e-12)
    assert p.sphere_radius == pytest.approx(3.2777e-6, rel=1e-4)
    with pytest.raises(ValueError, match="k_l"):
        Network3DParameters(k_l=-1.0)
    with pytest.raises(ValueError, match="alpha"):
        Network3DParameters(alpha=float("nan"))


def test_protocol_and_reference(mesh1):
    net = SpringNetwork3D(mesh1.X, mesh1.triangles)
    assert isinstance(net, Membrane)
    assert net.dim == 3 and net.n_nodes == 50 and net.cells.shape == (96, 3)
    assert net.area(net.X_sphere) == pytest.approx(135e-12, rel=1e-14, abs=0)   # scaled to 135 µm²
    assert net.C_bend == pytest.approx(6e-18 * 144 / (2 * net.l_S.sum()))
    th = net.angles(net.X_sphere)
    assert np.all(th > 0)                                              # convex: θ > 0
    e = net.energies(net.X_sphere)
    assert e["stretch"] == e["local_area"] == e["global_area"] == 0.0 and e["bend"] > 0
    # B = E_b(sphere)/(8π) near the equilateral estimate k_b/(8√3)
    assert net.bending_modulus == pytest.approx(6e-18 / (8 * math.sqrt(3)), rel=0.1)
    assert set(net.invariants(net.X_sphere)) == {"volume", "area"}


def test_hinge_orientation_checked(mesh1):
    T = np.array(mesh1.triangles)
    e, o = hinges(T)
    H = orient_hinges(T, e, o[:, ::-1])          # either order of the opposite nodes
    assert np.array_equal(H, orient_hinges(T, e, o))
    bad = T.copy()
    bad[0] = bad[0, ::-1]
    with pytest.raises(ValueError, match="orient|closed"):
        orient_hinges(bad, e, o)


@pytest.mark.parametrize("alpha", ALPHAS)
def test_forces_match_finite_differences(deformed, alpha):
    """-F of every term against central differences of its energy, every dof."""
    net, X = deformed
    net = net.with_alpha(alpha)
    G = net.gradients_by_term(X)
    h = 1e-7 * float(np.mean(net.l_S))
    for term in TERMS_3D:
        fd = np.zeros(X.size)
        for i in range(X.size):
            d = np.zeros(X.size)
            d[i] = h
            d = d.reshape(X.shape)
            fd[i] = (net.energies(X + d)[term] - net.energies(X - d)[term]) / (2 * h)
        err = np.max(np.abs(fd - G[term].ravel())) / np.max(np.abs(G[term]))
        assert err < 1e-6, (term, alpha, err)
    # the one-pass force kernel is the sum of the terms
    F = net.forces(X)
    assert np.max(np.abs(F + sum(G.values()))) < 1e-13 * np.max(np.abs(F))


@pytest.mark.parametrize("alpha", (0.0, 1.0))
def test_exact_hessian_matches_finite_differences_of_forces(deformed, alpha):
    net, X = deformed
    net = net.with_alpha(alpha)
    h = 1e-6 * float(np.mean(net.l_S))
    for term in TERMS_3D:
        H = net.hessian(X, terms=(term,)).toarray()
        fd = np.zeros_like(H)
        for i in range(X.size):
            d = np.zeros(X.size)
            d[i] = h
            d = d.reshape(X.shape)
            fd[:, i] = (net.gradients_by_term(X + d)[term] - net.gradients_by_term(X - d)[term]
                        ).ravel() / (2 * h)
        err = np.max(np.abs(fd - H)) / np.max(np.abs(H))
        assert err < 1e-6, (term, alpha, err)
        assert np.max(np.abs(H - H.T)) <= 1e-14 * np.max(np.abs(H))
    Hall = net.hessian(X, terms="all")
    V = np.random.default_rng(1).standard_normal(X.shape)
    hv = net.hessian_vector(X, V)
    assert np.max(np.abs(hv.ravel() - Hall @ V.ravel())) < 1e-12 * np.max(np.abs(hv))


@pytest.mark.parametrize("alpha", ALPHAS)
def test_gauss_newton_psd_and_zero_on_rigid_motions(deformed, alpha):
    net, X = deformed
    net = net.with_alpha(alpha)
    for terms in (net.stiff_terms, "all"):
        H = net.hessian(X, terms=terms, psd=True)
        Hd = H.toarray()
        assert np.max(np.abs(Hd - Hd.T)) <= 1e-14 * np.max(np.abs(Hd))
        ev = np.linalg.eigvalsh(Hd)
        assert ev[0] > -1e-12 * ev[-1], (terms, ev[0], ev[-1])
        for u in rigid_motions(X):
            assert np.linalg.norm(H @ u) < 1e-10 * ev[-1], terms
    # the exact Hessian annihilates translations (forces are translation invariant)
    He = net.hessian(X, terms="all")
    for u in rigid_motions(X)[0::2]:
        assert np.linalg.norm(He @ u) < 1e-10 * abs(He).max()


def test_energies_invariant_and_no_net_force_or_torque(deformed):
    net, X = deformed
    net = net.with_alpha(0.3)
    a, b = 0.7, -1.2
    Ra = np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])
    Rb = np.array([[math.cos(b), 0, math.sin(b)], [0, 1, 0], [-math.sin(b), 0, math.cos(b)]])
    Y = X @ (Ra @ Rb).T + np.array([3e-6, -2e-6, 5e-6])
    e0, e1 = net.energies(X), net.energies(Y)
    for k in e0:
        assert e1[k] == pytest.approx(e0[k], rel=1e-10, abs=1e-30), k
    for F in net.forces_by_term(X).values():
        scale = np.max(np.abs(F)) * np.max(np.abs(X))
        assert np.max(np.abs(F.sum(axis=0))) < 1e-12 * np.max(np.abs(F))
        assert np.max(np.abs(np.cross(X, F).sum(axis=0))) < 1e-12 * scale


def test_memory_is_stationary(deformed):
    """At the memory shape the α-sums of (2.17)-(2.18) are at their minimum (zero force)."""
    net, _ = deformed
    X = net.X_sphere * np.array([1.0, 1.0, 0.8])
    m = net.with_memory(X)
    d = m.with_alpha(1.0).gradients_by_term(X)["stretch"] - m.with_alpha(0.0).gradients_by_term(X)["stretch"]
    assert np.max(np.abs(d)) < 1e-12 * np.max(np.abs(m.gradients_by_term(X)["stretch"]))


@pytest.fixture(scope="module")
def rest1(tmp_path_factory):
    return get_rest_shape_3d(1, cache_dir=tmp_path_factory.mktemp("rest3d"))


def test_rest_shape_volume_area_and_biconcavity(rest1):
    d = rest1.diagnostics
    p = rest1.params
    m = rest1.model(0.0)
    assert abs(m.volume(rest1.X) / p.V_t - 1) < 1e-3
    assert abs(m.area(rest1.X) / p.sphere_area - 1) < 1e-3
    assert d["volume_penalty_only"] > p.V_t            # the bare penalty stops above V_t
    s = shape_measures(rest1.X, rest1.triangles)
    assert s["dimple_thickness"] < 0.8 * s["max_thickness"]          # biconcave
    assert 0.4 < s["max_thickness_radius_rel"] < 0.95
    assert 7.0e-6 < s["diameter"] < 9.0e-6
    assert np.any(m.angles(rest1.X) < 0)                             # concave dimples


def test_rest_shape_stress_free_for_every_alpha(rest1, tmp_path):
    tol = 1e-6 * rest1.params.k_l * float(np.mean(rest1.model().l_S))   # ~ 1e-17 N at level 1
    for alpha in ALPHAS:
        F = rest1.model(alpha).forces(rest1.X)
        assert np.max(np.abs(F)) < tol, (alpha, np.max(np.abs(F)), tol)
    again = get_rest_shape_3d(1, cache_dir=rest1.path.parent)         # from the cache
    assert again.from_cache and np.array_equal(again.X, rest1.X)


def test_stretching_monotone_and_conserving(rest1):
    model = rest1.model(0.0)
    neg, pos = end_nodes(rest1.X)
    assert len(neg) == len(pos) == 2                                  # 5 % of 50
    load = stretch_load(rest1.X, 100e-12)
    assert np.sum(load[:, 0][load[:, 0] > 0]) == pytest.approx(50e-12)   # F/2 per end
    assert np.sum(stretch_load(rest1.X, 100e-12, "per_end")[pos, 0]) == pytest.approx(100e-12)
    pts = stretching_curve(model, rest1.X, (0, 40, 80, 120))
    DA = [p.D_A for p in pts]
    DT = [p.D_T for p in pts]
    assert DA[0] == pytest.approx(diameters(rest1.X)[0], rel=1e-6)
    assert all(b > a for a, b in zip(DA, DA[1:])) and all(b < a for a, b in zip(DT, DT[1:]))
    for p in pts:
        # level 1 is the softest mesh: 0.3 % volume change at 40 pN (levels 2-4: see the demo)
        assert abs(p.volume_change) < 1e-2 and abs(p.area_change) < 1e-3 and p.local_area_change < 0.05
    # the convention: F per end equals 2F under the dissertation's F/2 per end
    q = stretch(model, rest1.X, 40e-12, "per_end", X0=pts[2].X)
    assert q.D_A == pytest.approx(pts[2].D_A, rel=1e-6)
    # the damped dynamics comes to the same equilibrium
    dyn, hist = stretch_dynamic(model, rest1.X, 80e-12)
    assert dyn.D_A == pytest.approx(pts[2].D_A, rel=1e-5) and dyn.D_T == pytest.approx(pts[2].D_T, rel=1e-5)
    with pytest.raises(ValueError, match="convention"):
        stretch_load(rest1.X, 1e-12, "both")


def test_shape_measures_of_a_sphere_and_the_trust_krylov_route(rest1):
    """thickness_profile of the level-3 sphere against 2√(R² - r²) (to the mesh's chord error), and
    scipy's trust-krylov reaching the Newton route's equilibrium from a perturbed rest shape."""
    from rbc_fem.membrane.rest_shape3d import EquilibriumSolver, minimise_energy, thickness_profile

    m = sphere_mesh(3)
    R = float(np.linalg.norm(m.X[0]))
    r = np.linspace(0.0, 0.8 * R, 9)
    h = thickness_profile(m.X, m.triangles, r)
    assert np.max(np.abs(h - 2 * np.sqrt(R * R - r * r))) < 0.01 * R
    s = shape_measures(m.X, m.triangles)
    assert s["diameter"] == pytest.approx(2 * R, rel=1e-12) and s["dimple_thickness"] == pytest.approx(2 * R, rel=0.01)
    model = rest1.model(0.3)
    X0 = rest1.X + 0.02e-6 * np.random.default_rng(3).standard_normal(rest1.X.shape)
    Xk, info = minimise_energy(model, X0, solver=EquilibriumSolver(method="trust-krylov"))
    Xn, _ = minimise_energy(model, X0)
    assert info["residual_force"] < info["residual_tol"]
    assert np.max(np.abs(Xk - Xn)) < 1e-4 * 1e-6
    with pytest.raises(ValueError, match="method"):
        EquilibriumSolver(method="bfgs")
