"""The lattice Fourier solvers of :mod:`.fastsolve` on several ranks: slabs and one transpose each way.

The diffusion operator α m + μ K on a lattice is diagonal under DFTs along periodic axes and
DST-I along Dirichlet axes (:class:`.fastsolve.LatticeHelmholtz`, eigenvalues λ_k there). Here the
lattice is cut into slabs along one periodic axis (the *slab axis*), one slab of planes per rank:
the transforms along the other axes are local; one all-to-all transpose (the slab axis whole, the
next axis cut) brings the slab axis local for its transform and the division by λ_k, and one
transpose back — the standard pencil-free ("slab") parallel FFT. A PETSc VecScatter moves the
velocity between the fluid system's distributed reduced vector and the slab layout.

:class:`DistributedStokesSchur` is :class:`.fastsolve.LatticeStokesSchur` on these transforms: the
two velocity solves in slabs, the products with B by its lattice stencil on the slabs
(:mod:`.slab_divergence`: the ranks' parts of B u summed by one all-reduce; else PETSc's
distributed matrix), and the pressure Schur complement (shift invariant, one dense block per
wavenumber; its unknowns are ~1/24 of the velocity's in 3D) solved redundantly on every rank.
"""

from __future__ import annotations

import numpy as np
import scipy.fft as sfft

from .._dolfinx import MPI, PETSc
from .fastsolve import LatticeStokesSchur, _schur

__all__ = ["SlabTransforms", "SlabHelmholtz", "DistributedStokesSchur", "distributed_stokes_schur", "DistributedHelmholtz",
           "distributed_helmholtz", "GatheredSolver", "distributed_schur"]


def _split(n: int, size: int) -> np.ndarray:
    """Counts of a block split of n items over ``size`` ranks (the first n % size get one more)."""
    return np.array([n // size + (r < n % size) for r in range(size)], dtype=np.int64)


class SlabTransforms:
    """The diagonal solve of α h^d + μ h^{d-2} Σ_a (2 - 2 cos θ_a) (the eigenvalues of
    :class:`.fastsolve.LatticeHelmholtz`) on a lattice array distributed in slabs of axis 0.

    ``shape``: the node counts per axis in slab order (axis 0 periodic; a Dirichlet axis counts
    its two wall planes, which are left as they are); ``dirichlet``: which axes are Dirichlet.
    :meth:`solve` takes this rank's slab (planes ``lo:hi`` of axis 0, every other axis whole,
    then a batch axis of components) and returns the solution on it: x = b on the wall planes.
    """

    def __init__(self, comm, shape, dirichlet, h: float, alpha: float, mu: float):
        self.comm, self.shape, self.dirichlet = comm, tuple(int(n) for n in shape), tuple(bool(b) for b in dirichlet)
        if self.dirichlet[0]:
            raise ValueError("the slab axis must be periodic")
        d, P = len(self.shape), comm.size
        self.d = d
        self.planes = _split(self.shape[0], P)
        self.lo = int(self.planes[: comm.rank].sum())
        self.hi = self.lo + int(self.planes[comm.rank])
        self.inner = tuple(slice(1, -1) if self.dirichlet[a] else slice(None) for a in range(d))
        ishape = [n - 2 if self.dirichlet[a] else n for a, n in enumerate(self.shape)]
        self.ishape = ishape
        self.dst_axes = tuple(a for a in range(1, d) if self.dirichlet[a])
        self.fft_axes = tuple(a for a in range(1, d) if not self.dirichlet[a])
        # after the local transforms: real (only DSTs) or complex, and axis 1's transformed length
        self.complex_local = bool(self.fft_axes)
        k = list(ishape)
        if self.fft_axes:
            k[self.fft_axes[-1]] = ishape[self.fft_axes[-1]] // 2 + 1  # rfftn halves its last axis
        if not self.complex_local:
            k[0] = ishape[0] // 2 + 1  # axis 0 by rfft after the transpose
        self.kshape = k
        self.cut = _split(k[1], P)  # the transpose cuts axis 1 (in its transformed length)
        self.c_lo = int(self.cut[: comm.rank].sum())
        self.c_hi = self.c_lo + int(self.cut[comm.rank])
        lam = np.full([1] * d, alpha * h**d)
        for a in range(d):
            n = ishape[a]
            if self.dirichlet[a]:
                theta = np.pi * (np.arange(n) + 1) / (n + 1)
            else:
                theta = 2 * np.pi * np.arange(k[a]) / n  # (full, or the halved rfft grid)
            if a == 1:
                theta = theta[self.c_lo:self.c_hi]
            sh = [1] * d
            sh[a] = theta.size
            lam = lam + mu * h ** (d - 2) * (2 - 2 * np.cos(theta)).reshape(sh)
        self.inv_lam = (1.0 / lam)[..., None]  # (the batch axis of components)

    @property
    def local_shape(self) -> tuple[int, ...]:
        """This rank's slab: planes lo:hi of axis 0, the other axes whole."""
        return (self.hi - self.lo,) + self.shape[1:]

    def _transpose(self, f: np.ndarray) -> np.ndarray:
        """(planes lo:hi, axis 1 whole, ...) -> (axis 0 whole, axis 1's part c_lo:c_hi, ...): each
        destination's block copied once into the send buffer, received in place."""
        comm, P = self.comm, self.comm.size
        rest = f.shape[2:]
        n_rest = int(np.prod(rest))
        planes = f.shape[0]
        scount = planes * self.cut * n_rest
        rcount = self.planes * self.cut[comm.rank] * n_rest
        send = np.empty(int(scount.sum()), dtype=f.dtype)
        sd = _displ(scount)
        for r in range(P):
            c0 = int(self.cut[:r].sum())
            np.copyto(send[sd[r]:sd[r] + scount[r]].reshape((planes, int(self.cut[r])) + rest), f[:, c0:c0 + int(self.cut[r])])
        recv = np.empty(int(rcount.sum()), dtype=f.dtype)
        self._alltoallv(send, scount, recv, rcount)
        return recv.reshape((self.shape[0], self.c_hi - self.c_lo) + rest)

    def _transpose_back(self, g: np.ndarray) -> np.ndarray:
        """The inverse of :meth:`_transpose`."""
        comm, P = self.comm, self.comm.size
        rest = g.shape[2:]
        n_rest = int(np.prod(rest))
        g = np.ascontiguousarray(g)
        scount = self.planes * self.cut[comm.rank] * n_rest
        rcount = self.planes[comm.rank] * self.cut * n_rest
        recv = np.empty(int(rcount.sum()), dtype=g.dtype)
        self._alltoallv(g.reshape(-1), scount, recv, rcount)
        out = np.empty((self.hi - self.lo, int(self.cut.sum())) + rest, dtype=g.dtype)
        offs = _displ(rcount)
        for r in range(P):
            c0 = int(self.cut[:r].sum())
            out[:, c0:c0 + int(self.cut[r])] = recv[offs[r]:offs[r] + rcount[r]].reshape(
                (self.hi - self.lo, int(self.cut[r])) + rest)
        return out

    def _alltoallv(self, send: np.ndarray, scount, recv: np.ndarray, rcount) -> None:
        w = 2 if np.iscomplexobj(send) else 1  # complex as pairs of doubles
        self.comm.Alltoallv([send.view(np.float64), (scount * w, _displ(scount * w)), MPI.DOUBLE],
                            [recv.view(np.float64), (rcount * w, _displ(rcount * w)), MPI.DOUBLE])

    def solve(self, x: np.ndarray) -> np.ndarray:
        """x ← the solution of (α m + μ K) x = b for b = x on this rank's slab (``local_shape`` +
        (components,)), in place, returned; every rank calls it."""
        f = np.ascontiguousarray(x[self.inner])
        if self.dst_axes:
            f = sfft.dstn(f, type=1, axes=self.dst_axes, overwrite_x=True)
        if self.fft_axes:
            f = sfft.rfftn(f, axes=self.fft_axes, overwrite_x=True)
        f = self._transpose(f)
        if self.complex_local:
            f = sfft.fft(f, axis=0, overwrite_x=True)
            f *= self.inv_lam
            f = sfft.ifft(f, axis=0, overwrite_x=True)
        else:
            f = sfft.rfft(f, axis=0, overwrite_x=True)
            f *= self.inv_lam
            f = sfft.irfft(f, n=self.ishape[0], axis=0, overwrite_x=True)
        f = self._transpose_back(f)
        if self.fft_axes:
            f = sfft.irfftn(f, s=[self.ishape[a] for a in self.fft_axes], axes=self.fft_axes, overwrite_x=True)
        if self.dst_axes:
            f = sfft.idstn(f, type=1, axes=self.dst_axes, overwrite_x=True)
        x[self.inner] = f
        return x


def _displ(counts: np.ndarray) -> np.ndarray:
    return np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64)


class SlabHelmholtz:
    """The diffusion solve of a fluid system's reduced vector (``ncomp`` interleaved components per
    node) on :class:`SlabTransforms`: a VecScatter into the slab layout and back."""

    def __init__(self, vec: PETSc.Vec, lin: np.ndarray, ncomp: int, transforms: SlabTransforms):
        self.t, self.ncomp = transforms, ncomp
        self.vec = vec.duplicate()
        n_slab = int(np.prod(transforms.local_shape)) * ncomp
        self.slab = PETSc.Vec().createMPI((n_slab, PETSc.DECIDE), comm=vec.getComm())
        lo = self.slab.getOwnershipRange()[0]
        if lo != transforms.lo * int(np.prod(transforms.shape[1:])) * ncomp:
            raise RuntimeError("the slab vector's ownership does not follow the planes")
        rstart = vec.getOwnershipRange()[0]
        src = PETSc.IS().createGeneral(np.arange(rstart, rstart + vec.getLocalSize(), dtype=PETSc.IntType),
                                       comm=vec.getComm())
        dst = PETSc.IS().createGeneral((lin[:, None] * ncomp + np.arange(ncomp)).reshape(-1).astype(PETSc.IntType),
                                       comm=vec.getComm())
        self.scatter = PETSc.Scatter().create(self.vec, src, self.slab, dst)
        # the same map as a matrix Q (slab <- reduced), to carry other operators into the slab layout
        n_loc, n_glob = vec.getLocalSize(), vec.getSize()
        Q = PETSc.Mat().create(comm=vec.getComm())
        Q.setSizes([(n_slab, n_glob), (n_loc, n_glob)])
        Q.setType(PETSc.Mat.Type.AIJ)
        Q.setPreallocationCOO(dst.getIndices(), src.getIndices())  # (rows owned elsewhere: COO sends them)
        Q.setValuesCOO(np.ones(n_loc))
        Q.assemble()
        self.Q = Q

    def to_slab(self, values: np.ndarray) -> np.ndarray:
        """The local part of a reduced vector in the slab layout (a view of the slab vector:
        ``local_shape`` + (components,), valid until the next call)."""
        self.vec.array[:] = values
        self.scatter.scatter(self.vec, self.slab, PETSc.InsertMode.INSERT_VALUES, PETSc.ScatterMode.FORWARD)
        return self.slab.getArray().reshape(self.t.local_shape + (self.ncomp,))

    def from_slab(self) -> np.ndarray:
        """The slab vector back in the reduced layout (a view of the local part)."""
        self.scatter.scatter(self.slab, self.vec, PETSc.InsertMode.INSERT_VALUES, PETSc.ScatterMode.REVERSE)
        return self.vec.getArray(readonly=True)

    def solve_array(self, b: np.ndarray) -> np.ndarray:
        """x with A x = b for the local part of a reduced vector (n,) or columns (n, c)."""
        b = np.asarray(b, dtype=float)
        cols = b.reshape(b.shape[0], -1)
        x = np.empty_like(cols)
        for j in range(cols.shape[1]):
            self.t.solve(self.to_slab(cols[:, j]))
            x[:, j] = self.from_slab()
        return x.reshape(b.shape)


class DistributedStokesSchur(LatticeStokesSchur):
    """:class:`.fastsolve.LatticeStokesSchur` on several ranks: velocity solves by
    :class:`SlabHelmholtz` (the d components together), B and Bᵀ in :meth:`solve_array` by the slab
    stencil (:meth:`use_stencil`) or PETSc's distributed matrix (``Bs``; :meth:`divergence` and
    :meth:`gradient` always), the pressure Schur complement redundantly on every rank."""

    stencil_route = "PETSc's distributed matrix"
    #: B's lattice stencil on this rank's slab (:mod:`.slab_divergence`), else None (PETSc's matrix);
    #: the serial ``stencil`` stays None (its padded layout is the whole lattice's)
    slab_stencil = None

    def __init__(self, iu, ip, d, helmholtz: SlabHelmholtz, B: PETSc.Mat, wall, pin_local: int | None,
                 pressure_range: tuple[int, int], n_pressure: int):
        self.iu, self.ip, self.d = iu, ip, d
        self.helmholtz, self.schur, self.Bm = helmholtz, None, B
        self.wall, self.pin = wall, pin_local  # the saddle vector's local pinned row (rank 0), or None
        self.pin_p = 0  # the pinned pressure's global index (rank 0's first pressure unknown)
        self.p_range, self.n_p = pressure_range, n_pressure
        self._u, self._p = B.createVecRight(), B.createVecLeft()
        self._to_all, self._p_all = PETSc.Scatter.toAll(self._p)
        # Bᵀ in the slab layout (rows: slab velocity), so that a solve scatters twice, not four times
        Bt = B.copy()
        Bt.transpose()
        self.Bs = helmholtz.Q.matMult(Bt)
        self._us = self.Bs.createVecLeft()
        tr = helmholtz.t
        self._slab_walls = [(slice(None),) * a + (w,) for a in range(1, tr.d) if tr.dirichlet[a] for w in (0, -1)]

    def velocity_solve(self, f: np.ndarray) -> np.ndarray:
        return self.helmholtz.solve_array(f)

    def divergence(self, u: np.ndarray) -> np.ndarray:
        cols = u.reshape(u.shape[0], -1)
        out = np.empty((self._p.getLocalSize(), cols.shape[1]))
        for j in range(cols.shape[1]):
            self._u.array[:] = cols[:, j]
            self._u.array[self.wall] = 0.0
            self.Bm.mult(self._u, self._p)
            out[:, j] = self._p.getArray(readonly=True)
        return out.reshape((-1,) + u.shape[1:])

    def gradient(self, p: np.ndarray) -> np.ndarray:
        cols = p.reshape(p.shape[0], -1)
        out = np.empty((self._u.getLocalSize(), cols.shape[1]))
        for j in range(cols.shape[1]):
            self._p.array[:] = cols[:, j]
            self.Bm.multTranspose(self._p, self._u)
            w = self._u.getArray()
            w[self.wall] = 0.0
            out[:, j] = w
        return out.reshape((-1,) + p.shape[1:])

    def gather(self, r: np.ndarray) -> np.ndarray:
        """The whole pressure vector on every rank from its local parts (columns (n_loc, c))."""
        cols = r.reshape(r.shape[0], -1)
        out = np.empty((self.n_p, cols.shape[1]))
        for j in range(cols.shape[1]):
            self._p.array[:] = cols[:, j]
            self._to_all.scatter(self._p, self._p_all, PETSc.InsertMode.INSERT_VALUES, PETSc.ScatterMode.FORWARD)
            out[:, j] = self._p_all.getArray(readonly=True)
        return out

    def use_stencil(self, system, lin: np.ndarray, slab_order, xp: np.ndarray, dirichlet_local: np.ndarray) -> str:
        """B u and Bᵀ p in :meth:`solve_array` by B's stencil on the slabs (:func:`.slab_divergence.slab_divergence`)
        where it applies and agrees with ``Bs``'s products to 1e-12 on random vectors; returns the route.
        ``lin``: the local velocity nodes' slab positions; ``slab_order``: lattice -> slab indices;
        ``xp``: every pressure dof's coordinates (global order)."""
        import scipy.sparse as sp

        from .slab_divergence import slab_divergence

        comm, T, d = self.helmholtz.t.comm, self.helmholtz.t, self.d
        v_lo = self._u.getOwnershipRange()[0]
        vel_index = np.concatenate(comm.allgather(np.stack(np.unravel_index(lin, T.shape), axis=1)))
        p_index = slab_order(system.domain.lattice.index_of(xp))
        indptr, indices, data = self.Bm.getValuesCSR()
        B_rows = sp.csr_matrix((data, indices, indptr), shape=(indptr.size - 1, self.Bm.getSize()[1]))
        try:
            div, why = slab_divergence(comm, B_rows, self.p_range[0], v_lo + np.asarray(dirichlet_local), vel_index,
                                       p_index, T.shape, [not w for w in T.dirichlet], T.lo, T.hi)
        except Exception as exc:  # no compiler, unwritable cache, ...: PETSc's products still work
            div, why = None, f"the stencil kernel is not available ({type(exc).__name__}: {exc})"
        if not comm.allreduce(div is not None, op=MPI.LAND):
            div = None
        if div is not None:
            err = self._stencil_error(div)
            if not err <= 1e-12:
                div, why = None, f"the slab stencil differs from PETSc's products by {err:.1e}"
        self.slab_stencil = div
        self._r_all, self._send = np.empty(self.n_p), np.empty(self.n_p)
        self.stencil_route = why if div is not None else f"PETSc's distributed matrix ({why})"
        return self.stencil_route

    def _stencil_error(self, div) -> float:
        """max relative difference of the slab stencil's B u and Bᵀ p from ``Bs``'s (random u off the walls, random p)."""
        comm, H = self.helmholtz.t.comm, self.helmholtz
        rng = np.random.default_rng(11 + comm.rank)
        us = H.slab.getArray().reshape(H.t.local_shape + (self.d,))
        us[:] = rng.standard_normal(us.shape)
        for w in self._slab_walls:
            us[w] = 0.0
        self.Bs.multTranspose(H.slab, self._p)
        ref = self._p.getArray(readonly=True)
        bu = np.empty(self.n_p)
        comm.Allreduce(div.partial_divergence(us), bu, op=MPI.SUM)
        lo, hi = self.p_range
        err = np.abs(bu[lo:hi] - ref).max(initial=0.0) / max(comm.allreduce(np.abs(ref).max(initial=0.0), op=MPI.MAX), 1e-300)
        p_all = np.random.default_rng(12).standard_normal(self.n_p)
        self._p.array[:] = p_all[lo:hi]
        self.Bs.mult(self._p, H.slab)
        ref = H.slab.getArray(readonly=True).reshape(us.shape).copy()
        got = div.gradient(p_all, np.empty_like(ref))
        for w in self._slab_walls:
            ref[w] = got[w] = 0.0
        err_t = np.abs(got - ref).max(initial=0.0) / max(comm.allreduce(np.abs(ref).max(initial=0.0), op=MPI.MAX), 1e-300)
        return comm.allreduce(max(err, err_t), op=MPI.MAX)

    def _solve_stencil(self, x: np.ndarray, out: np.ndarray) -> None:
        """One column of :meth:`solve_array` with B by the slab stencil: B u as the ranks' parts summed by one
        all-reduce (with -g), the pressure solve redundant, Bᵀ p from the whole p without communication."""
        H, T, D = self.helmholtz, self.helmholtz.t, self.slab_stencil
        lo, hi = self.p_range
        fs = H.to_slab(x[self.iu])
        F = fs.copy()
        T.solve(fs)
        for w in self._slab_walls:
            fs[w] = 0.0
        send, r_all = self._send, self._r_all
        np.negative(D.partial_divergence(fs), out=send)
        send[lo:hi] -= x[self.ip]
        T.comm.Allreduce(send, r_all, op=MPI.SUM)
        r_all[self.pin_p] = 0.0  # (as LatticeStokesSchur: the pinned row carries no equation)
        p_all = self.schur.solve_array(r_all)
        gs = D.gradient(p_all, fs)  # (fs is the slab vector's array: Bᵀ p written over it)
        for w in self._slab_walls:
            gs[w] = 0.0
        gs += F
        T.solve(gs)
        out[self.iu] = H.from_slab()
        out[self.ip] = p_all[lo:hi]

    def solve_array(self, b: np.ndarray) -> np.ndarray:
        """As :meth:`.fastsolve.LatticeStokesSchur.solve_array`, the velocity kept in the slab layout
        between its two solves (B by the slab stencil, else by ``Bs``); column by column."""
        b = np.asarray(b, dtype=float)
        x = b.reshape(b.shape[0], -1)
        out = np.empty_like(x)
        H, T = self.helmholtz, self.helmholtz.t
        lo, hi = self.p_range
        for j in range(x.shape[1]):
            if self.slab_stencil is not None:
                self._solve_stencil(x[:, j], out[:, j])
                continue
            fs = H.to_slab(x[self.iu, j])
            F = fs.copy()
            T.solve(fs)
            for w in self._slab_walls:
                fs[w] = 0.0
            self.Bs.multTranspose(H.slab, self._p)
            r = -x[self.ip, j] - self._p.getArray(readonly=True)
            r_all = self.gather(r)[:, 0]
            r_all[self.pin_p] = 0.0  # (as LatticeStokesSchur: the pinned row carries no equation)
            p = self.schur.solve_array(r_all)[lo:hi]
            self._p.array[:] = p
            self.Bs.mult(self._p, H.slab)
            gs = H.slab.getArray().reshape(fs.shape)
            for w in self._slab_walls:
                gs[w] = 0.0
            gs += F
            T.solve(gs)
            out[self.iu, j] = H.from_slab()
            out[self.ip, j] = p
        if self.pin is not None:
            out[self.pin] = x[self.pin]
        return out.reshape(b.shape)


def _velocity_slabs(s, scalar: np.ndarray, alpha: float):
    """The :class:`SlabTransforms` of α m + μ K on the velocity nodes, each local node's index in
    the slab layout and the map of lattice indices into the slab layout's, or None (on every rank) unless the walls ``scalar`` (local scalar node indices)
    are exactly the faces of the non-periodic axes and the nodes fill the lattice once."""
    comm, d, lat = s.comm, s.d, s.domain.lattice
    periodic = tuple(s.flow.periodic)
    idx = lat.index_of(s.node_coordinates())
    shape = []
    is_dir = np.zeros(idx.shape[0], dtype=bool)
    is_dir[scalar] = True
    on_faces = np.zeros(idx.shape[0], dtype=bool)
    for a in range(d):
        n = lat.shape[a]
        if a in periodic:
            idx[:, a] %= n
            shape.append(n)
        else:
            shape.append(n + 1)
            on_faces |= (idx[:, a] == 0) | (idx[:, a] == n)
    ok = np.array_equal(on_faces, is_dir) and comm.allreduce(idx.shape[0]) == int(np.prod(shape))
    if not comm.allreduce(bool(ok), op=MPI.LAND):
        return None
    # the slab axis and its direction that leave most nodes on their own rank (the mesh partition
    # is not in slabs; a periodic axis may be reflected, i -> -i mod n: the operator is symmetric)
    best = None
    for a in periodic:
        planes = _split(shape[a], comm.size)
        lo = int(planes[: comm.rank].sum())
        for flip in (False, True):
            i = (-idx[:, a]) % shape[a] if flip else idx[:, a]
            own = comm.allreduce(int(((i >= lo) & (i < lo + planes[comm.rank])).sum()))
            if best is None or own > best[0]:
                best = (own, a, flip)
    _, a0, flip = best
    if flip:
        idx[:, a0] = (-idx[:, a0]) % shape[a0]
    order = [a0] + [a for a in range(d) if a != a0]
    shape_s = [shape[a] for a in order]
    lin = np.ravel_multi_index(idx[:, order].T, shape_s)

    def slab_order(ix: np.ndarray) -> np.ndarray:  # lattice indices -> the slab layout's (periodic wrap, reflection, order)
        ix = np.array(ix, dtype=np.int64)
        for a in periodic:
            ix[:, a] %= shape[a]
        if flip:
            ix[:, a0] = (-ix[:, a0]) % shape[a0]
        return ix[:, order]

    transforms = SlabTransforms(comm, shape_s, [a not in periodic for a in order], lat.spacing, alpha, s.fluid.mu)
    return transforms, lin, slab_order


def distributed_stokes_schur(stokes):
    """A verified :class:`DistributedStokesSchur` for a :class:`.stokes.StokesSolver` on several ranks
    (the cases of :func:`.fastsolve.lattice_stokes_schur`: unsteady, no obstacles, lumped mass, a
    lattice with a periodic axis, walls holding every component), or None."""
    from .fastsolve import _reproduces

    s = stokes.sys
    comm = s.comm
    if (s.domain.kind != "lattice" or not s.flow.periodic or not s.pressure_has_nullspace or stokes.constraints is not None
            or not stokes.alpha or s.M is not None):
        return None
    d = s.d
    dl = s.dirichlet_local
    scalar = dl[dl % d == 0] // d
    every = np.array_equal(np.sort(dl), np.sort((scalar[:, None] * d + np.arange(d)).reshape(-1)))
    if not comm.allreduce(bool(every), op=MPI.LAND):
        return None  # a wall node with some components free
    slabs = _velocity_slabs(s, scalar, stokes.alpha)
    if slabs is None:
        return None
    transforms, lin, slab_order = slabs
    helmholtz = SlabHelmholtz(s.new_velocity(), lin, d, transforms)
    wall = np.zeros(s.new_velocity().getLocalSize(), dtype=bool)
    wall[dl] = True
    lo = stokes.K.getOwnershipRange()[0]
    iu, ip = stokes.isu.getIndices() - lo, stokes.isp.getIndices() - lo
    pin_local = None if stokes.pin is None else int(stokes.pin - lo)
    p_lo, p_hi = s.B.getOwnershipRange()
    n_p = s.B.getSize()[0]
    solver = DistributedStokesSchur(iu, ip, d, helmholtz, s.B, wall, pin_local, (p_lo, p_hi), n_p)

    def entries_of_rows(rows, chunk=8):  # S's columns at the reference slab's pressures (S symmetric)
        vals = np.empty((rows.size, n_p))
        for c0 in range(0, rows.size, chunk):
            part = rows[c0:c0 + chunk]
            E = np.zeros((p_hi - p_lo, part.size))
            mine = (part >= p_lo) & (part < p_hi)
            E[part[mine] - p_lo, np.flatnonzero(mine)] = 1.0
            vals[c0:c0 + part.size] = solver.gather(solver.divergence(solver.velocity_solve(solver.gradient(E)))).T
        return np.repeat(rows, n_p), np.tile(np.arange(n_p), rows.size), vals.reshape(-1)

    beta = float(entries_of_rows(np.array([0]))[2][0])  # S[0, 0]
    xp = np.vstack(comm.allgather(s.node_coordinates("pressure")))
    schur = _schur(s, entries_of_rows, beta, 0, coordinates=xp)
    if not comm.allreduce(schur is not None, op=MPI.LAND):
        return None
    solver.schur = schur
    solver.use_stencil(s, lin, slab_order, xp, dl)
    return solver if _reproduces(solver, stokes.K, parts=(iu, ip), rtol=(1e-10, 1e-6)) else None


class DistributedHelmholtz:
    """:class:`.fastsolve.LatticeHelmholtz` on several ranks (the Lie step's diffusion, (2.40)):
    a whole velocity (n nodes, d components interleaved) or scalar columns by
    :class:`SlabHelmholtz`; PETSc python-PC context on the scalar block."""

    def __init__(self, velocity: SlabHelmholtz, scalar: SlabHelmholtz, d: int):
        self.velocity, self.scalar, self.d = velocity, scalar, d

    def solve_array(self, b: np.ndarray) -> np.ndarray:
        """x with A x = b per component: ``b`` (n, d) a local velocity's nodes, or (n,) / (n, c) scalars."""
        b = np.asarray(b, dtype=float)
        if b.ndim == 2 and b.shape[1] == self.d and b.size == self.velocity.vec.getLocalSize():
            return self.velocity.solve_array(b.reshape(-1)).reshape(b.shape)
        return self.scalar.solve_array(b)

    def apply(self, pc, x: PETSc.Vec, y: PETSc.Vec) -> None:
        y.array[:] = self.solve_array(x.getArray(readonly=True))


def distributed_helmholtz(system, As: PETSc.Mat, alpha: float, dirichlet_scalar: np.ndarray):
    """A verified :class:`DistributedHelmholtz` for the scalar diffusion matrix ``As`` on several ranks, or None."""
    from .fastsolve import _reproduces

    s = system
    if s.domain.kind != "lattice" or not s.flow.periodic or s.M is not None:
        return None
    slabs = _velocity_slabs(s, dirichlet_scalar, alpha)
    if slabs is None:
        return None
    transforms, lin, _ = slabs
    solver = DistributedHelmholtz(SlabHelmholtz(s.new_velocity(), lin, s.d, transforms),
                                  SlabHelmholtz(As.createVecRight(), lin, 1, transforms), s.d)
    return solver if _reproduces(solver, As) else None


class GatheredSolver:
    """A serial lattice solver of a whole (small) vector — the projection's pressure matrix
    S = B D Bᵀ, :class:`.fastsolve.LatticeSchur` — applied on every rank to the all-gathered
    right-hand side; PETSc python-PC context."""

    def __init__(self, solver, vec: PETSc.Vec):
        self.solver = solver
        self._v = vec.duplicate()
        self._to_all, self._all = PETSc.Scatter.toAll(self._v)
        self.lo, self.hi = vec.getOwnershipRange()

    def solve_array(self, b: np.ndarray) -> np.ndarray:
        b = np.asarray(b, dtype=float)
        cols = b.reshape(b.shape[0], -1)
        x = np.empty_like(cols)
        for j in range(cols.shape[1]):
            self._v.array[:] = cols[:, j]
            self._to_all.scatter(self._v, self._all, PETSc.InsertMode.INSERT_VALUES, PETSc.ScatterMode.FORWARD)
            x[:, j] = self.solver.solve_array(self._all.getArray(readonly=True))[self.lo:self.hi]
        return x.reshape(b.shape)

    def apply(self, pc, x: PETSc.Vec, y: PETSc.Vec) -> None:
        y.array[:] = self.solve_array(x.getArray(readonly=True))


def distributed_schur(system, S: PETSc.Mat, pin: int):
    """A verified :class:`GatheredSolver` of :class:`.fastsolve.LatticeSchur` for the projection's
    pressure matrix ``S`` (before its row ``pin`` (global, rank 0's first) is pinned) on several ranks, or None."""
    from .fastsolve import _entries_of_rows, _reproduces

    s = system
    comm = s.comm
    lo, hi = S.getOwnershipRange()
    diag = S.getDiagonal()
    beta = diag.sum() / diag.getSize()

    def entries_of_rows(rows):  # every rank's share of the reference slab's rows, gathered
        mine = rows[(rows >= lo) & (rows < hi)]
        parts = comm.allgather(_entries_of_rows(S, mine) if mine.size else
                               (np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0)))
        return tuple(np.concatenate([q[i] for q in parts]) for i in range(3))

    xp = np.vstack(comm.allgather(s.node_coordinates("pressure")))
    schur = _schur(s, entries_of_rows, beta, pin, coordinates=xp)
    if not comm.allreduce(schur is not None, op=MPI.LAND):
        return None
    solver = GatheredSolver(schur, S.createVecLeft())
    return solver if _reproduces(solver, S, pin=pin - lo if lo <= pin < hi else None) else None
