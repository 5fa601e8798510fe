"""The advection step (2.39) by the wave-like equation method (2.60)-(2.65).

Each velocity component φ solves ∂φ/∂t + (U·∇)φ = 0 over (tⁿ, tⁿ⁺¹) with U = u^{n+1/3} frozen.
Since div U = 0 and ∂U/∂t = 0 it is equivalent to the wave-like problem (2.61), discretised by
the centred scheme (2.63)-(2.65) with Q sub-steps τ = Δt/Q. With the trapezoidal rule for the
first and third integrals of (2.65) (lumped velocity mass m and lumped outflow mass m_Γ =
∫_{Γ\\Γ⁻} (U·n) φ_i) the scheme is explicit:

    φ¹      = φ⁰ - τ m⁻¹ (C φ⁰ + ½τ A φ⁰) + ½τ² m⁻¹ m_Γ m⁻¹ C φ⁰                     ((2.64) in (2.65), q = 0)
    (m/τ² + m_Γ/2τ) φ^{q+1} = 2m/τ² φ^q - A φ^q - (m/τ² - m_Γ/2τ) φ^{q-1}               (2.65), q >= 1

with C φ = ∫ (U·∇φ) v, A φ = ∫ (U·∇φ)(U·∇v), and φ^{q+1} = g on the inflow boundary Γ⁻.
Remark 2.3.1: stability needs τ <= c h/‖U‖; Q is the smallest integer with
τ ‖U‖_∞ / h_min <= ``courant`` (default 0.5, checked by the tests).

A and C change with U every step; they are applied matrix-free, never as matrices: on a lattice
by the compiled stencil of :mod:`.lattice_advection` (on several ranks in blocks of planes),
checked against the forms at set-up (with outflows the boundary mass m_Γ is still assembled), else
by assembling their action with DOLFINx (one vector assembly per sub-step).
"""

from __future__ import annotations

import math

import numpy as np
import ufl

from .._dolfinx import MPI, PETSc, dolfinx
from .lattice_advection import AdvectionKernel, lattice_advection
from .system import FluidSystem

__all__ = ["AdvectionStep", "KERNELS"]

#: ``kernel`` choices: the lattice stencil where it applies (else DOLFINx), always DOLFINx, or the
#: lattice stencil required
KERNELS = ("auto", "dolfinx", "lattice")

fem = dolfinx.fem


class AdvectionStep:
    """Explicit wave-like advection of the reduced velocity, Q chosen from the CFL bound."""

    def __init__(self, system: FluidSystem, dt: float, courant: float = 0.5, max_substeps: int = 10000,
                 kernel: str = "auto"):
        if not 0 < courant <= 1.0:
            raise ValueError(f"advection courant = {courant!r}: accepted is 0 < courant <= 1")
        if kernel not in KERNELS:
            raise ValueError(f"advection kernel = {kernel!r}: accepted: {', '.join(map(repr, KERNELS))}")
        self.sys, self.dt, self.courant, self.max_substeps = system, dt, courant, max_substeps
        s = system
        V = s.V
        msh = s.domain.fine
        msh.topology.create_entities(1)
        msh.topology.create_connectivity(1, msh.topology.dim)
        nedge = msh.topology.index_map(1).size_local
        # the shortest edge (the lattice spacing h on uniform meshes, not the cell diameter)
        self.h_min = s.comm.allreduce(float(msh.h(1, np.arange(nedge, dtype=np.int32)).min()), op=MPI.MIN)
        self.U = fem.Function(V, name="U")  # the frozen advecting field u^{n+1/3}
        self.phi = fem.Function(V, name="phi")
        self.tau = fem.Constant(msh, PETSc.ScalarType(dt))
        v = ufl.TestFunction(V)
        U, phi = self.U, self.phi
        Ugrad = lambda w: ufl.grad(w) * U  # (U·∇)w for a vector field w
        # hot path (one assembly per sub-step): -O3 -march=native measured 15.5 ms vs 21.5 ms (-O2)
        # on the 2D dissertation grid; FFCx caches the kernel per machine
        jit = {"cffi_extra_compile_args": ["-O3", "-march=native"]}
        self.form_A = fem.form(ufl.inner(Ugrad(phi), Ugrad(v)) * ufl.dx, jit_options=jit)
        self.form_first = fem.form(ufl.inner(Ugrad(phi), v + 0.5 * self.tau * Ugrad(v)) * ufl.dx, jit_options=jit)
        # self-advection (φ⁰ = U, the step (2.39)): one coefficient, one gather fewer per cell
        self.form_first_self = fem.form(ufl.inner(Ugrad(U), v + 0.5 * self.tau * Ugrad(v)) * ufl.dx, jit_options=jit)
        self.has_outflow = bool(s.flow.outflows)
        if self.has_outflow:
            ids = [s.domain.boundary_ids[n] for o in s.flow.outflows for n in o.boundaries]
            ds = ufl.Measure("ds", domain=msh, subdomain_data=s.domain.facet_tags)
            n = ufl.FacetNormal(msh)
            one = ufl.as_vector([1.0] * s.d)
            self.form_C = fem.form(ufl.inner(Ugrad(phi), v) * ufl.dx)
            self.form_mG = fem.form(sum(ufl.dot(U, n) * ufl.inner(one, v) * ds(i) for i in ids))
        self._b = fem.petsc.create_vector(V)
        self._red = [s.new_velocity() for _ in range(4)]
        self._mG = s.new_velocity()
        self.minv = s.m.copy()
        self.minv.reciprocal()
        self.substeps = 0
        self.lattice: AdvectionKernel | None = None
        self.route = "DOLFINx assembly (numerics.advection_kernel = 'dolfinx')"
        if kernel != "dolfinx":
            self.lattice, why = lattice_advection(system)
            if not s.comm.allreduce(self.lattice is not None, op=MPI.LAND) and self.lattice is not None:
                self.lattice, why = None, "declined on another rank"
            if self.lattice is not None:
                err = self._kernel_error()
                if err > 1e-10:
                    self.lattice, why = None, f"the lattice kernel differs from the forms by {err:.1e}"
            self.route = why if self.lattice is not None else f"DOLFINx assembly ({why})"
            if kernel == "lattice" and self.lattice is None:
                raise ValueError(f"advection kernel = 'lattice': declined, {why}; accepted there: 'auto' or 'dolfinx'")

    def _kernel_error(self) -> float:
        """max |kernel - assembled| / max |assembled| of C φ and A φ for random U, φ (seeded)."""
        s, rng = self.sys, np.random.default_rng(11)
        U, phi, out = s.new_velocity(), s.new_velocity(), s.new_velocity()
        U.array[:] = rng.standard_normal(U.array.size)
        phi.array[:] = rng.standard_normal(phi.array.size)
        s.to_function(U, self.U)
        self.tau.value = 0.0
        err = 0.0
        for form, c_C, c_A in ((self.form_first, 1.0, 0.0), (self.form_A, 0.0, 1.0)):
            ref = self._apply(form, phi, out).array.copy()
            got = self.lattice.apply(phi.array, U.array, c_C, c_A, np.empty_like(ref))
            comm = s.comm
            num = comm.allreduce(float(np.abs(got - ref).max(initial=0.0)), op=MPI.MAX)
            err = max(err, num / comm.allreduce(float(np.abs(ref).max(initial=0.0)), op=MPI.MAX))
        self.tau.value = self.dt
        return err
    def substep_count(self, u: PETSc.Vec) -> int:
        """Q = ceil(Δt ‖U‖_∞ / (courant · h_min)), ‖U‖ the largest nodal speed."""
        speed = self.sys.max_speed(u)
        Q = max(1, math.ceil(self.dt * speed / (self.courant * self.h_min) - 1e-12))
        if Q > self.max_substeps:
            raise RuntimeError(
                f"advection needs Q = {Q} sub-steps (max speed {speed:.3e} m/s, dt = {self.dt:.3e} s, "
                f"h = {self.h_min:.3e} m): the flow is too fast for this time step; reduce dt"
            )
        return Q

    def _apply(self, form, phi_red: PETSc.Vec, out: PETSc.Vec) -> PETSc.Vec:
        """out = Rᵀ ∫ ... for the reduced φ (matrix-free action of A, C or the first-step form)."""
        self.sys.to_function(phi_red, self.phi)
        b = self._b
        with b.localForm() as bl:
            bl.set(0.0)
        fem.petsc.assemble_vector(b, form)
        b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        return self.sys.reduce(b, out)

    def __call__(self, u: PETSc.Vec, t: float) -> PETSc.Vec:
        """Advect ``u`` (reduced, in place) by itself over one time step (2.39); inflow data g(t)."""
        return self.advect(u, u, t, _self=True)

    def advect(self, u: PETSc.Vec, U: PETSc.Vec, t: float, _self: bool = False) -> PETSc.Vec:
        """Transport ``u`` (reduced, in place) by the frozen field ``U`` over one time step (2.60)."""
        s = self.sys
        Q = self.substep_count(U)
        self.substeps = Q
        tau = self.dt / Q
        self.tau.value = tau
        kern = self.lattice
        if kern is None or self.has_outflow:  # (the outflow mass m_Γ is assembled: a boundary integral)
            s.to_function(U, self.U)
        Ua = U.getArray(readonly=True)
        inflow = s.inflow_local
        g = s.dirichlet_values(t).getArray(readonly=True)[inflow] if inflow.size else None
        prev, cur, nxt, work = self._red
        m, minv = s.m, self.minv
        # q = 0: (2.64) substituted into (2.65)
        if kern is not None:  # C φ⁰ + ½τ A φ⁰ (self-advection: φ⁰ = U, one gather of it)
            kern.apply(Ua if _self else u.getArray(readonly=True), Ua, 1.0, 0.5 * tau, work.array)
        elif _self:
            self.sys.reduce(self._assemble(self.form_first_self), work)  # C U + ½τ A U
        else:
            self._apply(self.form_first, u, work)  # C φ⁰ + ½τ A φ⁰
        work.pointwiseMult(work, minv)
        if Q == 1 and not self.has_outflow:  # one sub-step: φ¹ in place, no copies
            u.axpy(-tau, work)
            if g is not None:
                u.array[inflow] = g
            return u
        u.copy(cur)
        cur.copy(nxt)
        nxt.axpy(-tau, work)
        if self.has_outflow:
            mG = s.reduce(self._assemble(self.form_mG), self._mG)
            if kern is not None:
                z = work
                kern.apply(cur.array, Ua, 1.0, 0.0, z.array)  # C φ⁰
            else:
                z = self._apply(self.form_C, cur, work)
            z.pointwiseMult(z, minv)
            z.pointwiseMult(z, mG)
            z.pointwiseMult(z, minv)
            nxt.axpy(0.5 * tau * tau, z)
        if g is not None:
            nxt.array[inflow] = g
        mArr = m.getArray(readonly=True)
        for q in range(1, Q):
            prev, cur, nxt = cur, nxt, prev
            if kern is not None:
                kern.apply(cur.array, Ua, 0.0, 1.0, work.array)  # A φ^q
            else:
                self._apply(self.form_A, cur, work)
            a = mArr / tau**2
            if self.has_outflow:
                bG = mG.getArray(readonly=True) / (2 * tau)
            else:
                bG = 0.0
            nxt.array[:] = (2 * a * cur.array - work.array - (a - bG) * prev.array) / (a + bG)
            if g is not None:
                nxt.array[inflow] = g
        nxt.copy(u)
        return u

    def _assemble(self, form) -> PETSc.Vec:
        b = self._b
        with b.localForm() as bl:
            bl.set(0.0)
        fem.petsc.assemble_vector(b, form)
        b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        return b
