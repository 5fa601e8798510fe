"""A monolithic unsteady-Stokes time step: the alternative to the Lie splitting for Stokes flow.

Backward Euler for the unsteady Stokes equations on P1-iso-P2 / P1, velocity and pressure
solved together ((2.33)-(2.34) with the time derivative of (2.40)):

    ⎡ (ρ/Δt) m + K   -Bᵀ ⎤ ⎡uⁿ⁺¹⎤   ⎡ (ρ/Δt) m uⁿ + F(tⁿ⁺¹) + F_extra ⎤
    ⎣      -B         0  ⎦ ⎣pⁿ⁺¹⎦ = ⎣                0                  ⎦ ,    uⁿ⁺¹ = g(tⁿ⁺¹) on Γ_D,

factored once (MUMPS, :class:`.stokes.StokesSolver`), one pair of triangular solves per step —
or, on a periodic lattice without obstacles, one application of an exact Fourier solver,
:class:`.fastsolve.LatticeStokesSchur` (the pressure Schur complement, one dense block per
wavenumber; several times faster than MUMPS's solves: ``docs/measurements.md``; on several ranks
in slabs, :class:`.lattice_mpi.DistributedStokesSchur`), else :class:`.fastsolve.LatticeSaddle`.

Why: the Lie scheme (2.37)-(2.40) projects, then diffuses. Its splitting error is small only for
Δt ≲ ρh²/μ (1.6e-8 s on the 2D dissertation grid); at the Δt that a semi-implicit membrane
coupling allows (1e-5 s, ~10³ times larger) the viscous step lets divergence-carrying modes
move that the projection blocks, and the result depends on Δt without converging: the
tumbling benchmark (``benchmarks/semi_implicit_tumbling.py``) measured an observed order of
0.11 in Δt for the node positions. The monolithic step has no splitting error: it is a
first-order (backward Euler) discretisation of the unsteady Stokes problem for every Δt, and
in the Reynolds numbers of the dissertation (1e-4..0.4) the inertial term is a small
perturbation of steady Stokes flow.

It has no advection step: scenes whose Reynolds number asks for advection use the Lie scheme
(the constructor refuses ``advection=True``). Obstacles (§2.3.6) enter as the third block row of
:class:`.stokes.StokesSolver` (Lagrange multipliers at the points of Λ_h).

It is a :class:`.base.FluidStep` with the optional capabilities :class:`.base.HasBatchedResponses`
and :class:`.base.HasHomogeneousBlock` (the semi-implicit coupling's direct solve).
"""

from __future__ import annotations

import time
from collections import defaultdict
from typing import Mapping

import numpy as np

from .._dolfinx import PETSc
from .base import FluidStep, HasBatchedResponses, HasHomogeneousBlock, NamesItsSolvers, state_array
from .linalg import solver_name
from .stokes import StokesSolver
from .system import FluidSystem

__all__ = ["MonolithicStokes"]


class MonolithicStokes(FluidStep, HasBatchedResponses, HasHomogeneousBlock, NamesItsSolvers):
    """Time stepper of the fluid by one saddle-point solve per Δt (no splitting)."""

    scheme = "monolithic"
    #: cost model of :meth:`homogeneous_block` in single solves: BLOCK_COST·|S|²/nnz(factors) (a
    #: triangular solve streams the factors, the selected inverse costs per entry of the |S|² block;
    #: calibrated in docs/semi_implicit.md, "The cost of a block")
    BLOCK_COST = 240.0
    #: ``homogeneous_response(final=True)`` is the mobility's response itself: the semi-implicit
    #: coupling may build the correction from GMRES's products instead of one more solve
    final_response_is_homogeneous = True

    def __init__(self, system: FluidSystem, dt: float, *, t0: float = 0.0, constraints=None,
                 advection: bool = False, prefix: str = "rbc_stokes_"):
        if not dt > 0:
            raise ValueError(f"dt = {dt!r}: the time step must be a positive number of seconds")
        if advection:
            raise ValueError("the monolithic fluid scheme solves unsteady Stokes flow and has no advection "
                             "step: use numerics.fluid_step = 'lie' when advection is on")
        self.sys, self.dt, self.t, self.n = system, dt, t0, 0
        self.advection = None
        self.constraints = constraints
        self.stokes = StokesSolver(system, dt, prefix=prefix, constraints=constraints)
        self.obstacle_forces = None
        if constraints is not None:
            from .dlm import ObstacleForceHistory

            self.obstacle_forces = ObstacleForceHistory(constraints)
        self.u = system.new_velocity()
        self.p = system.new_pressure()
        self.timings: dict[str, float] = defaultdict(float)

    def set_velocity(self, f) -> None:
        """u⁰ from a callable ``f(x) -> (d, n)`` (m/s); it enters the first step only through ρ/Δt m u⁰."""
        self.sys.from_callable(f).copy(self.u)

    def _solve(self, load: PETSc.Vec | None, t1: float) -> PETSc.Vec:
        c0 = time.perf_counter()
        self.stokes.solve(load, t1, u_old=self.u, out=(self.u, self.p))
        self.timings["stokes"] += time.perf_counter() - c0
        return self.u

    def step(self, extra_rhs: PETSc.Vec | None = None, between=None) -> PETSc.Vec:
        """One step. ``between(uⁿ)`` runs before the solve and may return the load (explicit IB)."""
        t1 = self.t + self.dt
        if between is not None:
            extra_rhs = between(self.u) if extra_rhs is None else extra_rhs
        self._solve(extra_rhs, t1)
        if self.obstacle_forces is not None:
            self.obstacle_forces.record(t1)
        self.t, self.n = t1, self.n + 1
        return self.u

    # -- the hooks of the semi-implicit coupling (:mod:`rbc_fem.ib.implicit`) ---------------------
    def begin_step(self, t1: float) -> PETSc.Vec:
        """Nothing to do before the explicit solve; uⁿ is divergence free already."""
        return self.u

    def explicit_step(self, load: PETSc.Vec, t1: float) -> PETSc.Vec:
        """uⁿ⁺¹ of the explicit force ``load``; the field the membrane's U₀ is interpolated from."""
        return self._solve(load, t1)

    def correct(self, response: PETSc.Vec, scale: float) -> None:
        """uⁿ⁺¹ += scale · response (the implicit force's share of the step, linear in the load)."""
        self.u.axpy(scale, response)

    def homogeneous_response(self, load: PETSc.Vec, out: PETSc.Vec, final: bool = False) -> PETSc.Vec:
        """The velocity a load alone produces in one step (zero uⁿ, homogeneous data): the
        mobility's black box, symmetric positive semi-definite in the load."""
        c0 = time.perf_counter()
        self.stokes.homogeneous(load, out)
        self.timings["stokes_homogeneous"] += time.perf_counter() - c0
        return out

    def homogeneous_responses(self, loads: np.ndarray) -> np.ndarray:
        """:meth:`homogeneous_response` of every column of ``loads`` (local reduced velocity x m)."""
        c0 = time.perf_counter()
        out = self.stokes.homogeneous_many(loads)
        self.timings["stokes_homogeneous"] += time.perf_counter() - c0
        return out

    @property
    def batched_cost(self) -> float:
        """Cost of one column of :meth:`homogeneous_responses` relative to one
        :meth:`homogeneous_response`, by solver (MUMPS with many right-hand sides against one
        solve, the lattice solvers' chunks, or column by column: 1); the figures it is calibrated
        on are in ``docs/measurements.md``."""
        from .fastsolve import LatticeStokesSchur

        st = self.stokes
        schur = isinstance(st.fast, LatticeStokesSchur)
        if st.lattice_columns_preferred:  # (3D: no MUMPS factorisation asked for)
            return 0.9
        if st._factored():
            return 0.25 if st.fast is None else (0.7 if schur else 0.45)
        return (0.9 if schur else 0.5) if st.fast is not None else 1.0

    @property
    def block_note(self) -> str:
        """Why :meth:`homogeneous_block` returned None ("" where it did not)."""
        return self.stokes.block_note

    def homogeneous_block(self, dofs: np.ndarray, cols: np.ndarray | None = None) -> np.ndarray | None:
        """The homogeneous map restricted to the velocity ``dofs`` (rows) and ``cols`` (default
        ``dofs``; MUMPS selected inverse entries, one rank), or None: then the coupling uses
        :meth:`homogeneous_responses`."""
        c0 = time.perf_counter()
        out = self.stokes.homogeneous_block(dofs, cols)
        self.timings["stokes_homogeneous"] += time.perf_counter() - c0
        return out

    def block_cost(self, n_dofs: int) -> float:
        """Cost of :meth:`homogeneous_block` on ``n_dofs`` dofs in single solves (the model above;
        deterministic, so that the rebuild schedule, and with it the run, is reproducible)."""
        nnz = self.stokes.ksp.getPC().getFactorMatrix().getMumpsInfog(29)
        nnz = nnz if nnz > 0 else -1e6 * nnz  # MUMPS reports large counts in millions, negated
        return max(1.0, self.BLOCK_COST * n_dofs ** 2 / nnz)

    def end_step(self, t1: float) -> None:
        self.t, self.n = t1, self.n + 1

    def linear_solvers(self) -> dict[str, str]:
        """{"saddle": the saddle point's solver} (the lattice transforms, in slabs on several ranks, or MUMPS;
        with the Schur route also "saddle_divergence": how B and Bᵀ are applied)."""
        from .fastsolve import LatticeStokesSchur

        names = {"saddle": solver_name(self.stokes.fast, self.stokes.ksp)}
        if isinstance(self.stokes.fast, LatticeStokesSchur):
            names["saddle_divergence"] = self.stokes.fast.stencil_route
        return names

    # -- state --------------------------------------------------------------------------------
    def state(self) -> dict[str, np.ndarray]:
        """``t``, ``n``, ``u``, ``p`` (this rank's part, copies): the saddle solve keeps no history."""
        return {"t": np.array(self.t), "n": np.array(self.n), "u": self.u.getArray(readonly=True).copy(),
                "p": self.p.getArray(readonly=True).copy()}

    def set_state(self, state: Mapping[str, np.ndarray], strict: bool = True) -> None:
        """Restore :meth:`state` (copies; other keys are ignored; ``strict`` changes nothing here)."""
        who = "MonolithicStokes"
        u = state_array(state, "u", (self.u.getLocalSize(),), who)
        p = state_array(state, "p", (self.p.getLocalSize(),), who)
        t, n = float(state_array(state, "t", (), who)), int(state_array(state, "n", (), who))
        self.u.array[:] = u
        self.p.array[:] = p
        self.t, self.n = t, n
