"""Import DOLFINx in the order its PyPI binary needs.

The ``dolfinx-solver-real`` wheel ships its own MPI and PETSc; ``import dolfinx_solver`` must run
before ``import dolfinx``. Other installations (conda, apt, spack) do not have that module, and
then nothing is done. Every module of rbc_fem imports DOLFINx through here.

It also runs numpy's and scipy's BLAS on one thread per process (each ships its own OpenBLAS,
which starts one thread per core; scipy's, under SuperLU, LAPACK and ARPACK, is loaded here so that
the cap reaches it), unless ``OPENBLAS_NUM_THREADS``, ``OMP_NUM_THREADS`` or ``MKL_NUM_THREADS`` is set. rbc_fem's
own dense algebra is small (the heavy solves are PETSc's and MUMPS's), so threads gain nothing and
fight other processes for the cores (measurements: ``docs/measurements.md``).
"""

import os

try:  # the PyPI wheel (extra `dolfinx`)
    import dolfinx_solver  # noqa: F401
except ImportError:  # conda / apt / source DOLFINx
    pass

import dolfinx  # noqa: E402
import dolfinx.fem.petsc  # noqa: E402,F401  (not imported by `import dolfinx`)
from mpi4py import MPI  # noqa: E402
from petsc4py import PETSc  # noqa: E402

__all__ = ["dolfinx", "MPI", "PETSc", "blas_threads"]


def _limit_blas_threads() -> int | None:
    """One BLAS thread per process; the cap, or None where the environment sets it or
    threadpoolctl is missing."""
    if any(v in os.environ for v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")):
        return None
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:
        return None
    # the cap reaches only libraries already loaded: scipy ships its own OpenBLAS (under SuperLU,
    # LAPACK and ARPACK), loaded by scipy.linalg, so load it first
    import scipy.linalg  # noqa: F401
    threadpool_limits(limits=1, user_api="blas")
    return 1


blas_threads = _limit_blas_threads()
