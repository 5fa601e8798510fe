"""The L²-projection step (2.38): make u divergence free, as the degenerate Stokes problem (2.41)-(2.42).

With α = ρ/Δt and the lumped velocity mass m (so that (2.45) and (2.50) need no linear solve),
write u = ũ + α⁻¹ D Bᵀ p, where ũ is u* with the Dirichlet data g written in, and D = diag(1/m)
with zeros at Dirichlet dofs (test functions of V_0h vanish there). The constraint B u = 0 is then
the pressure equation

    S p = -α B ũ,      S = B D Bᵀ,                                            (Schur form)

whose matrix is a pressure Laplacian of the coarse mesh. Two routes give the same (u, p):

* ``"uzawa"``: the dissertation's Uzawa / preconditioned conjugate gradient algorithm
  (2.44)-(2.59), literally, with the pressure Laplacian L_p as preconditioner ((2.47), (2.52));
  the stopping test is (r^{k+1}, g^{k+1}) / (r^0, g^0) <= ε.
* ``"schur"``: S assembled once and solved by a KSP (default: on serial lattice runs with a
  periodic axis, the exact Fourier solver :class:`~.fastsolve.LatticeSchur` as a python PC —
  0.9 ms against MUMPS's 5 ms per solve at 26 k pressure dofs; otherwise MUMPS factorisation
  once, one pair of triangular solves per step; ``-rbc_projection_ksp_type cg
  -rbc_projection_pc_type gamg`` is the scalable alternative).

p is defined up to a constant when no boundary is an outflow: it is then returned in L²_0 (2.32).

Pressure schemes (``pressure``; Guermond, Minev & Shen 2006, §3): ``"dissertation"`` is (2.38) as
written, the pressure is the multiplier of this projection alone. ``"incremental"`` and
``"rotational"`` solve the same equation for an increment φ and accumulate p ← p + φ (rotational:
p ← p + φ - μ m_p⁻¹ B ũ, the discrete μ div ũ); the diffusion step then carries Bᵀ p (see
:mod:`.splitting`). A projection made for a linear map (``homogeneous=True``) or a look-ahead
(``accumulate=False``) leaves the accumulated p untouched.

Obstacles in the projection (``constraints``, a :class:`.dlm.PointConstraints`; route "schur"):
the projected velocity also satisfies the point constraints (2.82), C u = 0, with multipliers μ of
the stacked constraint G = [B; C ⊗ I_d]: u = ũ + α⁻¹ D Gᵀ (p, μ), G D Gᵀ (p, μ) = -α G ũ, factored
once by MUMPS. The pressure rows whose velocity dofs are all held (points at nodes, or Dirichlet),
whose divergence C u = 0 already implies, get δ · max diag(S) (δ = 1e-10) on the diagonal.
"""

from __future__ import annotations

import numpy as np

from .._dolfinx import PETSc
from .linalg import make_ksp, solver_chosen_by_user
from .system import FluidSystem

__all__ = ["ProjectionStep", "PRESSURE_SCHEMES"]

#: how the projection's multiplier becomes the pressure (module docstring)
PRESSURE_SCHEMES = ("dissertation", "incremental", "rotational")

DIRECT = {"ksp_type": "preonly", "pc_type": "lu", "pc_factor_mat_solver_type": "mumps"}


def _pin(A: PETSc.Mat, rows_global: np.ndarray) -> None:
    """Replace rows/cols by identity: removes the constant null space (compatible right-hand sides)."""
    A.zeroRowsColumns(rows_global.astype(PETSc.IntType), diag=1.0)


class ProjectionStep:
    """Solve (2.41)-(2.42) for given u* and boundary data; routes "schur" (fast) or "uzawa" (2.44)-(2.59)."""

    def __init__(self, system: FluidSystem, dt: float, route: str = "schur", eps: float = 1e-16,
                 max_iterations: int = 500, prefix: str = "rbc_projection_", fast: bool = True,
                 pressure: str = "dissertation", constraints=None):
        if route not in ("schur", "uzawa"):
            raise ValueError(f"projection route {route!r}: accepted are 'schur' and 'uzawa'")
        if pressure not in PRESSURE_SCHEMES:
            raise ValueError(f"pressure scheme {pressure!r}: accepted are {', '.join(map(repr, PRESSURE_SCHEMES))}")
        if constraints is not None and route != "schur":
            raise ValueError(f"projection route {route!r} with obstacles in the projection: accepted is 'schur'")
        self.sys, self.route, self.eps, self.max_iterations = system, route, eps, max_iterations
        self.pressure, self.constraints = pressure, constraints
        self.alpha = system.fluid.rho / dt
        s = system
        Dinv = s.m.copy()
        Dinv.reciprocal()
        Dinv.array[s.dirichlet_local] = 0.0
        self.D = Dinv
        self.pin = 0  # the pinned pressure row (2.32), global index: on rank 0
        self._pin_rows = np.array([self.pin] if s.comm.rank == 0 else [], dtype=PETSc.IntType)
        self.p = s.new_pressure()
        # the unknown of the solve: p itself (dissertation) or the increment φ (incremental schemes)
        self.phi = self.p if pressure == "dissertation" else s.new_pressure()
        self._div = s.new_pressure() if pressure == "rotational" else None  # B ũ
        self.iterations = 0
        self._rhs, self._w = s.new_pressure(), s.new_velocity()
        self.fast = None  # the Fourier solver of S (route "schur" only)
        if constraints is not None:
            self._constrained_setup(constraints, prefix)
        elif route == "schur":
            BD = s.B.copy()
            BD.diagonalScale(None, self.D)
            S = BD.matTransposeMult(s.B)  # B D Bᵀ
            self.S = S.copy()  # without the product's work data
            S.destroy()
            BD.destroy()
            if fast and not solver_chosen_by_user(prefix):
                from .fastsolve import lattice_schur

                self.fast = lattice_schur(s, self.S, pin=self.pin)
            if s.pressure_has_nullspace:
                _pin(self.S, self._pin_rows)
            defaults = DIRECT if self.fast is None else {"ksp_type": "preonly", "pc_type": "python"}
            self.ksp = make_ksp(s.comm, self.S, prefix, defaults, pc_context=self.fast)
        else:
            Lp = s.Lp.copy()
            if s.pressure_has_nullspace:
                _pin(Lp, self._pin_rows)
            else:
                # an outflow removes the null space of S but not of the Neumann Laplacian: make the
                # preconditioner definite by decoupling the outflow nodes, each keeping its diagonal
                # (a Dirichlet-like SPD preconditioner; p itself stays free there)
                rows = self._outflow_pressure_rows()
                dg = Lp.getDiagonal()
                Lp.zeroRowsColumns(rows, diag=1.0)
                lo = dg.getOwnershipRange()[0]
                dg2 = Lp.getDiagonal()
                dg2.array[rows - lo] = dg.array[rows - lo]
                Lp.setDiagonal(dg2)
            self.Lp = Lp
            self.ksp = make_ksp(s.comm, Lp, prefix + "pc_", DIRECT)
            self._vec = {k: s.new_pressure() for k in ("r", "g", "w", "rb", "phib", "tmp")}
            self._ubar = s.new_velocity()
            self._B_norm = s.B.norm(PETSc.NormType.INFINITY)

    def _constrained_setup(self, constraints, prefix: str) -> None:
        """G = [B; C ⊗ I_d], S = G D Gᵀ (regularised inside ω, pinned without outflow), MUMPS."""
        s = self.sys
        if constraints.sys is not s:
            raise ValueError("constraints were built for another FluidSystem; build them on this one")
        nest = PETSc.Mat().createNest([[s.B], [constraints.blocked_matrix()]], comm=s.comm)
        self.G = nest.convert("aij")  # in place (petsc4py converts ``self`` when no ``out`` is given)
        GD = self.G.copy()
        GD.diagonalScale(None, self.D)
        S = GD.matTransposeMult(self.G)
        self.S = S.copy()
        S.destroy()
        GD.destroy()
        dg = self.S.getDiagonal()
        reg = self.G.createVecLeft()
        reg.zeroEntries()
        n_p = s.mp.getLocalSize()
        reg.array[:n_p][self._implied_rows(constraints)] = 1e-10 * dg.max()[1]
        self.S.setDiagonal(reg, addv=PETSc.InsertMode.ADD_VALUES)
        if s.pressure_has_nullspace:
            _pin(self.S, self._pin_rows)
        self.ksp = make_ksp(s.comm, self.S, prefix, DIRECT)
        self._grhs, self._y = self.G.createVecLeft(), self.G.createVecLeft()
        self.mu = np.zeros((constraints.n_local, s.d))  # the projection's multipliers (impulses)

    def _implied_rows(self, constraints) -> np.ndarray:
        """Mask of the local pressure rows of B whose velocity dofs are all held (points of Λ_h
        at nodes, or Dirichlet): their divergence is implied by C u = 0 and S is singular there."""
        s = self.sys
        ai, aj, av = s.B.getValuesCSR()
        B2 = s.B.duplicate()
        B2.setValuesCSR(ai, aj, av * av)
        B2.assemble()
        unheld = s.new_velocity()
        ua = unheld.array.reshape(-1, s.d)
        ua[:] = s.free_mask.reshape(-1, s.d).astype(float)
        ua[constraints.node_local] = 0.0
        r = s.new_pressure()
        B2.mult(unheld, r)
        B2.destroy()
        return r.getArray(readonly=True) == 0.0

    def _schur_constrained(self, u: PETSc.Vec) -> None:
        s, G, rhs, y, w = self.sys, self.G, self._grhs, self._y, self._w
        G.mult(u, rhs)
        rhs.scale(-self.alpha)
        if s.pressure_has_nullspace:
            rhs.array[self._pin_rows - rhs.getOwnershipRange()[0]] = 0.0
        self.ksp.solve(rhs, y)
        self.iterations = self.ksp.getIterationNumber()
        G.multTranspose(y, w)  # u += α⁻¹ D Gᵀ (p, μ)
        w.pointwiseMult(w, self.D)
        u.axpy(1.0 / self.alpha, w)
        n_p = self.phi.getLocalSize()
        ya = y.getArray(readonly=True)
        self.phi.array[:] = ya[:n_p]
        self.mu[...] = ya[n_p:].reshape(self.mu.shape)

    def _outflow_pressure_rows(self) -> np.ndarray:
        s = self.sys
        dom = s.domain
        ind = s.spaces.Vh_scalar
        from .._dolfinx import dolfinx

        facets = np.concatenate([dom.facets(n) for o in s.flow.outflows for n in o.boundaries])
        nodes = dolfinx.fem.locate_dofs_topological(ind, dom.gdim - 1, facets.astype(np.int32))
        fine = s.spaces.P.createVecLeft()
        fine.set(0.0)
        fine.array[nodes[nodes < fine.getLocalSize()]] = 1.0
        coarse_full = s.spaces.P.createVecRight()
        s.spaces.P.multTranspose(fine, coarse_full)  # >= 1 exactly at coarse nodes on the outflow
        red = s.new_pressure()
        s.Rp.R.multTranspose(coarse_full, red)
        return (np.flatnonzero(red.array >= 1.0 - 1e-12) + red.getOwnershipRange()[0]).astype(PETSc.IntType)

    # -- the step ----------------------------------------------------------------------------
    def __call__(self, u: PETSc.Vec, t: float, homogeneous: bool = False, accumulate: bool = True) -> PETSc.Vec:
        """Project ``u`` (reduced, in place) onto discretely divergence-free fields with data g(t).

        Incremental schemes: p ← p + φ (rotational: - μ m_p⁻¹ B ũ) unless ``homogeneous`` or
        ``accumulate=False``."""
        s = self.sys
        if homogeneous:  # a linear map: no boundary data, no warm start
            u.array[s.dirichlet_local] = 0.0
            self.phi.zeroEntries()
        else:
            s.apply_dirichlet(u, t)  # ũ
        update = self.phi is not self.p and not homogeneous and accumulate
        if update and self._div is not None:
            s.B.mult(u, self._div)  # ∫ q div ũ
        if self.constraints is not None:
            self._schur_constrained(u)
        elif self.route == "schur":
            self._schur(u)
        else:
            self._uzawa(u)
        s.remove_pressure_mean(self.phi)
        if update:
            self.p.axpy(1.0, self.phi)
            if self._div is not None:  # - μ div ũ as a P1(T_2h) field (lumped pressure mass)
                self._div.pointwiseDivide(self._div, s.mp)
                self.p.axpy(-s.fluid.mu, self._div)
            s.remove_pressure_mean(self.p)
        return u

    def _schur(self, u: PETSc.Vec) -> None:
        s, rhs, w = self.sys, self._rhs, self._w
        s.B.mult(u, rhs)
        rhs.scale(-self.alpha)
        if s.pressure_has_nullspace:
            rhs.array[self._pin_rows - rhs.getOwnershipRange()[0]] = 0.0
        self.ksp.solve(rhs, self.phi)
        self.iterations = self.ksp.getIterationNumber()
        s.B.multTranspose(self.phi, w)  # u += α⁻¹ D Bᵀ p
        w.pointwiseMult(w, self.D)
        u.axpy(1.0 / self.alpha, w)

    def _precondition(self, r: PETSc.Vec, out: PETSc.Vec) -> None:
        """out = α L_p⁻¹ r, in L²_0: (2.47)/(2.52) followed by (2.48)/(2.57)."""
        s, tmp = self.sys, self._vec["tmp"]
        r.copy(tmp)
        if s.pressure_has_nullspace:
            tmp.array[self._pin_rows - tmp.getOwnershipRange()[0]] = 0.0
        self.ksp.solve(tmp, out)
        s.remove_pressure_mean(out)
        out.scale(self.alpha)

    def _velocity_from_pressure(self, p: PETSc.Vec, out: PETSc.Vec) -> None:
        """out = α⁻¹ D Bᵀ p: the solution of α ∫ ū·v = ∫ p div v, ū ∈ V_0h ((2.45), (2.50))."""
        self.sys.B.multTranspose(p, out)
        out.pointwiseMult(out, self.D)
        out.scale(1.0 / self.alpha)

    def _uzawa(self, u: PETSc.Vec) -> None:
        s, V = self.sys, self._vec
        r, g, w, rb, phib = V["r"], V["g"], V["w"], V["rb"], V["phib"]
        p, ubar = self.phi, self._ubar
        # Step 0, (2.44)-(2.49): p⁰ = 0, so u⁰ = ũ (2.45). (A warm start from the previous step's
        # pressure makes the relative test (r, g)/(r⁰, g⁰) <= ε unreachable in floating point once
        # the flow is nearly steady, since r⁰ is then tiny.)
        p.zeroEntries()
        s.B.mult(u, r)  # r⁰ = div u⁰ as a functional (2.46)
        self._precondition(r, g)  # g⁰ = α φ⁰ (2.47)-(2.48)
        g.copy(w)  # (2.49)
        rg0 = r.dot(g)
        rg = rg0
        self.iterations = 0
        # besides (2.58)'s relative test: stop at round-off, ‖r‖∞ <= 1e-13 ‖B‖∞ ‖u‖∞ (a flow that is
        # already divergence free, e.g. steady Poiseuille, has r⁰ at round-off level)
        floor = 1e-13 * self._B_norm * max(u.norm(PETSc.NormType.INFINITY), 1e-300)
        if abs(rg0) < 1e-300 or r.norm(PETSc.NormType.INFINITY) <= floor:
            return
        for k in range(self.max_iterations):
            self._velocity_from_pressure(w, ubar)  # (2.50)
            s.B.mult(ubar, rb)  # (2.51)
            self._precondition(rb, phib)  # α φ̄ (2.52)
            rho_k = rg / rb.dot(w)  # (2.53)
            u.axpy(-rho_k, ubar)  # (2.54)
            p.axpy(-rho_k, w)  # (2.55)
            r.axpy(-rho_k, rb)  # (2.56)
            g.axpy(-rho_k, phib)  # (2.57)
            rg_new = r.dot(g)
            self.iterations = k + 1
            if rg_new / rg0 <= self.eps or r.norm(PETSc.NormType.INFINITY) <= floor:  # Step 2
                break
            gamma = rg_new / rg  # (2.58)
            rg = rg_new
            w.aypx(gamma, g)  # (2.59): w = g + γ w
        else:
            raise RuntimeError(
                f"Uzawa/PCG projection did not reach ε = {self.eps} in {self.max_iterations} iterations "
                f"(ratio {rg_new / rg0:.3e})"
            )
