"""Fast lattice solvers for the fluid steps on uniform lattices (serial): the diffusion step, the
projection's pressure equation and the monolithic step's saddle point.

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

The monolithic step's saddle-point matrix has the same shift invariance. :class:`LatticeStokesSchur`
solves it by its pressure Schur complement B A⁻¹ Bᵀ — the velocity block A = αm + μK by the
diffusion step's transforms, the Schur complement (dense, shift invariant) by one dense Hermitian
inverse per wavenumber, built from its columns at one slab — and :class:`LatticeSaddle`, where that
route declines (steady Stokes, consistent mass), by one sparse system per wavenumber, factored
once by SuperLU. The pinned solvers decline outflows (no null space to pin) and non-lattice
meshes; on several ranks the diffusion, projection and Schur-route solvers run in slabs
(:mod:`.lattice_mpi`), the slab route declines; the saddle solvers also obstacles (their multipliers are not shift invariant;
the projection's S does not see them), the Schur route also steady Stokes, consistent mass and
wall nodes with free components.
"""

from __future__ import annotations

import numpy as np
import scipy.fft as sfft

from .._dolfinx import MPI, PETSc

__all__ = ["LatticeHelmholtz", "lattice_helmholtz", "LatticeSchur", "lattice_schur", "LatticeStokesSchur",
           "lattice_stokes_schur", "LatticeSaddle", "lattice_saddle"]


class _PythonPC:
    """The petsc4py python-PC protocol of the lattice solvers: y = solve_array(x)."""

    def apply(self, pc, x: PETSc.Vec, y: PETSc.Vec) -> None:
        y.array[:] = self.solve_array(x.getArray(readonly=True))

    def solve_into(self, b: np.ndarray, out: np.ndarray) -> np.ndarray:
        """out[:] = solve_array(b) for one right-hand side (1-D arrays)."""
        out[:] = self.solve_array(b)
        return out


class LatticeHelmholtz(_PythonPC):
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
        # the unknowns at the interior lattice nodes, in lattice order: one gather and one scatter
        # per solve (the Dirichlet rows are identity rows: x = b there)
        at = np.empty(perm.size, dtype=np.intp)
        at[perm] = np.arange(perm.size)
        self.interior = np.ascontiguousarray(at.reshape(self.shape)[self.inner])

    def solve_array(self, b: np.ndarray) -> np.ndarray:
        """x with A x = b, for one right-hand side (n,) or several columns (n, c), column by
        column (each copied contiguous first: measured 4-10 % faster on the 2D dissertation grid
        than gathering from the interleaved columns, and than one batched transform of them)."""
        b = np.asarray(b, dtype=float)
        cols = b.reshape(b.shape[0], -1)
        x = np.empty_like(cols)
        for j in range(cols.shape[1]):
            xj = cols[:, j].copy()
            xj[self.interior] = self._interior_solve(xj[self.interior])
            x[:, j] = xj
        return x.reshape(b.shape)

    def _interior_solve(self, f: np.ndarray) -> np.ndarray:
        """The transform solve on the interior unknowns of one column, in lattice order."""
        if self.dax:
            f = sfft.dstn(f, type=1, axes=self.dax, overwrite_x=True)
        if self.pax:
            f = sfft.rfftn(f, axes=self.pax, overwrite_x=True)
            f *= self.inv_lam
            f = sfft.irfftn(f, s=[self.ishape[a] for a in self.pax], axes=self.pax, overwrite_x=True)
        else:
            f *= self.inv_lam
        if self.dax:
            f = sfft.idstn(f, type=1, axes=self.dax, overwrite_x=True)
        return f


def lattice_helmholtz(system, As: PETSc.Mat, alpha: float, dirichlet_scalar: np.ndarray):
    """A verified :class:`LatticeHelmholtz` for the scalar diffusion matrix ``As``, or None (several
    ranks: :func:`.lattice_mpi.distributed_helmholtz`)."""
    if system.comm.size > 1:
        from .lattice_mpi import distributed_helmholtz

        return distributed_helmholtz(system, As, alpha, dirichlet_scalar)
    solver = _helmholtz(system, alpha, dirichlet_scalar)
    return solver if solver is not None and _reproduces(solver, As) else None


def _helmholtz(system, alpha: float, dirichlet_scalar: np.ndarray):
    """The :class:`LatticeHelmholtz` of α m + μ K with the walls ``dirichlet_scalar`` (scalar node
    indices), unchecked; None where the lattice or the walls are not its case."""
    s = system
    dom = s.domain
    if dom.kind != "lattice" or s.comm.size > 1 or s.M is not None:
        return None
    d, lat = dom.gdim, dom.lattice
    coords = s.node_coordinates()
    idx = lat.index_of(coords)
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
    return LatticeHelmholtz(perm, shape, periodic, dax, lat.spacing, alpha, s.fluid.mu, d, is_dir)


def _reproduces(solver, A: PETSc.Mat, pin: int | None = None, parts=(slice(None),), rtol=(1e-8,)) -> bool:
    """The set-up check of every lattice solver: ``solver.solve_array(A x) = x`` for a random x,
    to ``rtol[i]`` times max(1, max|x|) in each of ``parts[i]`` (index sets of unknowns solved to different
    accuracy). A wrong shift structure or an unsupported boundary gives errors of order one, far
    above any of the tolerances. With ``pin``, A is the matrix *before* row and column ``pin``
    were replaced by the identity's (the pinned product is A x̃ with x̃[pin] = 0, then
    b[pin] = x[pin]: no copy of A)."""
    x = A.createVecRight()
    x.array[:] = np.random.default_rng(7).standard_normal(x.getLocalSize())
    xa = x.getArray(readonly=True).copy()
    if pin is not None:
        x.array[pin] = 0.0
    b = A.createVecLeft()
    A.mult(x, b)
    ba = b.getArray(readonly=True).copy()
    if pin is not None:
        ba[pin] = xa[pin]
    err = np.abs(solver.solve_array(ba) - xa)
    ok = all(err[q].max(initial=0.0) <= tol * max(1.0, np.abs(xa[q]).max(initial=0.0))
             for q, tol in zip(parts, rtol, strict=True))
    comm = A.getComm()
    return comm.tompi4py().allreduce(ok, op=MPI.LAND) if comm.getSize() > 1 else ok


def _entries_of_rows(A: PETSc.Mat, rows: np.ndarray):
    """(row, column, value) of every stored entry in ``rows`` of a serial AIJ matrix: the
    reference slab's couplings, from which the shift-invariant solvers build their blocks (row by
    row: the slab is a small part of A, whose CSR arrays are not copied)."""
    got = [A.getRow(int(r)) for r in rows]
    counts = np.array([c.size for c, _ in got], dtype=np.int64)
    cols = np.concatenate([c for c, _ in got]).astype(np.int64)
    vals = np.concatenate([v for _, v in got])
    return np.repeat(np.asarray(rows, dtype=np.int64), counts), cols, vals


def _rfft_grid(n_per: list[int]) -> list[int]:
    """The wavenumber grid of a real FFT over the periodic axes (the last one halved)."""
    return n_per[:-1] + [n_per[-1] // 2 + 1]


class _PinnedLatticeSolver(_PythonPC):
    """The shared frame of :class:`LatticeSchur` and :class:`LatticeSaddle`: the pinned row of the
    physical system (2.32), the gather onto the slab grid and the real FFTs along the periodic axes.

    ``perm`` maps the system's unknowns to row-major positions of ``(*n_per, m)``: the periodic
    (slab) indices, then the m unknowns of one slab. Row ``pin`` of the matrix is the identity row
    and column that removes the constants; ``pressure`` are the unknowns whose constants it removes.
    ``solve_array`` takes one right-hand side (n,) or several columns (n, c).
    """

    def __init__(self, perm, n_per, m: int, pin: int, pressure=slice(None)):
        self.perm, self.n_per, self.m = perm, tuple(n_per), m
        self.pin, self.pressure = pin, pressure
        self.paxes = tuple(range(len(self.n_per)))

    def _solve_hat(self, f: np.ndarray) -> np.ndarray:
        """The per-wavenumber solves on f of shape (*k_shape, m, c)."""
        raise NotImplementedError

    def solve_array(self, b: np.ndarray) -> np.ndarray:
        """x with A_pin x = b: A w = y, where y is b with row ``pin`` replaced by the value that
        makes it compatible (Σ over ``pressure`` = 0), and x = w - w[pin] on ``pressure``,
        x[pin] = b[pin]."""
        b = np.asarray(b, dtype=float)
        y = b.reshape(b.shape[0], -1).copy()
        y[self.pin] = 0.0
        y[self.pin] = -y[self.pressure].sum(axis=0)
        g = np.empty_like(y)
        g[self.perm] = y
        f = sfft.rfftn(g.reshape(self.n_per + (self.m, -1)), axes=self.paxes)
        f = self._solve_hat(f)
        w = sfft.irfftn(f, s=self.n_per, axes=self.paxes).reshape(y.shape)[self.perm]
        w[self.pressure] -= w[self.pin].copy()
        w[self.pin] = b.reshape(w.shape[0], -1)[self.pin]
        return w.reshape(b.shape)


class LatticeSchur(_PinnedLatticeSolver):
    """Exact solver of the pinned pressure matrix S of the projection step; PETSc python-PC context.

    The unknowns are the pressure dofs on the nodes of T_2h (slab: one line of nodes across the
    wall-bounded axes; periodic axes first, in ``flow.periodic`` order). ``inv_hat`` holds the
    inverses of Ŝ_k (at k = 0 of Ŝ_0 + β 11ᵀ/m), shape (*k_shape, m, m).
    """

    def __init__(self, perm, n_per, inv_hat: np.ndarray, pin: int):
        super().__init__(perm, n_per, inv_hat.shape[-1], pin)
        self.inv_hat = inv_hat

    def _solve_hat(self, f):
        return np.matmul(self.inv_hat, f)


def lattice_schur(system, S: PETSc.Mat, pin: int, max_bytes: float = 2.0**30):
    """A verified :class:`LatticeSchur` for the pressure matrix ``S`` (before its row ``pin`` is
    pinned), or None (see :func:`_schur`; several ranks: :func:`.lattice_mpi.distributed_schur`)."""
    if system.comm.size > 1:
        from .lattice_mpi import distributed_schur

        return distributed_schur(system, S, pin)
    beta = float(np.mean(S.getDiagonal().getArray(readonly=True)))
    solver = _schur(system, lambda rows: _entries_of_rows(S, rows), beta, pin, max_bytes)
    return solver if solver is not None and _reproduces(solver, S, pin=pin) else None


def _schur(system, entries_of_rows, beta: float, pin: int, max_bytes: float = 2.0**30, coordinates=None,
           dense_rows=None):
    """The :class:`LatticeSchur` of a shift-invariant pressure matrix S given by
    ``entries_of_rows(rows) -> (row, column, value)`` (or, for a dense S, ``dense_rows(rows) ->
    S[rows, :]``, which needs no index triplets: a tenth of the set-up's memory for the duct's
    cross-sections of ~10³ pressure nodes) and the mean of its diagonal ``beta``, unchecked.

    None unless the domain is a lattice with at least one periodic axis and no outflow (p has the
    constants as null space), the run is serial, every pressure dof sits on a node of T_2h and the
    per-wavenumber blocks take at most ``max_bytes``. On several ranks, with the ``coordinates`` of
    every pressure dof (global order), the solver of the whole gathered vector (any rank's copy).
    """
    s = system
    dom = s.domain
    periodic = tuple(s.flow.periodic)
    if dom.kind != "lattice" or (s.comm.size > 1 and coordinates is None) or not periodic or not s.pressure_has_nullspace:
        return None
    d, lat = dom.gdim, dom.lattice
    fidx = lat.index_of(s.node_coordinates("pressure") if coordinates is None else coordinates)
    if (fidx % 2).any():  # not every pressure dof on a node of T_2h
        return None
    idx = fidx // 2
    cells = [n // 2 for n in lat.shape]
    order = list(periodic) + [a for a in range(d) if a not in periodic]
    shape = [cells[a] if a in periodic else cells[a] + 1 for a in order]
    idx = idx[:, order]
    for j, a in enumerate(order):
        if a in periodic:
            idx[:, j] %= cells[a]
    npa, m = len(periodic), int(np.prod(shape[len(periodic):]))
    n_per = shape[:npa]
    k_shape = _rfft_grid(n_per)
    if int(np.prod(k_shape)) * m * m * 16 > max_bytes:
        return None
    perm = np.ravel_multi_index(idx.T, shape)
    if np.unique(perm).size != perm.size or perm.size != int(np.prod(shape)):
        return None
    # the rows of the reference slab (all periodic indices 0) and their couplings A_δ
    rows = np.flatnonzero((idx[:, :npa] == 0).all(axis=1))
    inner_shape = shape[npa:]

    def inner(i):  # the index within the slab of the dofs i
        return np.ravel_multi_index(idx[i, npa:].T, inner_shape) if inner_shape else np.zeros(np.size(i), int)

    # Ŝ_k = Σ_δ A_δ e^{+2πi k·δ/n} on the rfft grid of wavenumbers: the conjugate of a real FFT
    # over δ of the couplings A_δ gathered on the (shift, row, column) grid (a handful of shifts
    # for B D Bᵀ, every shift for the dense B A⁻¹ Bᵀ of LatticeStokesSchur)
    grid = tuple(n_per) + (m, m)
    if dense_rows is not None:
        # every column once: δ is the column's own periodic index (the rows' is 0), each (δ, row,
        # column) distinct, so placing S[rows, :] is the sum below without its index triplets
        D = np.zeros(grid)
        D[tuple(idx[:, :npa].T) + (inner(rows)[:, None], inner(np.arange(idx.shape[0])))] = dense_rows(rows)
    else:
        r_of, c_of, v = entries_of_rows(rows)
        delta = idx[c_of, :npa] - idx[r_of, :npa]  # in [0, n): the column's shift along each periodic axis
        lin = np.ravel_multi_index(tuple(delta.T) + (inner(r_of), inner(c_of)), grid)
        D = np.bincount(lin, weights=v, minlength=int(np.prod(grid))).reshape(grid)
        del r_of, c_of, v, delta, lin
    S_hat = sfft.rfftn(D, axes=tuple(range(npa)))
    del D
    np.conj(S_hat, out=S_hat)
    # k = 0: Ŝ_0 has the constants as its null space; inverting Ŝ_0 + β 11ᵀ/m instead solves
    # every compatible right-hand side up to a constant, which the gauge w[pin] = 0 removes
    # (numpy's pinv keeps round-off eigenvalues of size 1e-15 here: not usable)
    S_hat = S_hat.reshape(-1, m, m)
    S_hat[0] += beta / m  # beta > 0; Ŝ_0 = 0 when every axis is periodic
    for k in range(S_hat.shape[0]):  # in place, one wavenumber at a time (no second copy of all)
        S_hat[k] = np.linalg.inv(S_hat[k])
    inv_hat = S_hat.reshape(tuple(k_shape) + (m, m))
    return LatticeSchur(perm, n_per, inv_hat, pin)


class LatticeStokesSchur(_PythonPC):
    """Exact solver of the monolithic step's pinned saddle-point matrix by its pressure Schur
    complement, on a periodic lattice: with A = αm + μK (walls' identity rows; per component the
    diffusion operator, diagonal under FFT/DST: :class:`LatticeHelmholtz`) and B the divergence
    with the walls' columns removed,

        A u - Bᵀ p = f,  -B u = g   ⇒   S p = -g - B A⁻¹ f,  u = A⁻¹ (f + Bᵀ p),  S = B A⁻¹ Bᵀ,

    where S is shift invariant like the projection's B D Bᵀ and is solved by a
    :class:`LatticeSchur` (one dense Hermitian inverse per wavenumber, built from S's columns of
    one slab). Two transform solves per velocity component, one pressure solve and the products with
    B: no sparse factorisation. A single right-hand side keeps the velocity in the padded lattice
    layout of B's stencil (:mod:`.lattice_divergence`) between the transforms and those products. The pinned pressure row (2.32): ``g[pin]`` is replaced by the value
    that makes the system compatible, the gauge p[pin] = 0 taken, and x[pin] = b[pin]."""

    #: B's lattice stencil (:mod:`.lattice_divergence`), used for single vectors (:meth:`use_stencil`)
    stencil = None
    stencil_route = "sparse products (scipy CSR)"

    def __init__(self, iu, ip, d, helmholtz: LatticeHelmholtz, schur: LatticeSchur, B, wall, pin: int):
        self.iu, self.ip, self.d = iu, ip, d
        # B and Bᵀ with the walls' columns / rows dropped once (the same sums as masking the
        # vectors at every product: the dropped terms were zeros)
        B = B.tocsr(copy=True)
        B.data[np.asarray(wall)[B.indices]] = 0.0
        B.eliminate_zeros()  # (keeps the other entries' order: each row sums the same terms in turn)
        self.helmholtz, self.schur, self.B, self.BT = helmholtz, schur, B, B.T.tocsr()
        self.wall, self.pin = wall, pin  # wall: the reduced velocity dofs on walls (bool)
        self.pin_p = int(np.flatnonzero(ip == pin)[0])
        self._X = self._Y = None  # the stencil's padded velocity arrays (built on first use)

    def velocity_solve(self, f: np.ndarray) -> np.ndarray:
        """A⁻¹ f on the reduced velocity (components interleaved), one or several columns."""
        out = np.empty_like(f)
        for c in range(self.d):
            out[c::self.d] = self.helmholtz.solve_array(f[c::self.d])
        return out

    def divergence(self, u: np.ndarray) -> np.ndarray:
        """B u with the walls' columns removed."""
        if self.stencil is not None and u.ndim == 1:
            return self.stencil.mult(u)
        return self.B @ u

    def gradient(self, p: np.ndarray) -> np.ndarray:
        """Bᵀ p with the walls' rows removed."""
        if self.stencil is not None and p.ndim == 1:
            return self.stencil.mult_transpose(p)
        return self.BT @ p

    def use_stencil(self, system) -> str:
        """B u and Bᵀ p of single vectors by B's lattice stencil where it applies (it agrees with the
        sparse products to 1e-12: :func:`.lattice_divergence.lattice_divergence`); returns the route."""
        from .lattice_divergence import lattice_divergence

        lat = system.domain.lattice
        per = tuple(system.flow.periodic)
        vidx = lat.index_of(system.node_coordinates())
        pidx = lat.index_of(system.node_coordinates("pressure"))
        for a in per:
            vidx[:, a] %= lat.shape[a]
            pidx[:, a] %= lat.shape[a]
        try:
            stencil, why = lattice_divergence(self.B, vidx, pidx, lat.shape, per)
        except Exception as exc:  # no compiler, unwritable cache, ...: the sparse products still work
            stencil, why = None, f"the stencil kernel is not available ({type(exc).__name__}: {exc})"
        self.stencil = stencil
        self.stencil_route = why if stencil is not None else f"sparse products (scipy CSR; {why})"
        return self.stencil_route

    def solve_into(self, b: np.ndarray, out: np.ndarray) -> np.ndarray:
        """out[:] = the solution for one right-hand side ``b`` (both 1-D). With B's stencil the
        velocity stays in its padded lattice layout between the transforms and the products with B
        and Bᵀ: f is gathered from ``b`` and u written into ``out`` once (no reduced-order copies)."""
        S = self.stencil
        if S is None:
            out[:] = self.solve_array(b).reshape(out.shape)
            return out
        H, d = self.helmholtz, self.d
        if self._X is None:
            self._X, self._Y = np.zeros((d,) + S.padded), np.zeros((d,) + S.padded)
            iu = np.asarray(self.iu)
            self._fidx = [iu[H.interior * d + c] for c in range(d)]  # f's interior dofs, lattice order
            self._wall_pos = iu[np.flatnonzero(self.wall)]
        X, Y, at = self._X, self._Y, S.interior(True)  # at: the interior nodes (no wall planes)
        f_in = [b.take(self._fidx[c]) for c in range(d)]
        for c in range(d):
            X[c][at] = H._interior_solve(f_in[c].copy())
        S.fill_images(X)
        r = -b[self.ip] - S.mult_padded(X)
        r[self.pin_p] = 0.0  # (as solve_array)
        p = self.schur.solve_array(r)
        Y.fill(0.0)
        S.fold_images(S.mult_transpose_padded(p, Y))
        for c in range(d):
            f_in[c] += Y[c][at]
            out[self._fidx[c]] = H._interior_solve(f_in[c])
        out[self._wall_pos] = b[self._wall_pos]  # the walls' identity rows (Bᵀp has no wall rows)
        out[self.ip] = p
        out[self.pin] = b[self.pin]
        return out

    def solve_array(self, b: np.ndarray) -> np.ndarray:
        b = np.asarray(b, dtype=float)
        x = b.reshape(b.shape[0], -1)
        if self.stencil is not None and x.shape[1] == 1:
            return self.solve_into(x[:, 0], np.empty(x.shape[0])).reshape(b.shape)
        f, g = x[self.iu], x[self.ip]
        r = -g - self.divergence(self.velocity_solve(f))
        # the pinned row carries no equation: its value is what makes the system compatible (Σ r = 0,
        # the constants being S's null space), which LatticeSchur restores; the gauge p[pin] = 0
        r[self.pin_p] = 0.0
        p = self.schur.solve_array(r)
        out = np.empty_like(x)
        out[self.iu] = self.velocity_solve(f + self.gradient(p))
        out[self.ip] = p
        out[self.pin] = x[self.pin]
        return out.reshape(b.shape)


def lattice_stokes_schur(stokes):
    """A verified :class:`LatticeStokesSchur` for a :class:`.stokes.StokesSolver` (unsteady, no
    obstacles, velocity block αm + μK on a periodic lattice with walls), or None."""
    import scipy.sparse as sp

    s = stokes.sys
    if s.comm.size > 1:  # the transforms in slabs (:mod:`.lattice_mpi`)
        from .lattice_mpi import distributed_stokes_schur

        return distributed_stokes_schur(stokes)
    if (s.domain.kind != "lattice" or not s.flow.periodic or not s.pressure_has_nullspace
            or stokes.constraints is not None or not stokes.alpha or s.M is not None or stokes.pin is None):
        return None
    d = s.d
    dl = s.dirichlet_local
    scalar = dl[dl % d == 0] // d
    if not np.array_equal(np.sort(dl), np.sort((scalar[:, None] * d + np.arange(d)).reshape(-1))):
        return None  # a wall node with some components free: not this solver's case
    helmholtz = _helmholtz(s, stokes.alpha, scalar)
    if helmholtz is None:
        return None
    indptr, indices, data = s.B.getValuesCSR()
    B = sp.csr_matrix((data, indices, indptr), shape=s.B.getSize())
    wall = np.zeros(B.shape[1], dtype=bool)
    wall[dl] = True
    iu, ip = stokes.isu.getIndices(), stokes.isp.getIndices()
    solver = LatticeStokesSchur(iu, ip, d, helmholtz, None, B, wall, stokes.pin)

    def dense_rows(rows, chunk=8):  # S's rows at the reference slab's pressures: its columns (S is symmetric)
        n_p = B.shape[0]
        vals = np.empty((rows.size, n_p))
        for c0 in range(0, rows.size, chunk):  # (chunks of columns: the velocity fields are large)
            part = rows[c0:c0 + chunk]
            E = np.zeros((n_p, part.size))
            E[part, np.arange(part.size)] = 1.0
            vals[c0:c0 + part.size] = solver.divergence(solver.velocity_solve(solver.gradient(E))).T
        return vals

    beta = float(dense_rows(np.array([0]))[0, 0])  # S[0, 0]: the scale of the k = 0 term (any β > 0)
    schur = _schur(s, None, beta, solver.pin_p, dense_rows=dense_rows)
    if schur is None:
        return None
    solver.schur = schur
    solver.use_stencil(s)
    return solver if _reproduces(solver, stokes.K, parts=(iu, ip), rtol=(1e-10, 1e-6)) else None


class LatticeSaddle(_PinnedLatticeSolver):
    """Exact solver of the monolithic step's pinned saddle-point matrix on a periodic lattice.

    The matrix of :class:`.stokes.StokesSolver` (velocity rows of αm + K with the walls' identity
    rows, -B and -Bᵀ, one pinned pressure row) is, without the pinned row, invariant under a shift
    by one node of T_2h along each periodic axis. A real FFT along those axes splits it into one
    sparse complex system per wavenumber over the unknowns of one slab (the fine velocity nodes of
    a coarse cell's width, the coarse pressure nodes; 725 on the 2D dissertation grid), symmetrically
    scaled (velocity rows by 1/√diag, pressure rows to order-one couplings) and factored once as a
    single block-diagonal SuperLU factorisation; at k = 0 one pressure unknown is pinned (the
    constants). The pinned row of the physical system is handled by :class:`_PinnedLatticeSolver`.
    """

    def __init__(self, perm, n_per, m, scale, lu, pin, pin_inner, pressure):
        super().__init__(perm, n_per, m, pin, pressure)
        self.scale, self.lu, self.pin_inner = scale[:, None], lu, pin_inner

    def _solve_hat(self, f):
        f = f * self.scale
        f.reshape(-1, self.m, f.shape[-1])[0, self.pin_inner] = 0.0  # k = 0: the pinned pressure unknown
        return self.lu.solve(f.reshape(-1, f.shape[-1])).reshape(f.shape) * self.scale


def lattice_saddle(stokes, max_unknowns: int = 20000):
    """A verified lattice solver for a :class:`.stokes.StokesSolver` without obstacles — the Schur
    route :class:`LatticeStokesSchur` where it applies, else :class:`LatticeSaddle` — or None (not
    a periodic lattice, several ranks, an outflow, a slab of more than ``max_unknowns`` for the
    slab route, or the random-problem check fails)."""
    fast = lattice_stokes_schur(stokes)
    if fast is not None:
        return fast
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    s = stokes.sys
    dom = s.domain
    periodic = tuple(s.flow.periodic)
    if (dom.kind != "lattice" or s.comm.size > 1 or not periodic or not s.pressure_has_nullspace
            or stokes.constraints is not None):
        return None
    d, lat = dom.gdim, dom.lattice
    iu, ip = stokes.isu.getIndices(), stokes.isp.getIndices()
    n = stokes.K.getSize()[0]
    X = np.empty((n, d))
    kind = np.empty(n, dtype=np.int64)
    xu = s.node_coordinates()
    for c in range(d):
        X[iu[c::d]], kind[iu[c::d]] = xu, c
    X[ip] = s.node_coordinates("pressure")
    kind[ip] = d
    fidx = lat.index_of(X)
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
    # the slab-0 rows of the unpinned matrix with the walls fixed: K0's, walls' rows and columns
    # replaced by the identity's (as StokesSolver does, without copying the matrix)
    wall = np.zeros(n, dtype=bool)
    wall[iu[s.dirichlet_local]] = True
    r_of, c_of, v = _entries_of_rows(stokes.K0, ref)
    keep = ~wall[r_of] & ~wall[c_of]
    wall_ref = ref[wall[ref]]
    r_of = np.concatenate([r_of[keep], wall_ref])
    c_of = np.concatenate([c_of[keep], wall_ref])
    v = np.concatenate([v[keep], np.ones(wall_ref.size)])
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
    K = np.stack([g.reshape(-1) for g in np.meshgrid(*[np.arange(q) for q in _rfft_grid(ncell)], indexing="ij")],
                 axis=1)
    pin = int(stokes.pin)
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
    solver = LatticeSaddle(perm, ncell, m, scale, lu, pin, pin_inner, ip)
    # K is the pinned matrix itself. The pressures' round-off grows with the grid (measured with
    # this check: 2e-11 / 2e-10 / 3e-9 at 3.5 k / 10 k / 232 k unknowns, velocities ≤ 5e-13)
    return solver if _reproduces(solver, stokes.K, parts=(iu, ip), rtol=(1e-10, 1e-6)) else None
