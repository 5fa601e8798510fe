"""Small PETSc helpers shared by the fluid steps: matrices from triplets, KSPs with prefixes."""

from __future__ import annotations

import numpy as np

from .._dolfinx import MPI, PETSc

__all__ = ["matrix_from_triplets", "make_ksp", "set_default_options", "clear_options", "solver_chosen_by_user",
           "solver_name"]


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


def set_default_options(prefix: str, defaults: dict[str, object]) -> list[str]:
    """Put ``defaults`` into the PETSc options database under ``prefix`` unless the user set them.

    Users override any solver from the command line or ``PETSC_OPTIONS``, e.g.
    ``-rbc_diffusion_ksp_type preonly -rbc_diffusion_pc_type lu``. Returns the names inserted, so
    that the caller removes them after ``setFromOptions`` (defaults must not leak to the next
    solver created with the same prefix).
    """
    opts = PETSc.Options()
    inserted = []
    for key, value in defaults.items():
        full = f"{prefix}{key}"
        if not opts.hasName(full):
            opts[full] = "" if value is None else value
            inserted.append(full)
    return inserted


def solver_chosen_by_user(prefix: str) -> bool:
    """Whether the options database sets this solver's KSP or PC type (then the fast lattice
    solvers step aside and the user's choice runs)."""
    opts = PETSc.Options()
    return opts.hasName(prefix + "ksp_type") or opts.hasName(prefix + "pc_type")


def clear_options(names: list[str]) -> None:
    opts = PETSc.Options()
    for name in names:
        opts.delValue(name)


def make_ksp(comm: MPI.Comm, A: PETSc.Mat, prefix: str, defaults: dict[str, object],
             P: PETSc.Mat | None = None, pc_context=None, setup: bool = True) -> PETSc.KSP:
    """A KSP on ``A`` with its own options prefix, defaults filled in, set up once.

    ``pc_context``: a petsc4py python-PC object used when the PC type ends up ``python``.
    """
    inserted = set_default_options(prefix, defaults)
    try:
        ksp = PETSc.KSP().create(comm)
        ksp.setOptionsPrefix(prefix)
        ksp.setOperators(A, P if P is not None else A)
        if pc_context is not None and PETSc.Options().getString(prefix + "pc_type", "") == "python":
            ksp.getPC().setType("python")
            ksp.getPC().setPythonContext(pc_context)
        ksp.setFromOptions()
        if setup:
            ksp.setUp()
    finally:
        clear_options(inserted)
    return ksp


def solver_name(fast, ksp: PETSc.KSP | None) -> str:
    """What solves a fluid sub-step's system: the lattice Fourier solver's class (``fast``), else the
    KSP's type and PC (with the factorisation package), for run summaries."""
    if fast is not None:
        return type(fast).__name__
    if ksp is None:
        return "none"
    pc = ksp.getPC()
    name = f"{ksp.getType()}/{pc.getType()}"
    return name + f" ({pc.getFactorSolverType()})" if pc.getType() in ("lu", "cholesky") else name
