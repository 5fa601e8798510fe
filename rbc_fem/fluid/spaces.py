"""P1-iso-P2 / P1 spaces (§2.3.2, eqs. (2.29)-(2.32)) and the coarse-to-fine prolongation.

Velocity: continuous P1 on T_h (the fine mesh), vector valued. Pressure: continuous P1 on T_2h.
The velocity-pressure coupling ``∫ q div v`` is assembled on T_h with q in P1(T_h) and then
restricted to P1(T_2h) through the prolongation P (coarse P1 -> fine P1): ``B = Pᵀ B_h``. The
product is exact, not an approximation, because P1(T_2h) ⊂ P1(T_h).

P is built from the geometry, never from ``dolfinx.fem.petsc.interpolation_matrix`` (which is
wrong across two meshes, see DOLFINX_NOTES): on a lattice every fine node is a coarse node
(weight 1) or the midpoint of a coarse edge (weights 1/2, 1/2); on refined meshes the weights are
the barycentric coordinates of the fine node in its parent cell.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._dolfinx import PETSc, dolfinx
from ..domain import Domain
from .linalg import matrix_from_triplets

__all__ = ["P1isoP2", "prolongation_matrix", "owned_dof_coordinates"]


@dataclass
class P1isoP2:
    """The finite element spaces of the fluid solver.

    V: vector P1 on T_h (velocity); Vh_scalar: scalar P1 on T_h (fine "pressure" test space of
    B_h); Q: scalar P1 on T_2h (pressure); P: prolongation Q -> Vh_scalar (PETSc Mat).
    """

    domain: Domain
    V: dolfinx.fem.FunctionSpace
    Vh_scalar: dolfinx.fem.FunctionSpace
    Q: dolfinx.fem.FunctionSpace
    P: PETSc.Mat

    @classmethod
    def build(cls, domain: Domain) -> "P1isoP2":
        d = domain.gdim
        V = dolfinx.fem.functionspace(domain.fine, ("Lagrange", 1, (d,)))
        Vs = dolfinx.fem.functionspace(domain.fine, ("Lagrange", 1))
        Q = dolfinx.fem.functionspace(domain.coarse, ("Lagrange", 1))
        return cls(domain, V, Vs, Q, prolongation_matrix(domain, Q, Vs))


def owned_dof_coordinates(S: dolfinx.fem.FunctionSpace) -> np.ndarray:
    """Coordinates (n_owned_nodes, 3) of the owned nodes of a P1 space."""
    n = S.dofmap.index_map.size_local
    return S.tabulate_dof_coordinates()[:n]


def _global_dofs(S: dolfinx.fem.FunctionSpace, local: np.ndarray) -> np.ndarray:
    return S.dofmap.index_map.local_to_global(np.asarray(local, dtype=np.int32)).astype(np.int64)


def prolongation_matrix(domain: Domain, Q: dolfinx.fem.FunctionSpace,
                        Vs: dolfinx.fem.FunctionSpace) -> PETSc.Mat:
    """The matrix P with ``q_h = P q_2h`` for every coarse P1 function (rows fine, cols coarse)."""
    if domain.kind == "lattice":
        rows, cols, vals = _lattice_triplets(domain, Q, Vs)
    elif domain.kind == "refined":
        rows, cols, vals = _refined_triplets(domain, Q, Vs)
    else:
        raise ValueError(f"domain.kind = {domain.kind!r}: expected 'lattice' or 'refined'")
    imf, imc = Vs.dofmap.index_map, Q.dofmap.index_map
    return matrix_from_triplets(
        domain.comm, rows, cols, vals,
        (imf.size_local, imc.size_local), (imf.size_global, imc.size_global),
    )


def _lattice_triplets(domain: Domain, Q, Vs):
    """Fine lattice node i·h is the coarse node i/2·(2h) if i is even, else the midpoint of the
    coarse edge between (i - p)/2 and (i + p)/2, p = i mod 2 (a 0/1 vector: the edges of the
    right-diagonal / Kuhn triangulation join lattice points that differ by a 0/1 vector)."""
    lat = domain.lattice
    coarse_shape = np.array(lat.shape) // 2 + 1
    # coarse node lattice index -> global coarse dof, through a PETSc application ordering
    xc = owned_dof_coordinates(Q)
    ic = np.rint((xc[:, : lat.gdim] - lat.origin) / (2 * lat.spacing)).astype(np.int64)
    app = np.ravel_multi_index(ic.T, coarse_shape).astype(PETSc.IntType)
    petsc = _global_dofs(Q, np.arange(xc.shape[0])).astype(PETSc.IntType)
    ao = PETSc.AO().createMapping(app, petsc, comm=domain.comm)

    xf = owned_dof_coordinates(Vs)
    idx = lat.index_of(xf)
    parity = idx % 2
    a = (idx - parity) // 2
    b = (idx + parity) // 2
    is_vertex = ~parity.any(axis=1)
    rows_local = np.arange(xf.shape[0])
    grow = _global_dofs(Vs, rows_local)
    ca = ao.app2petsc(np.ravel_multi_index(a.T, coarse_shape).astype(PETSc.IntType))
    cb = ao.app2petsc(np.ravel_multi_index(b.T, coarse_shape).astype(PETSc.IntType))
    rows = np.concatenate([grow[is_vertex], grow[~is_vertex], grow[~is_vertex]])
    cols = np.concatenate([ca[is_vertex], ca[~is_vertex], cb[~is_vertex]])
    vals = np.concatenate([np.ones(is_vertex.sum()), np.full(2 * (~is_vertex).sum(), 0.5)])
    return rows, cols, vals


def _refined_triplets(domain: Domain, Q, Vs):
    """Barycentric coordinates of each owned fine node in the parent cell of a fine cell that holds it."""
    fine, coarse = domain.fine, domain.coarse
    tdim = fine.topology.dim
    nfc = fine.topology.index_map(tdim).size_local
    parents = np.asarray(domain.fine_to_coarse_cell)[:nfc]
    fdofs = Vs.dofmap.list[:nfc]  # (nfc, tdim+1) local fine dofs
    cdofs = Q.dofmap.list[parents]  # (nfc, tdim+1) local coarse dofs, ordered as the geometry
    xg = coarse.geometry.x
    cverts = xg[coarse.geometry.dofmaps[0][parents]][:, :, : domain.gdim]  # (nfc, tdim+1, gdim)
    xf = Vs.tabulate_dof_coordinates()[:, : domain.gdim]
    # λ_1..λ_d solve T λ = x - x0 with T = [x1-x0, ..., xd-x0]; λ_0 = 1 - Σλ
    T = np.transpose(cverts[:, 1:, :] - cverts[:, :1, :], (0, 2, 1))  # (nfc, gdim, tdim)
    rhs = xf[fdofs] - cverts[:, :1, :]  # (nfc, tdim+1, gdim)
    lam = np.linalg.solve(T[:, None, :, :], rhs[..., None])[..., 0]  # (nfc, tdim+1, tdim)
    lam = np.concatenate([1.0 - lam.sum(axis=2, keepdims=True), lam], axis=2)  # (nfc, nv, nv)
    if lam.min() < -1e-8:
        raise RuntimeError("prolongation: a fine node lies outside its parent cell (bad parent map)")
    lam[np.abs(lam) < 1e-12] = 0.0
    nown = Vs.dofmap.index_map.size_local
    flat_f = fdofs.reshape(-1)
    _, first = np.unique(flat_f, return_index=True)
    first = first[flat_f[first] < nown]
    if first.size != nown:
        raise RuntimeError("prolongation: an owned fine node is in no owned fine cell")
    cell, vert = np.divmod(first, tdim + 1)
    w = lam[cell, vert, :]  # (nown, nv)
    nz = w != 0.0
    rows = np.repeat(_global_dofs(Vs, flat_f[first]), nz.sum(axis=1))
    cols = _global_dofs(Q, cdofs[cell][nz])
    return rows, cols, w[nz]
