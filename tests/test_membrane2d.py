"""The 2D spring-ring membrane (§2.1, eqs. (2.6)-(2.10)) and its rest shape: pure numpy/scipy."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from rbc_fem.membrane import (TERMS, RestShapeSolver, Ring2DParameters, SpringRing2D, circle,
                              get_rest_shape, rest_shape_cache_dir, signed_area, turning_angles)

P = Ring2DParameters()
R0, N = P.R0, P.N
PHI = 2.0 * np.pi * np.arange(N) / N


def perturbed_ellipse(seed=1, amp=0.01):
    rng = np.random.default_rng(seed)
    X = np.column_stack([1.3 * R0 * np.cos(PHI), 0.7 * R0 * np.sin(PHI)])
    return X + amp * R0 * rng.standard_normal((N, 2))


def other_shape():
    """A non-symmetric reference shape for θ⁰ (three lobes, shifted, perturbed)."""
    rng = np.random.default_rng(7)
    r = R0 * (1.0 + 0.15 * np.cos(3 * PHI + 0.4) + 0.05 * np.sin(PHI))
    X = r[:, None] * np.column_stack([np.cos(PHI), np.sin(PHI)])
    return X + 0.003 * R0 * rng.standard_normal((N, 2))


def model(alpha, area=0.6):
    return SpringRing2D(P.replace(alpha=alpha), theta0=turning_angles(other_shape()),
                        area_target=area * math.pi * R0 ** 2)


def fd_gradient(fun, X, h):
    G = np.zeros(X.size)
    x = X.ravel()
    for k in range(x.size):
        xp, xm = x.copy(), x.copy()
        xp[k] += h
        xm[k] -= h
        G[k] = (fun(xp.reshape(X.shape)) - fun(xm.reshape(X.shape))) / (2 * h)
    return G.reshape(X.shape)


def fd_jacobian(fun, X, h):
    """Columns d fun(X)/d x_k (fun returns an (N, 2) array), dof order x0, y0, x1, ..."""
    x = X.ravel()
    J = np.zeros((x.size, x.size))
    for k in range(x.size):
        xp, xm = x.copy(), x.copy()
        xp[k] += h
        xm[k] -= h
        J[:, k] = (fun(xp.reshape(X.shape)) - fun(xm.reshape(X.shape))).ravel() / (2 * h)
    return J


def rel(a, b):
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


# ---------------------------------------------------------------------------------------------
# geometry
# ---------------------------------------------------------------------------------------------

def test_geometry_of_regular_polygon_and_sign_conventions():
    m = SpringRing2D(P)
    X = circle(R0, N)
    assert np.allclose(m.angles(X), 2 * np.pi / N, rtol=0, atol=1e-14)
    assert np.allclose(m.lengths(X), P.l0_circle, rtol=1e-14)
    assert m.l0 == pytest.approx(np.full(N, 2 * R0 * math.sin(math.pi / N)), rel=1e-15)
    assert m.area(X) == pytest.approx(0.5 * N * R0 ** 2 * math.sin(2 * math.pi / N), rel=1e-13)
    assert m.perimeter(X) == pytest.approx(N * P.l0_circle, rel=1e-13)
    # clockwise: negative area and angles
    Xcw = X[::-1]
    assert m.area(Xcw) < 0 and np.all(m.angles(Xcw) < 0)
    # straight pieces turn by 0, the corners of a square by π/2
    sq = np.array([[0, 0], [1, 0], [2, 0], [2, 1], [2, 2], [1, 2], [0, 2], [0, 1]], float)
    th = turning_angles(sq)
    assert np.allclose(th[1::2], 0.0, atol=1e-15) and np.allclose(th[::2], np.pi / 2)
    assert signed_area(sq) == pytest.approx(4.0)
    # a regular polygon at rest: no stretching, bending of the uniform state only
    e = m.energies(X)
    assert e["stretch"] == pytest.approx(0.0, abs=1e-30) and e["area"] == 0.0
    assert e["bend"] == pytest.approx(0.5 * P.k_b * N * math.tan(math.pi / N) ** 2, rel=1e-12)


def test_alpha_selects_the_bending_sums():
    X, th0 = perturbed_ellipse(), turning_angles(other_shape())
    th = turning_angles(X)
    kb = P.k_b
    uni = 0.5 * kb * np.sum(np.tan(th / 2) ** 2)
    mem = 0.5 * kb * np.sum(np.tan((th - th0) / 2) ** 2)
    for a in (0.0, 0.05, 1.0):
        m = SpringRing2D(P.replace(alpha=a), theta0=th0)
        assert m.energies(X)["bend"] == pytest.approx((1 - a) * uni + a * mem, rel=1e-12)
    # α = 0 ignores θ⁰, and α = 1 with θ⁰ = 0 is the uniform state too
    a0 = SpringRing2D(P.replace(alpha=0.0), theta0=th0)
    u1 = SpringRing2D(P.replace(alpha=1.0))
    assert np.array_equal(a0.forces(X), SpringRing2D(P.replace(alpha=0.0)).forces(X))
    assert np.allclose(u1.forces(X), a0.forces(X), rtol=0, atol=1e-15 * np.abs(a0.forces(X)).max())


# ---------------------------------------------------------------------------------------------
# forces and Hessians against finite differences
# ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("alpha", [0.0, 0.05, 1.0])
def test_forces_are_minus_gradient_term_by_term(alpha):
    m = model(alpha)
    X = perturbed_ellipse()
    F = m.forces_by_term(X)
    h = 1e-6 * R0
    for term in TERMS:
        G = fd_gradient(lambda Y: m.energies(Y)[term], X, h)
        assert rel(F[term], -G) <= 1e-6, term
    # the time loop's forces() (its own sum) against the gradient of the total energy
    assert rel(m.forces(X), -fd_gradient(m.energy, X, h)) <= 1e-6
    e = m.energies(X)
    assert all(e[t] > 0 for t in TERMS)


@pytest.mark.parametrize("alpha", [0.0, 0.05, 1.0])
def test_internal_forces_have_no_net_force_or_torque(alpha):
    m = model(alpha)
    X = perturbed_ellipse(seed=3) + np.array([3e-6, -1e-6])       # away from the origin
    for term, F in m.forces_by_term(X).items():
        net = np.abs(F.sum(axis=0)).max() / np.abs(F).sum()
        torque = X[:, 0] * F[:, 1] - X[:, 1] * F[:, 0]
        assert net < 1e-12, term
        assert abs(torque.sum()) / np.abs(torque).sum() < 1e-12, term


@pytest.mark.parametrize("alpha", [0.0, 0.05, 1.0])
def test_hessian_against_finite_differences_of_forces(alpha):
    m = model(alpha)
    X = perturbed_ellipse(seed=2)
    h = 1e-6 * R0
    for term in TERMS:
        H = m.hessian(X, terms=(term,))
        assert H.shape == (2 * N, 2 * N)
        Hfd = -fd_jacobian(lambda Y: m.forces_by_term(Y)[term], X, h)
        assert rel(H.toarray(), Hfd) <= 1e-6, term
    Hd = m.hessian(X).toarray()                                   # default: stretch + bend
    Hfd = -fd_jacobian(lambda Y: (lambda F: F["stretch"] + F["bend"])(m.forces_by_term(Y)), X, h)
    assert rel(Hd, Hfd) <= 1e-6
    Ha = m.hessian(X, terms="all").toarray()
    assert rel(Ha, -fd_jacobian(m.forces, X, h)) <= 1e-6
    assert np.array_equal(Ha, Ha.T)
    # translations are exact null vectors of the exact Hessian
    for d in range(2):
        t = np.zeros((N, 2))
        t[:, d] = 1.0
        assert np.abs(Ha @ t.ravel()).max() <= 1e-10 * np.abs(Ha).max()


@pytest.mark.parametrize("alpha", [0.0, 0.05, 1.0])
def test_gauss_newton_hessian_is_symmetric_positive_semidefinite(alpha):
    m = model(alpha)
    X = perturbed_ellipse(seed=4, amp=0.03)
    for terms in [("stretch",), ("bend",), ("area",), ("stretch", "bend"), "all"]:
        H = m.hessian(X, terms=terms, psd=True).toarray()
        assert np.array_equal(H, H.T)
        ev = np.linalg.eigvalsh(H)
        assert ev.min() >= -1e-10 * ev.max(), terms
    # the exact one is indefinite here (compressed springs, strongly bent vertices) ...
    ex = np.linalg.eigvalsh(m.hessian(X, terms="all").toarray())
    assert ex.min() < -1e-6 * ex.max()
    # ... and both agree at a stress-free state: the polygon with l0 = its sides, θ⁰ = its angles
    Xc = circle(R0, N)
    mc = SpringRing2D(P.replace(alpha=1.0), theta0=turning_angles(Xc))
    assert rel(mc.hessian(Xc, psd=True).toarray(), mc.hessian(Xc).toarray()) < 1e-12


def test_hessian_sparsity_pattern():
    m = model(0.05)
    H = m.hessian(perturbed_ellipse())
    # particle i couples to i±1, i±2 (bending): 5 particles x 2 dofs per row
    assert H.nnz == 2 * N * 10
    with pytest.raises(ValueError, match="terms"):
        m.hessian(perturbed_ellipse(), terms=("shear",))


# ---------------------------------------------------------------------------------------------
# rest shape (§2.1)
# ---------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def cache_root(tmp_path_factory):
    return tmp_path_factory.mktemp("rbc_fem_cache")


@pytest.fixture(autouse=True)
def _isolated_cache(cache_root, monkeypatch):
    monkeypatch.setenv("RBC_FEM_CACHE", str(cache_root))


@pytest.fixture(scope="module")
def biconcave(cache_root):
    mp = pytest.MonkeyPatch()
    mp.setenv("RBC_FEM_CACHE", str(cache_root))
    try:
        t0 = time.perf_counter()
        r = get_rest_shape(P, swelling_ratio=0.481)
        r.diagnostics["test_wall_time_s"] = time.perf_counter() - t0
    finally:
        mp.undo()
    return r


def mirror_distance(X, Y):
    """max over Y of the distance to the nearest point of X (point sets)."""
    d = np.linalg.norm(X[:, None, :] - Y[None, :, :], axis=2)
    return float(d.min(axis=0).max())


def test_rest_shape_biconcave(biconcave):
    r = biconcave
    d = r.diagnostics
    X = r.X
    assert not r.from_cache and d["converged"]
    assert X.shape == (N, 2) and r.theta0.shape == (N,)
    assert np.array_equal(r.theta0, turning_angles(X))
    s_e = 0.481 * math.pi * R0 ** 2
    assert r.area_target == pytest.approx(s_e)
    assert abs(signed_area(X) - s_e) / s_e < 1e-3
    l0 = 2 * R0 * math.sin(math.pi / N)
    assert r.l0 == pytest.approx(l0)
    per = np.sum(np.linalg.norm(np.roll(X, -1, 0) - X, axis=1))
    assert abs(per - N * l0) / (N * l0) < 5e-3
    # at rest under the uniform natural state (α = 1, θ⁰ = 0) it was computed with
    F = SpringRing2D(P.replace(alpha=1.0), area_target=s_e).forces(X)
    assert np.abs(F).max() < 1e-8 * P.k_l / l0
    # orientation: long axis x, particle 0 on the +x axis, counter-clockwise, centred
    assert np.ptp(X[:, 0]) > 2 * np.ptp(X[:, 1])
    assert X[0, 1] == pytest.approx(0.0, abs=1e-12 * R0) and X[0, 0] == X[:, 0].max()
    assert np.abs(X.mean(axis=0)).max() < 1e-12 * R0
    # symmetric about both axes (as point sets)
    for M in (np.array([1.0, -1.0]), np.array([-1.0, 1.0]), np.array([-1.0, -1.0])):
        assert mirror_distance(X, X * M) < 1e-9 * R0
    assert d["asymmetry_before_symmetrisation"] < 1e-9
    # two dimples: the curvature changes sign at 4 points; concave on the short (y) axis
    th = r.theta0
    assert int(np.sum(np.sign(th) != np.sign(np.roll(th, 1)))) == 4
    assert th[N // 4] < 0 and th[3 * N // 4] < 0 and th[0] > 0 and th[N // 2] > 0
    assert abs(X[N // 4, 0]) < 1e-12 * R0 and X[N // 4, 1] > 0
    # |y| has exactly two local minima along the contour (the dimples) and two maxima pairs
    ay = np.abs(X[:, 1])
    upper = ay[1:N // 2]                                            # open upper half
    mins = np.sum((upper[1:-1] < upper[:-2]) & (upper[1:-1] < upper[2:]))
    assert mins == 1                                               # one dimple per half
    assert d["concave_particles"] == int(np.sum(th < 0))
    # a rest shape with shape memory: bending energy 0 at X for α = 1
    mem = r.model(alpha=1.0)
    assert mem.energies(X)["bend"] == pytest.approx(0.0, abs=1e-30)
    assert mem.params.alpha == 1.0 and r.model().params.alpha == P.alpha


@pytest.mark.parametrize("s_star", [0.7, 0.9])
def test_rest_shape_other_swelling_ratios(s_star):
    r = get_rest_shape(P, swelling_ratio=s_star)
    s_e = s_star * math.pi * R0 ** 2
    assert r.diagnostics["converged"]
    assert abs(signed_area(r.X) - s_e) / s_e < 1e-3
    assert abs(r.diagnostics["perimeter_rel_error"]) < 5e-3
    assert np.ptp(r.X[:, 0]) > np.ptp(r.X[:, 1])


def test_rest_shape_diagnostics_and_time_step(biconcave):
    d = biconcave.diagnostics
    m, gamma, dt = d["m"], d["gamma"], d["dt"]
    assert m == pytest.approx(1000.0 * biconcave.area_target / N)
    assert dt < 2 * math.sqrt(m / d["lambda_max"])                  # stable central differences
    assert d["lambda_max"] == pytest.approx(4 * P.k_l / P.l0_circle ** 2, rel=0.1)
    assert gamma == pytest.approx(1.5 * 2 * math.sqrt(m * d["lambda_soft"]))
    assert d["test_wall_time_s"] < 20.0


def test_rest_shape_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("RBC_FEM_CACHE", str(tmp_path))
    assert rest_shape_cache_dir() == tmp_path / "rest_shapes"
    p = P.replace(N=40)
    t0 = time.perf_counter()
    a = get_rest_shape(p, swelling_ratio=0.5)
    t_compute = time.perf_counter() - t0
    assert not a.from_cache and a.path is not None and a.path.parent == tmp_path / "rest_shapes"
    assert a.path.suffix == ".npz"
    t0 = time.perf_counter()
    b = get_rest_shape(p, swelling_ratio=0.5)
    t_cached = time.perf_counter() - t0
    assert b.from_cache and b.path == a.path
    assert t_cached < 0.2 and t_cached < t_compute / 3
    assert np.array_equal(a.X, b.X) and np.array_equal(a.theta0, b.theta0)
    assert b.diagnostics == a.diagnostics
    # α plays no role in the computation: same file, but the result carries the new α
    c = get_rest_shape(p.replace(alpha=0.05), swelling_ratio=0.5)
    assert c.from_cache and c.params.alpha == 0.05 and np.array_equal(c.X, a.X)
    # any parameter change gives a new shape (and a new file)
    variants = [(p.replace(k_l=1.2 * p.k_l), 0.5), (p.replace(k_b=1.2 * p.k_b), 0.5),
                (p.replace(k_s=1.2 * p.k_s), 0.5), (p.replace(R0=1.1 * p.R0), 0.5),
                (p.replace(N=44), 0.5), (p, 0.55)]
    paths = {a.path}
    for q, s in variants:
        r = get_rest_shape(q, swelling_ratio=s)
        assert not r.from_cache and r.path not in paths
        paths.add(r.path)
        assert r.X.shape != a.X.shape or not np.allclose(r.X, a.X, rtol=0, atol=1e-12 * R0)
    r = get_rest_shape(p, swelling_ratio=0.5, solver=RestShapeSolver(force_tol=1e-10))
    assert not r.from_cache and r.path not in paths
    files = sorted((tmp_path / "rest_shapes").iterdir())
    assert len(files) == len(paths) + 1 and all(f.suffix == ".npz" and not f.name.startswith(".")
                                                for f in files)
    # a damaged file is recomputed and rewritten
    a.path.write_bytes(b"not an npz file")
    d = get_rest_shape(p, swelling_ratio=0.5)
    assert not d.from_cache and np.array_equal(d.X, a.X)
    assert get_rest_shape(p, swelling_ratio=0.5).from_cache
    # no cache at all
    e = get_rest_shape(p, swelling_ratio=0.5, use_cache=False)
    assert not e.from_cache and e.path is None and np.array_equal(e.X, a.X)
    # an explicit folder
    f = get_rest_shape(p, swelling_ratio=0.5, cache_dir=tmp_path / "elsewhere")
    assert f.path.parent == tmp_path / "elsewhere" and not f.from_cache


# ---------------------------------------------------------------------------------------------
# validation
# ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("name,value,rng", [
    ("k_l", 0.0, "(0, inf)"), ("k_l", -5e-8, "(0, inf)"), ("k_b", -1.0, "[0, inf)"),
    ("k_s", float("nan"), "[0, inf)"), ("R0", 0.0, "(0, inf)"), ("R0", "2.8e-6", "(0, inf)"),
    ("alpha", 1.5, "[0, 1]"), ("alpha", -0.1, "[0, 1]"), ("alpha", True, "[0, 1]"),
    ("N", 2, "integers >= 3"), ("N", 76.0, "integers >= 3"),
])
def test_bad_parameters(name, value, rng):
    with pytest.raises(ValueError) as exc:
        Ring2DParameters(**{name: value})
    msg = str(exc.value)
    assert f"{name} = {value!r}" in msg and "accepted range" in msg and rng in msg


def test_bad_model_and_rest_shape_arguments():
    with pytest.raises(ValueError, match=r"l0 = -1\.0: accepted range"):
        SpringRing2D(P, l0=-1.0)
    with pytest.raises(ValueError,
                       match=r"theta0 = <array of shape \(75,\), min 0, max 0>: accepted range"):
        SpringRing2D(P, theta0=np.zeros(N - 1))
    with pytest.raises(ValueError, match=r"area_target = 0\.0: accepted range \(0, inf\)"):
        SpringRing2D(P, area_target=0.0)
    with pytest.raises(ValueError, match=r"expected \(76, 2\)"):
        SpringRing2D(P).forces(np.zeros((N, 3)))
    with pytest.raises(ValueError, match=r"swelling_ratio = 1\.2: accepted range \(0, 1\]"):
        get_rest_shape(P, swelling_ratio=1.2, use_cache=False)
    with pytest.raises(ValueError, match=r"swelling_ratio = 0: accepted range \(0, 1\]"):
        get_rest_shape(P, swelling_ratio=0, use_cache=False)
    with pytest.raises(ValueError, match=r"N = 75: .*even"):
        get_rest_shape(P.replace(N=75), use_cache=False)
    with pytest.raises(ValueError, match=r"k_b = 0\.0: .*\(0, inf\)"):
        get_rest_shape(P.replace(k_b=0.0), use_cache=False)
    with pytest.raises(ValueError, match=r"courant = 1\.5: accepted range \(0, 1\)"):
        RestShapeSolver(courant=1.5)
    with pytest.raises(ValueError, match=r"max_steps = 0: accepted range"):
        RestShapeSolver(max_steps=0)


def test_not_at_rest_raises():
    with pytest.raises(RuntimeError, match="not at rest"):
        get_rest_shape(P.replace(N=40), 0.5, solver=RestShapeSolver(max_steps=100),
                       use_cache=False)


def test_time_step_is_halved_after_a_blow_up(monkeypatch):
    import rbc_fem.membrane.rest_shape as rs
    real, calls = rs._relax, []

    def flaky(params, s, solver, courant):
        calls.append(courant)
        if len(calls) == 1:
            return None, {"step": 1, "courant": courant}
        return real(params, s, solver, courant)

    monkeypatch.setattr(rs, "_relax", flaky)
    r = get_rest_shape(P.replace(N=40), 0.5, use_cache=False)
    assert calls == [0.7, 0.35] and r.diagnostics["courant"] == 0.35
    assert len(r.diagnostics["failed_attempts"]) == 1


def test_rest_shape_is_the_equilibrium_whatever_the_path(biconcave):
    """The Newton polish (rest_shape._polish) takes the rested shape to the D2-symmetric equilibrium
    at round-off, so another path there (another Courant number and damping: another time step, γ
    and number of steps, as other BLAS kernels give through λ_soft) ends at the same shape to
    1e-12 R0. Without the polish the two stopped 3.1e-6 R0 apart (the dynamics' force tolerance)."""
    from rbc_fem.membrane.rest_shape import RestShapeSolver

    other = get_rest_shape(P, swelling_ratio=0.481, solver=RestShapeSolver(courant=0.5, damping=1.2), use_cache=False)
    d = biconcave.diagnostics
    assert other.diagnostics["steps"] != d["steps"]
    assert 1 <= d["newton_steps"] <= 6 and d["max_force"] < 1e-4 * d["max_force_before_newton"]
    assert np.abs(other.X - biconcave.X).max() < 1e-12 * R0
