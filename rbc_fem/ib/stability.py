"""An a-priori estimate of the largest stable time step of the explicit IB coupling.

Model: a membrane mode with stiffness λ (the largest eigenvalue of the energy Hessian,
N/m² per unit thickness in 2D) pushes the fluid through the kernel; in one diffusion step a
lattice node answers a load b with u ≈ b / (ρ h^d/Δt + μ κ h^{d-2}) (the diagonal of the
backward-Euler operator for the kernel's wavelength ~4h, κ = 2d), and the node moves back with
U = Σ_j w_j u_j. With S = Σ_j w_j² = (3/8)^d the mode is multiplied by 1 - Δt λ S /(ρ h^d/Δt +
μ κ h^{d-2}) per step, stable while that factor stays >= -1:

    λ S Δt² <= 2 ρ h^d + 2 μ κ h^{d-2} Δt.

The model ignores incompressibility and the spread of the response over neighbouring nodes; it is
checked against measured blow-up thresholds (``benchmarks/ib_stable_dt.py``): with the
dissertation's membrane it is conservative, estimate/measured = 0.63 at h = 1/8 µm (2.1e-8 s vs
3.3e-8 s) and 0.37 at h = 1/4 µm (viscous damping of the kernel's modes is underestimated).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse.linalg as sla

__all__ = ["membrane_stiffness", "explicit_dt_estimate"]


def membrane_stiffness(model, X: np.ndarray) -> float:
    """Largest eigenvalue of the membrane's energy Hessian at X (all terms, exact)."""
    H = model.hessian(X, terms=("stretch", "bend", "area"), psd=False)
    return float(sla.eigsh(H, k=1, which="LA", return_eigenvectors=False)[0])


def explicit_dt_estimate(stiffness: float, h: float, rho: float, mu: float, d: int) -> float:
    """Largest Δt with λ S Δt² <= 2ρh^d + 2μκh^{d-2}Δt (see the module docstring), in s."""
    S = (3.0 / 8.0) ** d
    kappa = 2.0 * d
    a, b, c = stiffness * S, 2.0 * mu * kappa * h ** (d - 2), 2.0 * rho * h**d
    return (b + np.sqrt(b * b + 4.0 * a * c)) / (2.0 * a)
