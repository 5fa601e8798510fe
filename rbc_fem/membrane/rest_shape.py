"""The rest (reference) shape of the 2D cell by area reduction, §2.1.

The dissertation obtains the initial shape, which also serves as the natural state θ⁰ of the
shape-memory bending energy (2.7), as follows: a circle of radius R0 discretised by N particles,
with a *uniform* natural state (α = 1, θ⁰_i = 0), is deflated by the area penalty (2.8) towards
s_e = s* π R0² (s* the swelling ratio), each particle obeying the damped dynamics (2.10)

    m r̈_i + γ ṙ_i = F_i,

discretised by a second-order finite-difference scheme, until the ring is at rest. Here that
scheme is the central-difference (Störmer–Verlet with centred damping) recursion

    m (r^{n+1} - 2 r^n + r^{n-1})/Δt² + γ (r^{n+1} - r^{n-1})/(2Δt) = F(r^n),

second-order accurate, explicit, and stable for Δt < 2/ω_max = 2 √(m/λ_max) whatever γ.

Choices the text leaves open (m, γ, Δt, how the area is reduced), see :class:`RestShapeSolver`:

* m = ρ s_e / N, ρ = 1000 kg/m³ (the cell's content lumped onto the particles, per unit
  thickness). Only the equilibrium matters: scaling m by c and (Δt, γ) by √c leaves the
  iterates unchanged, so m only fixes the time unit.
* Δt = courant · 2 √(m/λ_max), λ_max the largest eigenvalue of the Gauss–Newton Hessian (all
  terms) at the initial circle (the stretching modes, ≈ 4 k_l/l0²).
* γ = damping · 2 √(m λ_soft), λ_soft the softest non-rigid eigenvalue of the exact Hessian of
  the circle (its n = 2 bending mode): about critical damping of the slowest mode, which makes
  the number of steps ∝ √(λ_max/λ_soft) instead of λ_max/λ_soft for an overdamped (gradient-flow)
  choice.
* The target area is lowered smoothly from the area of the initial polygon to s_e over
  ``ramp`` · √(m/λ_soft). Deflating at once releases k_s/2 ((s_0 - s_e)/s_e)² (≈ 6e-6 N at
  s* = 0.481), more than the springs can store by shrinking the circle (at most N k_l/2 ≈ 2e-6 N):
  the lightly damped stiff modes collapse the ring through itself (tried: the run blows up).
* The circle is seeded with a tiny cos 2φ perturbation (long axis x) so that it buckles into the
  two-dimpled (biconcave) shape, dimples on the y axis, particle 0 on the +x axis (N even).
* The exact dynamics keeps the D2 symmetry (mirror x, mirror y) of the seed, but round-off
  excites the unstable asymmetric modes while the circle buckles, and what they leave at rest is
  a rigid rotation plus a tank-treading shift of the particles along the contour: neutral (or
  nearly neutral, ~1e-5 N/m against ~1e6 N/m for stretching) modes of a uniform natural state,
  which the damping never removes (0.2° and 5e-4 R0 at s* = 0.481 without a remedy). So the state
  is projected onto the D2-symmetric configurations (the average over the four mirror images,
  particle indices mapped accordingly) every few steps: eq. (2.10) restricted to symmetric cells.
  The asymmetry found before the final projection is recorded in the diagnostics.

Results are cached in ``rest_shape_cache_dir()`` (``$RBC_FEM_CACHE/rest_shapes`` or
``~/.cache/rbc_fem/rest_shapes``), one ``.npz`` per set of parameters, written atomically.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import tempfile
import time
import warnings
from dataclasses import dataclass, field, fields
from numbers import Integral
from pathlib import Path

import numpy as np

from .ring2d import Ring2DParameters, SpringRing2D, _check_real, circle, signed_area, turning_angles

__all__ = ["RestShape", "RestShapeSolver", "get_rest_shape", "rest_shape_cache_dir",
           "CACHE_VERSION"]

#: Bumped whenever the algorithm changes the result, so that old cache files are not reused.
CACHE_VERSION = 2  # 2: the Newton polish (_polish)


@dataclass(frozen=True)
class RestShapeSolver:
    """Settings of the pseudo-dynamics (2.10) for the rest shape (dimensionless unless noted).

    courant:   Δt = courant · 2√(m/λ_max), in (0, 1).
    damping:   γ = damping · 2√(m λ_soft) (1 = critical damping of the softest bending mode).
    ramp:      duration of the area reduction in units of √(m/λ_soft).
    seed:      relative amplitude ε of the initial perturbation r = R0 (1 + ε cos 2φ).
    force_tol: rest when max|F_i| < force_tol · k_l/l0 and max|ṙ_i| < force_tol · k_l/(l0 γ)
               (the drift velocity such a force would give against the damping).
    max_steps: give up (RuntimeError) after this many steps.
    density:   ρ in m = ρ s_e/N, kg/m³.
    """

    courant: float = 0.7
    damping: float = 1.5
    ramp: float = 5.0
    seed: float = 1e-4
    force_tol: float = 1e-9
    max_steps: int = 500_000
    density: float = 1000.0

    def __post_init__(self):
        own = "RestShapeSolver"
        inf = math.inf
        _check_real(own, "courant", self.courant, 0.0, 1.0, True, True)
        _check_real(own, "damping", self.damping, 0.0, inf, True, True)
        _check_real(own, "ramp", self.ramp, 0.0, inf, False, True)
        _check_real(own, "seed", self.seed, 0.0, 0.1, True, False)
        _check_real(own, "force_tol", self.force_tol, 0.0, 1e-3, True, False)
        _check_real(own, "density", self.density, 0.0, inf, True, True, "kg/m³")
        if not (isinstance(self.max_steps, Integral) and not isinstance(self.max_steps, bool)
                and self.max_steps >= 1):
            raise ValueError(f"{own}.max_steps = {self.max_steps!r}: accepted range integers >= 1")


@dataclass
class RestShape:
    """A rest shape: positions X (N, 2) in m, counter-clockwise, long axis x, particle 0 on the +x
    axis; θ⁰ = angles(X) for eq. (2.7); the spring length l0 (2 R0 sin(π/N)) and area target s_e
    (= s* π R0²) it was computed with; diagnostics of the computation."""

    X: np.ndarray
    theta0: np.ndarray
    params: Ring2DParameters
    swelling_ratio: float
    l0: float
    area_target: float
    diagnostics: dict = field(default_factory=dict)
    from_cache: bool = False
    path: Path | None = None

    def model(self, alpha: float | None = None, area_penalty: bool = True) -> SpringRing2D:
        """The spring ring with this shape as its natural state: θ⁰ = angles(X), the same l0,
        s_e = s* π R0² (``area_penalty=False`` drops Γ_s) and α = ``alpha`` (default: the α of
        ``params``)."""
        p = self.params if alpha is None else self.params.replace(alpha=alpha)
        return SpringRing2D(p, l0=self.l0, theta0=self.theta0,
                            area_target=self.area_target if area_penalty else None)


# --------------------------------------------------------------------------------------------
# cache
# --------------------------------------------------------------------------------------------

def rest_shape_cache_dir() -> Path:
    """``$RBC_FEM_CACHE/rest_shapes`` if RBC_FEM_CACHE is set, else
    ``$XDG_CACHE_HOME/rbc_fem/rest_shapes`` (default ``~/.cache/rbc_fem/rest_shapes``)."""
    root = os.environ.get("RBC_FEM_CACHE")
    if root:
        return Path(root).expanduser() / "rest_shapes"
    xdg = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(xdg).expanduser() / "rbc_fem" / "rest_shapes"


def _cache_key(params: Ring2DParameters, swelling_ratio: float, solver: RestShapeSolver) -> dict:
    # α is not part of the key: the rest shape is computed with α = 1, θ⁰ = 0 whatever α is.
    key = {"version": CACHE_VERSION, "model": "ring2d",
           "k_l": params.k_l, "k_b": params.k_b, "k_s": params.k_s, "R0": params.R0, "N": params.N,
           "swelling_ratio": float(swelling_ratio)}
    key.update({f"solver.{f.name}": getattr(solver, f.name) for f in fields(solver)})
    return key


def _cache_path(directory: Path, key: dict) -> Path:
    digest = hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:20]
    return directory / f"ring2d_N{key['N']}_s{key['swelling_ratio']:.4f}_{digest}.npz"


def _load(path: Path, key: dict):
    try:
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
            if meta.get("key") != json.loads(json.dumps(key)):
                return None
            return np.array(z["X"]), np.array(z["theta0"]), meta["diagnostics"]
    except Exception:  # unreadable or partial file: recompute (and overwrite)
        return None


def _save(path: Path, key: dict, X, theta0, diagnostics) -> bool:
    meta = json.dumps({"key": key, "diagnostics": diagnostics}, sort_keys=True)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".tmp-", suffix=".npz")
        try:
            with os.fdopen(fd, "wb") as f:
                np.savez(f, X=X, theta0=theta0, meta=np.array(meta))
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        return True
    except OSError as exc:
        warnings.warn(f"rest shape not cached ({path.parent}: {exc})", RuntimeWarning, stacklevel=3)
        return False


# --------------------------------------------------------------------------------------------
# the computation
# --------------------------------------------------------------------------------------------

#: Project the state onto the D2-symmetric configurations every this many steps (see the module
#: docstring).
_SYMMETRISE_EVERY = 10


def _mirror_x(X):
    """Mirror about the x axis, re-indexed so that particle i maps to particle -i (N even)."""
    Y = X[(-np.arange(len(X))) % len(X)].copy()
    Y[:, 1] *= -1.0
    return Y


def _mirror_y(X):
    """Mirror about the y axis, re-indexed so that particle i maps to particle N/2 - i."""
    N = len(X)
    Y = X[(N // 2 - np.arange(N)) % N].copy()
    Y[:, 0] *= -1.0
    return Y


def _symmetrise(X):
    """Average over the group {id, mirror x, mirror y, both} (the D2 symmetry of the seed)."""
    A = _mirror_x(X)
    return 0.25 * (X + A + _mirror_y(X) + _mirror_y(A))


def _polish(model, X, steps: int = 6):
    """Newton steps H δ = F on the exact Hessian (all terms), each result symmetrised, from the
    rested shape: the dynamics stops at its force tolerance (~1e-9 k_l/l0), where the shape still
    depends on the path there (measured: OpenBLAS's kernels on another CPU change λ_soft in its
    ninth digit, so γ, and the shape by 1.5e-7 R0). The D2-symmetric equilibrium is unique, so
    polished to round-off it is the same on every machine. The rigid and the nearly neutral
    (tank-treading, ~1e-5 N/m) modes are not symmetric: they are cut from the least-squares solve
    (rcond 1e-9) and by the symmetrisation. Returns X and (steps taken, max|F| before)."""
    F = model.forces(X)
    f0 = float(np.max(np.abs(F)))
    k = 0
    for k in range(1, steps + 1):
        H = model.hessian(X, terms="all").toarray()
        delta = np.linalg.lstsq(H, F.reshape(-1), rcond=1e-9)[0].reshape(X.shape)
        X = _symmetrise(X + delta)
        F_new = model.forces(X)
        done = np.max(np.abs(F_new)) >= 0.5 * np.max(np.abs(F))  # no more gain: round-off reached
        F = F_new
        if done:
            break
    return X, (k, f0)


def _relax(params: Ring2DParameters, swelling_ratio: float, solver: RestShapeSolver,
           courant: float):
    N, R0 = params.N, params.R0
    p1 = params.replace(alpha=1.0)                 # uniform natural state: α = 1, θ⁰ = 0
    s_e = swelling_ratio * math.pi * R0 * R0
    l0 = params.l0_circle
    model = SpringRing2D(p1, l0=l0, theta0=np.zeros(N), area_target=s_e)

    phi = 2.0 * np.pi * np.arange(N) / N
    X = (R0 * (1.0 + solver.seed * np.cos(2.0 * phi)))[:, None] * np.column_stack(
        [np.cos(phi), np.sin(phi)])
    s0 = signed_area(X)

    lam_max = float(np.linalg.eigvalsh(model.hessian(X, terms="all", psd=True).toarray())[-1])
    ev = np.linalg.eigvalsh(model.hessian(circle(R0, N), terms=("stretch", "bend")).toarray())
    lam_soft = float(ev[3])                        # ev[0:3]: the rigid motions
    if not lam_soft > 0.0:
        raise RuntimeError(f"rest shape: no positive bending stiffness of the circle ({lam_soft})")
    m = solver.density * s_e / N
    dt = courant * 2.0 * math.sqrt(m / lam_max)
    gamma = solver.damping * 2.0 * math.sqrt(m * lam_soft)
    n_ramp = max(1, int(round(solver.ramp * math.sqrt(m / lam_soft) / dt)))
    f_tol = solver.force_tol * params.k_l / l0
    v_tol = f_tol / gamma

    a, b = m / (dt * dt), gamma / (2.0 * dt)
    c1, c2, c3 = 2.0 * a / (a + b), (a - b) / (a + b), 1.0 / (a + b)
    Xm = X.copy()
    converged = False
    fmax = vmax = math.inf
    n = 0
    for n in range(1, solver.max_steps + 1):
        if n <= n_ramp:
            u = n / n_ramp
            model.area_target = s0 + (s_e - s0) * u * u * (3.0 - 2.0 * u)
        F = model.forces(X)
        Xn = c1 * X - c2 * Xm + c3 * F
        fmax = float(np.max(np.abs(F)))
        if not math.isfinite(fmax):
            return None, {"step": n, "courant": courant}
        if n > n_ramp and fmax < f_tol:
            vmax = float(np.max(np.abs(Xn - Xm))) / (2.0 * dt)
            if vmax < v_tol:
                converged = True
                break
        if n % _SYMMETRISE_EVERY == 0:
            Xn, X = _symmetrise(Xn), _symmetrise(X)
        Xm, X = X, Xn
    diag = {"steps": n, "ramp_steps": n_ramp, "converged": converged, "m": m, "gamma": gamma,
            "dt": dt, "courant": courant, "lambda_max": lam_max, "lambda_soft": lam_soft,
            "force_tol": f_tol, "velocity_tol": v_tol, "max_force_dynamics": fmax,
            "max_velocity": vmax, "simulated_time": n * dt}
    return X, diag


def get_rest_shape(params: Ring2DParameters | None = None, swelling_ratio: float = 0.481,
               solver: RestShapeSolver | None = None, use_cache: bool = True,
               cache_dir: str | os.PathLike | None = None) -> RestShape:
    """The rest shape of swelling ratio s* = s_e/(π R0²) (§2.1), from the cache or computed.

    params: k_l, k_b, k_s, R0, N of the ring (N even, k_b > 0, k_s > 0); its α is kept in the
        result (for :meth:`RestShape.model`) but plays no role here: the rest shape is computed
        with the uniform natural state α = 1, θ⁰ = 0, as in the dissertation.
    swelling_ratio: s* ∈ (0, 1]; 0.481 is the dissertation's biconcave cell.
    solver: :class:`RestShapeSolver` settings (part of the cache key).
    use_cache / cache_dir: read and write ``cache_dir`` (default :func:`rest_shape_cache_dir`).

    Raises RuntimeError if the dynamics does not come to rest within ``solver.max_steps``.
    """
    params = Ring2DParameters() if params is None else params
    if not isinstance(params, Ring2DParameters):
        raise ValueError(f"params = {params!r}: expected a Ring2DParameters")
    solver = RestShapeSolver() if solver is None else solver
    if not isinstance(solver, RestShapeSolver):
        raise ValueError(f"solver = {solver!r}: expected a RestShapeSolver")
    s_star = _check_real("get_rest_shape", "swelling_ratio", swelling_ratio, 0.0, 1.0, True, False)
    if params.N % 2 or params.N < 8:
        raise ValueError(f"Ring2DParameters.N = {params.N!r}: the rest shape needs an even N >= 8 "
                         "(accepted range even integers >= 8)")
    for name in ("k_b", "k_s"):
        if getattr(params, name) <= 0.0:
            raise ValueError(f"Ring2DParameters.{name} = {getattr(params, name)!r}: the rest shape "
                             "needs it positive (accepted range (0, inf))")

    l0 = params.l0_circle
    s_e = s_star * math.pi * params.R0 ** 2
    key = _cache_key(params, s_star, solver)
    path = _cache_path(Path(cache_dir) if cache_dir is not None else rest_shape_cache_dir(), key)
    if use_cache and path.is_file():
        hit = _load(path, key)
        if hit is not None:
            X, theta0, diag = hit
            return RestShape(X, theta0, params, s_star, l0, s_e, diag, from_cache=True, path=path)

    t0 = time.perf_counter()
    courant, failures = solver.courant, []
    for _ in range(4):                             # halve Δt if the explicit scheme blows up
        X, diag = _relax(params, s_star, solver, courant)
        if X is not None:
            break
        failures.append(diag)
        courant *= 0.5
    else:
        raise RuntimeError(f"rest shape (s* = {s_star}): the dynamics blew up at every time step "
                           f"tried: {failures}")
    if not diag["converged"]:
        raise RuntimeError(f"rest shape (s* = {s_star}) not at rest after {diag['steps']} steps: "
                           f"max|F| = {diag['max_force_dynamics']:.3e} N/m "
                           f"(tolerance {diag['force_tol']:.3e}); diagnostics {diag}")

    # orientation (long axis x) and the D2 symmetry of the seed
    N = params.N
    if np.sum(X[:, 0] ** 2) < np.sum(X[:, 1] ** 2):
        if N % 4:
            raise RuntimeError("rest shape came out with its long axis on y (N not divisible by 4)")
        X = np.column_stack([X[:, 1], -X[:, 0]])   # rotate by -90°, then particle 0 back on +x
        X = np.concatenate([X[N // 4:], X[:N // 4]])
    X = X - X.mean(axis=0)
    Xs = _symmetrise(X)
    asym = float(np.max(np.abs(Xs - X)) / params.R0)
    X = Xs

    model = SpringRing2D(params.replace(alpha=1.0), l0=l0, area_target=s_e)
    X, newton = _polish(model, X)
    diag["newton_steps"], diag["max_force_before_newton"] = newton
    F = model.forces(X)
    theta0 = turning_angles(X)
    area, perim = model.area(X), model.perimeter(X)
    diag.update({
        "wall_time_s": time.perf_counter() - t0,
        "failed_attempts": failures,
        "asymmetry_before_symmetrisation": asym,
        "max_force": float(np.max(np.abs(F))),
        "area": area, "area_target": s_e, "area_rel_error": (area - s_e) / s_e,
        "perimeter": perim, "perimeter_circle_polygon": N * l0,
        "perimeter_rel_error": (perim - N * l0) / (N * l0),
        "energies": model.energies(X),
        "concave_particles": int(np.sum(theta0 < 0.0)),
    })
    diag = json.loads(json.dumps(diag))             # plain JSON types (as from the cache)
    saved = use_cache and _save(path, key, X, theta0, diag)
    return RestShape(X, theta0, params, s_star, l0, s_e, diag, from_cache=False,
                     path=path if saved else None)
