"""Import DOLFINx in the order its PyPI binary needs.

The ``dolfinx-solver-real`` wheel ships its own MPI and PETSc; ``import dolfinx_solver`` must run
before ``import dolfinx``. Other installations (conda, apt, spack) do not have that module, and
then nothing is done. Every module of rbc_fem imports DOLFINx through here.
"""

try:  # the PyPI wheel (extra `dolfinx`)
    import dolfinx_solver  # noqa: F401
except ImportError:  # conda / apt / source DOLFINx
    pass

import dolfinx  # noqa: E402
import dolfinx.fem.petsc  # noqa: E402,F401  (not imported by `import dolfinx`)
from mpi4py import MPI  # noqa: E402
from petsc4py import PETSc  # noqa: E402

__all__ = ["dolfinx", "MPI", "PETSc"]
