"""Peskin's discrete delta function (2.68) and its d-dimensional form (2.67).

The 1D kernel, in units of the lattice spacing h (``δ_h(z) = φ(z/h)/h``):

    φ(r) = (3 - 2|r| + sqrt(1 + 4|r| - 4r²)) / 8          |r| <= 1
    φ(r) = (5 - 2|r| - sqrt(-7 + 12|r| - 4r²)) / 8        1 <= |r| <= 2
    φ(r) = 0                                              otherwise.

For every shift it satisfies Σ_j φ(r - j) = 1, Σ_j (r - j) φ(r - j) = 0 and Σ_j φ(r - j)² = 3/8.

**On (2.67).** The dissertation prints D_h(x - r) = Σ_j δ_h(x_j - r_j), a *sum* over the
coordinates. Peskin's kernel, which the dissertation cites and whose properties (partition of
unity, first moment, the 3/8 rule) the method relies on, is the tensor *product*
D_h(x - r) = Π_j δ_h(x_j - r_j); a sum would not even integrate to one. This module implements the
product.
"""

from __future__ import annotations

import numpy as np

__all__ = ["peskin4", "SUPPORT"]

SUPPORT = 2  # φ vanishes for |r| >= 2: four lattice nodes per axis carry weight


def peskin4(r: np.ndarray) -> np.ndarray:
    """The 4-point kernel φ(r) of (2.68), r in units of h (vectorised)."""
    a = np.abs(np.asarray(r, dtype=float))
    out = np.zeros_like(a)
    inner = a <= 1.0
    outer = (a > 1.0) & (a < 2.0)
    ai, ao = a[inner], a[outer]
    out[inner] = (3.0 - 2.0 * ai + np.sqrt(np.maximum(1.0 + 4.0 * ai - 4.0 * ai * ai, 0.0))) / 8.0
    out[outer] = (5.0 - 2.0 * ao - np.sqrt(np.maximum(-7.0 + 12.0 * ao - 4.0 * ao * ao, 0.0))) / 8.0
    return out
