"""The diffusion step (2.40): backward Euler for ρ ∂u/∂t - μ Δu = f, u ∈ V_g.

    (α M + K) u^{n+1} = α M u^{n+2/3} + F_body(t^{n+1}) + F_extra,     α = ρ/Δt,

with M the lumped (default, as in the projection) or consistent velocity mass, F_body the body
forces and F_extra a hook for any other load on the reduced space (the immersed-boundary forces
(2.66) enter through it). Dirichlet data are imposed by symmetric elimination with the lifting
precomputed per boundary term, so that only vector operations remain in the time loop.

The vector operator is block diagonal with the same scalar block for every component (μ ∫ ∇u:∇v
does not couple components and every Dirichlet condition fixes all components of a node), so
the d components are solved one after the other with one scalar KSP: half (2D) or a third (3D)
of the work of the blocked system (the lattice transform solver takes all d at once, without the
KSP round trip: 5.8 -> 4.7 ms per step on the 2D dissertation grid). Default solver: on a uniform lattice with periodic/Dirichlet
axes (serial), the exact transform solver of :mod:`.fastsolve` as a PETSc python PC; otherwise
CG + Jacobi warm-started from u^{n+2/3}, GAMG when ν Δt/h² > 50 (options prefix ``rbc_diffusion_``,
which also overrides the default).

Obstacles (§2.3.6): with ``constraints`` (a :class:`.dlm.PointConstraints`) each component is
solved together with its Lagrange multipliers, the load ⟨λ, v_h⟩ added to the right-hand side of
(2.40) and the velocity held at zero at the points of Λ_h ((2.79), (2.82)); see :mod:`.dlm`. The
multipliers of the last step are ``constraints.lam``.

Semi-implicit convection (``convection=True``, the incremental routes of :mod:`.splitting`): the
step becomes the Oseen problem (α M + K + N_U) u^{n+1} = α M U + F, N_U = Rᵀ ∫ ρ (U·∇)u · v with
U = u^{n+1/3} the projected velocity, in place of the wave-like sub-step (2.39): at a fixed point
U = u^{n+1} and N_U u = N(u) of the steady problem (:mod:`.steady`). N_U changes every step: the
scalar block is re-assembled and factored (MUMPS, prefix ``rbc_oseen_``); Dirichlet rows are
eliminated by rows only (no lifting); with obstacles the DLM saddle point of the Oseen block is
factored anew every step. Linear maps (``t=None``) keep the diffusion operator.
"""

from __future__ import annotations

import numpy as np

from .._dolfinx import PETSc
from .linalg import make_ksp, solver_chosen_by_user
from .system import FluidSystem

__all__ = ["DiffusionStep"]


class DiffusionStep:
    """Backward-Euler viscous step on the reduced space, one scalar solve per component."""

    def __init__(self, system: FluidSystem, dt: float, prefix: str = "rbc_diffusion_", rtol: float = 1e-8,
                 fast: bool = True, constraints=None, convection: bool = False):
        s = system
        self.sys, self.dt = s, dt
        self.alpha = alpha = s.fluid.rho / dt
        d = s.d
        if s.M is not None:
            A = s.M.copy()
            A.scale(alpha)
            A.axpy(1.0, s.K)
        else:
            A = s.K.copy()
            diag = s.m.copy()
            diag.scale(alpha)
            A.setDiagonal(diag, addv=PETSc.InsertMode.ADD_VALUES)
        lo, hi = s.m.getOwnershipRange()
        comp0 = PETSc.IS().createStride((hi - lo) // d, first=lo, step=d, comm=s.comm)
        As = A.createSubMatrix(comp0, comp0)  # the scalar block
        dir0 = s.dirichlet_local[s.dirichlet_local % d == 0] // d
        self.dirichlet_scalar = dir0.astype(PETSc.IntType)
        slo = As.getOwnershipRange()[0]
        As_bc = As.copy()
        As_bc.zeroRowsColumns((dir0 + slo).astype(PETSc.IntType), diag=1.0)
        self.As = As_bc
        nu_dt_h2 = s.fluid.nu * dt / s.domain.h**2
        self.nu_dt_h2 = nu_dt_h2
        # rtol is relative to the initial residual of the warm start, i.e. to the size of the
        # step's change, not to ‖b‖ ≈ α‖M u‖ (which would demand ~1e-10 of the whole field)
        defaults = {"ksp_type": "cg", "pc_type": "gamg" if nu_dt_h2 > 50 else "jacobi",
                    "ksp_rtol": rtol, "ksp_atol": 1e-300, "ksp_max_it": 5000,
                    "ksp_converged_use_initial_residual_norm": None}
        from .fastsolve import lattice_helmholtz

        user_chose = solver_chosen_by_user(prefix)
        self.fast = None if (user_chose or not fast) else lattice_helmholtz(s, As_bc, alpha, self.dirichlet_scalar)
        if self.fast is not None:  # exact transform solver: one application, no iterations
            defaults.update({"ksp_type": "preonly", "pc_type": "python"})
        # without it (in parallel) a 2D scalar block is factored once (redundant LU): the semi-implicit
        # coupling applies the step hundreds of times per preconditioner rebuild, where CG+Jacobi
        # (~40 iterations per solve) made 2 ranks tens of times slower than 1; 3D keeps CG/GAMG
        self.direct = self.fast is None and not user_chose and s.domain.gdim == 2
        if self.direct:
            # redundant sequential LU (every rank factors the whole 2D block): unlike parallel
            # MUMPS, whose asynchronous factorisation varies at round-off between runs, it keeps
            # restarts bit for bit under MPI
            defaults.update({"ksp_type": "preonly", "pc_type": "redundant", "redundant_pc_type": "lu"})
        self.ksp = make_ksp(s.comm, As_bc, prefix, defaults, pc_context=self.fast)
        self.ksp.setInitialGuessNonzero(self.fast is None and not self.direct)
        self.constraints, self.dlm = constraints, None
        if constraints is not None:
            self._setup_constraints(constraints, defaults)
        # lifting of each Dirichlet term: L_k = A G_k on free rows
        self.lifts = []
        for schedule, G in s.dirichlet_terms:
            L = s.new_velocity()
            A.mult(G, L)
            L.array[s.dirichlet_local] = 0.0
            self.lifts.append((schedule, L))
        A.destroy()  # the blocked operator is only needed for the liftings (3D: ~0.4 GiB)
        self.mass_u = s.new_velocity()
        self.b = s.new_velocity()
        self._bs, self._xs = As_bc.createVecRight(), As_bc.createVecRight()
        self.iterations = 0
        self.convection = None
        if convection:
            self.convection = _Oseen(s, As, comp0, self.dirichlet_scalar + slo)

    def _setup_constraints(self, constraints, defaults) -> None:
        """The DLM solver of the scalar component system ((2.40) with ⟨λ, v⟩, (2.82)), built once."""
        from .dlm import PointConstraints
        from .dlm_solvers import SaddlePointSolve, UzawaSolve

        s = self.sys
        if not isinstance(constraints, PointConstraints):
            raise ValueError(f"constraints = {constraints!r}: expected a rbc_fem.fluid.dlm.PointConstraints or None")
        if constraints.sys is not s:
            raise ValueError("constraints were built for another FluidSystem; build them on this one")
        if constraints.route == "saddle":
            self.dlm = SaddlePointSolve(self.As, constraints.C_free, constraints.node_local, constraints.n_node_rows)
        else:  # inner solves: the same operator and solver, to round-off, from a zero guess
            inner = dict(defaults)
            inner.pop("ksp_converged_use_initial_residual_norm", None)
            if self.fast is None and not self.direct:
                inner.update({"ksp_rtol": 1e-13, "ksp_max_it": 20000})
            self.dlm_inner = make_ksp(s.comm, self.As, "rbc_dlm_inner_", inner, pc_context=self.fast)
            self.dlm = UzawaSolve(self.As, constraints.C_free, self.dlm_inner)
        self._moving = constraints.couples_walls and any(
            G.norm(PETSc.NormType.INFINITY) > 0 for _, G in s.dirichlet_terms)
        self._gs, self._rs = self.As.createVecRight(), constraints.C.createVecLeft()
        self._lam = np.zeros(constraints.n_local)
        # multipliers of homogeneous solves (t=None: force_response, a linear map) are kept apart, so
        # that constraints.lam stays those of the last time step
        self.lam_homogeneous = np.zeros_like(constraints.lam)
        self.dlm_iterations = 0

    def rhs(self, u: PETSc.Vec, t: float | None, extra: PETSc.Vec | None, lift: bool = True) -> PETSc.Vec:
        """α M u + F_body(t) + F_extra, lifted (``lift``), with the Dirichlet values g(t) in the Dirichlet rows."""
        s, b = self.sys, self.b
        if s.M is not None:
            s.M.mult(u, b)
        else:
            b.pointwiseMult(u, s.m)
        b.scale(self.alpha)
        if extra is not None:
            b.axpy(1.0, extra)
        if t is None:  # homogeneous: no body force, no boundary data
            b.array[s.dirichlet_local] = 0.0
            return b
        s.body_force(t, b)
        for schedule, L in (self.lifts if lift else ()):
            c = schedule(t)
            if c != 0.0:
                b.axpy(-c, L)
        b.array[s.dirichlet_local] = s.dirichlet_values(t).getArray(readonly=True)[s.dirichlet_local]
        return b

    def __call__(self, u: PETSc.Vec, t: float | None, extra: PETSc.Vec | None = None) -> PETSc.Vec:
        """u ← u^{n+1} from u = u^{n+2/3} (in place). ``t=None``: homogeneous data (a linear map).
        With ``convection``, u is also the convecting field U of N_U (assembled before the solve)."""
        oseen = self.convection is not None and t is not None
        if oseen:
            ksp = self.convection.operator(u)
        b = self.rhs(u, t, extra, lift=not oseen)
        d = self.sys.d
        barr, uarr = b.getArray(readonly=True), u.array
        bs, xs = self._bs, self._xs
        self.iterations = 0
        if oseen and self.dlm is not None:  # the saddle point of this step's Oseen operator, factored anew
            from .dlm_solvers import SaddlePointSolve

            cons = self.constraints
            solver = SaddlePointSolve(self.convection.A, cons.C_free, cons.node_local, cons.n_node_rows,
                                      prefix="rbc_dlm_oseen_")
            return self._constrained(u, t, barr, uarr, solver)
        if oseen:
            for c in range(d):
                bs.array[:] = barr[c::d]
                ksp.solve(bs, xs)
                if ksp.getConvergedReason() < 0:
                    raise RuntimeError(f"Oseen KSP diverged (reason {ksp.getConvergedReason()})")
                self.iterations += ksp.getIterationNumber()
                uarr[c::d] = xs.getArray(readonly=True)
            return u
        if self.dlm is not None:
            return self._constrained(u, t, barr, uarr)
        if self.fast is not None:  # the KSP is preonly + this solver: all components at once
            uarr[:] = self.fast.solve_array(barr.reshape(-1, d)).reshape(-1)
            return u
        for c in range(d):
            bs.array[:] = barr[c::d]
            xs.array[:] = uarr[c::d]
            self.ksp.solve(bs, xs)
            if self.ksp.getConvergedReason() < 0:
                raise RuntimeError(f"diffusion KSP diverged (reason {self.ksp.getConvergedReason()})")
            self.iterations += self.ksp.getIterationNumber()
            uarr[c::d] = xs.getArray(readonly=True)
        return u

    def _constrained(self, u, t, barr, uarr, solver=None) -> PETSc.Vec:
        """Each component with its multipliers: A u_c - C_fᵀ λ_c = b_c, C u_c = 0 (C_D g_c on walls);
        ``solver``: another DLM solve of the same form (the Oseen step's), default the factored one."""
        solver = self.dlm if solver is None else solver
        d, cons = self.sys.d, self.constraints
        bs, xs, lam = self._bs, self._xs, self._lam
        g = self.sys.dirichlet_values(t).getArray(readonly=True) if (t is not None and self._moving) else None
        self.dlm_iterations = 0
        for c in range(d):
            bs.array[:] = barr[c::d]
            xs.array[:] = uarr[c::d]
            r = None
            if g is not None:
                self._gs.array[:] = g[c::d]
                r = cons.wall_rhs(self._gs, self._rs).getArray(readonly=True)
            store = cons.lam if t is not None else self.lam_homogeneous
            lam[:] = store[:, c]
            solver.solve(bs, r, xs, lam)
            store[:, c] = lam
            self.dlm_iterations += solver.iterations
            uarr[c::d] = xs.getArray(readonly=True)
        return u


class _Oseen:
    """The scalar block α M + K + N_U of the semi-implicit convection, re-assembled per step."""

    def __init__(self, s: FluidSystem, As: PETSc.Mat, comp0: PETSc.IS, dirichlet_rows: np.ndarray):
        import ufl

        from .._dolfinx import dolfinx

        self._fem = fem = dolfinx.fem
        self.sys, self.As, self.comp0 = s, As, comp0
        self.rows = dirichlet_rows.astype(PETSc.IntType)
        self.U = fem.Function(s.V, name="U_convecting")
        du, v = ufl.TrialFunction(s.V), ufl.TestFunction(s.V)
        self.form = fem.form(s.fluid.rho * ufl.inner(ufl.grad(du) * self.U, v) * ufl.dx)
        self.A = None
        self.ksp = None

    def operator(self, U: PETSc.Vec) -> PETSc.KSP:
        """The KSP of α M + K + N_U (rows of Dirichlet nodes replaced by identity rows)."""
        s = self.sys
        s.to_function(U, self.U)
        Cf = self._fem.petsc.assemble_matrix(self.form)
        Cf.assemble()
        Cr = Cf.PtAP(s.Ru.R)
        Cs = Cr.createSubMatrix(self.comp0, self.comp0)
        Cf.destroy()
        Cr.destroy()
        if self.A is None:
            self.A = Cs.copy()
            self.A.axpy(1.0, self.As, PETSc.Mat.Structure.DIFFERENT_NONZERO_PATTERN)
            self.A.setOption(PETSc.Mat.Option.KEEP_NONZERO_PATTERN, True)
            self.ksp = make_ksp(s.comm, self.A, "rbc_oseen_",
                                {"ksp_type": "preonly", "pc_type": "lu", "pc_factor_mat_solver_type": "mumps"})
        else:
            self.A.zeroEntries()
            self.A.axpy(1.0, Cs, PETSc.Mat.Structure.SUBSET_NONZERO_PATTERN)
            self.A.axpy(1.0, self.As, PETSc.Mat.Structure.SUBSET_NONZERO_PATTERN)
        Cs.destroy()
        self.A.zeroRows(self.rows, diag=1.0)
        self.ksp.setOperators(self.A)
        return self.ksp
