"""The 2D elastic spring ring of the dissertation, §2.1, eqs. (2.6)-(2.9).

The membrane is a closed chain of N particles r_0, ..., r_{N-1} (array ``X`` of shape (N, 2),
counter-clockwise, SI units: metres). Spring i joins particle i and particle i+1 (indices cyclic),

    e_i = r_{i+1} - r_i,   l_i = |e_i|,

and θ_i is the *signed turning angle* at particle i from spring (i-1, i) to spring (i, i+1),

    θ_i = atan2(e_{i-1} × e_i, e_{i-1} · e_i) ∈ (-π, π],

so that a counter-clockwise regular N-gon has θ_i = 2π/N, a straight chain θ_i = 0 and a concave
(dimple) vertex of a counter-clockwise ring θ_i < 0. The energies per unit thickness (N·m/m = N)
are

* stretching, eq. (2.6):  E_l = k_l/2 Σ_i ((l_i - l0_i)/l0_i)²,
* bending with shape memory, eq. (2.7):
  E_b = k_b/2 [(1-α) Σ_i tan²(θ_i/2) + α Σ_i tan²((θ_i - θ⁰_i)/2)]
  (for α = 1 this is the bending energy of eq. (2.6) with the natural state θ⁰),
* area penalty, eq. (2.8):  Γ_s = k_s/2 ((s - s_e)/s_e)², s the signed (shoelace) area,

and the membrane force on particle i is F_i = -∂(E_l + E_b + Γ_s)/∂r_i, eq. (2.9) (force per unit
thickness, N/m). All gradients and Hessians are analytic and vectorised over the particles.

Hessians use the degree-of-freedom order (x_0, y_0, x_1, y_1, ...). Every energy is a sum of
scalar functions of scalar geometric quantities q (l_i, θ_i, s): E = Σ f(q), so

    ∇²E = Σ f''(q) ∇q ∇qᵀ + Σ f'(q) ∇²q     (exact),
    ∇²E ≈ Σ max(f''(q), 0) ∇q ∇qᵀ = Jᵀ W J   (Gauss–Newton, symmetric positive semi-definite).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from numbers import Integral, Real

import numpy as np
import scipy.sparse as sp

__all__ = ["Ring2DParameters", "SpringRing2D", "TERMS", "circle", "polygon_spring_length",
           "signed_area", "turning_angles"]

#: Names of the energy terms, in the order of eqs. (2.6)/(2.7), (2.8).
TERMS = ("stretch", "bend", "area")


# --------------------------------------------------------------------------------------------
# parameters
# --------------------------------------------------------------------------------------------

def _describe(value) -> str:
    """repr for scalars; shape and range for arrays (keeps error messages short)."""
    a = np.asarray(value) if not isinstance(value, (str, bytes)) else None
    if a is None or a.ndim == 0:
        return repr(value)
    try:
        af = a.astype(float)
        fin = af[np.isfinite(af)]
        rng = f", min {fin.min():.6g}, max {fin.max():.6g}" if fin.size else ""
        bad = "" if np.all(np.isfinite(af)) else ", with non-finite values"
    except (TypeError, ValueError):
        rng = bad = ""
    return f"<array of shape {a.shape}{rng}{bad}>"


def _as_float_array(value):
    """``np.asarray(value, float)``, or None if it is not numeric."""
    if isinstance(value, (str, bytes)):
        return None
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return None


def _check_real(owner: str, name: str, value, lo: float, hi: float, lo_open: bool, hi_open: bool,
                unit: str = "") -> float:
    rng = f"{'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"
    ok = isinstance(value, Real) and not isinstance(value, bool) and math.isfinite(value)
    if ok:
        v = float(value)
        ok = (v > lo if lo_open else v >= lo) and (v < hi if hi_open else v <= hi)
    if not ok:
        raise ValueError(f"{owner}.{name} = {value!r}: accepted range {rng}"
                         + (f" ({unit})" if unit else ""))
    return float(value)


@dataclass(frozen=True)
class Ring2DParameters:
    """Parameters of the 2D spring ring, §2.1, SI units. Defaults are the dissertation's values.

    k_l:   stretching constant of eq. (2.6), N (energy per unit thickness), 5e-8 N.
    k_b:   bending constant of eqs. (2.6)-(2.7), N, 5e-10 N.
    k_s:   area-penalty coefficient of eq. (2.8), N, 1e-5 N.
    R0:    radius of the initial circle, m, 2.8 µm.
    N:     number of membrane particles (= number of springs), 76.
    alpha: shape-memory coefficient α ∈ [0, 1] of eq. (2.7); α = 0 is the uniform natural state
           (no memory, the natural angle is 0), α = 1 the fully non-uniform one. The dissertation
           uses α ∈ {0, 0.05, ..., 1}; the default 1.0 is its go-and-stop / §3.2 case.
    """

    k_l: float = 5e-8
    k_b: float = 5e-10
    k_s: float = 1e-5
    R0: float = 2.8e-6
    N: int = 76
    alpha: float = 1.0

    def __post_init__(self):
        inf = math.inf
        own = "Ring2DParameters"
        for name, lo, lo_open, unit in (("k_l", 0.0, True, "N"), ("k_b", 0.0, False, "N"),
                                        ("k_s", 0.0, False, "N"), ("R0", 0.0, True, "m")):
            object.__setattr__(self, name, _check_real(own, name, getattr(self, name), lo, inf,
                                                       lo_open, True, unit))
        object.__setattr__(self, "alpha", _check_real(own, "alpha", self.alpha, 0.0, 1.0,
                                                      False, False))
        n = self.N
        if not (isinstance(n, Integral) and not isinstance(n, bool) and n >= 3):
            raise ValueError(f"{own}.N = {n!r}: accepted range integers >= 3 (number of particles)")
        object.__setattr__(self, "N", int(n))

    def replace(self, **changes) -> "Ring2DParameters":
        """A copy with some fields changed (validated again)."""
        return replace(self, **changes)

    @property
    def l0_circle(self) -> float:
        """Spring length of the initial circle, 2 R0 sin(π/N) (m): the default l0 of eq. (2.6)."""
        return polygon_spring_length(self.R0, self.N)


# --------------------------------------------------------------------------------------------
# geometry helpers
# --------------------------------------------------------------------------------------------

def polygon_spring_length(R0: float, N: int) -> float:
    """Side 2 R0 sin(π/N) of the regular N-gon inscribed in the circle of radius R0."""
    return 2.0 * R0 * math.sin(math.pi / N)


def circle(R0: float, N: int, phase: float = 0.0) -> np.ndarray:
    """N particles on the circle of radius R0, counter-clockwise, particle 0 at angle ``phase``."""
    phi = phase + 2.0 * np.pi * np.arange(N) / N
    return R0 * np.column_stack([np.cos(phi), np.sin(phi)])


def _as_positions(X, N: int | None = None) -> np.ndarray:
    X = np.asarray(X, dtype=float)
    if X.ndim != 2 or X.shape[1] != 2 or (N is not None and X.shape[0] != N):
        want = f"({N}, 2)" if N is not None else "(N, 2)"
        raise ValueError(f"positions X have shape {X.shape}: expected {want}")
    return X


def _nx(a):
    """a[i+1] (cyclic, along the first axis); cheaper than roll for short arrays."""
    return np.concatenate((a[1:], a[:1]))


def _pv(a):
    """a[i-1] (cyclic, along the first axis)."""
    return np.concatenate((a[-1:], a[:-1]))


def _cross(a, b):
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def _perp(a):
    """Rotation by +90°: J (x, y) = (-y, x)."""
    return np.stack([-a[..., 1], a[..., 0]], axis=-1)


def signed_area(X) -> float:
    """Signed shoelace area ½ Σ r_i × r_{i+1} (positive for a counter-clockwise ring)."""
    X = _as_positions(X)
    return 0.5 * float(np.sum(_cross(X, _nx(X))))


def turning_angles(X) -> np.ndarray:
    """θ_i = signed angle from spring (i-1, i) to spring (i, i+1), in (-π, π]."""
    X = _as_positions(X)
    e = _nx(X) - X
    ep = _pv(e)
    return np.arctan2(_cross(ep, e), np.sum(ep * e, axis=1))


def _tan2_half_derivs(u):
    """g(u) = tan²(u/2) and its first two derivatives g' = t(1+t²), g'' = (1+t²)(1+3t²)/2."""
    t = np.tan(0.5 * u)
    t2 = t * t
    return t2, t * (1.0 + t2), 0.5 * (1.0 + t2) * (1.0 + 3.0 * t2)


def _phi_hessian(v, l2):
    """Hessian of the polar angle atan2(v_y, v_x) with respect to v: (n, 2, 2)."""
    vx, vy = v[:, 0], v[:, 1]
    inv = 1.0 / (l2 * l2)
    h = np.empty((v.shape[0], 2, 2))
    h[:, 0, 0] = 2.0 * vx * vy * inv
    h[:, 1, 1] = -h[:, 0, 0]
    h[:, 0, 1] = h[:, 1, 0] = (vy * vy - vx * vx) * inv
    return h


# --------------------------------------------------------------------------------------------
# the model
# --------------------------------------------------------------------------------------------

class SpringRing2D:
    """Energies (2.6)-(2.8), forces (2.9) and Hessians of the 2D spring ring.

    Parameters
    ----------
    params:
        :class:`Ring2DParameters` (k_l, k_b, k_s, R0, N, α).
    l0:
        reference spring length(s) of eq. (2.6), m: a scalar or an array of N values (spring i
        joins particles i and i+1). Default: the spring length of the initial circle,
        2 R0 sin(π/N) (§2.1: the cell is a circle of radius R0 discretised by N particles).
    theta0:
        reference angles θ⁰_i of eq. (2.7) (the natural state), array of N values; use
        ``theta0 = model.angles(X_rest)`` for a shape-memory cell. Default: zeros (the uniform
        natural state, for which α plays no role).
    area_target:
        s_e of eq. (2.8), m². ``None`` (default) switches the area penalty off (Γ_s ≡ 0).

    All methods are pure functions of the positions ``X`` (N, 2); nothing is cached between
    calls. The bending sums of eq. (2.7) that carry zero weight (the memory sum for α = 0, the
    uniform sum for α = 1) are not evaluated.
    """

    def __init__(self, params: Ring2DParameters | None = None, l0=None, theta0=None,
                 area_target: float | None = None):
        self.params = params if params is not None else Ring2DParameters()
        if not isinstance(self.params, Ring2DParameters):
            raise ValueError(f"params = {params!r}: expected a Ring2DParameters")
        N = self.N = self.params.N
        if l0 is None:
            l0 = self.params.l0_circle
        l0a = _as_float_array(l0)
        if l0a is not None and l0a.ndim == 0:
            l0a = np.full(N, float(l0a))
        if l0a is None or l0a.shape != (N,) or not np.all(np.isfinite(l0a)) or not np.all(l0a > 0):
            raise ValueError(f"l0 = {_describe(l0)}: accepted range positive finite lengths (m), "
                             f"a scalar or {N} values")
        self.l0 = l0a
        if theta0 is None:
            theta0 = np.zeros(N)
        th = _as_float_array(theta0)
        if (th is None or th.shape != (N,) or not np.all(np.isfinite(th))
                or np.any(np.abs(th) > np.pi)):
            raise ValueError(f"theta0 = {_describe(theta0)}: accepted range {N} finite angles in "
                             "[-π, π] (rad)")
        self.theta0 = th
        if area_target is not None:
            area_target = _check_real("SpringRing2D", "area_target", area_target, 0.0, math.inf,
                                      True, True, "m²")
        self.area_target = area_target

    # ---- the Membrane interface (rbc_fem.membrane.base) --------------------------------------
    dim = 2
    terms = TERMS
    #: treated implicitly by the semi-implicit coupling (the area penalty too: see rbc_fem.ib.implicit)
    stiff_terms = TERMS

    @property
    def n_nodes(self) -> int:
        return self.N

    @property
    def bending_modulus(self) -> float:
        """B = k_b l0 / 4 (N m), the small-angle limit of (2.7) with l0 = 2 R0 sin(π/N): Ca = μ γ̇ R0³ / B."""
        return self.params.k_b * self.params.l0_circle / 4.0

    @property
    def cells(self) -> np.ndarray:
        """The springs (i, i+1) as (N, 2) segments."""
        i = np.arange(self.N)
        return np.column_stack([i, (i + 1) % self.N])

    def invariants(self, X) -> dict:
        """The enclosed (signed) area s (m²) and the perimeter Σ l_i (m)."""
        return {"area": self.area(X), "perimeter": self.perimeter(X)}

    def energy_scale(self) -> float:
        """(2.6) with (l - l0)/l0 = 1 % on every spring (N): the guard's energy floor."""
        return 0.5 * self.params.k_l * self.N * 1e-4

    @property
    def alpha(self) -> float:
        return self.params.alpha

    def _bend_weights(self):
        """(weight of the uniform sum, weight of the memory sum) of eq. (2.7)."""
        a = self.params.alpha
        return 1.0 - a, a

    # ---- geometry --------------------------------------------------------------------------
    def _springs(self, X):
        X = _as_positions(X, self.N)
        e = _nx(X) - X
        return X, e

    def lengths(self, X) -> np.ndarray:
        """Spring lengths l_i = |r_{i+1} - r_i|, (N,)."""
        _, e = self._springs(X)
        return np.hypot(e[:, 0], e[:, 1])

    def angles(self, X) -> np.ndarray:
        """Signed turning angles θ_i at the particles, (N,); 2π/N for a CCW regular N-gon."""
        return turning_angles(_as_positions(X, self.N))

    def area(self, X) -> float:
        """Signed shoelace area s of eq. (2.8) (m²; positive counter-clockwise)."""
        return signed_area(_as_positions(X, self.N))

    def perimeter(self, X) -> float:
        """Σ l_i (m)."""
        return float(np.sum(self.lengths(X)))

    # ---- the scalar functions f(q) and their derivatives ----------------------------------
    def _stretch_f(self, l):
        k, l0 = self.params.k_l, self.l0
        d = (l - l0) / l0
        return 0.5 * k * d * d, k * d / l0, np.full_like(l, k) / (l0 * l0)

    def _bend_f(self, theta):
        k = self.params.k_b
        wu, wm = self._bend_weights()
        f = np.zeros_like(theta)
        f1 = np.zeros_like(theta)
        f2 = np.zeros_like(theta)
        if wu != 0.0:
            g, g1, g2 = _tan2_half_derivs(theta)
            f += wu * g
            f1 += wu * g1
            f2 += wu * g2
        if wm != 0.0:
            g, g1, g2 = _tan2_half_derivs(theta - self.theta0)
            f += wm * g
            f1 += wm * g1
            f2 += wm * g2
        return 0.5 * k * f, 0.5 * k * f1, 0.5 * k * f2

    def _bend_dE(self, theta):
        """dE_b/dθ_i only (the force path): ½ k_b Σ_w w g'(u), g'(u) = t(1+t²), t = tan(u/2)."""
        wu, wm = self._bend_weights()
        c = None
        if wu != 0.0:
            t = np.tan(0.5 * theta)
            c = (0.5 * self.params.k_b * wu) * t * (1.0 + t * t)
        if wm != 0.0:
            t = np.tan(0.5 * (theta - self.theta0))
            cm = (0.5 * self.params.k_b * wm) * t * (1.0 + t * t)
            c = cm if c is None else c + cm
        return c

    def _area_f(self, s):
        if self.area_target is None:
            return 0.0, 0.0, 0.0
        k, se = self.params.k_s, self.area_target
        d = (s - se) / se
        return 0.5 * k * d * d, k * d / se, k / (se * se)

    # ---- energies --------------------------------------------------------------------------
    def energies(self, X) -> dict:
        """Energies per unit thickness (N): 'stretch' E_l (2.6), 'bend' E_b (2.7), 'area' Γ_s
        (2.8) and their sum 'total'."""
        X = _as_positions(X, self.N)
        out = {"stretch": float(np.sum(self._stretch_f(self.lengths(X))[0])),
               "bend": float(np.sum(self._bend_f(self.angles(X))[0])),
               "area": float(self._area_f(self.area(X))[0])}
        out["total"] = out["stretch"] + out["bend"] + out["area"]
        return out

    def energy(self, X) -> float:
        """E_l + E_b + Γ_s (N)."""
        return self.energies(X)["total"]

    # ---- gradients ---------------------------------------------------------------------------
    def _grad_stretch(self, X, e):
        l = np.hypot(e[:, 0], e[:, 1])
        l0 = self.l0
        c = self.params.k_l * (l - l0) / (l0 * l0)       # dE/dl_i
        w = (c / l)[:, None] * e                        # dE/dl_i * t_i
        # dl_i/dr_{i+1} = t_i, dl_i/dr_i = -t_i
        return _pv(w) - w

    def _grad_bend(self, X, e):
        l2 = np.sum(e * e, axis=1)
        ep = _pv(e)
        theta = np.arctan2(_cross(ep, e), np.sum(ep * e, axis=1))
        c = self._bend_dE(theta)                        # dE/dθ_i
        g = _perp(e) / l2[:, None]                      # ∂φ(e_j)/∂e_j, φ the polar angle
        # θ_i = φ(e_i) - φ(e_{i-1}): ∂θ_i/∂r_{i-1} = g_{i-1}, ∂θ_i/∂r_i = -g_{i-1} - g_i,
        # ∂θ_i/∂r_{i+1} = g_i, hence ∂E/∂r_j = g_j (c_{j+1} - c_j) + g_{j-1} (c_{j-1} - c_j).
        cn, cp = _nx(c), _pv(c)
        return g * (cn - c)[:, None] + _pv(g) * (cp - c)[:, None]

    def _area_gradient(self, X):
        """∂s/∂r_i = ½ (y_{i+1} - y_{i-1}, x_{i-1} - x_{i+1})."""
        d = _nx(X) - _pv(X)
        return 0.5 * np.column_stack([d[:, 1], -d[:, 0]])

    def _grad_area(self, X):
        if self.area_target is None:
            return np.zeros_like(X)
        c = self._area_f(0.5 * float(np.sum(_cross(X, _nx(X)))))[1]
        return c * self._area_gradient(X)

    def forces_by_term(self, X) -> dict:
        """F = -∂E/∂r of each term (eq. (2.9)), (N, 2) arrays in N/m: 'stretch', 'bend', 'area',
        and 'total'."""
        X, e = self._springs(X)
        out = {"stretch": -self._grad_stretch(X, e), "bend": -self._grad_bend(X, e),
               "area": -self._grad_area(X)}
        out["total"] = out["stretch"] + out["bend"] + out["area"]
        return out

    def forces(self, X) -> np.ndarray:
        """Membrane forces F_i = -∂(E_l + E_b + Γ_s)/∂r_i, eq. (2.9), (N, 2) in N/m."""
        X, e = self._springs(X)
        g = self._grad_stretch(X, e) + self._grad_bend(X, e)
        if self.area_target is not None:
            g += self._grad_area(X)
        return -g

    # ---- Hessians ------------------------------------------------------------------------------
    def hessian_parts(self, X, terms=("stretch", "bend"), psd: bool = False):
        """:meth:`hessian` as (H, U, w) with an empty low-rank part: the ring's (2N)² is small, so its
        rank-one area term stays in H."""
        H = self.hessian(X, terms, psd)
        return H, np.zeros((H.shape[0], 0)), np.zeros(0)

    def hessian(self, X, terms=("stretch", "bend"), psd: bool = False) -> sp.csr_array:
        """Hessian ∂²E/∂r∂r of the chosen energy terms, a (2N, 2N) scipy.sparse CSR array in the
        dof order (x_0, y_0, x_1, y_1, ...), units N/m²; the Jacobian of :meth:`forces` is -H.

        terms: any of 'stretch' (E_l, eq. (2.6)), 'bend' (E_b, eq. (2.7)), 'area' (Γ_s,
            eq. (2.8); its Gauss–Newton part Γ''∇s∇sᵀ is a dense rank-one matrix; nothing if
            area_target is None), or 'all'. The default leaves the area penalty out: the
            banded part (particle i couples to i±1 and i±2), 20 N non-zeros.
        psd: False: the exact Hessian Σ f''(q)∇q∇qᵀ + Σ f'(q)∇²q (symmetric, indefinite in
            general). True: the Gauss–Newton approximation Σ max(f''(q), 0) ∇q∇qᵀ = JᵀWJ over
            q ∈ {l_i, θ_i, s}, symmetric positive semi-definite by construction (for eqs.
            (2.6)-(2.8) every f'' is in fact > 0, so the clipping is only a safeguard); it drops
            the geometric terms f'(q)∇²q, which are small near a stress-free natural state.
        """
        if isinstance(terms, str):
            terms = TERMS if terms == "all" else (terms,)
        bad = [t for t in terms if t not in TERMS]
        if bad:
            raise ValueError(f"terms = {tuple(terms)!r}: accepted values {TERMS} or 'all'")
        X, e = self._springs(X)
        N = self.N
        rows, cols, vals = [], [], []

        def add(dofs, blocks):
            # dofs (n, k) global dof indices, blocks (n, k, k)
            k = dofs.shape[1]
            rows.append(np.repeat(dofs, k, axis=1).ravel())
            cols.append(np.tile(dofs, (1, k)).ravel())
            vals.append(blocks.ravel())

        idx = np.arange(N)
        nxt, prv = (idx + 1) % N, (idx - 1) % N

        def pdofs(*parts):
            return np.column_stack([np.column_stack([2 * p, 2 * p + 1]) for p in parts])

        if "stretch" in terms:
            l = np.hypot(e[:, 0], e[:, 1])
            _, f1, f2 = self._stretch_f(l)
            t = e / l[:, None]
            gq = np.concatenate([-t, t], axis=1)                          # ∂l_i/∂(r_i, r_{i+1})
            w2 = np.maximum(f2, 0.0) if psd else f2
            blocks = w2[:, None, None] * gq[:, :, None] * gq[:, None, :]
            if not psd:
                P = (np.eye(2)[None] - t[:, :, None] * t[:, None, :]) / l[:, None, None]
                C = np.array([[1.0, -1.0], [-1.0, 1.0]])
                blocks += f1[:, None, None] * np.einsum("pq,nab->npaqb", C, P).reshape(N, 4, 4)
            add(pdofs(idx, nxt), blocks)

        if "bend" in terms:
            l2 = np.sum(e * e, axis=1)
            a, b = _pv(e), e                               # e_{i-1}, e_i
            la2, lb2 = _pv(l2), l2
            theta = np.arctan2(_cross(a, b), np.sum(a * b, axis=1))
            _, f1, f2 = self._bend_f(theta)
            ga, gb = _perp(a) / la2[:, None], _perp(b) / lb2[:, None]
            gq = np.concatenate([ga, -ga - gb, gb], axis=1)      # ∂θ_i/∂(r_{i-1}, r_i, r_{i+1})
            w2 = np.maximum(f2, 0.0) if psd else f2
            blocks = w2[:, None, None] * gq[:, :, None] * gq[:, None, :]
            if not psd:
                Ca = np.array([[1.0, -1.0, 0.0], [-1.0, 1.0, 0.0], [0.0, 0.0, 0.0]])
                Cb = np.array([[0.0, 0.0, 0.0], [0.0, 1.0, -1.0], [0.0, -1.0, 1.0]])
                Hth = (np.einsum("pq,nab->npaqb", Cb, _phi_hessian(b, lb2))
                       - np.einsum("pq,nab->npaqb", Ca, _phi_hessian(a, la2))).reshape(N, 6, 6)
                blocks += f1[:, None, None] * Hth
            add(pdofs(prv, idx, nxt), blocks)

        if "area" in terms and self.area_target is not None:
            _, f1, f2 = self._area_f(self.area(X))
            gs = self._area_gradient(X).ravel()
            w2 = max(f2, 0.0) if psd else f2
            H = sp.csr_array(w2 * np.outer(gs, gs))
            if not psd:
                # ∂²s/∂r_i∂r_{i+1} = ½ [[0, 1], [-1, 0]] (and its transpose for (i+1, i))
                r = np.concatenate([2 * idx, 2 * idx + 1, 2 * nxt + 1, 2 * nxt])
                c = np.concatenate([2 * nxt + 1, 2 * nxt, 2 * idx, 2 * idx + 1])
                v = 0.5 * f1 * np.concatenate([np.ones(N), -np.ones(N), np.ones(N), -np.ones(N)])
                H = H + sp.csr_array((v, (r, c)), shape=(2 * N, 2 * N))
        else:
            H = None

        if rows:
            Hs = sp.coo_array((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                              shape=(2 * N, 2 * N)).tocsr()
        else:
            Hs = sp.csr_array((2 * N, 2 * N))
        if H is not None:
            Hs = Hs + H
        # exactly symmetric (the blocks are; this only removes round-off of the summation order)
        return ((Hs + Hs.T) * 0.5).tocsr()
