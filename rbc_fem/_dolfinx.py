"""Import DOLFINx in the order its PyPI binary needs.

The ``dolfinx-solver-real`` wheel ships its own MPI and PETSc; ``import dolfinx_solver`` must run
before ``import dolfinx``. Other installations (conda, apt, spack) do not have that module, and
then nothing is done. Every module of rbc_fem imports DOLFINx through here.

It also caps the BLAS threads of each MPI rank (numpy's and scipy's OpenBLAS start one thread per
core) at cores / ranks on the node, unless ``OPENBLAS_NUM_THREADS``, ``OMP_NUM_THREADS`` or
``MKL_NUM_THREADS`` is set: with ``mpiexec -n 2`` on this 2-core machine the ranks' spinning BLAS
threads oversubscribed the cores and slowed the dense membrane solves of the semi-implicit
coupling about 7× (§3.4 quick case, 100 against 15 ms per step; :mod:`rbc_fem.ib.implicit`).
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
    """Cap BLAS threads at cores // (ranks on this node); the cap, or None where left alone."""
    if any(v in os.environ for v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")):
        return None
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:
        return None
    node = MPI.COMM_WORLD.Split_type(MPI.COMM_TYPE_SHARED)
    ranks = node.size
    node.Free()
    if ranks == 1:
        return None
    cap = max(1, (os.cpu_count() or 1) // ranks)
    threadpool_limits(limits=cap, user_api="blas")
    return cap


blas_threads = _limit_blas_threads()
