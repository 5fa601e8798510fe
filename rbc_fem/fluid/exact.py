"""Exact solutions of the Navier–Stokes equations used as references (SI units).

Plane Couette and Poiseuille flow, start-up of plane Couette and Poiseuille flow, Poiseuille flow in a
rectangular duct (series solution, its start-up double series and its mean speed) and the
Taylor–Green vortex. ``m`` is a math module (numpy or ufl) so that the same formula gives nodal
values and UFL expressions.
"""

from __future__ import annotations

import numpy as np

__all__ = ["couette", "couette_startup", "poiseuille", "poiseuille_startup", "duct_poiseuille",
           "duct_poiseuille_startup", "duct_poiseuille_mean", "taylor_green"]


def couette(y, y0: float, y1: float, u0: float, u1: float):
    """Plane Couette flow between walls at y0 (speed u0) and y1 (speed u1)."""
    return u0 + (u1 - u0) * (y - y0) / (y1 - y0)


def _sine_series(y, y0: float, W: float, n, coefficients, decay_rate, t: float):
    """Σ_n c_n sin(nπŷ/W) exp(-λ_n t), ŷ = y - y0, summed once per distinct y (a lattice has few)."""
    yu, inverse = np.unique(np.asarray(y, dtype=float) - y0, return_inverse=True)
    n = n[:, None]
    modes = np.sin(n * np.pi * yu[None, :] / W) * (coefficients * np.exp(-decay_rate * t))[:, None]
    return modes.sum(axis=0)[inverse.reshape(np.shape(y))]


def couette_startup(y, t: float, y0: float, y1: float, u0: float, u1: float, nu: float,
                    terms: int = 800):
    """Start-up from rest of plane Couette flow: the walls at y0, y1 start at speeds u0, u1 at t = 0.

    u(y, t) = couette(y) - Σ_n 2/(nπ) (u0 - (-1)ⁿ u1) sin(nπŷ/W) exp(-n²π² ν t/W²), ŷ = y - y0
    (the sine series of the steady profile, decaying; t > 0: at t = 0 it is Gibbs-limited).
    """
    W = y1 - y0
    n = np.arange(1, terms + 1)
    c = 2.0 / (n * np.pi) * (u0 - (-1.0) ** n * u1)
    return couette(np.asarray(y), y0, y1, u0, u1) - _sine_series(
        y, y0, W, n, c, n**2 * np.pi**2 * nu / W**2, t)


def poiseuille(y, y0: float, y1: float, G: float | None = None, mu: float | None = None, *,
               u_max: float | None = None):
    """Steady plane Poiseuille flow between walls at y0 and y1, the one definition of its profile.

    Driven by the body force G (N/m³) in a fluid of viscosity μ: u = G (y-y0)(y1-y) / 2μ; or given
    by its centre-line speed ``u_max`` = G W²/(8μ) (W = y1 - y0): u = 4 u_max (y-y0)(y1-y) / W².
    Both evaluate ``c (y-y0) (y1-y) / q`` left to right, (c, q) = (G, 2μ) or (4 u_max, W²).
    """
    if u_max is None:
        if G is None or mu is None:
            raise ValueError(f"poiseuille: give G and mu (got G = {G!r}, mu = {mu!r}) or u_max")
        c, q = G, 2.0 * mu
    elif G is not None or mu is not None:
        raise ValueError(f"poiseuille: give either G and mu or u_max, not both (G = {G!r}, mu = {mu!r}, "
                         f"u_max = {u_max!r})")
    else:
        c, q = 4.0 * u_max, (y1 - y0) ** 2
    return c * (y - y0) * (y1 - y) / q


def poiseuille_startup(y, t: float, y0: float, y1: float, G: float, mu: float, rho: float,
                       terms: int = 400):
    """Start-up from rest of plane Poiseuille flow (separation of variables, odd sine modes).

    u(y, t) = G ŷ(W-ŷ)/2μ - Σ_{n odd} 4 G W²/(μ π³ n³) sin(nπŷ/W) exp(-n²π² ν t/W²), ŷ = y - y0.
    """
    W = y1 - y0
    n = np.arange(1, 2 * terms, 2)
    c = 4.0 * G * W**2 / (mu * np.pi**3 * n**3)
    series = _sine_series(y, y0, W, n, c, n**2 * np.pi**2 * (mu / rho) / W**2, t)
    return poiseuille(np.asarray(y), y0, y1, G, mu) - series


def _distinct(v):
    """Distinct values of ``v`` and the index of each entry among them (a lattice has few)."""
    u, inverse = np.unique(np.ravel(np.asarray(v, dtype=float)), return_inverse=True)
    return u, inverse.reshape(-1)


def _mode_sum(X, Y, ix, iy):
    """Σ_m X[m, ix] Y[m, iy] for each point: through the grid of distinct values when that is small
    (lattice nodes), else point by point."""
    if X.shape[1] * Y.shape[1] <= 4 * ix.size + 4096:
        return (X.T @ Y)[ix, iy]
    return np.einsum("mp,mp->p", X[:, ix], Y[:, iy])


def duct_poiseuille(x, y, a: float, b: float, G: float, mu: float, terms: int = 200):
    """Poiseuille flow along z in the duct (-a, a) × (-b, b) (cross-section centred at 0).

    u = 16 G a²/(μ π³) Σ_{n odd} (-1)^{(n-1)/2} n⁻³ [1 - cosh(nπy/2a)/cosh(nπb/2a)] cos(nπx/2a).
    The truncation error is O(terms⁻²) of u_max (O(terms⁻³) at x = 0). Summed per distinct x and y.
    """
    shape = np.shape(x)
    xu, ix = _distinct(x)
    yu, iy = _distinct(np.abs(np.asarray(y, dtype=float)))
    n = np.arange(1, 2 * terms, 2)[:, None]
    k = n * np.pi / (2 * a)
    # cosh ratio written with exponentials to avoid overflow for large n
    ratio = (np.exp(k * (yu[None, :] - b)) + np.exp(-k * (yu[None, :] + b))) / (1 + np.exp(-2 * k * b))
    s = _mode_sum((-1.0) ** ((n - 1) // 2) / n**3 * np.cos(k * xu[None, :]), 1 - ratio, ix, iy)
    return (16 * G * a**2 / (mu * np.pi**3) * s).reshape(shape)


def duct_poiseuille_startup(x, y, t: float, a: float, b: float, G: float, mu: float, rho: float,
                            terms: int = 200, steady_terms: int = 2000):
    """Start-up from rest of Poiseuille flow in the duct (-a, a) × (-b, b): G switched on at t = 0.

    u = duct_poiseuille(x, y) - Σ_{m,n odd} c_mn cos(α_m x) cos(β_n y) exp(-ν λ_mn t), with
    α_m = mπ/2a, β_n = nπ/2b, λ_mn = α_m² + β_n² and c_mn = 16 G (-1)^{(m+n)/2-1} / (μ π² m n λ_mn)
    (the double cosine series of the steady flow, -μΔu = G: the coefficients of 1 divided by μλ).
    ``terms`` odd modes along each axis (for t > 0: at t = 0 the double series converges slowly;
    each mode solves the heat equation exactly); the steady part is :func:`duct_poiseuille` with
    ``steady_terms``.
    """
    xu, ix = _distinct(x)
    yu, iy = _distinct(y)
    n = np.arange(1, 2 * terms, 2)
    alpha, beta = n * np.pi / (2 * a), n * np.pi / (2 * b)
    lam = alpha[:, None] ** 2 + beta[None, :] ** 2
    sign = (-1.0) ** ((n - 1) // 2)
    c = 16.0 * G * np.outer(sign / n, sign / n) / (mu * np.pi**2 * lam) * np.exp(-(mu / rho) * lam * t)
    transient = _mode_sum(np.cos(alpha[:, None] * xu[None, :]), c @ np.cos(beta[:, None] * yu[None, :]), ix, iy)
    steady = duct_poiseuille(x, y, a, b, G, mu, terms=steady_terms)
    return steady - transient.reshape(np.shape(x))


def duct_poiseuille_mean(a: float, b: float, G: float, mu: float, terms: int = 200) -> float:
    """Mean speed of Poiseuille flow in the duct (-a, a) × (-b, b) (the flux over the area 4ab):

    U_ave = G a²/(3μ) [1 - 192 a/(π⁵ b) Σ_{n odd} tanh(nπb/2a) / n⁵] (the series of
    :func:`duct_poiseuille` integrated term by term).
    """
    n = np.arange(1, 2 * terms, 2)
    series = (np.tanh(n * np.pi * b / (2 * a)) / n**5).sum()
    return float(G * a**2 / (3.0 * mu) * (1.0 - 192.0 * a / (np.pi**5 * b) * series))


def taylor_green(x, t: float, L: float, U: float, nu: float, m=np):
    """2D Taylor–Green vortex in the periodic square (0, L)²: decays as exp(-2νk²t), k = 2π/L.

    Its kinetic energy decays as exp(-4νk²t) (an exact Navier–Stokes solution: advection is
    balanced by the pressure p = -ρU²/4 (cos 2kx + cos 2ky) exp(-4νk²t)).
    """
    k = 2 * np.pi / L
    f = U * np.exp(-2 * nu * k**2 * t)
    return [f * m.sin(k * x[0]) * m.cos(k * x[1]), -f * m.cos(k * x[0]) * m.sin(k * x[1])]
