"""The interface every membrane model offers: what the couplings, the guard, the diagnostics and
the outputs ask of a cell's membrane, whatever its dimension.

Positions ``X`` are (n, dim) arrays in metres. Forces are -∂E/∂X (N in 3D; N/m, per unit thickness,
in 2D). Hessians are scipy.sparse arrays in the dof order (x_0, y_0[, z_0], x_1, ...), the
Jacobian of :meth:`Membrane.forces` being -H; with ``psd=True`` the Gauss–Newton part JᵀWJ, which
is positive semi-definite and vanishes on rigid motions (what the semi-implicit coupling needs).
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np
import scipy.sparse as sp

__all__ = ["Membrane"]


@runtime_checkable
class Membrane(Protocol):
    """A membrane model: energies, forces (2.9)/(2.22), Hessians and invariants of positions X."""

    #: spatial dimension of the positions (2: the ring of §2.1, 3: the network of §2.2)
    dim: int
    #: names of the energy terms, as :meth:`energies` keys them (without "total")
    terms: tuple[str, ...]
    #: the terms a semi-implicit coupling treats implicitly (its Hessian's ``terms``)
    stiff_terms: tuple[str, ...]

    @property
    def n_nodes(self) -> int:
        """The number of membrane nodes n."""

    @property
    def bending_modulus(self) -> float:
        """The bending modulus B (N m in 3D; N m²/m in 2D) that defines Ca = μ γ̇ R³ / B."""

    @property
    def cells(self) -> np.ndarray:
        """The membrane's cells for output: (n, 2) segments in 2D, (m, 3) triangles in 3D."""

    def forces(self, X: np.ndarray) -> np.ndarray:
        """F = -∂E/∂X, (n, dim)."""

    def hessian(self, X: np.ndarray, terms=None, psd: bool = False) -> sp.csr_array:
        """∂²E/∂X² of the chosen ``terms`` ((dim·n)²), exact or (``psd``) Gauss–Newton."""

    def hessian_parts(self, X: np.ndarray, terms=None, psd: bool = False):
        """The same Hessian as (H_s, U, w) = sparse part, and a low-rank part U diag(w) Uᵀ kept
        factored (the global terms' f''∇q∇qᵀ; U (dim·n, r), w (r,), r = 0 where there is none)."""

    def energies(self, X: np.ndarray) -> dict[str, float]:
        """Energy of each term of :attr:`terms`, and their sum "total"."""

    def energy(self, X: np.ndarray) -> float:
        """The total energy."""

    def invariants(self, X: np.ndarray) -> dict[str, float]:
        """The conserved measures: {"area", "perimeter"} in 2D, {"volume", "area"} in 3D (SI)."""

    def energy_scale(self) -> float:
        """An energy of reference for the guard: that of a 1 % uniform stretch."""
