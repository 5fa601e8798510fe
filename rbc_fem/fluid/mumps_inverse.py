"""Selected entries of the inverse of a MUMPS-factored matrix (MUMPS ICNTL(30), ``MatMumpsGetInverse``).

The lagged preconditioner of the semi-implicit membrane coupling needs the mobility
M = J A⁻¹ Jᵀ, which involves A⁻¹ only on the lattice dofs under the membrane's kernels (≈ 1300
velocity dofs for the 2D cell of 76 particles). MUMPS computes such a block of A⁻¹ from the
existing factors, pruning the elimination tree on both triangular solves: measured on the 2D
dissertation grid (saddle point of 232 k unknowns, footprint of 1296 dofs) 0.91 s against 5.45 s
for the 152 columns J A⁻¹ Jᵀ e_k by dense multiple-right-hand-side solves (both with the machine
loaded; the blocks agree to 2e-16).

petsc4py does not wrap ``MatMumpsGetInverse``; it is called from the PETSc library already
loaded in this process (found in ``/proc/self/maps``, so whichever PETSc provider is in use).
Where that is not possible (not Linux, no such symbol, more than one rank: the requested pattern
then lives on the host only, not implemented here) :func:`selected_inverse` returns ``None`` and
the caller takes its general route.
"""

from __future__ import annotations

import ctypes
import functools
import os

import numpy as np

from .._dolfinx import PETSc

__all__ = ["selected_inverse"]


@functools.lru_cache(maxsize=1)
def _get_inverse():
    """``MatMumpsGetInverse`` of the loaded libpetsc, or None."""
    try:
        with open("/proc/self/maps") as f:
            paths = {line.split()[-1] for line in f if "libpetsc" in line}
    except OSError:
        return None
    for path in sorted(p for p in paths if os.path.isabs(p) and os.path.basename(p).startswith("libpetsc")
                       and ".so" in os.path.basename(p)):
        try:
            fn = ctypes.CDLL(path).MatMumpsGetInverse
        except (OSError, AttributeError):
            continue
        fn.argtypes, fn.restype = [ctypes.c_void_p, ctypes.c_void_p], ctypes.c_int
        return fn
    return None


def selected_inverse(ksp: PETSc.KSP, rows: np.ndarray, cols: np.ndarray | None = None,
                     max_entries: float = 2.5e7) -> np.ndarray | None:
    """(A⁻¹)[rows, cols] (dense, in the given orders; ``cols`` defaults to ``rows``) for the
    matrix factored by ``ksp`` (preonly + MUMPS LU), on one rank; None where not available or
    ``len(rows)·len(cols)`` exceeds ``max_entries`` (the dense block's memory). MUMPS's cost
    grows with the number of columns (one pruned pair of triangular solves each)."""
    rows = np.asarray(rows, dtype=np.int64)
    cols = rows if cols is None else np.asarray(cols, dtype=np.int64)
    if ksp.getComm().size != 1 or rows.size == 0 or cols.size == 0 or rows.size * cols.size > max_entries:
        return None
    fn = _get_inverse()
    if fn is None:
        return None
    F = ksp.getPC().getFactorMatrix()
    if F.getType() != "mumps":
        return None
    N = F.getSize()[0]
    order_r, order_c = np.argsort(rows), np.argsort(cols)
    gr, gc = rows[order_r], cols[order_c]
    counts = np.zeros(N, dtype=PETSc.IntType)
    counts[gc] = gr.size  # row c of Bt: the requested entries of column c of A⁻¹
    indptr = np.concatenate([[0], np.cumsum(counts)]).astype(PETSc.IntType)
    indices = np.tile(gr, gc.size).astype(PETSc.IntType)
    Bt = PETSc.Mat().createAIJ([N, N], csr=(indptr, indices, np.zeros(indices.size)), comm=PETSc.COMM_SELF)
    Bt.assemble()
    spRHS = PETSc.Mat().createTranspose(Bt)
    try:
        ierr = fn(ctypes.c_void_p(F.handle), ctypes.c_void_p(spRHS.handle))
        if ierr != 0:
            return None
        vals = Bt.getValuesCSR()[2].reshape(gc.size, gr.size).T  # Bt holds the transpose of the entries
        inv = np.empty((rows.size, cols.size))
        inv[np.ix_(order_r, order_c)] = vals
        return inv
    finally:
        # the interface leaves these set; the next ordinary solve would fail (INFOG(1) = -47)
        F.setMumpsIcntl(30, 0)
        F.setMumpsIcntl(20, 0)
        spRHS.destroy()
        Bt.destroy()
