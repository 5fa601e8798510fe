"""Immersed-boundary coupling on the uniform T_h lattice: spreading (2.66) and interpolation (2.69).

With the lattice weights w_kj = Π_a φ((x_j,a - X_k,a)/h) of the 4^d nodes around membrane point
X_k (see :mod:`.delta`),

    interpolation (2.69):   U(X_k) = Σ_j h^d u_j D_h(x_j - X_k) = Σ_j w_kj u_j       (U = W u)
    spreading (2.66):       ∫ f_B · v_j = m_j f_B(x_j) = Σ_k w_kj F_k                 (b = Wᵀ F)

where the load of the diffusion step's weak form ∫ f·v uses the lumped mass m_j = h^d (uniform on
the lattice, see :mod:`rbc_fem.domain.lattice`). Spreading is therefore the exact transpose of
interpolation: the same weights at the same positions, so Σ_k F_k·U_k = Σ_j b_j·u_j to round-off
(the energy identity on which the stability of implicit coupling depends).

No searches: each point's stencil is integer arithmetic on the lattice. Periodic axes wrap the
stencil around. Along a non-periodic axis the kernel's support can meet a wall: lattice nodes that
would lie beyond the wall do not exist and are dropped (their weight is lost, so Σ_j w_kj < 1 for
points closer than 2h to a wall); nodes *on* a wall take part — in interpolation they carry the
wall velocity, in spreading their load is overwritten by the Dirichlet condition. Points should
stay at least 2h from walls for the identities to hold exactly; the run-time guard watches that.

Parallel: the membrane is replicated on every rank; each rank holds the weights of the reduced
velocity nodes it owns, interpolation is a sum over ranks (one ``allreduce``), spreading writes
only owned entries — so results do not depend on the number of ranks beyond round-off.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._dolfinx import MPI, PETSc
from .delta import SUPPORT, peskin4

__all__ = ["LatticeCoupling", "Stencil"]


@dataclass
class Stencil:
    """Weights of a point set: ``node[k, j]`` local reduced node (or -1), ``w[k, j]``."""

    node: np.ndarray  # (n, 4^d) int64, -1 where the node is not owned here or does not exist
    w: np.ndarray  # (n, 4^d)
    weight_sum: np.ndarray  # (n,) Σ_j w_kj over all ranks' nodes (1 away from walls)


class LatticeCoupling:
    """Spreading and interpolation between membrane points and the reduced velocity of a system."""

    def __init__(self, system):
        dom = system.domain
        if dom.kind != "lattice":
            raise ValueError(
                f"the immersed boundary needs a uniform lattice domain (rectangle/box), got kind {dom.kind!r}"
            )
        self.sys, self.comm = system, system.comm
        self.d = d = dom.gdim
        lat = dom.lattice
        self.h, self.origin = lat.spacing, lat.origin
        self.periodic = np.zeros(d, dtype=bool)
        self.periodic[list(system.flow.periodic)] = True
        self.grid = np.array([n if self.periodic[a] else n + 1 for a, n in enumerate(lat.shape)], dtype=np.int64)
        coords = system.node_coordinates()
        idx = lat.index_of(coords)  # owned reduced nodes are masters: indices in [0, grid)
        flat = np.ravel_multi_index(idx.T, self.grid)
        self.lookup = np.full(int(np.prod(self.grid)), -1, dtype=np.int64)
        self.lookup[flat] = np.arange(flat.size)
        self.n_local_nodes = flat.size
        offs = np.arange(-SUPPORT + 1, SUPPORT + 1)  # -1, 0, 1, 2 relative to floor(s)
        self._offsets = np.stack(np.meshgrid(*([offs] * d), indexing="ij"), axis=-1).reshape(-1, d)

    def stencil(self, X: np.ndarray) -> Stencil:
        """Weights of the points X (n, d) in metres."""
        X = np.asarray(X, dtype=float)
        s = (X - self.origin) / self.h
        base = np.floor(s).astype(np.int64)
        nodes = base[:, None, :] + self._offsets[None, :, :]  # (n, 4^d, d)
        # Π_a φ(s_a - node_a) from the 4 per-axis values (the same factors, multiplied in the same
        # order as a product over the axes of the (n, 4^d, d) array: bit for bit, 4^(d-1)x fewer φ)
        offs = np.arange(-SUPPORT + 1, SUPPORT + 1)
        phi = peskin4(s[:, :, None] - (base[:, :, None] + offs))  # (n, d, 4)
        col = self._offsets + SUPPORT - 1
        w = phi[:, 0, col[:, 0]]
        for a in range(1, self.d):
            w = w * phi[:, a, col[:, a]]
        exists = np.ones(w.shape, dtype=bool)
        for a in range(self.d):
            if self.periodic[a]:
                nodes[..., a] %= self.grid[a]
            else:
                exists &= (nodes[..., a] >= 0) & (nodes[..., a] < self.grid[a])
        w = np.where(exists, w, 0.0)
        flat = np.where(exists, np.ravel_multi_index(np.where(exists[..., None], nodes, 0).transpose(2, 0, 1),
                                                      self.grid), 0)
        node = np.where(exists, self.lookup[flat], -1)
        return Stencil(node=node, w=np.where(node >= 0, w, 0.0), weight_sum=w.sum(axis=1))

    def interpolate(self, u: PETSc.Vec, X: np.ndarray, st: Stencil | None = None) -> np.ndarray:
        """U(X_k) = Σ_j w_kj u_j (2.69), (n, d), identical on every rank."""
        st = st if st is not None else self.stencil(X)
        ua = u.getArray(readonly=True).reshape(-1, self.d)
        vals = ua[np.maximum(st.node, 0)]  # (n, 4^d, d)
        local = np.einsum("kj,kjc->kc", st.w, vals)
        out = np.empty_like(local)
        self.comm.Allreduce(local, out, op=MPI.SUM)
        return out

    def spread(self, F: np.ndarray, X: np.ndarray, out: PETSc.Vec, st: Stencil | None = None) -> PETSc.Vec:
        """Add the load Σ_k w_kj F_k (2.66) of point forces F (n, d) (N, or N/m in 2D) to ``out``."""
        st = st if st is not None else self.stencil(X)
        mask = st.node >= 0
        nodes = st.node[mask]
        contrib = (st.w[..., None] * np.asarray(F, dtype=float)[:, None, :])[mask]  # (m, d)
        oa = out.array.reshape(-1, self.d)
        for c in range(self.d):
            oa[:, c] += np.bincount(nodes, weights=contrib[:, c], minlength=self.n_local_nodes)
        return out

    def spread_columns(self, st: Stencil, dofs: np.ndarray) -> np.ndarray:
        """The loads of unit point forces, one column per membrane dof ``k·d + c`` in ``dofs``:
        the columns of Wᵀ as a dense (local reduced velocity x len(dofs)) array."""
        dofs = np.asarray(dofs, dtype=np.int64)
        k, c = np.divmod(dofs, self.d)
        out = np.zeros((self.n_local_nodes * self.d, dofs.size))
        node, w = st.node[k], st.w[k]  # (m, 4^d)
        col = np.broadcast_to(np.arange(dofs.size)[:, None], node.shape)
        mask = node >= 0
        out[(node * self.d + c[:, None])[mask], col[mask]] = w[mask]
        return out

    def footprint_size(self, st: Stencil) -> int:
        """The number of local reduced velocity dofs under the kernels (:meth:`footprint`'s
        ``dofs.size``, without forming L: in 3D L is ~10⁴ × d·n)."""
        node = np.unique(st.node[st.node >= 0])
        return int(node.size) * self.d

    def footprint(self, st: Stencil, sparse: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """The local reduced velocity dofs under the kernels, sorted, and the spreading matrix
        restricted to them, L (len(dofs), n·d): the columns of :meth:`spread_columns` on their
        support, so that J A⁻¹ Jᵀ = Lᵀ A⁻¹[dofs, dofs] L on one rank (interpolation is the
        transpose of spreading). ``sparse``: L as a scipy CSR matrix (4^d entries per column)."""
        n = st.node.shape[0]
        mask = st.node >= 0
        k = np.broadcast_to(np.arange(n)[:, None], st.node.shape)[mask]
        node, w = st.node[mask], st.w[mask]
        rows = (node[:, None] * self.d + np.arange(self.d)).reshape(-1)
        cols = (k[:, None] * self.d + np.arange(self.d)).reshape(-1)
        vals = np.repeat(w, self.d)
        dofs, pos = np.unique(rows, return_inverse=True)
        if sparse:
            from scipy.sparse import csr_matrix

            return dofs, csr_matrix((vals, (pos, cols)), shape=(dofs.size, n * self.d))  # duplicates summed
        L = np.zeros((dofs.size, n * self.d))
        np.add.at(L, (pos, cols), vals)
        return dofs, L

    def interpolate_columns(self, u_cols: np.ndarray, st: Stencil) -> np.ndarray:
        """:meth:`interpolate` of every column of ``u_cols`` (local reduced velocity x m): (n·d, m)."""
        m = u_cols.shape[1]
        ua = u_cols.reshape(self.n_local_nodes, self.d, m)
        vals = ua[np.maximum(st.node, 0)]  # (n, 4^d, d, m)
        local = np.einsum("kj,kjcm->kcm", st.w, vals).reshape(-1, m)
        out = np.empty_like(local)
        self.comm.Allreduce(local, out, op=MPI.SUM)
        return out
