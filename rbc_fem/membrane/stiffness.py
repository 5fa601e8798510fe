"""The semi-implicit coupling's stiffness K = H_s + U diag(w) Uᵀ without its dense part.

The global terms of the 3D network, area (2.20) and volume (2.21), are functions f(q) of one
quantity q of all nodes; their Gauss–Newton Hessians f''(q) ∇q∇qᵀ are rank-one and dense
((3n)² entries: 680 MB at level 4). :class:`SparsePlusLowRank` keeps them factored and offers
what the coupling asks of K (:mod:`rbc_fem.ib.implicit`, :mod:`rbc_fem.ib.mobility`): products
with vectors and dense blocks, the transpose, and the dense array for the direct solve.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

__all__ = ["SparsePlusLowRank", "stiffness_operator"]


class SparsePlusLowRank:
    """K = S + U diag(w) Uᵀ, S sparse symmetric (N, N), U (N, r), w (r,); symmetric."""

    def __init__(self, S, U: np.ndarray, w: np.ndarray):
        self.S, self.U, self.w = sp.csr_array(S), np.asarray(U, dtype=float), np.asarray(w, dtype=float)
        self.shape = self.S.shape
        if self.U.shape != (self.shape[0], self.w.size):
            raise ValueError(f"U {self.U.shape} and w {self.w.shape} do not fit S {self.shape}")

    def __matmul__(self, x):
        x = np.asarray(x)
        low = self.U @ (self.w.reshape((-1,) + (1,) * (x.ndim - 1)) * (self.U.T @ x))
        return np.asarray(self.S @ x) + low

    @property
    def T(self) -> "SparsePlusLowRank":
        """Kᵀ = K (S is symmetric: a Gauss–Newton or exact Hessian)."""
        return self

    def toarray(self) -> np.ndarray:
        return self.S.toarray() + (self.U * self.w) @ self.U.T


def stiffness_operator(S, U: np.ndarray, w: np.ndarray):
    """S as CSR where there is no low-rank part (the coupling's sparse fast path), else
    :class:`SparsePlusLowRank`."""
    return sp.csr_array(S) if np.asarray(w).size == 0 else SparsePlusLowRank(S, U, w)
