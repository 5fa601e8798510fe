"""The Lie operator-splitting scheme (2.37)-(2.40) over whichever sub-steps are active.

For n >= 0, with uⁿ known:

1. projection (2.38): uⁿ → u^{n+1/3}, discretely divergence free, boundary data g(tⁿ⁺¹);
2. advection (2.39): u^{n+1/3} → u^{n+2/3}, wave-like scheme, skipped when ``advection=False``
   (Stokes flow: the dissertation's Reynolds numbers are 1e-4..0.4);
3. diffusion (2.40): u^{n+2/3} → uⁿ⁺¹, backward Euler with body forces and extra loads.

The immersed boundary enters between the steps, in the order (2.71)-(2.73): the membrane moves
with the velocity interpolated from u^{n+1/3} and its forces are spread into the diffusion step's
right-hand side (``extra_rhs``). :meth:`LieSplitting.force_response` applies one step to a force
alone (zero old velocity, zero data) reusing every factorisation — the linear map that a
semi-implicit membrane coupling applies many times per step.

Pressure schemes (``pressure``, :data:`.projection.PRESSURE_SCHEMES`): ``"dissertation"`` is
(2.37)-(2.40) as written. Its fixed point (uⁿ⁺¹ = uⁿ = u) satisfies, with u' = P u the projected
velocity and p the projection's multiplier, K u + N_h(u') - Bᵀ p = F and B u' = 0 where u' = u +
α⁻¹ D Bᵀ p: the steady equations with an O(Δt) gap between the velocity that diffuses and the one
that is divergence free (the splitting error of a non-incremental projection). ``"incremental"``
and ``"rotational"`` (Guermond, Minev & Shen 2006) let the projection compute an increment φ and
the diffusion step carry Bᵀ p of the accumulated pressure. With the projection first and the
diffusion last, a fixed point has φ = 0 (rotational: B u = 0 makes the correction vanish too), so
u' = u, B u = 0 and K u + N_h(u) - Bᵀ p = F: the discrete steady problem of :mod:`.steady` exactly
when N_h(u) = N(u), i.e. without advection (Stokes) or with ``convection="semi-implicit"``, where
the diffusion step is the Oseen problem with U = u^{n+1/3} in place of the wave-like sub-step
(2.39). The wave-like sub-step's fixed point has α m (u - A_Δt u) = N(u) - ½ ρ Δt (u·∇)²u + ...,
an O(Δt) streamline diffusion of relative size Δt |u|² / (2ν).

Obstacles (§2.3.6): ``constraints`` (a :class:`.dlm.PointConstraints`) adds the multiplier load
⟨λ, v_h⟩ to the diffusion step (2.40) and holds the velocity at zero at the points of Λ_h;
``constrained_projection=True`` also holds them in the projection (2.38) (:mod:`.projection`), so
that u^{n+1/3}, the divergence-free velocity that the membrane moves with, holds them too. The
forces and torques on the obstacles (the diffusion step's multipliers) are recorded after every
step in ``obstacle_forces`` (:class:`.dlm.ObstacleForceHistory`). Immersed-boundary loads still enter through ``extra_rhs``.
"""

from __future__ import annotations

import time
from collections import defaultdict
from typing import Mapping

import numpy as np

from .._dolfinx import PETSc
from .advection import AdvectionStep
from .base import FluidStep, HasBatchedResponses, NamesItsSolvers, state_array
from .diffusion import DiffusionStep
from .linalg import solver_name
from .projection import PRESSURE_SCHEMES, ProjectionStep
from .system import FluidSystem

__all__ = ["LieSplitting", "CONVECTION_SCHEMES"]

#: how the convective term enters the step (module docstring)
CONVECTION_SCHEMES = ("wave", "semi-implicit")


class LieSplitting(FluidStep, HasBatchedResponses, NamesItsSolvers):
    """Time stepper of the fluid: ``step()`` advances (u, p) by one Δt."""

    scheme = "lie"
    #: cost of one column of :meth:`homogeneous_responses` relative to one :meth:`homogeneous_response`
    batched_cost = 1.0
    #: the final response is A⁻¹ P load, which the next projection completes (not the mobility's)
    final_response_is_homogeneous = False

    def __init__(self, system: FluidSystem, dt: float, *, projection: str = "schur",
                 advection: bool = True, courant: float = 0.5, uzawa_eps: float = 1e-16,
                 diffusion_rtol: float = 1e-8, t0: float = 0.0, constraints=None,
                 pressure: str = "dissertation", convection: str = "wave", constrained_projection: bool = False,
                 advection_kernel: str = "auto"):
        if not dt > 0:
            raise ValueError(f"dt = {dt!r}: the time step must be a positive number of seconds")
        if pressure not in PRESSURE_SCHEMES:
            raise ValueError(f"pressure = {pressure!r}: accepted are {', '.join(map(repr, PRESSURE_SCHEMES))}")
        if convection not in CONVECTION_SCHEMES:
            raise ValueError(f"convection = {convection!r}: accepted are {', '.join(map(repr, CONVECTION_SCHEMES))}")
        if convection == "semi-implicit" and not advection:
            raise ValueError("convection = 'semi-implicit' with advection=False: there is no convection to treat; "
                             "accepted: advection=True, or convection='wave'")
        if constrained_projection and constraints is None:
            raise ValueError("constrained_projection=True without constraints: there are no obstacles to hold; "
                             "accepted: constraints=PointConstraints(...), or constrained_projection=False")
        self.sys, self.dt, self.t, self.n = system, dt, t0, 0
        self.pressure_scheme, self.convection = pressure, convection
        self.projection = ProjectionStep(system, dt, route=projection, eps=uzawa_eps, pressure=pressure,
                                         constraints=constraints if constrained_projection else None)
        implicit = convection == "semi-implicit"
        self.advection = (AdvectionStep(system, dt, courant=courant, kernel=advection_kernel)
                          if advection and not implicit else None)
        self.diffusion = DiffusionStep(system, dt, rtol=diffusion_rtol, constraints=constraints,
                                       convection=implicit)
        self._grad_p = system.new_velocity() if pressure != "dissertation" else None  # Bᵀ p (+ loads)
        self.constraints = constraints
        self.obstacle_forces = None
        if constraints is not None:
            from .dlm import ObstacleForceHistory

            self.obstacle_forces = ObstacleForceHistory(constraints)
        self.u = system.new_velocity()
        self._u0 = self._density = None  # work vectors of the semi-implicit hooks (made when first used)
        self.timings: dict[str, float] = defaultdict(float)

    @property
    def p(self) -> PETSc.Vec:
        """The pressure of the last projection (2.38) (incremental schemes: the accumulated one), in
        L²_0 when defined up to a constant."""
        return self.projection.p

    def _load(self, extra: PETSc.Vec | None) -> PETSc.Vec | None:
        """The diffusion step's extra load: ``extra``, plus Bᵀ p for the incremental schemes."""
        if self._grad_p is None:
            return extra
        self.sys.B.multTranspose(self.projection.p, self._grad_p)
        if extra is not None:
            self._grad_p.axpy(1.0, extra)
        return self._grad_p

    def set_velocity(self, f) -> None:
        """u⁰ from a callable ``f(x) -> (d, n)`` (m/s); projected at the first step (2.35)."""
        self.sys.from_callable(f).copy(self.u)

    def step(self, extra_rhs: PETSc.Vec | None = None, between=None) -> PETSc.Vec:
        """One Lie step. ``between(u_third)`` runs after the projection (membrane update, (2.72))."""
        t1 = self.t + self.dt
        clock = time.perf_counter
        t0 = clock()
        self.projection(self.u, t1)
        t_a = clock()
        self.timings["projection"] += t_a - t0
        if between is not None:
            extra_rhs = between(self.u) if extra_rhs is None else extra_rhs
        t_b = clock()
        if self.advection is not None:
            self.advection(self.u, t1)
        t_c = clock()
        self.timings["advection"] += t_c - t_b
        self.diffusion(self.u, t1, self._load(extra_rhs))
        self.timings["diffusion"] += clock() - t_c
        if self.obstacle_forces is not None:
            self.obstacle_forces.record(t1)
        self.t, self.n = t1, self.n + 1
        return self.u

    def force_response(self, force: PETSc.Vec, out: PETSc.Vec, project: bool = True) -> PETSc.Vec:
        """The velocity one step produces from the load ``force`` alone (linear in ``force``).

        Diffusion with zero old velocity and homogeneous data, followed (``project=True``) by the
        projection of the next step, so that the response is discretely divergence free.
        """
        out.zeroEntries()
        self.diffusion(out, None, force)
        if project:
            self.projection(out, None, homogeneous=True)
        return out

    # -- the hooks of the semi-implicit coupling (:mod:`rbc_fem.ib.implicit`) ---------------------
    def begin_step(self, t1: float) -> PETSc.Vec:
        """Projection (2.38) and advection (2.39) of the step ending at t1: u^{n+2/3}."""
        self.projection(self.u, t1)
        if self.advection is not None:
            self.advection(self.u, t1)
        return self.u

    def explicit_step(self, load: PETSc.Vec, t1: float) -> PETSc.Vec:
        """Diffusion (2.40) with ``load`` (u_D, kept in ``u``: obstacles held) and the projection
        of its result, u₀ = P u_D: the field the next step's projection starts from, from which the
        membrane's U₀ is interpolated."""
        self.diffusion(self.u, t1, self._load(load))
        self._work()
        self.u.copy(self._u0)
        self.projection(self._u0, t1, accumulate=False)  # the next step's projection accumulates
        return self._u0

    def _work(self) -> None:
        if self._u0 is None:
            self._u0, self._density = self.u.duplicate(), self.u.duplicate()

    def correct(self, response: PETSc.Vec, scale: float) -> None:
        """u_D += scale · response (a :meth:`homogeneous_response` with ``final=True``)."""
        self.u.axpy(scale, response)

    def homogeneous_response(self, load: PETSc.Vec, out: PETSc.Vec, final: bool = False) -> PETSc.Vec:
        """P A⁻¹ P load: the divergence-free velocity a load alone produces (``final=True``:
        A⁻¹ P load, the diffusion step's part, which the next projection makes P A⁻¹ P load).

        The force density is projected before the homogeneous step (diffusion, projection): its
        gradient part, which in Stokes flow only raises the pressure, then drives no flow, and
        the map is symmetric on the free velocity dofs (P is self-adjoint for the lumped mass,
        A⁻¹ is symmetric) — the split step without it is not (measured 8 % asymmetry)."""
        s = self.sys
        self._work()
        f = self._density
        f.pointwiseDivide(load, s.m)  # force density at the nodes
        self.projection(f, None, homogeneous=True)
        f.pointwiseMult(f, s.m)
        return self.force_response(f, out, project=not final)

    def homogeneous_responses(self, loads: np.ndarray) -> np.ndarray:
        """:meth:`homogeneous_response` of every column of ``loads`` (local reduced velocity x m)."""
        load, resp = self.sys.new_velocity(), self.sys.new_velocity()
        out = np.empty_like(loads)
        for j in range(loads.shape[1]):
            load.array[:] = loads[:, j]
            out[:, j] = self.homogeneous_response(load, resp).getArray(readonly=True)
        return out

    def end_step(self, t1: float) -> None:
        self.t, self.n = t1, self.n + 1

    def linear_solvers(self) -> dict[str, str]:
        """{"diffusion": ..., "projection": ...}: the solvers of (2.40) and of (2.41)-(2.42) (the Uzawa
        route names its L_p solve; obstacles name the DLM solve of the diffusion), and with advection
        how its forms are applied (:attr:`.AdvectionStep.route`)."""
        diff, proj = self.diffusion, self.projection
        d = type(diff.dlm).__name__ if diff.dlm is not None else solver_name(diff.fast, diff.ksp)
        p = solver_name(proj.fast, proj.ksp)
        out = {"diffusion": d, "projection": p if proj.route == "schur" else f"uzawa, L_p by {p}"}
        if self.advection is not None:
            out["advection"] = self.advection.route
        return out

    # -- state --------------------------------------------------------------------------------
    def state(self) -> dict[str, np.ndarray]:
        """``t``, ``n``, ``u``, ``p`` (this rank's part, copies) and with obstacles ``lam_warm``,
        the multipliers the diffusion step's DLM solve starts from."""
        s = {"t": np.array(self.t), "n": np.array(self.n), "u": self.u.getArray(readonly=True).copy(),
             "p": self.p.getArray(readonly=True).copy()}
        if self.constraints is not None:
            s["lam_warm"] = np.array(self.diffusion._lam, copy=True)
        return s

    def set_state(self, state: Mapping[str, np.ndarray], strict: bool = True) -> None:
        """Restore :meth:`state` (copies; other keys are ignored). ``strict=False`` takes t, n, u and
        p only (not the DLM warm start)."""
        who = "LieSplitting"
        u = state_array(state, "u", (self.u.getLocalSize(),), who)
        p = state_array(state, "p", (self.p.getLocalSize(),), who)
        t, n = float(state_array(state, "t", (), who)), int(state_array(state, "n", (), who))
        lam = None
        if strict and self.constraints is not None and "lam_warm" in state:
            lam = state_array(state, "lam_warm", self.diffusion._lam.shape, who)
        self.u.array[:] = u
        self.p.array[:] = p
        self.t, self.n = t, n
        if lam is not None:
            self.diffusion._lam[...] = lam
