"""The (unsteady) Stokes saddle-point problem on P1-iso-P2 / P1, factored once.

    ⎡ αM + K   -Bᵀ ⎤ ⎡u⎤   ⎡ αM u_old + F ⎤
    ⎣  -B       0  ⎦ ⎣p⎦ = ⎣      0       ⎦ ,        u = g on Dirichlet boundaries,

(2.33)-(2.34) with backward Euler (α = ρ/Δt) or steady (α = 0). Used to verify the spaces against
manufactured solutions (no splitting error) and as the monolithic black box of a semi-implicit
membrane coupling. One MUMPS factorisation (options prefix ``rbc_stokes_``), then one pair of
triangular solves per call.
"""

from __future__ import annotations

import numpy as np

from .._dolfinx import PETSc
from .linalg import make_ksp
from .projection import DIRECT
from .system import FluidSystem

__all__ = ["StokesSolver"]


class StokesSolver:
    """Monolithic Stokes solver; ``solve(F, t)`` returns reduced (u, p)."""

    def __init__(self, system: FluidSystem, dt: float | None = None, prefix: str = "rbc_stokes_"):
        s = system
        self.sys = s
        self.alpha = 0.0 if dt is None else s.fluid.rho / dt
        A = s.K.copy()
        if self.alpha:
            if s.M is not None:
                A.axpy(self.alpha, s.M)
            else:
                diag = s.m.copy()
                diag.scale(self.alpha)
                A.setDiagonal(diag, addv=PETSc.InsertMode.ADD_VALUES)
        Bt = s.B.copy()
        Bt.transpose()
        Bt.scale(-1.0)
        mB = s.B.copy()
        mB.scale(-1.0)
        np_loc, np_glob = s.B.getSizes()[0]
        Z = PETSc.Mat().createAIJ([(np_loc, np_glob), (np_loc, np_glob)], nnz=1, comm=s.comm)
        zero = s.new_pressure()
        zero.zeroEntries()
        Z.setDiagonal(zero)  # structural zeros: zeroRowsColumns needs a diagonal entry in every row
        Z.assemble()
        nest = PETSc.Mat().createNest([[A, Bt], [mB, Z]], comm=s.comm)
        self.isu, self.isp = nest.getNestISs()[0]
        self.K0 = nest.convert("aij")  # unconstrained, for the lifting
        K = self.K0.copy()
        rows = [self.isu.getIndices()[s.dirichlet_local]]
        if s.pressure_has_nullspace and s.comm.rank == 0:
            rows.append(self.isp.getIndices()[:1])
        self._fixed = np.concatenate(rows).astype(PETSc.IntType)
        K.zeroRowsColumns(self._fixed, diag=1.0)
        self.K = K
        self.ksp = make_ksp(s.comm, K, prefix, DIRECT)
        self.x, self.b, self.xg = K.createVecRight(), K.createVecLeft(), K.createVecRight()
        self._lo = self.x.getOwnershipRange()[0]

    def solve(self, F: PETSc.Vec | None, t: float = 0.0, u_old: PETSc.Vec | None = None):
        """Solve for (u, p) with load F (reduced), data g(t) and, if unsteady, the old velocity."""
        s = self.sys
        bu = s.new_velocity()
        if F is not None:
            F.copy(bu)
        s.body_force(t, bu)
        if self.alpha and u_old is not None:
            w = s.new_velocity()
            if s.M is not None:
                s.M.mult(u_old, w)
            else:
                w.pointwiseMult(u_old, s.m)
            bu.axpy(self.alpha, w)
        g = s.dirichlet_values(t)
        iu = self.isu.getIndices() - self._lo
        ip = self.isp.getIndices() - self._lo
        self.xg.zeroEntries()
        self.xg.array[iu] = g.getArray(readonly=True)
        self.b.zeroEntries()
        self.b.array[iu] = bu.getArray(readonly=True)
        lift = self.b.duplicate()
        self.K0.mult(self.xg, lift)
        self.b.axpy(-1.0, lift)
        fixed_local = self._fixed - self._lo
        self.b.array[fixed_local] = self.xg.getArray(readonly=True)[fixed_local]
        self.ksp.solve(self.b, self.x)
        u, p = s.new_velocity(), s.new_pressure()
        u.array[:] = self.x.getArray(readonly=True)[iu]
        p.array[:] = self.x.getArray(readonly=True)[ip]
        s.remove_pressure_mean(p)
        return u, p
