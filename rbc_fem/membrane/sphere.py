"""Triangulated spheres of §4.1, eqs. (4.1)-(4.3): the meshes the 3D cell starts from.

Level 0 is the 14-node mesh of eq. (4.1) (the poles and two rings of six nodes); level n+1 splits
every triangle of level n into four at the edge midpoints, projects the new nodes onto the sphere
and equalises the edge lengths by the constrained minimisation (4.2)-(4.3). The levels 1-4 have
the node/edge/triangle counts of Fig. 4.2 (50/144/96 ... 3074/9216/6144); they are not
icospheres (12/42/162/642/2562 nodes). Equalised meshes are cached on disk (one ``.npz`` per
level, :func:`sphere_cache_dir`), being the only costly step. :func:`hinges` gives the bending
stencil (the two triangles at each edge and their opposite vertices) the 3D network needs.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
import time
import warnings
from dataclasses import dataclass, field
from numbers import Integral, Real
from pathlib import Path

import numpy as np
import scipy.optimize
from threadpoolctl import threadpool_limits

__all__ = ["R_SPHERE", "MAX_LEVEL", "SPHERE_CACHE_VERSION", "SphereMesh", "sphere_mesh",
           "level0", "subdivide", "equalise_edge_lengths", "edges_of", "hinges",
           "edge_length_stats", "signed_volume", "sphere_cache_dir", "mesh_counts"]

#: The radius of the dissertation's sphere, whose area is 135 µm² (§4.1): √(135 µm²/4π), in m.
R_SPHERE = math.sqrt(135e-12 / (4.0 * math.pi))
#: The finest level :func:`sphere_mesh` builds (level 6: 49 154 nodes).
MAX_LEVEL = 6
#: Bumped whenever the construction or the equalisation changes the result (old cache files are
#: then recomputed, not reused).
SPHERE_CACHE_VERSION = 1

# L-BFGS settings of the equalisation (part of the cache key)
_LBFGS = {"maxiter": 20000, "maxcor": 20, "ftol": 1e-15, "gtol": 1e-10}


# --------------------------------------------------------------------------------------------
# topology
# --------------------------------------------------------------------------------------------

def level0(radius: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """The level-0 mesh of eq. (4.1): nodes (14, 3) and outward triangles (24, 3).

    x = R sin φ cos ψ, y = R sin φ sin ψ, z = R cos φ with φ ∈ {0, π/3, 2π/3, π} and
    ψ ∈ {0, π/3, ..., 5π/3}: node 0 the north pole (φ = 0), nodes 1-6 the ring φ = π/3, nodes 7-12
    the ring φ = 2π/3, node 13 the south pole (φ = π; (4.1) lists φ = 0, π/3, 2π/3, the south pole
    being the φ = π node its 14 nodes need). Both rings have the same ψ, as (4.1) states (no twist):
    the band between them is six quadrilaterals, each split by the diagonal from ring-1 node k to
    ring-2 node k+1 (every ring node then has degree 5, the poles degree 6). 36 edges: pole-ring
    and vertical ones of length R, ring edges R √3/2, diagonals R √7/2.
    """
    psi = np.arange(6) * (math.pi / 3.0)
    ring = lambda phi: np.column_stack([np.sin(phi) * np.cos(psi), np.sin(phi) * np.sin(psi),
                                        np.full(6, np.cos(phi))])
    X = np.vstack([[0.0, 0.0, 1.0], ring(math.pi / 3), ring(2 * math.pi / 3), [0.0, 0.0, -1.0]])
    k = np.arange(6)
    a, a1 = 1 + k, 1 + (k + 1) % 6          # ring 1: node k, node k+1
    b, b1 = 7 + k, 7 + (k + 1) % 6          # ring 2
    T = np.concatenate([np.column_stack([np.zeros(6, int), a, a1]),   # north cap
                        np.column_stack([a, b, b1]),                  # band, lower triangles
                        np.column_stack([a, b1, a1]),                 # band, upper triangles
                        np.column_stack([np.full(6, 13), b1, b])])    # south cap
    return radius * X, T


def edges_of(triangles: np.ndarray) -> np.ndarray:
    """The edges (k, 2) of a triangulation: sorted pairs (i < j), unique, in lexicographic order."""
    T = np.asarray(triangles)
    e = np.sort(np.concatenate([T[:, [0, 1]], T[:, [1, 2]], T[:, [2, 0]]]), axis=1)
    return np.unique(e, axis=0)


def subdivide(X: np.ndarray, triangles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One 4-way split (§4.1): the midpoint of every edge is a new node (appended after the old
    nodes, in the order of :func:`edges_of`), and each triangle (a, b, c) becomes (a, ab, ca),
    (ab, b, bc), (ca, bc, c), (ab, bc, ca), keeping its orientation. The midpoints are *not*
    projected onto the sphere (``X`` may be any surface)."""
    T = np.asarray(triangles)
    e = np.sort(np.concatenate([T[:, [0, 1]], T[:, [1, 2]], T[:, [2, 0]]]), axis=1)
    edges, inv = np.unique(e, axis=0, return_inverse=True)
    mid = X.shape[0] + inv.reshape(3, -1).T          # midpoints of (01), (12), (20) of each triangle
    Xn = np.vstack([X, 0.5 * (X[edges[:, 0]] + X[edges[:, 1]])])
    a, b, c = T.T
    ab, bc, ca = mid.T
    Tn = np.concatenate([np.column_stack(t) for t in ([a, ab, ca], [ab, b, bc], [ca, bc, c],
                                                      [ab, bc, ca])])
    return Xn, Tn


def mesh_counts(level: int) -> tuple[int, int, int]:
    """(N_p, N_s, N_e) of level ``level`` (Fig. 4.2): 24·4^L triangles, 36·4^L edges, N_s - N_e + 2
    nodes (Euler's formula for the sphere)."""
    n_e, n_s = 24 * 4 ** level, 36 * 4 ** level
    return n_s - n_e + 2, n_s, n_e


def hinges(triangles: np.ndarray, return_triangles: bool = False):
    """The bending stencil of a closed, consistently oriented triangulation: for each edge its two
    triangles and their vertices opposite the edge.

    Returns ``(edges, opposite)`` (and ``faces`` if ``return_triangles``), each (k, 2), in the
    order of :func:`edges_of` (``edges[:, 0] < edges[:, 1]``, lexicographic). With
    (e0, e1) = ``edges[i]`` and (o0, o1) = ``opposite[i]``: the triangle ``faces[i, 0]`` is
    (e0, e1, o0) up to a cyclic shift, i.e. it runs along the edge from e0 to e1, and
    ``faces[i, 1]`` is (e1, e0, o1), running from e1 to e0. With outward-oriented triangles the
    normals are n0 ∝ (x_e1 - x_e0) × (x_o0 - x_e0) and n1 ∝ (x_e0 - x_e1) × (x_o1 - x_e1).

    Raises ValueError if the triangulation is not closed, not manifold or not consistently
    oriented (a directed edge found twice, or an edge found once).
    """
    T = np.asarray(triangles)
    if T.ndim != 2 or T.shape[1] != 3 or T.shape[0] == 0 or not np.issubdtype(T.dtype, np.integer):
        raise ValueError(f"triangles: shape {T.shape}, dtype {T.dtype}: expected a non-empty "
                         "(m, 3) integer array")
    m = T.shape[0]
    # directed half-edges (a -> b) with the opposite vertex o and the triangle they belong to
    a = np.concatenate([T[:, 0], T[:, 1], T[:, 2]])
    b = np.concatenate([T[:, 1], T[:, 2], T[:, 0]])
    o = np.concatenate([T[:, 2], T[:, 0], T[:, 1]])
    f = np.tile(np.arange(m), 3)
    n = int(T.max()) + 1
    fwd, bwd = a < b, a > b
    key_f = a[fwd].astype(np.int64) * n + b[fwd]        # (e0, e1) run e0 -> e1
    key_b = b[bwd].astype(np.int64) * n + a[bwd]        # (e0, e1) run e1 -> e0
    of, ob = np.argsort(key_f, kind="stable"), np.argsort(key_b, kind="stable")
    kf, kb = key_f[of], key_b[ob]
    dup = int(np.sum(kf[1:] == kf[:-1]) + np.sum(kb[1:] == kb[:-1]))
    if dup or kf.size != kb.size or not np.array_equal(kf, kb):
        only_once = np.setxor1d(kf, kb).size
        raise ValueError(f"triangles: not a closed consistently oriented manifold ({dup} directed "
                         f"edges found twice, {only_once} edges without a reversed partner)")
    edges = np.column_stack([kf // n, kf % n])
    opposite = np.column_stack([o[fwd][of], o[bwd][ob]])
    if return_triangles:
        return edges, opposite, np.column_stack([f[fwd][of], f[bwd][ob]])
    return edges, opposite


# --------------------------------------------------------------------------------------------
# geometry
# --------------------------------------------------------------------------------------------

def edge_length_stats(X: np.ndarray, edges: np.ndarray) -> dict[str, float]:
    """min, mean, max and (population) standard deviation of the edge lengths |x_j - x_i|."""
    l = np.linalg.norm(X[edges[:, 1]] - X[edges[:, 0]], axis=1)
    return {"min": float(l.min()), "mean": float(l.mean()), "max": float(l.max()),
            "std": float(l.std())}


def signed_volume(X: np.ndarray, triangles: np.ndarray) -> float:
    """The enclosed volume Σ x_a · (x_b × x_c) / 6: positive for outward-oriented triangles."""
    a, b, c = (X[triangles[:, i]] for i in range(3))
    return float(np.sum(a * np.cross(b, c)) / 6.0)


def _objective(Y: np.ndarray, edges: np.ndarray, scale: float):
    """Eq. (4.2) on the unit sphere r = y/|y| (so (4.3) holds for every y), divided by ``scale``:
    f = Σ (l_i - l_mean)² / scale and its gradient with respect to y (flattened)."""
    Y = Y.reshape(-1, 3)
    rho = np.linalg.norm(Y, axis=1)
    r = Y / rho[:, None]
    d = r[edges[:, 1]] - r[edges[:, 0]]
    l = np.linalg.norm(d, axis=1)
    dev = l - l.mean()
    f = float(dev @ dev) / scale
    # ∂f/∂r: Σ 2 (l_i - l_mean) ∂l_i/∂r (the l_mean term drops out as Σ (l_i - l_mean) = 0)
    w = (2.0 / scale) * (dev / l)[:, None] * d
    n = r.shape[0]
    g = np.column_stack([np.bincount(edges[:, 1], w[:, c], n) - np.bincount(edges[:, 0], w[:, c], n)
                         for c in range(3)])
    # chain rule through r = y/|y|: ∂r/∂y = (I - r rᵀ)/|y|
    g = (g - np.sum(g * r, axis=1, keepdims=True) * r) / rho[:, None]
    return f, g.ravel()


def equalise_edge_lengths(X: np.ndarray, edges: np.ndarray) -> tuple[np.ndarray, dict]:
    """Eqs. (4.2)-(4.3): minimise Σ_i (l_i - l_mean)² over the node positions subject to
    |r_j| = R, from the positions ``X`` (on the sphere of radius R = |X_0|).

    The constraint is eliminated by the parametrisation r_j = R y_j/|y_j| (y_j ∈ R³ free; the
    objective is invariant along y_j, so the minimiser never drives y_j towards 0), and the
    objective, divided by N_s l_mean² of the start so that it is O(var/mean²), is minimised by
    scipy's L-BFGS-B with the analytic gradient (vectorised over the edges). The result is a
    local minimiser near the start (the objective is invariant under rotations; it is not convex).
    Returns the positions (exactly on the sphere) and diagnostics (objective before/after,
    iterations, the optimiser's message, wall time).
    """
    X = np.asarray(X, dtype=float)
    R = float(np.linalg.norm(X[0]))
    Y0 = X / R
    l0 = np.linalg.norm(Y0[edges[:, 1]] - Y0[edges[:, 0]], axis=1)
    scale = float(edges.shape[0] * l0.mean() ** 2)
    f0, _ = _objective(Y0.ravel(), edges, scale)
    t0 = time.perf_counter()
    with threadpool_limits(1, user_api="blas"):   # BLAS threads only slow L-BFGS-B's vector work
        res = scipy.optimize.minimize(_objective, Y0.ravel(), args=(edges, scale), jac=True,
                                      method="L-BFGS-B", options=dict(_LBFGS))
    wall = time.perf_counter() - t0
    Y = res.x.reshape(-1, 3)
    r = Y / np.linalg.norm(Y, axis=1, keepdims=True)
    diag = {"objective_before": f0 * scale, "objective_after": float(res.fun) * scale,
            "relative_variance_before": f0, "relative_variance_after": float(res.fun),
            "iterations": int(res.nit), "evaluations": int(res.nfev),
            "message": str(res.message), "wall_time_s": wall}
    return R * r, diag


# --------------------------------------------------------------------------------------------
# the meshes and their cache
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class SphereMesh:
    """A sphere mesh of §4.1: nodes ``X`` (n, 3) in m on the sphere of radius ``radius`` (to
    round-off), outward-oriented ``triangles`` (m, 3), ``edges`` (k, 2) as :func:`edges_of`
    gives them, its ``level``, whether it was ``equalised`` by (4.2)-(4.3); ``diagnostics`` of the
    equalisation of each level (keys "1", "2", ...: objective before/after, iterations, time) and
    whether it came ``from_cache``. The arrays are read-only (copy them to modify)."""

    X: np.ndarray
    triangles: np.ndarray
    edges: np.ndarray
    level: int
    radius: float
    equalised: bool
    diagnostics: dict = field(default_factory=dict)
    from_cache: bool = False

    @property
    def n_nodes(self) -> int:
        return int(self.X.shape[0])

    @property
    def counts(self) -> tuple[int, int, int]:
        """(N_p, N_s, N_e): nodes, edges, triangles (Fig. 4.2)."""
        return self.n_nodes, int(self.edges.shape[0]), int(self.triangles.shape[0])

    def edge_length_stats(self) -> dict[str, float]:
        """:func:`edge_length_stats` of this mesh (m)."""
        return edge_length_stats(self.X, self.edges)

    def hinges(self, return_triangles: bool = False):
        """:func:`hinges` of this mesh's triangles."""
        return hinges(self.triangles, return_triangles)


def sphere_cache_dir() -> Path:
    """``sphere_meshes`` beside the rest shapes' cache: ``$RBC_FEM_CACHE/sphere_meshes`` if
    RBC_FEM_CACHE is set, else ``$XDG_CACHE_HOME/rbc_fem/sphere_meshes`` (default ``~/.cache``)."""
    from .rest_shape import rest_shape_cache_dir
    return rest_shape_cache_dir().parent / "sphere_meshes"


def _cache_key(level: int) -> dict:
    return {"version": SPHERE_CACHE_VERSION, "model": "sphere (4.1)-(4.3)", "level": level,
            "lbfgs": dict(_LBFGS)}


def _cache_path(directory: Path, level: int) -> Path:
    return directory / f"sphere_L{level}_v{SPHERE_CACHE_VERSION}.npz"


def _load(path: Path, level: int):
    """The unit-sphere nodes and diagnostics of a cache file, or None if it is missing, unreadable,
    of another key or not a valid level-``level`` mesh (then it is recomputed)."""
    try:
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
            Y = np.array(z["X"], dtype=float)
        if meta.get("key") != json.loads(json.dumps(_cache_key(level))):
            return None
        if Y.shape != (mesh_counts(level)[0], 3) or not np.all(np.isfinite(Y)):
            return None
        if np.max(np.abs(np.linalg.norm(Y, axis=1) - 1.0)) > 1e-13:
            return None
        return Y, meta["diagnostics"]
    except Exception:  # unreadable, partial or foreign file: recompute (and overwrite)
        return None


def _save(path: Path, level: int, Y: np.ndarray, diagnostics: dict) -> None:
    meta = json.dumps({"key": _cache_key(level), "diagnostics": diagnostics}, sort_keys=True)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".tmp-", suffix=".npz")
        try:
            with os.fdopen(fd, "wb") as f:
                np.savez(f, X=Y, meta=np.array(meta))
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
    except OSError as exc:
        warnings.warn(f"sphere mesh not cached ({path.parent}: {exc})", RuntimeWarning, stacklevel=3)


def _topology(level: int) -> tuple[np.ndarray, np.ndarray]:
    """Unit-sphere nodes (subdivided and projected, not equalised) and triangles of a level."""
    X, T = level0()
    for _ in range(level):
        X, T = subdivide(X, T)
        X /= np.linalg.norm(X, axis=1, keepdims=True)
    return X, T


def _equalised(level: int, use_cache: bool, directory: Path) -> tuple[np.ndarray, dict, bool]:
    """Unit-sphere nodes of the equalised level, its diagnostics (all levels up to it) and whether
    they came from the cache. Level n+1 is built from the equalised level n (§4.1)."""
    if level == 0:
        return level0()[0], {}, False
    path = _cache_path(directory, level)
    if use_cache and path.is_file():
        hit = _load(path, level)
        if hit is not None:
            return hit[0], hit[1], True
    Yc, diag, _ = _equalised(level - 1, use_cache, directory)
    _, Tc = _topology(level - 1)
    Y, T = subdivide(Yc, Tc)
    Y /= np.linalg.norm(Y, axis=1, keepdims=True)
    edges = edges_of(T)
    before = edge_length_stats(Y, edges)
    Y, d = equalise_edge_lengths(Y, edges)
    Y /= np.linalg.norm(Y, axis=1, keepdims=True)
    d.update(stats_before=before, stats_after=edge_length_stats(Y, edges))
    diag = dict(diag)
    diag[str(level)] = d
    diag = json.loads(json.dumps(diag))
    if use_cache:
        _save(path, level, Y, diag)
    return Y, diag, False


def _check_level(level) -> int:
    if not (isinstance(level, Integral) and not isinstance(level, bool) and 0 <= level <= MAX_LEVEL):
        raise ValueError(f"sphere_mesh: level = {level!r}: accepted integers 0..{MAX_LEVEL}")
    return int(level)


def _check_radius(radius) -> float:
    if not (isinstance(radius, Real) and not isinstance(radius, bool) and math.isfinite(radius)
            and radius > 0):
        raise ValueError(f"sphere_mesh: radius = {radius!r}: accepted a finite real number > 0 "
                         f"(metres; the dissertation's sphere R_SPHERE = {R_SPHERE:.6g} m)")
    return float(radius)


def sphere_mesh(level: int, radius: float = R_SPHERE, equalise: bool = True, *,
                use_cache: bool = True, cache_dir: str | os.PathLike | None = None) -> SphereMesh:
    """The level-``level`` sphere mesh of §4.1 on the sphere of ``radius`` (m).

    Level 0 is (4.1) (:func:`level0`). ``equalise=True``: each level n+1 is the equalised level n
    subdivided (:func:`subdivide`), projected onto the sphere and equalised by (4.2)-(4.3)
    (:func:`equalise_edge_lengths`), as §4.1 describes; ``equalise=False``: subdivision and
    projection only (level 0 is the same either way). The equalised unit-sphere nodes are read
    from / written to ``cache_dir`` (default :func:`sphere_cache_dir`) when ``use_cache``; a file
    that cannot be read or does not match is recomputed and overwritten.

    Raises ValueError for a level outside the integers 0..MAX_LEVEL or a radius that is not a
    positive finite number.
    """
    level, radius = _check_level(level), _check_radius(radius)
    if not isinstance(equalise, (bool, np.bool_)):
        raise ValueError(f"sphere_mesh: equalise = {equalise!r}: accepted True or False")
    directory = Path(cache_dir) if cache_dir is not None else sphere_cache_dir()
    Yraw, T = _topology(level)
    if equalise:
        Y, diag, cached = _equalised(level, use_cache, directory)
    else:
        Y, diag, cached = Yraw, {}, False
    X = radius * Y
    edges = edges_of(T)
    for a in (X, T, edges):
        a.flags.writeable = False
    return SphereMesh(X, T, edges, level, radius, bool(equalise), diag, cached)
