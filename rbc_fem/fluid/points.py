"""Point location on a fluid system's velocity mesh T_h: the owning rank, cell and P1 weights.

Fixed points are located once (bounding-box tree of the owned cells, then barycentric coordinates)
and owned by the lowest rank whose owned cells hold them. The constraint matrix of
:class:`.dlm.PointConstraints` (rows of P1 basis values at the points of Λ_h, §2.3.6) and the
diagnostic :class:`PointEvaluator` share this location.
"""

from __future__ import annotations

import numpy as np

from .._dolfinx import MPI, PETSc, dolfinx
from ..domain.core import barycentric

__all__ = ["PointEvaluator"]  # the _-helpers are the package's: .dlm builds C with them


# ------------------------------------------------------------------------------------------------
# Point location and P1 weights on T_h
# ------------------------------------------------------------------------------------------------


def _locate(system, X: np.ndarray):
    """Owned cells of T_h holding the points X (n, d), replicated on every rank.

    Returns ``(mine, cells, lam, found)``: indices of the points this rank owns (the lowest rank
    whose owned cells hold it), their local cells, P1 weights (barycentric coordinates of the
    cell's dofs, ``V.dofmap.list[cells]`` order) and a global mask of located points.
    """
    dom, V, comm = system.domain, system.V, system.comm
    d = dom.gdim
    msh = dom.fine
    n = X.shape[0]
    owner = np.full(n, comm.size, dtype=np.int64)
    cell = np.full(n, -1, dtype=np.int32)
    if n:
        # candidates from the bounding boxes, then the cell by barycentric coordinates (DOLFINx's
        # compute_colliding_cells has an absolute tolerance, about 1e-6, which is 1 µm here)
        ncell = msh.topology.index_map(d).size_local
        tree = dolfinx.geometry.bb_tree(msh, d, entities=np.arange(ncell, dtype=np.int32))
        X3 = np.zeros((n, 3))
        X3[:, :d] = X
        cand = dolfinx.geometry.compute_collisions_points(tree, X3)
        offs = np.asarray(cand.offsets)
        cc = np.asarray(cand.array, dtype=np.int32)
        pt = np.repeat(np.arange(n), np.diff(offs))
        if cc.size:
            xyz = V.tabulate_dof_coordinates()[:, :d]
            lam_c = barycentric(xyz[V.dofmap.list[cc]], X[pt])
            worst = lam_c.min(axis=1)
            tol = -1e-10
            best = np.full(n, -np.inf)
            np.maximum.at(best, pt, worst)
            ok = (worst >= tol) & (worst == best[pt])
            first = np.full(n, -1, dtype=np.int64)
            idx = np.flatnonzero(ok)
            first[pt[idx[::-1]]] = idx[::-1]  # the first candidate with the best coordinate
            hit = first >= 0
            cell[hit] = cc[first[hit]]
            owner[hit] = comm.rank
    glob = np.empty_like(owner)
    comm.Allreduce(owner, glob, op=MPI.MIN)
    mine = np.flatnonzero(glob == comm.rank)
    cells = cell[mine]
    dofs = V.dofmap.list[cells]
    xyz = V.tabulate_dof_coordinates()[:, :d]
    lam = barycentric(xyz[dofs], X[mine]) if mine.size else np.zeros((0, d + 1))
    if lam.size and lam.min() < -1e-8:
        raise RuntimeError(f"point location: a point lies outside its cell (barycentric {lam.min():.3e})")
    lam = np.clip(lam, 0.0, None)
    if lam.size:
        lam /= lam.sum(axis=1, keepdims=True)
        lam[lam < 1e-14] = 0.0
    return mine, dofs, lam, glob < comm.size


def _reduced_node_index(system) -> np.ndarray:
    """Global reduced (periodic) scalar node index of every local node of T_h, owned and ghost."""
    V, d = system.V, system.d
    im = V.dofmap.index_map
    n_own = im.size_local
    indptr, indices, _ = system.Ru.R.getValuesCSR()
    red = indices[indptr[np.arange(n_own) * d]] // d  # the component-0 row of each owned node
    vec = dolfinx.la.vector(im, 1, dtype=np.float64)
    vec.array[:n_own] = red
    vec.scatter_forward()
    return np.rint(vec.array).astype(np.int64)


def _ghosted_node_values(system, reduced: PETSc.Vec) -> np.ndarray:
    """A reduced blocked vector's values at all local nodes (owned and ghost), shape (n, d)."""
    fn = dolfinx.fem.Function(system.V)
    system.to_function(reduced, fn)
    return fn.x.array.reshape(-1, system.d).copy()


class PointEvaluator:
    """u(x_k) for fixed points x_k (m), located once: ``values(u_red)`` -> (n, d), on every rank.

    Points outside the mesh get NaN (``found`` is False there). A diagnostic (profiles, fluxes);
    the constraint matrix of :class:`PointConstraints` uses the same location and weights.
    """

    def __init__(self, system, points: np.ndarray):
        self.sys = system
        X = np.asarray(points, dtype=float).reshape(-1, system.d)
        self.n = X.shape[0]
        self.mine, self.dofs, self.lam, self.found = _locate(system, X)
        self._fn = dolfinx.fem.Function(system.V)

    def values(self, u: PETSc.Vec) -> np.ndarray:
        d = self.sys.d
        self.sys.to_function(u, self._fn)
        U = self._fn.x.array.reshape(-1, d)
        local = np.zeros((self.n, d))
        local[self.mine] = np.einsum("kj,kjc->kc", self.lam, U[self.dofs])
        out = np.empty_like(local)
        self.sys.comm.Allreduce(local, out, op=MPI.SUM)
        out[~self.found] = np.nan
        return out
