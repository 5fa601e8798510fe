"""Solvers of the diffusion step (2.40) with point multipliers ((2.79), (2.82)), one component at a time.

Per scalar component c (A = αM + K with Dirichlet rows eliminated; C_f, C_D the constraint matrix
on free and on Dirichlet columns; g the wall data):

    ⎡  A    -C_fᵀ ⎤ ⎡u_c⎤   ⎡  b_c   ⎤
    ⎣ -C_f    0   ⎦ ⎣λ_c⎦ = ⎣ C_D g_c ⎦          (C u_c = 0 at every point, moving walls included)

Two routes (``PointConstraints(route=...)``): ``"saddle"`` factors the saddle-point matrix once,
the unit rows (nodes) eliminated first (:class:`SaddlePointSolve`, prefix ``rbc_dlm_``);
``"uzawa"`` runs CG on λ with S = C_f A⁻¹ C_fᵀ (:class:`UzawaSolve`, prefixes ``rbc_dlm_uzawa_``
and ``rbc_dlm_inner_``). Measured costs and conditioning: ``docs/dlm.md``.
"""

from __future__ import annotations

import numpy as np

from .._dolfinx import PETSc
from .linalg import make_ksp
from .projection import DIRECT

__all__ = ["SaddlePointSolve", "UzawaSolve"]


# ------------------------------------------------------------------------------------------------
# Solvers for one scalar component: saddle point (a) and Uzawa/CG on λ (b)
# ------------------------------------------------------------------------------------------------


class SaddlePointSolve:
    """Route (a): ⎡A -C_fᵀ; -C_f 0⎤ assembled and factored once (default MUMPS, prefix ``rbc_dlm_``).

    The unit rows of C (the nodes deeper than the margin, ``held``, the first ``n_node_rows``
    points of this rank) are eliminated first, like Dirichlet rows with value 0, so that the
    factored matrix ⎡A_h -C_bᵀ; -C_b 0⎤ carries only the points of ∂ω (C_b: their rows with the
    held columns removed); the nodes' multipliers then follow from their own rows of (2.40),
    λ_j = (A u - C_bᵀ λ_b - b)_j. The zero block is ~10x smaller than with every point in it,
    which MUMPS needs (with every point in it, it ran out of workspace on 2 ranks in 3D:
    ``docs/dlm.md``).
    """

    def __init__(self, A: PETSc.Mat, Cf: PETSc.Mat, held: np.ndarray | None = None, n_node_rows: int = 0,
                 prefix: str = "rbc_dlm_"):
        comm = A.getComm()
        self.A = A
        self.held = np.zeros(0, dtype=np.int64) if held is None else np.asarray(held, dtype=np.int64)
        self.n_nodes = int(n_node_rows)
        if self.held.size != self.n_nodes:
            raise ValueError(f"held: {self.held.size} nodes for {self.n_nodes} node rows of C")
        rlo, rhi = Cf.getOwnershipRange()
        clo, chi = Cf.getOwnershipRangeColumn()
        rows = PETSc.IS().createStride(rhi - rlo - self.n_nodes, first=rlo + self.n_nodes, step=1, comm=comm)
        cols = PETSc.IS().createStride(chi - clo, first=clo, step=1, comm=comm)
        self.Cb_full = Cf.createSubMatrix(rows, cols)  # the points of ∂ω, every column
        keep = self.Cb_full.createVecRight()
        keep.set(1.0)
        keep.array[self.held] = 0.0
        Cb = self.Cb_full.copy()
        Cb.diagonalScale(None, keep)
        Ah = A.copy()
        Ah.zeroRowsColumns((self.held + A.getOwnershipRange()[0]).astype(PETSc.IntType), diag=1.0)
        self.n_boundary = Cb.getSize()[0]
        if self.n_boundary:
            CbT = Cb.copy()
            CbT.transpose()
            CbT.scale(-1.0)
            Cb.scale(-1.0)
            nest = PETSc.Mat().createNest([[Ah, CbT], [Cb, None]], comm=comm)
            isu, isl = nest.getNestISs()[0]
            self.K = nest.convert("aij")
            CbT.destroy()
            Ah.destroy()
        else:  # nodes only: A with the held rows eliminated
            self.K = Ah
            isu = isl = None
        Cb.destroy()
        self.ksp = make_ksp(comm.tompi4py(), self.K, prefix, DIRECT)
        self.x, self.b = self.K.createVecRight(), self.K.createVecLeft()
        lo = self.x.getOwnershipRange()[0]
        n = A.getLocalSize()[0]
        self.iu = np.arange(n, dtype=np.int64) if isu is None else (isu.getIndices() - lo).astype(np.int64)
        self.il = np.zeros(0, dtype=np.int64) if isl is None else (isl.getIndices() - lo).astype(np.int64)
        self._au, self._ct = A.createVecLeft(), A.createVecLeft()
        self._lb = self.Cb_full.createVecLeft()
        self.iterations = 0

    def solve(self, b: PETSc.Vec, r: np.ndarray | None, x: PETSc.Vec, lam: np.ndarray) -> None:
        """x, λ from A x - C_fᵀ λ = b, -C_f x = r (r = C_D g_c or None for 0); λ written into ``lam``."""
        ba = self.b.array
        bl = b.getArray(readonly=True)
        ba[self.iu] = bl
        ba[self.iu[self.held]] = 0.0  # held nodes: u = 0
        ba[self.il] = 0.0 if r is None else r[self.n_nodes:]
        self.ksp.solve(self.b, self.x)
        if self.ksp.getConvergedReason() < 0:
            raise RuntimeError(f"DLM saddle-point KSP failed (reason {self.ksp.getConvergedReason()})")
        xa = self.x.getArray(readonly=True)
        x.array[:] = xa[self.iu]
        lam[self.n_nodes:] = xa[self.il]
        # the held nodes' multipliers from their rows: λ_j = (A u - C_bᵀ λ_b - b)_j
        self.A.mult(x, self._au)
        self._lb.array[:] = xa[self.il]
        self.Cb_full.multTranspose(self._lb, self._ct)
        lam[: self.n_nodes] = (self._au.getArray(readonly=True)[self.held] - self._ct.getArray(readonly=True)[self.held]
                               - bl[self.held])
        self.iterations = self.ksp.getIterationNumber()


class _Schur:
    """PETSc python-Mat context: S λ = C_f A⁻¹ C_fᵀ λ with the inner KSP."""

    def __init__(self, Cf: PETSc.Mat, inner: PETSc.KSP):
        self.Cf, self.inner = Cf, inner
        self.t, self.z = Cf.createVecRight(), Cf.createVecRight()
        self.inner_iterations = 0

    def mult(self, mat, x, y):
        self.Cf.multTranspose(x, self.t)
        self.inner.solve(self.t, self.z)
        if self.inner.getConvergedReason() < 0:
            raise RuntimeError(f"DLM inner diffusion KSP failed (reason {self.inner.getConvergedReason()})")
        self.inner_iterations += self.inner.getIterationNumber()
        self.Cf.mult(self.z, y)


class UzawaSolve:
    """Route (b): CG on λ for S λ = -r - C_f A⁻¹ b, S = C_f A⁻¹ C_fᵀ, then x = A⁻¹ (b + C_fᵀ λ).

    S is a shell matrix (prefix ``rbc_dlm_uzawa_``, default CG, residual = the constraint
    violation C_f x + r in the unpreconditioned norm, rtol 1e-12); the preconditioner is the
    sparse P = C_f diag(A)⁻¹ C_fᵀ, factored once (MUMPS Cholesky; cond(P⁻¹S) against Jacobi's:
    ``docs/dlm.md``). λ starts from the previous step's value (``lam`` passed in).
    """

    def __init__(self, A: PETSc.Mat, Cf: PETSc.Mat, inner: PETSc.KSP, prefix: str = "rbc_dlm_uzawa_"):
        comm = A.getComm()
        self.Cf, self.inner = Cf, inner
        self.ctx = _Schur(Cf, inner)
        sizes = Cf.getSizes()[0]
        self.S = PETSc.Mat().createPython([sizes, sizes], self.ctx, comm=comm)
        self.S.setUp()
        dinv = A.getDiagonal()
        dinv.reciprocal()
        Cd = Cf.copy()
        Cd.diagonalScale(None, dinv)
        P = Cd.matTransposeMult(Cf)
        self.P = P.copy()
        P.destroy()
        Cd.destroy()
        defaults = {"ksp_type": "cg", "pc_type": "cholesky", "pc_factor_mat_solver_type": "mumps",
                    "ksp_rtol": 1e-12, "ksp_atol": 1e-300, "ksp_max_it": 5000,
                    "ksp_norm_type": "unpreconditioned"}
        self.ksp = make_ksp(comm.tompi4py(), self.S, prefix, defaults, P=self.P)
        self.ksp.setInitialGuessNonzero(True)
        self.rhs, self.lamv = self.P.createVecLeft(), self.P.createVecRight()
        self.z, self.t = Cf.createVecRight(), Cf.createVecRight()
        self.iterations = 0

    def solve(self, b: PETSc.Vec, r: np.ndarray | None, x: PETSc.Vec, lam: np.ndarray) -> None:
        inner = self.inner
        inner.solve(b, self.z)  # A⁻¹ b
        self.Cf.mult(self.z, self.rhs)
        self.rhs.scale(-1.0)
        if r is not None:
            self.rhs.array[:] -= r
        self.lamv.array[:] = lam  # warm start
        self.ksp.solve(self.rhs, self.lamv)
        if self.ksp.getConvergedReason() < 0:
            raise RuntimeError(f"DLM Uzawa/CG did not converge (reason {self.ksp.getConvergedReason()}, "
                               f"{self.ksp.getIterationNumber()} iterations)")
        self.iterations = self.ksp.getIterationNumber()
        self.Cf.multTranspose(self.lamv, self.t)
        self.t.axpy(1.0, b)
        inner.solve(self.t, x)
        lam[:] = self.lamv.getArray(readonly=True)
