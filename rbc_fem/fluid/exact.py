"""Exact solutions of the Navier–Stokes equations used as references (SI units).

Plane Couette and Poiseuille flow, start-up of plane Poiseuille flow, Poiseuille flow in a
rectangular duct (series solution) and the Taylor–Green vortex. ``m`` is a math module (numpy or
ufl) so that the same formula gives nodal values and UFL expressions.
"""

from __future__ import annotations

import numpy as np

__all__ = ["couette", "poiseuille", "poiseuille_startup", "duct_poiseuille", "taylor_green"]


def couette(y, y0: float, y1: float, u0: float, u1: float):
    """Plane Couette flow between walls at y0 (speed u0) and y1 (speed u1)."""
    return u0 + (u1 - u0) * (y - y0) / (y1 - y0)


def poiseuille(y, y0: float, y1: float, G: float, mu: float):
    """Steady plane Poiseuille flow driven by the body force G (N/m³): u = G (y-y0)(y1-y) / 2μ."""
    return G * (y - y0) * (y1 - y) / (2.0 * mu)


def poiseuille_startup(y, t: float, y0: float, y1: float, G: float, mu: float, rho: float,
                       terms: int = 400):
    """Start-up from rest of plane Poiseuille flow (separation of variables, odd sine modes).

    u(y, t) = G ŷ(W-ŷ)/2μ - Σ_{n odd} 4 G W²/(μ π³ n³) sin(nπŷ/W) exp(-n²π² ν t/W²), ŷ = y - y0.
    """
    W = y1 - y0
    yy = np.asarray(y) - y0
    nu = mu / rho
    n = np.arange(1, 2 * terms, 2)[:, None]
    series = (4.0 * G * W**2 / (mu * np.pi**3 * n**3) * np.sin(n * np.pi * yy[None, :] / W)
              * np.exp(-(n**2) * np.pi**2 * nu * t / W**2)).sum(axis=0)
    return poiseuille(yy, 0.0, W, G, mu) - series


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
