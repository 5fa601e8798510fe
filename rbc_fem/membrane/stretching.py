"""The stretching test of §4.2.1 (Fig. 4.4-4.6): the 3D cell pulled at both ends of a diameter.

The stretching force F is spread evenly over ``fraction`` = 5 % of the nodes at each end of the
axial diameter (the nodes of the rest shape with the largest and the smallest x), pulling
outwards along ±x; the cell's equilibrium under these constant loads is found by the same
minimisation as the rest shape (:func:`rbc_fem.membrane.rest_shape3d.minimise_energy`), each
force starting from the equilibrium of the previous one. D_A is the extent along x (the axial
diameter), D_T the largest extent perpendicular to x (the transverse diameter).

Force convention (``convention``): "dissertation" puts F/2 on each end (§4.2.1: "at each end
there is a force F/2"); "per_end" puts F on each end, as optical-tweezers experiments state the
force (Mills et al. 2004, whose data Fig. 4.6 shows): the same cell at F_per_end = F/2 of the
dissertation. :func:`stretch_dynamic` relaxes the damped dynamics γ Ẋ = F(X) + f (no fluid,
linearly implicit Euler with a growing step) to cross-check one static answer.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .network3d import SpringNetwork3D
from .rest_shape3d import EquilibriumSolver, minimise_energy
from .ring2d import _check_real

__all__ = ["CONVENTIONS", "FORCES_PN", "StretchPoint", "end_nodes", "stretch_load", "diameters",
           "stretch", "stretching_curve", "stretch_dynamic"]

#: "dissertation": F/2 on each end; "per_end": F on each end (optical tweezers).
CONVENTIONS = ("dissertation", "per_end")
#: The forces of Fig. 4.6 (pN): 0, 16, ..., 192 (13 forces).
FORCES_PN = tuple(float(f) for f in range(0, 193, 16))


def _check_convention(convention):
    if convention not in CONVENTIONS:
        raise ValueError(f"convention = {convention!r}: accepted {CONVENTIONS} (F/2 on each end, "
                         "or F on each end)")
    return convention


def end_nodes(X, fraction: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """The nodes at the two ends of the axial (x) diameter: the round(fraction · n) nodes with the
    smallest x and those with the largest x (at least one each)."""
    _check_real("end_nodes", "fraction", fraction, 0.0, 0.5, True, False)
    X = np.asarray(X, float)
    k = max(1, int(round(fraction * len(X))))
    order = np.argsort(X[:, 0], kind="stable")
    return np.sort(order[:k]), np.sort(order[-k:])


def stretch_load(X, force: float, convention: str = "dissertation", fraction: float = 0.05
                 ) -> np.ndarray:
    """The external node forces (n, 3), N, of a stretching force ``force`` (N): the end force
    (F/2 or F by ``convention``) shared evenly by the end nodes, along -x and +x."""
    _check_convention(convention)
    _check_real("stretch_load", "force", force, 0.0, math.inf, False, True, "N")
    neg, pos = end_nodes(X, fraction)
    f_end = 0.5 * force if convention == "dissertation" else force
    load = np.zeros((len(X), 3))
    load[neg, 0] = -f_end / len(neg)
    load[pos, 0] = f_end / len(pos)
    return load


def diameters(X, directions: int = 180) -> tuple[float, float]:
    """(D_A, D_T): the extent along x, and the largest extent along the directions
    perpendicular to x (``directions`` in [0, π))."""
    X = np.asarray(X, float)
    D_A = float(np.ptp(X[:, 0]))
    phi = np.arange(directions) * (math.pi / directions)
    proj = X[:, 1:] @ np.array([np.cos(phi), np.sin(phi)])
    return D_A, float(np.max(np.ptp(proj, axis=0)))


@dataclass
class StretchPoint:
    """One equilibrium of the stretching test: the force (N) and convention, D_A and D_T (m), the
    changes against the rest shape (relative: volume, total area, the largest local (triangle)
    area change), the residual force (N), iterations, wall time (s) and the positions X."""

    force: float
    convention: str
    D_A: float
    D_T: float
    volume_change: float
    area_change: float
    local_area_change: float
    residual_force: float
    iterations: int
    wall_time_s: float
    X: np.ndarray = field(repr=False)

    def row(self) -> dict:
        """The scalars (for tables and JSON)."""
        return {k: v for k, v in self.__dict__.items() if k != "X"}


def _point(model, X_rest, X, force, convention, info) -> StretchPoint:
    D_A, D_T = diameters(X)
    A_rest, A = model.triangle_areas(X_rest), model.triangle_areas(X)
    return StretchPoint(force, convention, D_A, D_T,
                        model.volume(X) / model.volume(X_rest) - 1.0,
                        float(A.sum() / A_rest.sum() - 1.0),
                        float(np.max(np.abs(A / A_rest - 1.0))),
                        info["residual_force"], info.get("iterations", 0), info["wall_time_s"], X)


def stretch(model: SpringNetwork3D, X_rest, force: float, convention: str = "dissertation",
            fraction: float = 0.05, X0=None, solver: EquilibriumSolver | None = None
            ) -> StretchPoint:
    """The static equilibrium of the cell ``model`` (its rest shape ``X_rest``, stress-free)
    under the stretching force ``force`` (N), from ``X0`` (default X_rest)."""
    load = stretch_load(X_rest, force, convention, fraction)
    X, info = minimise_energy(model, X_rest if X0 is None else X0, load=load, solver=solver)
    return _point(model, X_rest, X, force, convention, info)


def stretching_curve(model: SpringNetwork3D, X_rest, forces_pN=FORCES_PN,
                     convention: str = "dissertation", fraction: float = 0.05,
                     solver: EquilibriumSolver | None = None) -> list[StretchPoint]:
    """The equilibria at each force of ``forces_pN`` (pN, increasing), each from the previous."""
    out, X = [], None
    for f in forces_pN:
        p = stretch(model, X_rest, 1e-12 * float(f), convention, fraction, X0=X, solver=solver)
        out.append(p)
        X = p.X
    return out


def stretch_dynamic(model: SpringNetwork3D, X_rest, force: float, convention: str = "dissertation",
                    fraction: float = 0.05, relax: float = 1e-2, force_tol: float = 1e-7,
                    max_steps: int = 500) -> tuple[StretchPoint, dict]:
    """The same equilibrium reached by the damped dynamics γ Ẋ = F(X) + f (no fluid) from the
    rest shape, by linearly implicit Euler steps (γ/Δt_k + K) ΔX = F(X) + f with K the exact
    Hessian of every term (the global area and volume parts by Woodbury's formula) and the time
    step growing as the residual falls (switched evolution relaxation: γ/Δt_k = ``relax`` ·
    mean diag(K) · r_k/r_0, pseudo-transient continuation), until max|F + f| < force_tol · k_l l̄^S.

    Returns the StretchPoint and the history (steps, residual per step, simulated time in units
    of γ)."""
    load = stretch_load(X_rest, force, convention, fraction)
    X = np.array(X_rest, float)
    tol = force_tol * model.params.k_l * float(np.mean(model.l_S))
    t0 = time.perf_counter()
    res_hist, t_sim = [], 0.0
    step = 0
    for step in range(max_steps + 1):
        R = model.forces(X) + load
        r = float(np.max(np.abs(R)))
        res_hist.append(r)
        if r < tol or step == max_steps:
            break
        Ks, U, w = model.hessian_parts(X, terms="all")
        shift = relax * float(np.mean(np.abs(Ks.diagonal()))) * r / res_hist[0]
        t_sim += 1.0 / shift
        lu = spla.splu((Ks + shift * sp.identity(Ks.shape[0], format="csc")).tocsc())
        y = lu.solve(R.ravel())
        if len(w):
            Z = lu.solve(U)
            y = y - Z @ np.linalg.solve(np.diag(1.0 / w) + U.T @ Z, U.T @ y)
        X = X + y.reshape(-1, 3)
    if not res_hist[-1] < tol:
        raise RuntimeError(f"stretch_dynamic: residual {res_hist[-1]:.3e} N above {tol:.3e} N "
                           f"after {max_steps} steps")
    info = {"residual_force": res_hist[-1], "iterations": step,
            "wall_time_s": time.perf_counter() - t0}
    return _point(model, X_rest, X, force, convention, info), {"steps": step,
                                                              "residuals": res_hist,
                                                              "time_over_gamma": t_sim}
