"""The biconcave rest shape of the 3D cell, §4.1, and the static equilibria of the network.

§4.1 takes the sphere of area 135 µm² (a level-L mesh of :mod:`rbc_fem.membrane.sphere`) with
the uniform natural state (α = 0 in (2.17)-(2.18)) and reduces its volume to V_t = 94 µm³ by the
penalty (2.21); the equilibrium is the rest shape, which then becomes the memory (l^0, θ^0) of
(2.17)-(2.18). The dissertation relaxes the damped dynamics (2.10); here the equilibrium is found
by minimising W (:func:`minimise_energy`: Newton's method on the exact sparse Hessian inside a
Levenberg–Marquardt trust region that keeps the shifted Hessian positive definite, so it cannot
stop on a saddle; or scipy's ``trust-krylov`` with exact Hessian-vector products): the
equilibrium is the same, the route is shorter. Choices:

* Seed: the sphere flattened along z by ``seed_flattening`` (0.9), so that the volume loss
  buckles it into a discocyte with its axis on z (the meshes are mirror-symmetric in z).
* ``start = "coarser"`` (default): level L starts from the level L-1 rest shape subdivided
  (the level-L mesh is the level-L-1 one subdivided, §4.1), level 1 from the seeded sphere;
  ``"sphere"``: every level from the seeded sphere.
* The volume: with V_t in (2.21) and k_V = 50 N/m² the equilibrium volume is ~1 % above V_t
  (the penalty balances the pressure the bending and stretching need). With
  ``exact_volume`` (default) the reference volume of (2.21) is lowered until the equilibrium
  volume is V_t (to ``volume_rtol``); the model of the rest shape carries that reference
  (:attr:`RestShape3D.volume_reference`), so the shape stays an equilibrium. The pure-penalty
  volume is kept in the diagnostics.
* Orientation: centred on its centroid, the smallest principal axis turned onto z.

Results are cached in ``rest_shape_cache_dir()`` (as the 2D rest shapes), one ``.npz`` per
level and parameter set, written atomically.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import tempfile
import time
import warnings
from dataclasses import asdict, dataclass, field
from numbers import Integral
from pathlib import Path

import numpy as np
import scipy.optimize
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .network3d import Network3DParameters, SpringNetwork3D
from .rest_shape import rest_shape_cache_dir
from .ring2d import _check_real

__all__ = ["EquilibriumSolver", "RestShapeSolver3D", "RestShape3D", "get_rest_shape_3d",
           "minimise_energy", "shape_measures", "thickness_profile", "align_axis",
           "REST_SHAPE_3D_VERSION"]

#: Bumped whenever the algorithm changes the result, so that old cache files are not reused.
REST_SHAPE_3D_VERSION = 2


# --------------------------------------------------------------------------------------------
# static equilibrium
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class EquilibriumSolver:
    """Settings of :func:`minimise_energy`.

    method:    "newton": Newton's method on the exact sparse Hessian (the rank-one global
               terms by Woodbury's formula) with a Levenberg–Marquardt shift μ·d̄ (d̄ the mean
               diagonal) adapted by the ratio of actual to predicted decrease, i.e. a trust
               region, one sparse LU (scipy's SuperLU) per trial step; "trust-krylov": scipy's
               trust-region Newton–Krylov with exact Hessian-vector products (no preconditioner:
               many products on fine meshes).
    force_tol: stop when the residual force max_i |F_i + f_i| < force_tol · k_l l̄^S (l̄^S the
               mean sphere edge; k_l l̄^S ≈ 2 pN at level 4).
    maxiter:   iterations at most (RuntimeError beyond).
    """

    method: str = "newton"
    force_tol: float = 1e-7
    maxiter: int = 2000

    def __post_init__(self):
        if self.method not in ("newton", "trust-krylov"):
            raise ValueError(f"EquilibriumSolver.method = {self.method!r}: accepted 'newton' or "
                             "'trust-krylov'")
        _check_real("EquilibriumSolver", "force_tol", self.force_tol, 0.0, 1.0, True, False)
        if not (isinstance(self.maxiter, Integral) and not isinstance(self.maxiter, bool)
                and self.maxiter >= 1):
            raise ValueError(f"EquilibriumSolver.maxiter = {self.maxiter!r}: accepted integers >= 1")


def _newton(model, X, f_ext, tol, maxiter):
    """Levenberg–Marquardt-safeguarded Newton (see :class:`EquilibriumSolver`)."""
    def work(Y):
        return model.energy(Y) - float(np.sum(f_ext * Y))

    E = work(X)
    mu, mu_min = 1e-6, 1e-10
    free = not np.any(f_ext)
    n = len(X)
    c = X.mean(axis=0)
    rigid = np.zeros((3 * n, 6))
    for a in range(3):
        rigid[a::3, a] = 1.0
        e = np.zeros(3)
        e[a] = 1.0
        rigid[:, 3 + a] = np.cross(e, X - c).ravel()
    rigid = np.linalg.qr(rigid)[0]
    n_lu = it = 0
    resid = math.inf
    for it in range(maxiter + 1):
        g = (model.gradient(X) - f_ext).ravel()
        resid = float(np.max(np.abs(g)))
        if resid < tol or it == maxiter:
            break
        Hs, U, w = model.hessian_parts(X, terms="all")
        dbar = float(np.mean(np.abs(Hs.diagonal())))
        # the rigid motions the gradient is orthogonal to (translations; rotations too without a
        # load) are null directions of H: stiffened by d̄ (a low-rank term, it leaves the step
        # elsewhere unchanged), so that round-off in them cannot spoil the inertia test and μ
        # can fall to the Newton step
        R = rigid if free else rigid[:, :3]
        U, w = np.column_stack([U, R]), np.concatenate([w, np.full(R.shape[1], dbar)])
        I = sp.identity(Hs.shape[0], format="csc")
        for _ in range(60):
            try:
                lu = spla.splu((Hs + (mu * dbar) * I).tocsc(), permc_spec="MMD_AT_PLUS_A",
                               diag_pivot_thresh=0.0, options={"SymmetricMode": True})
                n_lu += 1
                # diagonal pivots: the signs of U's diagonal are the inertia of the sparse part
                # A = H_s + μ d̄ I (Sylvester); with S = W⁻¹ + UᵀA⁻¹U (Woodbury's capacitance)
                # A + UWUᵀ has neg(A) - neg(S) negative eigenvalues (Haynsworth). A shifted
                # Hessian that is not positive definite is shifted more.
                Z = lu.solve(U)
                S = np.diag(1.0 / w) + U.T @ Z
                S = 0.5 * (S + S.T)
                n_neg = int(np.sum(lu.U.diagonal() <= 0.0)) - int(np.sum(np.linalg.eigvalsh(S) < 0))
                if n_neg > 0 or np.any(lu.perm_r != lu.perm_c):
                    mu = max(mu, mu_min) * 8.0
                    continue
                d = lu.solve(-g)
                d = d - Z @ np.linalg.solve(S, U.T @ d)
            except RuntimeError:          # exactly singular: shift more
                mu *= 10.0
                continue
            Hd = Hs @ d + U @ (w * (U.T @ d))
            pred = float(g @ d + 0.5 * d @ Hd)
            Xn = X + d.reshape(-1, 3)
            En = work(Xn)
            if pred < 0.0 and np.isfinite(En) and (En - E) <= 0.25 * pred + 1e-15 * abs(E):
                ratio = (En - E) / pred
                X, E = Xn, En
                mu = max(mu_min, mu * (0.1 if ratio > 0.75 else 0.5))
                break
            mu = max(mu, mu_min) * 8.0
        else:
            break
    return X, {"iterations": it, "factorisations": n_lu, "residual_force": resid}


def minimise_energy(model: SpringNetwork3D, X0, load=None, solver: EquilibriumSolver | None = None
                    ) -> tuple[np.ndarray, dict]:
    """The static equilibrium nearest X0: a minimiser of W(X) - Σ_i f_i · X_i, f = ``load``
    (n, 3) constant external node forces (N; None: none), by the method of ``solver``
    (:class:`EquilibriumSolver`), analytic gradient and exact Hessian.

    Returns (X, info): info has the iterations, factorisations or Hessian-vector products, the
    residual max|F + f| (N) and its tolerance, the wall time. Raises RuntimeError if the residual
    is above the tolerance at the end.
    """
    solver = EquilibriumSolver() if solver is None else solver
    X0 = model._positions(X0)
    f_ext = np.zeros_like(X0) if load is None else model._positions(load)
    tol = solver.force_tol * model.params.k_l * float(np.mean(model.l_S))
    t0 = time.perf_counter()
    if solver.method == "newton":
        X, info = _newton(model, np.array(X0, float), f_ext, tol, solver.maxiter)
    else:
        X, info = _trust_krylov(model, X0, f_ext, tol, solver.maxiter)
    info.update(residual_tol=tol, method=solver.method, wall_time_s=time.perf_counter() - t0)
    if not info["residual_force"] < tol:
        raise RuntimeError(f"minimise_energy: residual force {info['residual_force']:.3e} N above "
                           f"the tolerance {tol:.3e} N after {info['iterations']} iterations")
    return X, info


def _trust_krylov(model, X0, f_ext, tol, maxiter):
    """scipy's trust-krylov; variables in µm, energy in k_l µm²."""
    L = 1e-6
    Es = model.params.k_l * L * L

    def fun(x):
        X = x.reshape(-1, 3) * L
        g = model.gradient(X) - f_ext
        return (model.energy(X) - float(np.sum(f_ext * X))) / Es, g.ravel() * (L / Es)

    def hessp(x, p):
        return model.hessian_vector(x.reshape(-1, 3) * L, p.reshape(-1, 3)).ravel() * (L * L / Es)

    x = X0.ravel() / L
    nit = nhev = 0
    for _ in range(3):     # a restart clears a trust radius shrunk by round-off
        res = scipy.optimize.minimize(fun, x, jac=True, hessp=hessp, method="trust-krylov",
                                      options={"maxiter": maxiter, "gtol": 0.5 * tol * L / Es})
        x = res.x
        nit += int(res.nit)
        nhev += int(getattr(res, "nhev", 0))
        resid = float(np.max(np.abs(res.jac))) * Es / L
        if resid < tol:
            break
    return x.reshape(-1, 3) * L, {"iterations": nit, "hessian_vector_products": nhev,
                                  "residual_force": resid}


# --------------------------------------------------------------------------------------------
# measures of a cell
# --------------------------------------------------------------------------------------------

def align_axis(X) -> np.ndarray:
    """X centred on its node centroid and turned (the smallest rotation) so that its smallest
    principal axis is z."""
    Y = np.asarray(X, float) - np.mean(X, axis=0)
    w, V = np.linalg.eigh(Y.T @ Y)
    a = V[:, 0] * (1.0 if V[2, 0] >= 0 else -1.0)
    z = np.array([0.0, 0.0, 1.0])
    v, c = np.cross(a, z), float(a @ z)
    if np.linalg.norm(v) < 1e-15:
        return Y
    K = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    R = np.eye(3) + K + K @ K / (1.0 + c)
    return Y @ R.T


def thickness_profile(X, triangles, radii, azimuths=6) -> np.ndarray:
    """The thickness (extent in z) of the closed surface along vertical lines at distance r from
    the z axis, averaged over ``azimuths`` directions; (len(radii),) in the units of X (NaN where a
    line misses the surface)."""
    X = np.asarray(X, float)
    P = X[np.asarray(triangles)]                          # (m, 3, 3)
    a, b, c = P[:, 0, :2], P[:, 1, :2], P[:, 2, :2]
    det = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (c[:, 0] - a[:, 0]) * (b[:, 1] - a[:, 1])
    out = np.zeros((azimuths, len(radii)))
    for k, phi in enumerate(np.arange(azimuths) * (math.pi / azimuths)):
        q = np.column_stack([np.cos(phi) * np.asarray(radii), np.sin(phi) * np.asarray(radii)])
        dx, dy = q[:, None, 0] - a[None, :, 0], q[:, None, 1] - a[None, :, 1]
        with np.errstate(divide="ignore", invalid="ignore"):
            u = (dx * (c[:, 1] - a[:, 1]) - dy * (c[:, 0] - a[:, 0])) / det
            v = (dy * (b[:, 0] - a[:, 0]) - dx * (b[:, 1] - a[:, 1])) / det
        inside = (u >= -1e-12) & (v >= -1e-12) & (u + v <= 1 + 1e-12) & (det != 0)
        z = P[:, 0, 2] + u * (P[:, 1, 2] - P[:, 0, 2]) + v * (P[:, 2, 2] - P[:, 0, 2])
        zt = np.where(inside, z, -np.inf).max(axis=1)
        zb = np.where(inside, z, np.inf).min(axis=1)
        out[k] = np.where(np.isfinite(zt) & np.isfinite(zb), zt - zb, np.nan)
    if azimuths == 1:
        return out[0]
    with warnings.catch_warnings():   # a radius that every line misses (past a bent rim) stays NaN
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmean(out, axis=0)


def shape_measures(X, triangles) -> dict:
    """Diameter (in the xy plane: twice the largest distance from the z axis), the thickness
    profile's maximum and the radius where it is, the dimple (centre) thickness; X aligned by
    :func:`align_axis` first. Lengths in m."""
    Y = align_axis(X)
    rho = np.hypot(Y[:, 0], Y[:, 1])
    R = float(rho.max())
    r = np.linspace(0.0, 0.98 * R, 197)
    h = thickness_profile(Y, triangles, r)
    i = int(np.nanargmax(h))
    return {"diameter": 2.0 * R, "max_thickness": float(h[i]), "max_thickness_radius": float(r[i]),
            "max_thickness_radius_rel": float(r[i] / R), "dimple_thickness": float(h[0]),
            "height_z": float(Y[:, 2].max() - Y[:, 2].min())}


# --------------------------------------------------------------------------------------------
# the rest shape
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class RestShapeSolver3D:
    """Settings of the rest shape (§4.1); part of the cache key.

    seed_flattening: the sphere's z scaled by this before the minimisation (0 < s ≤ 1).
    start:           "coarser" (level L from the level L-1 rest shape subdivided) or "sphere".
    exact_volume:    lower the reference volume of (2.21) until V = V_t (see the module).
    volume_rtol:     |V - V_t|/V_t accepted with exact_volume.
    equilibrium:     :class:`EquilibriumSolver`.
    """

    seed_flattening: float = 0.9
    start: str = "coarser"
    exact_volume: bool = True
    volume_rtol: float = 1e-5
    equilibrium: EquilibriumSolver = field(default_factory=EquilibriumSolver)

    def __post_init__(self):
        own = "RestShapeSolver3D"
        _check_real(own, "seed_flattening", self.seed_flattening, 0.0, 1.0, True, False)
        _check_real(own, "volume_rtol", self.volume_rtol, 0.0, 0.01, True, False)
        if self.start not in ("coarser", "sphere"):
            raise ValueError(f"{own}.start = {self.start!r}: accepted 'coarser' or 'sphere'")
        if not isinstance(self.exact_volume, bool):
            raise ValueError(f"{own}.exact_volume = {self.exact_volume!r}: accepted True or False")
        if not isinstance(self.equilibrium, EquilibriumSolver):
            raise ValueError(f"{own}.equilibrium = {self.equilibrium!r}: expected an EquilibriumSolver")


@dataclass
class RestShape3D:
    """A 3D rest shape: nodes X (n, 3) in m (centred, axis z), the sphere mesh it came from
    (``X_sphere`` scaled to the sphere area, ``triangles``), its ``level``, the parameters, the
    reference volume of (2.21) it is an equilibrium with, and diagnostics (see
    :func:`get_rest_shape_3d`)."""

    X: np.ndarray
    X_sphere: np.ndarray
    triangles: np.ndarray
    level: int
    params: Network3DParameters
    volume_reference: float
    diagnostics: dict = field(default_factory=dict)
    from_cache: bool = False
    path: Path | None = None

    def model(self, alpha: float | None = None) -> SpringNetwork3D:
        """The network with this shape as its memory (l^0 = lengths(X), θ^0 = angles(X)), the
        sphere's l^S, A^0, the reference volume and α = ``alpha`` (default: that of params)."""
        p = self.params if alpha is None else self.params.replace(alpha=alpha)
        base = SpringNetwork3D(self.X_sphere, self.triangles, p,
                               volume_reference=self.volume_reference)
        return base.with_memory(self.X)


def _sphere(level: int):
    from .sphere import sphere_mesh

    return sphere_mesh(level)


def _cache_key(level, params, solver, X_sphere) -> dict:
    p = {k: v for k, v in asdict(params).items() if k != "alpha"}  # α plays no role (α = 0)
    s = asdict(solver)
    digest = hashlib.sha256(np.ascontiguousarray(np.round(X_sphere, 15)).tobytes()).hexdigest()[:16]
    return {"version": REST_SHAPE_3D_VERSION, "model": "network3d", "level": level,
            "params": p, "solver": s, "sphere": digest}


def _cache_path(directory: Path, key: dict) -> Path:
    digest = hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:20]
    return directory / f"network3d_L{key['level']}_{digest}.npz"


def _load(path, key):
    try:
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
            if meta.get("key") != json.loads(json.dumps(key)):
                return None
            return np.array(z["X"]), float(meta["volume_reference"]), meta["diagnostics"]
    except Exception:  # unreadable or partial: recompute (and overwrite)
        return None


def _save(path, key, X, volume_reference, diagnostics) -> bool:
    meta = json.dumps({"key": key, "volume_reference": volume_reference,
                       "diagnostics": diagnostics}, sort_keys=True)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".tmp-", suffix=".npz")
        try:
            with os.fdopen(fd, "wb") as f:
                np.savez(f, X=X, meta=np.array(meta))
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        return True
    except OSError as exc:
        warnings.warn(f"3D rest shape not cached ({path.parent}: {exc})", RuntimeWarning,
                      stacklevel=3)
        return False


def get_rest_shape_3d(level: int, params: Network3DParameters | None = None,
                      solver: RestShapeSolver3D | None = None, use_cache: bool = True,
                      cache_dir: str | os.PathLike | None = None) -> RestShape3D:
    """The biconcave rest shape of the level-``level`` mesh (§4.1), from the cache or computed.

    params: the network's parameters (α is kept for :meth:`RestShape3D.model` but the shape is
        computed with α = 0). solver: :class:`RestShapeSolver3D`.

    Diagnostics: volume, area (m³, m²) and their errors against V_t and the sphere area, the
    shape measures of :func:`shape_measures`, the energies per term (J), the residual force (N),
    the pure-penalty volume, the reference volume, iterations, and the wall time (s; of this
    level alone, and with the coarser levels it started from).
    """
    if not (isinstance(level, Integral) and not isinstance(level, bool) and 1 <= level <= 6):
        raise ValueError(f"get_rest_shape_3d: level = {level!r}: accepted integers 1..6")
    params = Network3DParameters() if params is None else params
    if not isinstance(params, Network3DParameters):
        raise ValueError(f"params = {params!r}: expected a Network3DParameters")
    solver = RestShapeSolver3D() if solver is None else solver
    if not isinstance(solver, RestShapeSolver3D):
        raise ValueError(f"solver = {solver!r}: expected a RestShapeSolver3D")
    p0 = params.replace(alpha=0.0)
    mesh = _sphere(level)
    model = SpringNetwork3D(mesh.X, mesh.triangles, p0)
    key = _cache_key(level, params, solver, model.X_sphere)
    directory = Path(cache_dir) if cache_dir is not None else rest_shape_cache_dir()
    path = _cache_path(directory, key)
    if use_cache and path.is_file():
        hit = _load(path, key)
        if hit is not None:
            X, vref, diag = hit
            return RestShape3D(X, model.X_sphere, model.triangles, level, params, vref, diag,
                               from_cache=True, path=path)

    t_all = time.perf_counter()
    before = 0.0
    if solver.start == "coarser" and level > 1:
        from .sphere import subdivide

        coarse = get_rest_shape_3d(level - 1, params, solver, use_cache, cache_dir)
        X0 = subdivide(coarse.X, coarse.triangles)[0]
        vref = coarse.volume_reference
        before = float(coarse.diagnostics.get("wall_time_total_s", 0.0))
    else:
        c = model.X_sphere.mean(axis=0)
        X0 = c + (model.X_sphere - c) * np.array([1.0, 1.0, solver.seed_flattening])
        vref = params.V_t
    t0 = time.perf_counter()
    solves = []
    X, info = minimise_energy(model.with_volume_reference(vref), X0, solver=solver.equilibrium)
    solves.append(info)
    V_penalty = model.volume(X) if vref == params.V_t else None
    for _ in range(8):
        V = model.volume(X)
        if not solver.exact_volume or abs(V - params.V_t) < solver.volume_rtol * params.V_t:
            break
        # the pressure p = k_V (V - V_ref)/V_ref held, V_ref such that the equilibrium is V_t
        pk = (V - vref) / vref
        vref = params.V_t / (1.0 + pk)
        X, info = minimise_energy(model.with_volume_reference(vref), X, solver=solver.equilibrium)
        solves.append(info)
    else:
        raise RuntimeError(f"rest shape level {level}: volume {model.volume(X):.6g} m³ not within "
                           f"{solver.volume_rtol} of V_t = {params.V_t} after 8 corrections")
    wall = time.perf_counter() - t0
    if V_penalty is None:  # started from a coarser level: the pure penalty's volume once more
        Xp, _ = minimise_energy(model, X, solver=solver.equilibrium)
        V_penalty = model.volume(Xp)
    X = align_axis(X)
    final = model.with_volume_reference(vref)
    V, A = final.volume(X), final.area(X)
    F = final.forces(X)
    Al = final.triangle_areas(X)
    diag = {"level": level, "counts": [int(model.n_nodes), int(len(model.edges)),
                                        int(len(model.triangles))],
            "volume": V, "volume_rel_error": (V - params.V_t) / params.V_t,
            "area": A, "area_rel_error": (A - params.sphere_area) / params.sphere_area,
            "local_area_max_rel_change": float(np.max(np.abs(Al / model.A0_local - 1.0))),
            "volume_penalty_only": V_penalty,
            "volume_penalty_only_rel_error": (V_penalty - params.V_t) / params.V_t,
            "volume_reference": vref, "start": solver.start if level > 1 else "sphere",
            "residual_force": float(np.max(np.abs(F))),
            "force_scale": params.k_l * float(np.mean(model.l_S)),
            "energies": final.energies(X), **shape_measures(X, model.triangles),
            "iterations": sum(s["iterations"] for s in solves),
            "factorisations": sum(s.get("factorisations", 0) for s in solves),
            "hessian_vector_products": sum(s.get("hessian_vector_products", 0) for s in solves),
            "solves": len(solves), "wall_time_s": wall,
            "wall_time_total_s": before + (time.perf_counter() - t_all)}
    diag = json.loads(json.dumps(diag))
    saved = use_cache and _save(path, key, X, vref, diag)
    return RestShape3D(X, model.X_sphere, model.triangles, level, params, vref, diag,
                       from_cache=False, path=path if saved else None)
