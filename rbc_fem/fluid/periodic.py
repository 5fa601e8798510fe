"""Periodic boundary conditions by restriction, without dolfinx_mpc.

A periodic function space is the subspace of the (non-periodic) P1 space whose values on the
``max`` face of every periodic axis equal those on the ``min`` face. It is represented by the
restriction matrix R (full dofs x reduced dofs): ``u_full = R u_red``; every node on a max face
("slave") takes the value of its partner shifted back along every periodic axis it touches, so an
edge or corner node of a box periodic in several axes maps to the one corner that remains.
Operators are restricted as ``Rᵀ A R`` and loads as ``Rᵀ b``; with no periodic axis R = I.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from .._dolfinx import PETSc, dolfinx
from ..domain import Domain
from .linalg import matrix_from_triplets
from .spaces import owned_dof_coordinates

__all__ = ["PeriodicMap", "periodic_map"]


@dataclass
class PeriodicMap:
    """Restriction of a P1 space (scalar or blocked) to its periodic subspace."""

    R: PETSc.Mat  # full x reduced
    n_reduced_local: int
    n_reduced_global: int
    axes: tuple[int, ...]
    bs: int
    master: PETSc.Vec  # full vector: 1 at the dofs that carry a reduced dof (not on a max face)

    def restrict_values(self, f_full: PETSc.Vec, out: PETSc.Vec | None = None) -> PETSc.Vec:
        """Nodal values of a full-space function on the reduced space (the masters' values)."""
        out = out if out is not None else self.create_reduced_vec()
        w = f_full.copy()
        w.pointwiseMult(w, self.master)
        self.R.multTranspose(w, out)
        return out

    def create_reduced_vec(self) -> PETSc.Vec:
        return self.R.createVecRight()

    def create_full_vec(self) -> PETSc.Vec:
        return self.R.createVecLeft()


def periodic_map(V: dolfinx.fem.FunctionSpace, domain: Domain, axes=()) -> PeriodicMap:
    """Build R for the space ``V`` on ``domain`` with the given periodic ``axes`` (0=x, 1=y, 2=z)."""
    axes = tuple(sorted(set(int(a) for a in axes)))
    for a in axes:
        if not 0 <= a < domain.gdim:
            raise ValueError(f"periodic axis {a} does not exist in {domain.gdim}D (accepted: 0..{domain.gdim - 1})")
    comm = domain.comm
    bs = V.dofmap.index_map_bs
    im = V.dofmap.index_map
    n_own = im.size_local
    x = owned_dof_coordinates(V)
    tol = 1e-6 * domain.h
    lo, hi = domain.lower, domain.upper

    canon = x[:, : domain.gdim].copy()
    slave = np.zeros(n_own, dtype=bool)
    for a in axes:
        on_max = np.abs(x[:, a] - hi[a]) < tol
        canon[on_max, a] = lo[a]
        slave |= on_max
    master = ~slave
    n_red_local = int(master.sum())
    offset = comm.exscan(n_red_local) or 0
    n_red_global = comm.allreduce(n_red_local)
    red = np.full(n_own, -1, dtype=np.int64)
    red[master] = offset + np.arange(n_red_local)

    if axes and comm.allreduce(int(slave.sum())):
        # partners of slaves lie on a min face of some periodic axis: share those masters only
        on_min = np.zeros(n_own, dtype=bool)
        for a in axes:
            on_min |= np.abs(x[:, a] - lo[a]) < tol
        cand = master & on_min
        cx = np.concatenate(comm.allgather(canon[cand]))
        cr = np.concatenate(comm.allgather(red[cand]))
        if np.any(slave):
            dist, j = cKDTree(cx).query(canon[slave])
            bad = dist > tol
            if np.any(bad):
                p = x[slave][np.argmax(bad)]
                raise ValueError(
                    f"periodic axes {axes}: the node at {p[:domain.gdim]} m on a max face has no partner on "
                    "the opposite face; the mesh is not periodic (gmsh meshes need setPeriodic)"
                )
            red[slave] = cr[j]
    rows_node = im.local_range[0] + np.arange(n_own, dtype=np.int64)
    rows = (rows_node[:, None] * bs + np.arange(bs)).reshape(-1)
    cols = (red[:, None] * bs + np.arange(bs)).reshape(-1)
    R = matrix_from_triplets(
        comm, rows, cols, np.ones(rows.size),
        (n_own * bs, n_red_local * bs), (im.size_global * bs, n_red_global * bs),
    )
    mask = R.createVecLeft()
    mask.array[:] = np.repeat(master.astype(float), bs)
    return PeriodicMap(R, n_red_local * bs, n_red_global * bs, axes, bs, mask)
