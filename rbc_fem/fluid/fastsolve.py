"""Fast lattice solvers for the fluid steps on uniform lattices (serial): diffusion and pressure.

On the right-diagonal (2D) and Kuhn (3D) lattices the P1 stiffness matrix is the standard
5-point / 7-point Laplacian stencil times h^{d-2}, and the lumped mass is h^d at every node. With
each axis either periodic or Dirichlet at both ends, the diffusion operator α m + μ K of (2.40)
is diagonalised by a discrete Fourier transform along periodic axes and a discrete sine
transform (type I) along Dirichlet axes, as the dissertation does with FISHPAK [2]:

    λ_k = α h^d + μ h^{d-2} Σ_a (2 - 2 cos θ_{k,a}),
    θ = 2πk/n (periodic, n nodes),   θ = π(k+1)/(n_int + 1) (Dirichlet, n_int interior nodes).

It is used as a PETSc ``PCSHELL`` (``pc_type python``) of the diffusion KSP, so the step still runs
through PETSc and any other solver can be chosen by options. The set-up *verifies* the claim
``A x = b ⇒ solve(b) = x`` on a random vector against the assembled matrix and refuses (returns
``None``) when it does not hold — other meshes, boundary conditions or consistent mass.

The projection step's pressure matrix S = B D Bᵀ of (2.41)-(2.42) (see :mod:`.projection`) is,
on the same lattices, invariant under a shift by one node of T_2h along each periodic axis (T_h
repeats every two of its nodes, and the lumped mass is h^d away from the walls). A discrete
Fourier transform along the periodic axes therefore splits it into one small Hermitian matrix
per wavenumber k over the remaining (wall-bounded) axes,

    Ŝ_k = Σ_δ S[(0, ·), (δ, ·)] e^{+2πi k·δ/n},

inverted once (dense; the k = 0 block, singular with the constants, with β 11ᵀ/m added).
:class:`LatticeSchur` solves S with the projection's pinned row by one forward and one inverse
real FFT and a batched matrix-vector product — the same verification guards it.
"""

from __future__ import annotations

import numpy as np
import scipy.fft as sfft

from .._dolfinx import PETSc

__all__ = ["LatticeHelmholtz", "lattice_helmholtz", "LatticeSchur", "lattice_schur"]


class LatticeHelmholtz:
    """Exact solver of the scalar diffusion system on a lattice; PETSc python-PC context."""

    def __init__(self, perm, grid_shape, periodic_axes, dirichlet_axes, h, alpha, mu, d, is_dirichlet):
        self.perm, self.shape = perm, tuple(grid_shape)
        self.pax, self.dax = tuple(periodic_axes), tuple(dirichlet_axes)
        self.is_dirichlet = is_dirichlet
        inner = [slice(1, -1) if a in self.dax else slice(None) for a in range(d)]
        self.inner = tuple(inner)
        ishape = [n - 2 if a in self.dax else n for a, n in enumerate(self.shape)]
        lam = np.full([1] * d, alpha * h**d)
        for a in range(d):
            n = ishape[a]
            if a in self.dax:
                theta = np.pi * (np.arange(n) + 1) / (n + 1)
            elif self.pax and a == self.pax[-1]:
                theta = 2 * np.pi * np.arange(n // 2 + 1) / n  # rfft axis
            else:
                theta = 2 * np.pi * np.arange(n) / n
            sh = [1] * d
            sh[a] = theta.size
            lam = lam + mu * h ** (d - 2) * (2 - 2 * np.cos(theta)).reshape(sh)
        self.inv_lam = 1.0 / lam
        self.ishape = ishape

    def solve_array(self, b: np.ndarray) -> np.ndarray:
        g = np.empty(int(np.prod(self.shape)))
        g[self.perm] = b
        g = g.reshape(self.shape)
        f = g[self.inner]
        if self.dax:
            f = sfft.dstn(f, type=1, axes=self.dax)
        if self.pax:
            f = sfft.rfftn(f, axes=self.pax)
            f *= self.inv_lam
            f = sfft.irfftn(f, s=[self.ishape[a] for a in self.pax], axes=self.pax)
        else:
            f = f * self.inv_lam
        if self.dax:
            f = sfft.idstn(f, type=1, axes=self.dax)
        out = g.copy()  # Dirichlet rows are identity rows: x = b there
        out[self.inner] = f
        return out.reshape(-1)[self.perm]

    # petsc4py python-PC protocol
    def apply(self, pc, x: PETSc.Vec, y: PETSc.Vec) -> None:
        y.array[:] = self.solve_array(x.getArray(readonly=True))


def lattice_helmholtz(system, As: PETSc.Mat, alpha: float, dirichlet_scalar: np.ndarray):
    """A verified :class:`LatticeHelmholtz` for the scalar diffusion matrix ``As``, or None."""
    s = system
    dom = s.domain
    if dom.kind != "lattice" or s.comm.size > 1 or s.M is not None:
        return None
    d, lat = dom.gdim, dom.lattice
    coords = s.from_callable(lambda x: x[:d]).getArray(readonly=True).reshape(-1, d)
    idx = np.rint((coords - lat.origin) / lat.spacing).astype(np.int64)
    periodic = tuple(s.flow.periodic)
    shape, dax = [], []
    is_dir = np.zeros(coords.shape[0], dtype=bool)
    is_dir[dirichlet_scalar] = True
    on_faces = np.zeros(coords.shape[0], dtype=bool)
    for a in range(d):
        n = lat.shape[a]
        if a in periodic:
            shape.append(n)
        else:
            shape.append(n + 1)
            dax.append(a)
            on_faces |= (idx[:, a] == 0) | (idx[:, a] == n)
    if not np.array_equal(on_faces, is_dir):  # an outflow or a partial wall: not this solver's case
        return None
    perm = np.ravel_multi_index(idx.T, shape)
    if np.unique(perm).size != perm.size or perm.size != int(np.prod(shape)):
        return None
    solver = LatticeHelmholtz(perm, shape, periodic, dax, lat.spacing, alpha, s.fluid.mu, d, is_dir)
    x = As.createVecRight()
    x.array[:] = np.random.default_rng(7).standard_normal(x.getLocalSize())
    b = As.createVecLeft()
    As.mult(x, b)
    err = np.abs(solver.solve_array(b.getArray(readonly=True)) - x.getArray(readonly=True)).max()
    return solver if err < 1e-8 else None


def _entries_of_rows(A: PETSc.Mat, rows: np.ndarray):
    """(row, column, value) of every stored entry in ``rows`` of a serial AIJ matrix: the
    reference slab's couplings, from which the shift-invariant solvers build their blocks."""
    indptr, cols, vals = A.getValuesCSR()
    starts, stops = indptr[rows], indptr[rows + 1]
    take = np.concatenate([np.arange(a, b) for a, b in zip(starts, stops)])
    return np.repeat(rows, stops - starts), cols[take], vals[take]


class LatticeSchur:
    """Exact solver of the pinned pressure matrix S of the projection step; PETSc python-PC context.

    ``perm`` maps reduced pressure dofs to the row-major positions of the T_2h node grid
    ``shape`` (periodic axes first, in ``periodic_axes`` order, then the others); ``inv_hat``
    holds the inverses of Ŝ_k (at k = 0 of Ŝ_0 + β 11ᵀ/m), shape (*k_shape, m, m). Row ``pin``
    of the matrix is the identity row and column that removes the constants (2.32).
    """

    def __init__(self, perm, shape, n_periodic: int, inv_hat: np.ndarray, pin: int):
        self.perm, self.shape, self.npa = perm, tuple(shape), n_periodic
        self.inv_hat, self.pin = inv_hat, pin
        self.paxes = tuple(range(n_periodic))
        self.m = int(np.prod(self.shape[n_periodic:]))

    def solve_array(self, b: np.ndarray) -> np.ndarray:
        """x with S_pin x = b: S w = y, y = b with row ``pin`` replaced so that Σ y = 0, w[pin] = 0."""
        y = np.asarray(b, dtype=float).copy()
        b_pin = y[self.pin]
        y[self.pin] = 0.0
        y[self.pin] = -y.sum()  # the free residual of the pinned row: makes y compatible
        g = np.empty(y.size)
        g[self.perm] = y
        g = g.reshape(self.shape[: self.npa] + (self.m,))
        f = sfft.rfftn(g, axes=self.paxes)
        f = np.matmul(self.inv_hat, f[..., None])[..., 0]
        w = sfft.irfftn(f, s=self.shape[: self.npa], axes=self.paxes).reshape(-1)[self.perm]
        w -= w[self.pin]
        w[self.pin] = b_pin
        return w

    # petsc4py python-PC protocol
    def apply(self, pc, x: PETSc.Vec, y: PETSc.Vec) -> None:
        y.array[:] = self.solve_array(x.getArray(readonly=True))


def lattice_schur(system, S: PETSc.Mat, pin: int, max_bytes: float = 2.0**28):
    """A verified :class:`LatticeSchur` for the unpinned pressure matrix ``S``, or None.

    None unless the domain is a lattice with at least one periodic axis, the run is serial,
    every pressure dof sits on a node of T_2h, the per-wavenumber blocks take at most
    ``max_bytes`` and the solver reproduces the pinned matrix's solution of a random problem.
    """
    s = system
    dom = s.domain
    periodic = tuple(s.flow.periodic)
    if dom.kind != "lattice" or s.comm.size > 1 or not periodic or not s.pressure_has_nullspace:
        return None
    d, lat = dom.gdim, dom.lattice
    H = 2.0 * lat.spacing
    coords = np.column_stack([
        s.from_callable(lambda x, a=a: x[a], space="pressure").getArray(readonly=True) for a in range(d)
    ])
    rel = (coords - lat.origin) / H
    idx = np.rint(rel).astype(np.int64)
    if np.abs(rel - idx).max() > 1e-6:
        return None
    cells = [n // 2 for n in lat.shape]
    order = list(periodic) + [a for a in range(d) if a not in periodic]
    shape = [cells[a] if a in periodic else cells[a] + 1 for a in order]
    idx = idx[:, order]
    for j, a in enumerate(order):
        if a in periodic:
            idx[:, j] %= cells[a]
    npa, m = len(periodic), int(np.prod(shape[len(periodic):]))
    nper = shape[:npa]
    k_shape = nper[:-1] + [nper[-1] // 2 + 1]
    if int(np.prod(k_shape)) * m * m * 16 > max_bytes:
        return None
    perm = np.ravel_multi_index(idx.T, shape)
    if np.unique(perm).size != perm.size or perm.size != int(np.prod(shape)):
        return None
    # the rows of the reference slab (all periodic indices 0) and their couplings A_δ
    r_of, c_of, v = _entries_of_rows(S, np.flatnonzero((idx[:, :npa] == 0).all(axis=1)))
    inner_shape = shape[npa:]
    jr = np.ravel_multi_index(idx[r_of, npa:].T, inner_shape) if inner_shape else np.zeros(r_of.size, int)
    jc = np.ravel_multi_index(idx[c_of, npa:].T, inner_shape) if inner_shape else np.zeros(c_of.size, int)
    delta = idx[c_of, :npa] - idx[r_of, :npa]  # in [0, n): the column's shift along each periodic axis
    shifts, which = np.unique(delta, axis=0, return_inverse=True)
    which = which.reshape(-1)
    # Ŝ_k = Σ_δ A_δ e^{+2πi k·δ/n}, on the rfft grid of wavenumbers (a handful of shifts δ)
    K = np.meshgrid(*[np.arange(n) for n in k_shape], indexing="ij")
    S_hat = np.zeros(tuple(k_shape) + (m, m), dtype=complex)
    lin = jr * m + jc
    for q, dq in enumerate(shifts):
        A = np.bincount(lin[which == q], weights=v[which == q], minlength=m * m).reshape(m, m)
        phase = sum(K[a] * (dq[a] / nper[a]) for a in range(npa))
        S_hat += np.exp(2j * np.pi * phase)[..., None, None] * A
    # k = 0: Ŝ_0 has the constants as its null space; inverting Ŝ_0 + β 11ᵀ/m instead solves
    # every compatible right-hand side up to a constant, which the gauge w[pin] = 0 removes
    # (numpy's pinv keeps round-off eigenvalues of size 1e-15 here: not usable)
    S_hat = S_hat.reshape(-1, m, m)
    beta = float(np.mean(S.getDiagonal().getArray(readonly=True)))  # > 0; Ŝ_0 = 0 when every axis is periodic
    S_hat[0] += beta / m
    inv_hat = np.linalg.inv(S_hat).reshape(tuple(k_shape) + (m, m))
    solver = LatticeSchur(perm, shape, npa, inv_hat, pin)
    # verify against the pinned matrix itself
    Sp = S.copy()
    Sp.zeroRowsColumns(np.array([pin], dtype=PETSc.IntType), diag=1.0)
    x = Sp.createVecRight()
    x.array[:] = np.random.default_rng(7).standard_normal(x.getLocalSize())
    b = Sp.createVecLeft()
    Sp.mult(x, b)
    Sp.destroy()
    err = np.abs(solver.solve_array(b.getArray(readonly=True)) - x.getArray(readonly=True)).max()
    return solver if err < 1e-8 * max(1.0, np.abs(x.array).max()) else None


class LatticeSaddle:
    """Exact solver of the monolithic step's pinned saddle-point matrix on a periodic lattice.

    The matrix of :class:`.stokes.StokesSolver` (velocity rows of αm + K with the walls' identity
    rows, -B and -Bᵀ, one pinned pressure row) is, without the pinned row, invariant under a shift
    by one node of T_2h along each periodic axis. A real FFT along those axes splits it into one
    sparse complex system per wavenumber over the unknowns of one slab (the fine velocity nodes of
    a coarse cell's width, the coarse pressure nodes; 725 on the 2D dissertation grid), symmetrically
    scaled (velocity rows by 1/√diag, pressure rows to order-one couplings) and factored once as a
    single block-diagonal SuperLU factorisation; at k = 0 one pressure unknown is pinned (the
    constants). The pinned row of the physical system is handled as in :class:`LatticeSchur`.
    """

    def __init__(self, perm, shape, n_periodic, m, scale, lu, pin, pin_inner, pressure):
        self.perm, self.shape, self.npa, self.m = perm, tuple(shape), n_periodic, m
        self.scale, self.lu, self.pin, self.pin_inner = scale, lu, pin, pin_inner
        self.pressure = pressure  # positions of the pressure unknowns
        self.paxes = tuple(range(n_periodic))

    def solve_array(self, b: np.ndarray) -> np.ndarray:
        y = np.asarray(b, dtype=float).copy()
        b_pin = y[self.pin]
        y[self.pin] = 0.0
        y[self.pin] = -y[self.pressure].sum()  # the free residual of the pinned row: compatible
        g = np.empty(y.size)
        g[self.perm] = y
        f = sfft.rfftn(g.reshape(self.shape[: self.npa] + (self.m,)), axes=self.paxes) * self.scale
        f.reshape(-1, self.m)[0, self.pin_inner] = 0.0  # k = 0: the pinned pressure unknown
        f = self.lu.solve(f.reshape(-1)).reshape(f.shape) * self.scale
        w = sfft.irfftn(f, s=self.shape[: self.npa], axes=self.paxes).reshape(-1)[self.perm]
        w[self.pressure] -= w[self.pin]
        w[self.pin] = b_pin
        return w


def lattice_saddle(stokes, max_unknowns: int = 20000):
    """A verified :class:`LatticeSaddle` for a :class:`.stokes.StokesSolver` without obstacles, or
    None (not a periodic lattice, several ranks, an outflow, a slab of more than ``max_unknowns``,
    or the random-problem check fails)."""
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    s = stokes.sys
    dom = s.domain
    periodic = tuple(s.flow.periodic)
    if (dom.kind != "lattice" or s.comm.size > 1 or not periodic or not s.pressure_has_nullspace
            or stokes.constraints is not None):
        return None
    d, lat = dom.gdim, dom.lattice
    h = lat.spacing
    iu, ip = stokes.isu.getIndices(), stokes.isp.getIndices()
    n = stokes.K.getSize()[0]
    X = np.empty((n, d))
    kind = np.empty(n, dtype=np.int64)
    xu = np.column_stack([s.from_callable(lambda x, a=a: np.vstack([x[a]] * d)).getArray(readonly=True)[::d]
                          for a in range(d)])
    for c in range(d):
        X[iu[c::d]], kind[iu[c::d]] = xu, c
    X[ip] = np.column_stack([s.from_callable(lambda x, a=a: x[a], space="pressure").getArray(readonly=True)
                             for a in range(d)])
    kind[ip] = d
    fine = (X - lat.origin) / h
    fidx = np.rint(fine).astype(np.int64)
    if np.abs(fine - fidx).max() > 1e-6:
        return None
    others = [a for a in range(d) if a not in periodic]
    ncell = [lat.shape[a] // 2 for a in periodic]
    slab = np.column_stack([(fidx[:, a] // 2) % nc for a, nc in zip(periodic, ncell)])
    offset = np.column_stack([fidx[:, a] % 2 for a in periodic])
    # inner key: the non-periodic fine indices, the offsets within the coarse cell, the kind
    key = np.zeros(n, dtype=np.int64)
    for a in others:
        key = key * (lat.shape[a] + 1) + fidx[:, a]
    for j in range(len(periodic)):
        key = key * 2 + offset[:, j]
    key = key * (d + 1) + kind
    ref = np.flatnonzero((slab == 0).all(axis=1))
    keys0 = np.unique(key[ref])
    m = keys0.size
    if m != ref.size or m > max_unknowns:
        return None
    inner = np.searchsorted(keys0, key)
    if not np.array_equal(keys0[np.minimum(inner, m - 1)], key):
        return None
    perm = np.ravel_multi_index(slab.T, ncell) * m + inner
    if np.unique(perm).size != n or n != m * int(np.prod(ncell)):
        return None
    # the unpinned matrix (walls fixed) and its slab-0 rows
    Ku = stokes.K0.copy()
    Ku.zeroRowsColumns(iu[s.dirichlet_local].astype(PETSc.IntType), diag=1.0)
    r_of, c_of, v = _entries_of_rows(Ku, ref)
    Ku.destroy()
    ri, ci = inner[r_of], inner[c_of]
    delta = (slab[c_of] - slab[r_of]) % np.array(ncell)
    # symmetric scaling per inner unknown (translation invariant)
    is_p = np.zeros(m, dtype=bool)
    is_p[inner[ref]] = kind[ref] == d
    diag = np.zeros(m)
    on = r_of == c_of
    diag[ri[on]] = np.abs(v[on])
    if np.any(diag[~is_p] == 0):
        return None
    scale = np.ones(m)
    scale[~is_p] = 1.0 / np.sqrt(diag[~is_p])
    coupling = np.zeros(m)
    np.maximum.at(coupling, ri, np.where(is_p[ri] & ~is_p[ci], np.abs(v) * scale[ci], 0.0))
    if np.any(coupling[is_p] == 0):
        return None
    scale[is_p] = 1.0 / coupling[is_p]
    v = v * scale[ri] * scale[ci]
    # one sparse block per wavenumber on the rfft grid, factored together
    k_shape = ncell[:-1] + [ncell[-1] // 2 + 1]
    K = np.stack([g.reshape(-1) for g in np.meshgrid(*[np.arange(q) for q in k_shape], indexing="ij")], axis=1)
    pin = int(ip[0])
    pin_inner = int(inner[pin])
    blocks = []
    for kv in K:
        A = sp.coo_matrix((v * np.exp(2j * np.pi * (delta / np.array(ncell)) @ kv), (ri, ci)), shape=(m, m)).tocsr()
        if not kv.any():  # k = 0: pin one pressure unknown (the constants)
            A = A.tolil()
            A[pin_inner, :] = 0.0
            A[:, pin_inner] = 0.0
            A[pin_inner, pin_inner] = 1.0
            A = A.tocsr()
        blocks.append(A)
    lu = spla.splu(sp.block_diag(blocks, format="csc"))
    solver = LatticeSaddle(perm, list(ncell) + [m], len(periodic), m, scale, lu, pin, pin_inner, ip)
    x = stokes.K.createVecRight()
    x.array[:] = np.random.default_rng(7).standard_normal(n)
    b = stokes.K.createVecLeft()
    stokes.K.mult(x, b)
    w = solver.solve_array(b.getArray(readonly=True))
    xa = x.getArray(readonly=True)
    err_u = np.abs(w[iu] - xa[iu]).max()
    err_p = np.abs(w[ip] - xa[ip]).max()
    return solver if (err_u < 1e-10 and err_p < 1e-6) else None
