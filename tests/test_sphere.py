"""The sphere meshes of §4.1 (eqs. (4.1)-(4.3)): counts of Fig. 4.2, orientation, the equalisation,
the hinge stencil, the cache and the argument checks."""

import math
import time

import numpy as np
import pytest

from rbc_fem.membrane.sphere import (R_SPHERE, SPHERE_CACHE_VERSION, edge_length_stats, edges_of,
                                     equalise_edge_lengths, hinges, level0, mesh_counts,
                                     signed_volume, sphere_cache_dir, sphere_mesh, subdivide)

#: Fig. 4.2 (level 0: the 14-node mesh of (4.1))
COUNTS = {0: (14, 36, 24), 1: (50, 144, 96), 2: (194, 576, 384), 3: (770, 2304, 1536),
          4: (3074, 9216, 6144)}
#: std of the edge lengths after / before (4.2)-(4.3) at each level, "before" being the equalised
#: level n-1 subdivided and projected (benchmarks/sphere_levels.py prints both)
STD_RATIO = {1: 0.4697, 2: 0.8676, 3: 0.9422, 4: 0.9798}


@pytest.fixture(scope="module")
def meshes(tmp_path_factory):
    """Levels 0-4 equalised from scratch in a fresh cache folder (about 2 s on a quiet machine)."""
    cache = tmp_path_factory.mktemp("sphere_cache")
    t0 = time.perf_counter()
    out = {L: sphere_mesh(L, cache_dir=cache) for L in range(5)}
    out["wall_s"] = time.perf_counter() - t0
    out["cache"] = cache
    return out


def _normals_outward(X, T):
    """Per triangle (x_b - x_a) × (x_c - x_a) · centroid, scaled by the mean edge length²."""
    a, b, c = (X[T[:, i]] for i in range(3))
    return np.sum(np.cross(b - a, c - a) * (a + b + c) / 3, axis=1)


def test_level0_is_eq_4_1():
    X, T = level0(2.0)
    assert X.shape == (14, 3) and T.shape == (24, 3)
    phi = np.arccos(np.clip(X[:, 2] / 2.0, -1, 1))
    assert np.allclose(np.sort(np.unique(np.round(phi, 12))), [0, np.pi / 3, 2 * np.pi / 3, np.pi])
    psi = np.mod(np.arctan2(X[1:13, 1], X[1:13, 0]), 2 * np.pi)
    assert np.allclose(psi[:6], psi[6:]) and np.allclose(psi[:6], np.arange(6) * np.pi / 3)  # no twist
    l = np.sort(np.linalg.norm(np.diff(X[edges_of(T)], axis=1)[:, 0], axis=1) / 2.0)
    # 12 ring edges R√3/2, 18 pole-ring and vertical edges R, 6 diagonals R√7/2
    assert np.allclose(l, np.repeat([math.sqrt(3) / 2, 1.0, math.sqrt(7) / 2], [12, 18, 6]))
    degree = np.bincount(edges_of(T).ravel())
    assert degree[[0, 13]].tolist() == [6, 6] and np.all(degree[1:13] == 5)


@pytest.mark.parametrize("level", range(5))
def test_counts_orientation_and_sphere(meshes, level):
    m = meshes[level]
    assert m.counts == COUNTS[level] == mesh_counts(level)
    n_p, n_s, n_e = m.counts
    assert n_p - n_s + n_e == 2                                   # Euler characteristic of S²
    assert m.radius == R_SPHERE and m.level == level and m.equalised
    r = np.linalg.norm(m.X, axis=1)
    assert np.max(np.abs(r - R_SPHERE)) / R_SPHERE < 1e-12
    s = m.edge_length_stats()
    out = _normals_outward(m.X, m.triangles) / s["mean"] ** 2 / R_SPHERE
    assert out.min() > 0.3                                        # every normal points outwards
    V = signed_volume(m.X, m.triangles)
    assert 0 < V < 4 / 3 * math.pi * R_SPHERE ** 3
    if level >= 3:                                                # inscribed polyhedron -> ball
        assert V / (4 / 3 * math.pi * R_SPHERE ** 3) > 0.98
    assert np.array_equal(m.edges, edges_of(m.triangles))
    assert np.all(m.edges[:, 0] < m.edges[:, 1])
    assert np.unique(m.triangles.ravel()).size == n_p            # every node used


def test_the_equalisation_narrows_the_edge_lengths(meshes):
    ratios = {}
    for L in range(1, 5):
        d = meshes[L].diagnostics[str(L)]
        before, after = d["stats_before"], d["stats_after"]
        assert after["std"] < before["std"]
        assert d["objective_after"] < d["objective_before"]
        ratios[L] = after["std"] / before["std"]
        # the mesh holds the equalised positions (unit sphere in the diagnostics)
        assert meshes[L].edge_length_stats()["std"] == pytest.approx(after["std"] * R_SPHERE, rel=1e-12)
    assert ratios == pytest.approx(STD_RATIO, abs=2e-3), ratios
    # and against plain subdivision + projection (no (4.2) at any level): 2.5x narrower at level 4
    plain = sphere_mesh(4, equalise=False).edge_length_stats()
    eq = meshes[4].edge_length_stats()
    assert plain["std"] / plain["mean"] == pytest.approx(0.1624, abs=1e-3)
    assert eq["std"] / eq["mean"] == pytest.approx(0.0640, abs=1e-3)


def test_equalisation_gradient_and_constraint():
    """(4.2)'s analytic gradient against central differences; (4.3) holds at the result."""
    from rbc_fem.membrane.sphere import _objective

    X, T = subdivide(*level0())
    X /= np.linalg.norm(X, axis=1, keepdims=True)
    e = edges_of(T)
    rng = np.random.default_rng(1)
    y = (X * rng.uniform(0.8, 1.2, (len(X), 1))).ravel()        # off the sphere: the chain rule
    f, g = _objective(y, e, 1.0)
    v = rng.standard_normal(y.size)
    h = 1e-6
    fd = (_objective(y + h * v, e, 1.0)[0] - _objective(y - h * v, e, 1.0)[0]) / (2 * h)
    assert fd == pytest.approx(g @ v, rel=1e-7)
    l = np.linalg.norm(X[e[:, 1]] - X[e[:, 0]], axis=1)
    assert f == pytest.approx(np.sum((l - l.mean()) ** 2), rel=1e-12)
    Xe, d = equalise_edge_lengths(3.0 * X, e)
    assert np.max(np.abs(np.linalg.norm(Xe, axis=1) - 3.0)) < 1e-14 * 3.0
    assert d["objective_after"] < d["objective_before"]


@pytest.mark.parametrize("level", [0, 2, 4])
def test_hinges(meshes, level):
    m = meshes[level]
    X, T = m.X, m.triangles
    edges, opp, faces = hinges(T, return_triangles=True)
    assert np.array_equal(edges, m.edges) and opp.shape == faces.shape == edges.shape
    # each edge has two distinct triangles, each triangle three edges
    assert np.all(faces[:, 0] != faces[:, 1])
    assert np.all(np.bincount(faces.ravel(), minlength=len(T)) == 3)
    # the convention: faces[:, 0] is (e0, e1, o0), faces[:, 1] is (e1, e0, o1), up to a cyclic shift
    def cyclic(tri, rows):
        return np.any([np.all(np.roll(tri, s, axis=1) == rows, axis=1) for s in range(3)], axis=0)
    e0, e1 = edges.T
    assert np.all(cyclic(T[faces[:, 0]], np.column_stack([e0, e1, opp[:, 0]])))
    assert np.all(cyclic(T[faces[:, 1]], np.column_stack([e1, e0, opp[:, 1]])))
    # the normals the docstring gives point outwards
    c = X.mean(axis=0)
    n0 = np.cross(X[e1] - X[e0], X[opp[:, 0]] - X[e0])
    n1 = np.cross(X[e0] - X[e1], X[opp[:, 1]] - X[e1])
    assert np.all(np.sum(n0 * (X[e0] - c), axis=1) > 0) and np.all(np.sum(n1 * (X[e0] - c), axis=1) > 0)
    assert np.all(opp[:, 0] != opp[:, 1])


def test_hinges_refuses_an_open_or_misoriented_surface():
    _, T = level0()
    with pytest.raises(ValueError, match=r"0 directed edges found twice, 3 edges without a reversed partner"):
        hinges(T[1:])                                    # a hole: three edges with one triangle
    flipped = T.copy()
    flipped[0] = flipped[0, ::-1]
    with pytest.raises(ValueError, match="not a closed consistently oriented manifold"):
        hinges(flipped)
    with pytest.raises(ValueError, match=r"triangles: shape \(4,\)"):
        hinges(np.arange(4))


def test_cache_round_trip_and_corrupt_file(meshes, tmp_path):
    cache = meshes["cache"]
    files = sorted(p.name for p in cache.glob("*.npz"))
    assert files == [f"sphere_L{L}_v{SPHERE_CACHE_VERSION}.npz" for L in range(1, 5)]
    t0 = time.perf_counter()
    again = sphere_mesh(4, cache_dir=cache)
    t_cached = time.perf_counter() - t0
    assert again.from_cache and not meshes[4].from_cache
    assert np.array_equal(again.X, meshes[4].X) and np.array_equal(again.triangles, meshes[4].triangles)
    assert again.diagnostics == meshes[4].diagnostics
    # another radius: the same unit-sphere nodes, scaled
    big = sphere_mesh(3, radius=5e-6, cache_dir=cache)
    assert big.from_cache and np.allclose(big.X, meshes[3].X * (5e-6 / R_SPHERE), rtol=0, atol=1e-20)
    assert np.max(np.abs(np.linalg.norm(big.X, axis=1) - 5e-6)) < 1e-12 * 5e-6
    # corrupt / foreign files are recomputed (and rewritten), never a traceback
    for L, junk in ((2, b"not an npz file"), (3, None)):
        path = cache / f"sphere_L{L}_v{SPHERE_CACHE_VERSION}.npz"
        if junk is None:                                   # a valid npz of the wrong shape
            np.savez(path, X=np.ones((5, 3)), meta=np.array('{"key": {}}'))
        else:
            path.write_bytes(junk)
        m = sphere_mesh(L, cache_dir=cache)
        assert not m.from_cache and np.allclose(m.X, meshes[L].X, rtol=0, atol=1e-12 * R_SPHERE)
        assert sphere_mesh(L, cache_dir=cache).from_cache
    # use_cache=False neither reads nor writes
    fresh = tmp_path / "none"
    m = sphere_mesh(1, use_cache=False, cache_dir=fresh)
    assert not m.from_cache and not fresh.exists()
    # read-only arrays
    with pytest.raises(ValueError, match="read-only"):
        again.X[0, 0] = 0.0
    assert t_cached < 1.0, t_cached
    print(f"levels 0-4 equalised from scratch in {meshes['wall_s']:.2f} s, level 4 from the cache "
          f"in {t_cached:.3f} s")


def test_cache_dir_follows_the_rest_shapes(monkeypatch, tmp_path):
    monkeypatch.setenv("RBC_FEM_CACHE", str(tmp_path))
    assert sphere_cache_dir() == tmp_path / "sphere_meshes"


@pytest.mark.parametrize("kwargs,match", [
    ({"level": 7}, r"level = 7: accepted integers 0\.\.6"),
    ({"level": -1}, r"level = -1: accepted integers 0\.\.6"),
    ({"level": 2.0}, r"level = 2\.0: accepted integers 0\.\.6"),
    ({"level": True}, r"level = True: accepted integers 0\.\.6"),
    ({"level": "3"}, r"level = '3': accepted integers 0\.\.6"),
    ({"level": 1, "radius": 0.0}, r"radius = 0\.0: accepted a finite real number > 0"),
    ({"level": 1, "radius": -1e-6}, r"radius = -1e-06: accepted a finite real number > 0"),
    ({"level": 1, "radius": float("inf")}, r"radius = inf: accepted a finite real number > 0"),
    ({"level": 1, "radius": float("nan")}, r"radius = nan: accepted a finite real number > 0"),
    ({"level": 1, "radius": "3e-6"}, r"radius = '3e-6': accepted a finite real number > 0"),
    ({"level": 1, "equalise": "yes"}, r"equalise = 'yes': accepted True or False"),
])
def test_bad_arguments(kwargs, match, tmp_path):
    with pytest.raises(ValueError, match=match):
        sphere_mesh(**kwargs, cache_dir=tmp_path)


def test_radius_default_is_the_dissertation_sphere():
    assert 4 * math.pi * R_SPHERE ** 2 == pytest.approx(135e-12, rel=1e-14, abs=0)
    assert sphere_mesh(np.int64(0)).counts == (14, 36, 24)       # numpy integers are accepted
    X, T = level0()
    s = edge_length_stats(X, edges_of(T))
    assert s["min"] == pytest.approx(math.sqrt(3) / 2) and s["max"] == pytest.approx(math.sqrt(7) / 2)
