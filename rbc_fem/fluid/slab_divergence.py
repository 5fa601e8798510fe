"""The divergence B of (2.33)-(2.34) and its transpose by the lattice stencil on a rank's slab
(:mod:`.lattice_mpi`'s layout), for the saddle solve on several ranks.

B is shift invariant along the periodic axes (:mod:`.lattice_divergence`): every row is one of
a few stencils. On several ranks the velocity lives in slabs of planes of the slab axis
(:class:`.lattice_mpi.SlabTransforms`) and the pressure Schur complement is solved redundantly
on every rank, so the whole pressure vector is there. Hence, with B = Σ_r B_r (B_r: the
columns of rank r's planes),

    B u  = Σ_r B_r u_r      (each rank sums its own planes' taps into every row they reach;
                             one all-reduce of a pressure-sized vector adds the ranks' parts),
    (Bᵀ p)_r = B_rᵀ p      (no communication: p is whole on every rank).

The velocity is copied into a padded slab (the reach R on every side, 2R along the slab axis,
whose pads stay zero; the other periodic axes' pads hold their images) and the taps are summed by the compiled
kernels of :mod:`.lattice_divergence`; components are last, as in the slab layout. This replaces
the two products with PETSc's distributed matrix (the 64³ box: 5.1 M entries streamed twice per
solve) and the pressure gather.
"""

from __future__ import annotations

import numpy as np

from .._dolfinx import MPI
from .lattice_divergence import TapKernel

__all__ = ["SlabDivergence", "slab_divergence"]


class SlabDivergence(TapKernel):
    """This rank's part of B u and B_rᵀ p on its padded slab; built by :func:`slab_divergence`.

    ``padded``: the padded slab's shape (planes + 4R, the other axes + 2R, components);
    ``images``: the non-slab periodic axes (their pads repeat the other end);
    lines of pressure rows ``line_rows`` (global pressure indices) along one periodic axis, each
    row's taps at ``line_base`` + ``tap_off`` (flat offsets), rows ``stride`` apart."""

    def __init__(self, padded, reach, nodes, images, line_base, line_cls, line_rows, stride, tap_start, tap_off,
                 tap_w, n_pressure: int):
        # (the slab axis is padded by 2R: the rows within R of the slab reach R further)
        super().__init__(line_base, line_cls, line_rows, stride, tap_start, tap_off, tap_w)
        self.padded, self.reach = tuple(int(n) for n in padded), int(reach)
        self.nodes = tuple(int(n) for n in nodes)  # the slab's nodes per axis (planes, then whole axes)
        self.images = tuple(int(a) for a in images)
        self.n_pressure = int(n_pressure)
        R = self.reach
        self.own = (slice(2 * R, 2 * R + self.nodes[0]),) + tuple(slice(R, R + n) for n in self.nodes[1:]) + (slice(None),)
        self.X, self.Y = np.zeros(self.padded), np.zeros(self.padded)
        self._bu = np.zeros(self.n_pressure)  # rows this rank does not reach stay 0

    def _pairs(self):
        """(pad, node) slices of the images, axis by axis (as :meth:`.lattice_divergence.LatticeDivergence._images`)."""
        R = self.reach
        for a in self.images:
            n = self.nodes[a]
            for pad, node in ((slice(0, R), slice(n, n + R)), (slice(n + R, n + 2 * R), slice(R, 2 * R))):
                at = [slice(None)] * len(self.padded)
                at[a] = pad
                of = list(at)
                of[a] = node
                yield tuple(at), tuple(of)

    def partial_divergence(self, u_slab: np.ndarray) -> np.ndarray:
        """B_r u_r on every pressure row (0 where this rank's planes do not reach), for this rank's
        slab ``u_slab`` (the slab layout: planes, other axes, components); a view, valid until the next call."""
        X = self.X
        X[self.own] = u_slab
        for pad, node in self._pairs():
            X[pad] = X[node]
        return self._sum_taps(X, self._bu)

    def gradient(self, p_all: np.ndarray, out: np.ndarray) -> np.ndarray:
        """out[:] = B_rᵀ p on this rank's slab, for the whole pressure vector ``p_all``."""
        Y = self.Y
        Y.fill(0.0)
        self._spread_taps(p_all, Y)
        for pad, node in reversed(list(self._pairs())):
            Y[node] += Y[pad]
        out[...] = Y[self.own]
        return out


def slab_divergence(comm, B_rows, p_lo: int, wall_cols: np.ndarray, vel_index: np.ndarray, p_index: np.ndarray,
                    shape, periodic, lo: int, hi: int):
    """This rank's :class:`SlabDivergence` and its route, or (None, why) on every rank.

    ``B_rows``: this rank's rows of B (scipy CSR, global columns: the reduced velocity, components
    interleaved), the first being global row ``p_lo``; ``wall_cols``: the walls' columns (global,
    this rank's or all); ``vel_index`` (velocity nodes, d) and ``p_index`` (pressure dofs, d): every
    global node's lattice index *in slab order* (axis 0 the slab axis; periodic indices in
    [0, n)); ``shape``: the slab layout's node counts; ``periodic``: per axis; ``lo:hi``: this
    rank's planes. Collective. The caller checks the products against B's.
    """
    d = len(shape)
    shape = np.asarray(shape, np.int64)
    per = np.asarray(periodic, bool)
    vel_index, p_index = np.asarray(vel_index, np.int64), np.asarray(p_index, np.int64)
    n_p = p_index.shape[0]
    wall = np.zeros(vel_index.shape[0] * d, bool)
    wall[np.concatenate(comm.allgather(np.asarray(wall_cols, np.int64)))] = True
    scale = comm.allreduce(float(np.abs(B_rows.data).max()) if B_rows.nnz else 0.0, op=MPI.MAX)
    # the class of a row: its pressure node's index along the wall-bounded axes
    wall_axes = np.flatnonzero(~per)
    cls_all = (np.ravel_multi_index(p_index[:, wall_axes].T, shape[wall_axes]) if wall_axes.size
               else np.zeros(n_p, np.int64))
    n_cls = int(np.prod(shape[wall_axes])) if wall_axes.size else 1
    # each rank reads the taps of the classes among its rows (one row each); the lowest rank's are kept
    mine = {}
    rows_local = np.arange(p_lo, p_lo + B_rows.shape[0])
    for c, first in zip(*np.unique(cls_all[rows_local], return_index=True)):
        r = int(rows_local[first])
        a, b = B_rows.indptr[first], B_rows.indptr[first + 1]
        cols, w = B_rows.indices[a:b], B_rows.data[a:b]
        keep = ~wall[cols] & (np.abs(w) > 1e-13 * scale)  # (round-off entries: as lattice_divergence)
        cols, w = cols[keep], w[keep]
        off = vel_index[cols // d] - p_index[r]
        for ax in np.flatnonzero(per):  # the nearest periodic image
            off[:, ax] = (off[:, ax] + shape[ax] // 2) % shape[ax] - shape[ax] // 2
        mine[int(c)] = (off, cols % d, w)
    taps = {}
    for part in comm.allgather(mine):
        for c, t in part.items():
            taps.setdefault(c, t)
    used = np.unique(cls_all)
    if not all(int(c) in taps for c in used):
        return None, "a class of pressure rows without a stencil"
    R = max(int(np.abs(t[0]).max()) if t[0].size else 0 for t in taps.values())
    planes = hi - lo
    fail = None
    if planes < 1 or planes + 2 * R > shape[0]:
        fail = f"a slab of {planes} planes with the stencil's reach {R} (the slab axis has {shape[0]} planes)"
    elif (per & (2 * R + 1 > shape)).any():
        fail = f"the stencil's reach {R} wraps a periodic axis"
    elif (p_index % 2).any():
        fail = "a pressure dof off the nodes of T_2h"
    fail = comm.allgather(fail)
    if any(fail):
        return None, next(f for f in fail if f)
    # the rows this rank's planes reach: slab-axis index q (unwrapped) in [lo - R, hi + R)
    q = p_index[:, 0]
    qu = np.full(n_p, np.iinfo(np.int64).min)
    for m in (-1, 0, 1):
        c = q + m * shape[0]
        hit = (c >= lo - R) & (c < hi + R)
        qu[hit] = c[hit]
    rows = np.flatnonzero(qu > np.iinfo(np.int64).min)
    pos = p_index[rows].copy()
    pos[:, 0] = qu[rows] - lo + R
    pos += R  # positions in the padded slab (the slab axis padded by 2R, the others by R)
    nodes = np.array([planes] + list(shape[1:]))
    padded = (int(planes + 4 * R),) + tuple(int(n + 2 * R) for n in nodes[1:]) + (d,)
    strides = np.array([int(np.prod(padded[a + 1:])) for a in range(d)])  # in doubles (components last)
    line_axis = int(np.flatnonzero(per)[-1])
    others = [a for a in range(d) if a != line_axis]
    key = np.ravel_multi_index(pos[:, others].T, [padded[a] for a in others]) if others else np.zeros(rows.size, np.int64)
    order = np.lexsort((pos[:, line_axis], key))
    counts = np.unique(key, return_counts=True)[1]
    L = int(counts[0]) if counts.size else 0
    rows, pos, key = rows[order], pos[order], key[order]
    ok = counts.size and (counts == L).all()
    if ok:
        steps = np.diff(pos[:, line_axis].reshape(-1, L), axis=1)
        ok = bool((steps == 2).all())
    if not comm.allreduce(bool(ok), op=MPI.LAND):
        return None, "the pressure rows do not fill whole lines"
    line_rows = rows.reshape(-1, L)
    first = pos.reshape(-1, L, d)[:, 0]
    line_base = (first * strides).sum(axis=1)  # (the flat offset of component 0)
    line_cls = cls_all[line_rows[:, 0]]
    # the taps by class: flat offsets, the component added
    offs, ws, start = [], [], [0]
    for c in range(n_cls):
        off, comp, w = taps.get(c, (np.zeros((0, d), np.int64), np.zeros(0, np.int64), np.zeros(0)))
        offs.append((off * strides).sum(axis=1) + comp)
        ws.append(w)
        start.append(start[-1] + w.size)
    images = [a for a in range(1, d) if per[a]]
    div = SlabDivergence(padded, R, nodes, images, line_base, line_cls, line_rows, 2 * strides[line_axis],
                         np.array(start), np.concatenate(offs), np.concatenate(ws), n_p)
    return div, f"lattice stencil in slabs ({len(taps)} classes, {div.taps} taps, reach {R}; one all-reduce)"
