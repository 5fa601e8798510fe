"""An a-priori estimate of the largest stable time step of the explicit IB coupling.

Model: a membrane mode with stiffness λ (the largest eigenvalue of the energy Hessian,
N/m² per unit thickness in 2D) pushes the fluid through the kernel; in one diffusion step a
lattice node answers a load b with u ≈ b / (ρ h^d/Δt + μ κ h^{d-2}) (the diagonal of the
backward-Euler operator for the kernel's wavelength ~4h, κ = 2d), and the node moves back with
U = Σ_j w_j u_j. With S = Σ_j w_j² = (3/8)^d the mode is multiplied by 1 - Δt λ S /(ρ h^d/Δt +
μ κ h^{d-2}) per step, stable while that factor stays >= -1:

    λ S Δt² <= 2 ρ h^d + 2 μ κ h^{d-2} Δt.

The model ignores incompressibility and the spread of the response over neighbouring nodes, so
it is calibrated per dimension against measured blow-up thresholds (:data:`CALIBRATION`;
``benchmarks/stable_dt.py``; the measurements are in ``docs/explicit_dt.md``), and
``dt = "auto"`` applies ``numerics.dt_safety`` on top.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse.linalg as sla

__all__ = ["membrane_stiffness", "explicit_dt_estimate", "auto_time_step", "ADVECTION_SUBSTEPS"]

ADVECTION_SUBSTEPS = 20
SEMI_IMPLICIT_FACTOR = 400.0  # cap of the semi-implicit auto Δt, in explicit estimates (accuracy)


def membrane_stiffness(model, X: np.ndarray) -> float:
    """Largest eigenvalue of the membrane's energy Hessian at X (all terms, exact). Lanczos starts
    from a fixed vector: ARPACK's own random start changes between calls in one process, and with
    it the last digits of ``dt = "auto"`` (a restart was refused for a Δt 1.5e-15 apart)."""
    H = model.hessian(X, terms=model.terms, psd=False)
    v0 = np.random.default_rng(0).standard_normal(H.shape[0])
    return float(sla.eigsh(H, k=1, which="LA", v0=v0, return_eigenvectors=False)[0])


#: the measured largest stable Δt over the model's, per dimension (see the module docstring). In 3D
#: the smallest measured: 0.4 on the spring test membrane; the Chapter 4 network measured 0.62
#: (level 2) and 0.57 (level 3), for which 0.4 is conservative (benchmarks/stable_dt.py --3d)
CALIBRATION = {2: 1.0, 3: 0.4}


def explicit_dt_estimate(stiffness: float, h: float, rho: float, mu: float, d: int) -> float:
    """``CALIBRATION[d]`` times the largest Δt with λ S Δt² <= 2ρh^d + 2μκh^{d-2}Δt (see the module
    docstring), in s."""
    if d not in CALIBRATION:
        raise ValueError(f"d = {d!r}: the estimate is for 2D and 3D membranes")
    S = (3.0 / 8.0) ** d
    kappa = 2.0 * d
    a, b, c = stiffness * S, 2.0 * mu * kappa * h ** (d - 2), 2.0 * rho * h**d
    return CALIBRATION[d] * (b + np.sqrt(b * b + 4.0 * a * c)) / (2.0 * a)


def auto_time_step(membrane, X0, flow, h: float, d: int, fluid, numerics: dict, coupling: str | None,
                   advection: bool, t_end: float) -> tuple[float, str]:
    """The time step of a scene with ``time.dt = "auto"`` and the reason, from a-priori limits:

    - explicit coupling: ``dt_safety`` × :func:`explicit_dt_estimate` of the initial membrane;
    - semi-implicit coupling: accuracy, not stability, sets Δt (issue 5's measurements: stable at
      >= 1000× the explicit limit; shape error <= 0.3 % R0 needs γ̇Δt <= 0.01-0.02):
      Δt = ``shear_strain_per_step`` / γ̇, capped at ``SEMI_IMPLICIT_FACTOR`` = 400× the explicit
      estimate (≈ 1.1e-5 s at h = 0.25 µm), for accuracy at low shear rates, where the membrane's
      own relaxation is the fast process (measured: §3.1.2's case C, γ̇ = 100 1/s, 20 ms of shear:
      θ 1.5° apart between Δt = 1e-4 and 2.5e-5 s, both clean). The cap was first a stability
      limit — fluid speeds of 2-10× the wall speed above ~1e-5 s — which turned out to be GMRES's
      left-preconditioned stopping test misjudging the error (rbc_fem.ib.implicit): with the
      direct solve or right preconditioning the 7 µm channel is clean at 4e-5 s;
    - fluid only: Δt = ρh²/μ, the viscous time of one mesh cell (the splitting is implicit in the
      viscous term; this resolves start-up transients);
    - with advection, the sub-cycled advection step (Courant 0.5 per sub-step) caps Δt at
      ``ADVECTION_SUBSTEPS`` × 0.5 h / U for the largest imposed speed U (beyond that the
      explicit advection would cost more than the rest of the step).

    Args: the cell's ``membrane`` and initial positions ``X0`` (None: fluid only), the imposed
    ``flow`` (:class:`rbc_fem.effects.ImposedFlow`), the mesh size ``h`` (m) and dimension ``d``,
    the ``fluid`` parameters (ρ, μ), the scene's ``[numerics]``, ``coupling`` ("explicit" or
    "semi-implicit"), whether ``advection`` is on, and ``t_end`` (s).
    Returns: (Δt, the reason).
    """
    limits = []
    if membrane is not None:
        est = explicit_dt_estimate(membrane_stiffness(membrane, X0), h, fluid.rho, fluid.mu, d)
        if coupling == "explicit":
            limits.append((numerics["dt_safety"] * est, f"{numerics['dt_safety']:g} × explicit IB estimate {est:.3g} s"))
        else:
            if flow.shear_rate > 0:
                g = flow.shear_rate
                limits.append((numerics["shear_strain_per_step"] / g,
                               f"semi-implicit, γ̇Δt = {numerics['shear_strain_per_step']:g} at γ̇ = {g:.4g} 1/s"))
            # an accuracy cap where the shear is slow (see the docstring)
            limits.append((SEMI_IMPLICIT_FACTOR * est,
                           f"semi-implicit, {SEMI_IMPLICIT_FACTOR:g} × explicit IB estimate {est:.3g} s"))
    else:
        limits.append((fluid.rho * h * h / fluid.mu, f"fluid only: ρh²/μ at h = {h:.3g} m"))
    if advection and flow.speed > 0:
        n_sub = ADVECTION_SUBSTEPS
        limits.append((n_sub * 0.5 * h / flow.speed, f"advection: {n_sub} sub-steps at Courant 0.5"))
    dt, why = min(limits)
    if dt > t_end:
        dt, why = t_end, f"t_end (the limits allow {dt:.3g} s: {why})"
    return float(dt), why
