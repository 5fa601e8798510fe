"""Small PETSc helpers shared by the fluid steps: matrices from triplets, KSPs with prefixes."""

from __future__ import annotations

import numpy as np

from .._dolfinx import MPI, PETSc

__all__ = ["matrix_from_triplets", "make_ksp", "set_default_options", "vec_to_numpy_global"]


def matrix_from_triplets(comm: MPI.Comm, rows, cols, vals, local_sizes, global_sizes) -> PETSc.Mat:
    """An AIJ matrix from triplets whose rows are owned by this rank (global indices).

    Duplicated (row, col) pairs must carry the same value; one of them is kept.
    """
    rows = np.asarray(rows, dtype=np.int64)
    cols = np.asarray(cols, dtype=np.int64)
    vals = np.asarray(vals, dtype=PETSc.ScalarType)
    rstart = comm.scan(local_sizes[0]) - local_sizes[0]
    lr = rows - rstart
    if lr.size and (lr.min() < 0 or lr.max() >= local_sizes[0]):
        raise ValueError("matrix_from_triplets: a row is not owned by this rank")
    order = np.lexsort((cols, lr))
    lr, cols, vals = lr[order], cols[order], vals[order]
    keep = np.ones(lr.size, dtype=bool)
    keep[1:] = (lr[1:] != lr[:-1]) | (cols[1:] != cols[:-1])
    lr, cols, vals = lr[keep], cols[keep], vals[keep]
    indptr = np.zeros(local_sizes[0] + 1, dtype=PETSc.IntType)
    np.add.at(indptr, lr + 1, 1)
    indptr = np.cumsum(indptr).astype(PETSc.IntType)
    A = PETSc.Mat().createAIJ(
        [(local_sizes[0], global_sizes[0]), (local_sizes[1], global_sizes[1])],
        csr=(indptr, cols.astype(PETSc.IntType), vals), comm=comm,
    )
    A.assemble()
    return A


def set_default_options(prefix: str, defaults: dict[str, object]) -> None:
    """Put ``defaults`` into the PETSc options database under ``prefix`` unless the user set them.

    Users override any solver from the command line or ``PETSC_OPTIONS``, e.g.
    ``-rbc_diffusion_ksp_type preonly -rbc_diffusion_pc_type lu``.
    """
    opts = PETSc.Options()
    for key, value in defaults.items():
        full = f"{prefix}{key}"
        if not opts.hasName(full):
            opts[full] = "" if value is None else value


def make_ksp(comm: MPI.Comm, A: PETSc.Mat, prefix: str, defaults: dict[str, object],
             P: PETSc.Mat | None = None) -> PETSc.KSP:
    """A KSP on ``A`` with its own options prefix, defaults filled in, set up once."""
    set_default_options(prefix, defaults)
    ksp = PETSc.KSP().create(comm)
    ksp.setOptionsPrefix(prefix)
    ksp.setOperators(A, P if P is not None else A)
    ksp.setFromOptions()
    ksp.setUp()
    return ksp


def vec_to_numpy_global(v: PETSc.Vec) -> np.ndarray:
    """All entries of a distributed vector on every rank (tests and small diagnostics only)."""
    comm = v.getComm().tompi4py()
    return np.concatenate(comm.allgather(v.getArray(readonly=True).copy()))
