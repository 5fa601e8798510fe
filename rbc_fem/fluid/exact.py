"""Exact solutions of the Navier–Stokes equations used as references (SI units).

Plane Couette and Poiseuille flow, start-up of plane Couette and Poiseuille flow, Poiseuille flow in a
rectangular duct (series solution) and the Taylor–Green vortex. ``m`` is a math module (numpy or
ufl) so that the same formula gives nodal values and UFL expressions.
"""

from __future__ import annotations

import numpy as np

__all__ = ["couette", "couette_startup", "poiseuille", "poiseuille_startup", "duct_poiseuille", "taylor_green"]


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


def poiseuille(y, y0: float, y1: float, G: float, mu: float):
    """Steady plane Poiseuille flow driven by the body force G (N/m³): u = G (y-y0)(y1-y) / 2μ."""
    return G * (y - y0) * (y1 - y) / (2.0 * mu)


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


def duct_poiseuille(x, y, a: float, b: float, G: float, mu: float, terms: int = 200):
    """Poiseuille flow along z in the duct (-a, a) × (-b, b) (cross-section centred at 0).

    u = 16 G a²/(μ π³) Σ_{n odd} (-1)^{(n-1)/2} n⁻³ [1 - cosh(nπy/2a)/cosh(nπb/2a)] cos(nπx/2a).
    """
    x = np.asarray(x)[None, :]
    y = np.asarray(y)[None, :]
    n = np.arange(1, 2 * terms, 2)[:, None]
    k = n * np.pi / (2 * a)
    # cosh ratio written with exponentials to avoid overflow for large n
    ratio = (np.exp(k * (np.abs(y) - b)) + np.exp(-k * (np.abs(y) + b))) / (1 + np.exp(-2 * k * b))
    s = ((-1.0) ** ((n - 1) // 2) / n**3 * (1 - ratio) * np.cos(k * x)).sum(axis=0)
    return 16 * G * a**2 / (mu * np.pi**3) * s


def taylor_green(x, t: float, L: float, U: float, nu: float, m=np):
    """2D Taylor–Green vortex in the periodic square (0, L)²: decays as exp(-2νk²t), k = 2π/L.

    Its kinetic energy decays as exp(-4νk²t) (an exact Navier–Stokes solution: advection is
    balanced by the pressure p = -ρU²/4 (cos 2kx + cos 2ky) exp(-4νk²t)).
    """
    k = 2 * np.pi / L
    f = U * np.exp(-2 * nu * k**2 * t)
    return [f * m.sin(k * x[0]) * m.cos(k * x[1]), -f * m.cos(k * x[0]) * m.sin(k * x[1])]
