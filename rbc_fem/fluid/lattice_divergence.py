"""The discrete divergence B of (2.33)-(2.34) and its transpose on a uniform lattice, by a compiled
stencil (serial).

On the lattices of :mod:`.fastsolve` the P1-iso-P2 divergence B_{ij} = -∫ q_i ∇·φ_j (q_i on T_2h,
φ_j on T_h) is invariant under a shift by one node of T_2h along the periodic axes. So every row
is one of a few stencils — one per position of its pressure node across the wall-bounded axes —
and B u at the pressure node z is Σ_t w_t u(z + δ_t) over that stencil's taps (δ_t, component).
:class:`LatticeDivergence` reads the stencils off the assembled matrix (checking that the rows of
each class agree), gathers u into a lattice-ordered buffer padded by the stencil's reach (the
periodic images included) and sums the taps in C; Bᵀ p scatters the same taps and folds the
padding back. It replaces the sparse products, which stream the matrix's 12 bytes per entry (the
64³ box: 5.1 M entries), by the taps (a few hundred numbers) and the two vectors.
"""

from __future__ import annotations

import numpy as np

from .ckernels import compiled

__all__ = ["TapKernel", "LatticeDivergence", "lattice_divergence"]

_CDEF = """
void rbc_gather_pad(const double* x, const long* idx, long n, double* out);
void rbc_fold_pad(const double* ypad, const long* idx, long n, double* y);
void rbc_div(const double* x, long nlines, long L, long stride, const long* line_base, const int* line_cls,
             const long* line_rows, const long* tap_start, const long* tap_off, const double* tap_w, double* out);
void rbc_div_t(const double* p, long nlines, long L, long stride, const long* line_base, const int* line_cls,
               const long* line_rows, const long* tap_start, const long* tap_off, const double* tap_w, double* y);
"""

_SOURCE = r"""
#include <stdlib.h>
void rbc_gather_pad(const double* x, const long* idx, long n, double* out) {
  for (long q = 0; q < n; ++q) out[q] = idx[q] >= 0 ? x[idx[q]] : 0.0;
}
void rbc_fold_pad(const double* ypad, const long* idx, long n, double* y) {
  for (long q = 0; q < n; ++q) if (idx[q] >= 0) y[idx[q]] += ypad[q];
}
/* a line: L rows along one periodic axis, `stride` apart in x; every row of it has the line's taps */
void rbc_div(const double* x, long nlines, long L, long stride, const long* line_base, const int* line_cls,
             const long* line_rows, const long* tap_start, const long* tap_off, const double* tap_w, double* out) {
  double* acc = malloc(sizeof(double) * L);
  for (long l = 0; l < nlines; ++l) {
    for (long k = 0; k < L; ++k) acc[k] = 0.0;
    const long t0 = tap_start[line_cls[l]], t1 = tap_start[line_cls[l] + 1];
    for (long t = t0; t < t1; ++t) {
      const double w = tap_w[t];
      const double* xs = x + line_base[l] + tap_off[t];
      for (long k = 0; k < L; ++k) acc[k] += w * xs[k * stride];
    }
    const long* rows = line_rows + l * L;
    for (long k = 0; k < L; ++k) out[rows[k]] = acc[k];
  }
  free(acc);
}
void rbc_div_t(const double* p, long nlines, long L, long stride, const long* line_base, const int* line_cls,
               const long* line_rows, const long* tap_start, const long* tap_off, const double* tap_w, double* y) {
  double* pl = malloc(sizeof(double) * L);
  for (long l = 0; l < nlines; ++l) {
    const long* rows = line_rows + l * L;
    for (long k = 0; k < L; ++k) pl[k] = p[rows[k]];
    const long t0 = tap_start[line_cls[l]], t1 = tap_start[line_cls[l] + 1];
    for (long t = t0; t < t1; ++t) {
      const double w = tap_w[t];
      double* ys = y + line_base[l] + tap_off[t];
      for (long k = 0; k < L; ++k) ys[k * stride] += w * pl[k];
    }
  }
  free(pl);
}
"""


def kernel_module():
    """The compiled kernel (cffi module, :func:`.ckernels.compiled`)."""
    return compiled("_rbc_fem_divergence", _SOURCE, _CDEF)


class TapKernel:
    """The line-wise tap sums of the compiled kernel on stored lines and taps (the part that
    :class:`LatticeDivergence` and :class:`.slab_divergence.SlabDivergence` share): lines of
    ``line_rows`` (L rows each, ``stride`` apart from ``line_base``), the class ``line_cls`` of each
    line, and per class the taps ``tap_start[c]:tap_start[c+1]`` of flat offsets ``tap_off`` and
    weights ``tap_w``."""

    def __init__(self, line_base, line_cls, line_rows, stride: int, tap_start, tap_off, tap_w):
        self.line_base = np.ascontiguousarray(line_base, dtype=np.int64)
        self.line_cls = np.ascontiguousarray(line_cls, dtype=np.int32)
        self.line_rows = np.ascontiguousarray(line_rows, dtype=np.int64)  # (lines, L): pressure dofs
        self.stride = int(stride)
        self.tap_start = np.ascontiguousarray(tap_start, dtype=np.int64)
        self.tap_off = np.ascontiguousarray(tap_off, dtype=np.int64)
        self.tap_w = np.ascontiguousarray(tap_w, dtype=np.float64)
        mod = kernel_module()
        self._ffi, self._lib = mod.ffi, mod.lib

    @property
    def taps(self) -> int:
        """The number of stored taps (all classes)."""
        return int(self.tap_w.size)

    def _p(self, a, kind="double*"):
        return self._ffi.cast(kind, a.ctypes.data)

    def _sum_taps(self, x: np.ndarray, out: np.ndarray) -> np.ndarray:
        """out[rows] = Σ_taps w x[base + offset] for every line's rows (rows of no line untouched)."""
        P = self._p
        self._lib.rbc_div(P(x), self.line_rows.shape[0], self.line_rows.shape[1], self.stride, P(self.line_base, "long*"),
                          P(self.line_cls, "int*"), P(self.line_rows, "long*"), P(self.tap_start, "long*"),
                          P(self.tap_off, "long*"), P(self.tap_w), P(out))
        return out

    def _spread_taps(self, p: np.ndarray, y: np.ndarray) -> np.ndarray:
        """y[base + offset] += w p[row] over every line's rows and taps (the transpose of :meth:`_sum_taps`)."""
        P = self._p
        p = np.ascontiguousarray(p, dtype=np.float64)
        self._lib.rbc_div_t(P(p), self.line_rows.shape[0], self.line_rows.shape[1], self.stride,
                            P(self.line_base, "long*"), P(self.line_cls, "int*"), P(self.line_rows, "long*"),
                            P(self.tap_start, "long*"), P(self.tap_off, "long*"), P(self.tap_w), P(y))
        return y


class LatticeDivergence(TapKernel):
    """B u and Bᵀ p by the stencils of a shift-invariant B (rows: pressure dofs, columns: the
    reduced velocity, components interleaved); built by :func:`lattice_divergence`.

    The velocity side lives in a padded lattice array ``(d, *padded)`` (components first; the
    nodes' lattice indices shifted by the reach R, the periodic axes' images in the pads):
    :meth:`mult_padded` / :meth:`mult_transpose_padded` work on it directly, :meth:`mult` and
    :meth:`mult_transpose` gather and fold the reduced vectors."""

    def __init__(self, gidx, padded, reach, nodes, periodic, line_axis, line_base, line_cls, line_rows,
                 tap_start, tap_off, tap_w, n_rows: int, n_cols: int):
        self.gidx = np.ascontiguousarray(gidx, dtype=np.int64)  # padded position -> velocity dof (-1: none)
        self.padded, self.reach = tuple(int(p) for p in padded), int(reach)
        self.nodes, self.periodic = tuple(int(n) for n in nodes), tuple(bool(p) for p in periodic)
        self.d = len(self.padded)
        # the next row of a line: 2 nodes on
        super().__init__(line_base, line_cls, line_rows, 2 * int(np.prod(self.padded[line_axis + 1:])),
                         tap_start, tap_off, tap_w)
        self.shape = (int(n_rows), int(n_cols))
        self._pad = np.empty((self.d,) + self.padded)

    def _check(self, x: np.ndarray, n: int, name: str) -> np.ndarray:
        x = np.ascontiguousarray(x, dtype=np.float64)
        if x.shape != (n,):
            raise ValueError(f"{name}: a vector of {n} values expected, got shape {x.shape}")
        return x

    def interior(self, axes_wall_interior: bool = False) -> tuple[slice, ...]:
        """The lattice's nodes within a padded array's last d axes (without the walls' node planes
        when ``axes_wall_interior``)."""
        R = self.reach
        return tuple(slice(R + w, R + n - w) for n, w in
                     zip(self.nodes, [int(axes_wall_interior and not p) for p in self.periodic]))

    def _images(self):
        """(pad, node) index pairs of the periodic images: each pad of the padded array and
        the lattice's nodes at the other end that it repeats, axis by axis."""
        R = self.reach
        for a in range(self.d):
            if self.periodic[a]:
                n = self.nodes[a]
                for pad, node in ((slice(0, R), slice(n, n + R)), (slice(n + R, n + 2 * R), slice(R, 2 * R))):
                    at = [slice(None)] * (self.d + 1)
                    at[a + 1] = pad
                    of = list(at)
                    of[a + 1] = node
                    yield tuple(at), tuple(of)

    def fill_images(self, X: np.ndarray) -> np.ndarray:
        """The periodic axes' pads of ``X`` (d, *padded) set from the lattice's other end."""
        for pad, node in self._images():
            X[pad] = X[node]
        return X

    def fold_images(self, Y: np.ndarray) -> np.ndarray:
        """The reverse of :meth:`fill_images`: the pads of ``Y`` added onto their nodes (then zero),
        the axes in reverse order."""
        for pad, node in reversed(list(self._images())):
            Y[node] += Y[pad]
            Y[pad] = 0.0
        return Y

    def mult_padded(self, X: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """B u for u in the padded layout (pads filled)."""
        return self._sum_taps(X, np.empty(self.shape[0]) if out is None else out)

    def mult_transpose_padded(self, p: np.ndarray, Y: np.ndarray) -> np.ndarray:
        """Y += Bᵀ p in the padded layout (the pads to be folded: :meth:`fold_images`)."""
        return self._spread_taps(p, Y)

    def mult(self, u: np.ndarray) -> np.ndarray:
        """B u."""
        u = self._check(u, self.shape[1], "u")
        P = self._p
        self._lib.rbc_gather_pad(P(u), P(self.gidx, "long*"), self.gidx.size, P(self._pad))
        return self.mult_padded(self._pad)

    def mult_transpose(self, p: np.ndarray) -> np.ndarray:
        """Bᵀ p."""
        p = self._check(p, self.shape[0], "p")
        pad = self._pad
        pad.fill(0.0)
        self.mult_transpose_padded(p, pad)
        y = np.zeros(self.shape[1])
        self._lib.rbc_fold_pad(self._p(pad), self._p(self.gidx, "long*"), self.gidx.size, self._p(y))
        return y


def lattice_divergence(B, vel_index: np.ndarray, p_index: np.ndarray, cells, periodic, rtol: float = 1e-12):
    """The :class:`LatticeDivergence` of the CSR matrix ``B`` (scipy) and its route, or (None, why).

    ``vel_index`` (n_nodes, d): the fine-lattice index of each reduced velocity node (dof = node·d +
    component); ``p_index`` (n_p, d): that of each pressure dof; ``cells``: T_h's cells per axis;
    ``periodic``: the periodic axes (indices there in [0, cells), elsewhere in [0, cells]). The
    stencils are read off one row per class; the products are then checked against ``B``'s on
    random vectors, and the stencil declined where they differ by more than ``rtol`` (a matrix that
    is not shift invariant, a row with a longer reach).
    """
    import scipy.sparse as sp

    B = sp.csr_matrix(B)
    vel_index, p_index = np.asarray(vel_index, np.int64), np.asarray(p_index, np.int64)
    d = vel_index.shape[1]
    cells = np.asarray(cells, np.int64)
    per = np.zeros(d, bool)
    per[list(periodic)] = True
    n_nodes = np.where(per, cells, cells + 1)  # lattice nodes per axis
    if B.shape != (p_index.shape[0], vel_index.shape[0] * d):
        return None, f"B has shape {B.shape}, the dofs give {(p_index.shape[0], vel_index.shape[0] * d)}"
    if B.nnz == 0 or not per.any():
        return None, "B has no entries" if B.nnz == 0 else "no periodic axis"
    # the class of a row: its node's index along the wall-bounded axes; one row of each
    wall_axes = np.flatnonzero(~per)
    cls_of_row = (np.ravel_multi_index(p_index[:, wall_axes].T, n_nodes[wall_axes]) if wall_axes.size
                  else np.zeros(p_index.shape[0], np.int64))
    classes, first, cls_of_row = np.unique(cls_of_row, return_index=True, return_inverse=True)
    n_cls = classes.size
    Bs = B[first]
    r_of = np.repeat(np.arange(n_cls), np.diff(Bs.indptr))
    # entries of round-off size (cancellations, 1e-17 of the largest) are stored in some rows and
    # not in others: left out, they change the products by that much
    w = Bs.data
    keep = np.abs(w) > 1e-13 * np.abs(B.data).max()
    r_of, cols, w = r_of[keep], Bs.indices[keep], w[keep]
    node, comp = cols // d, cols % d
    off = vel_index[node] - p_index[first[r_of]]
    for a in np.flatnonzero(per):  # the nearest periodic image
        off[:, a] = (off[:, a] + cells[a] // 2) % cells[a] - cells[a] // 2
    R = int(np.abs(off).max())
    if (per & (2 * R + 1 > cells)).any():
        return None, f"the stencil's reach {R} wraps a periodic axis of {cells[per].min()} cells"
    tap_order = np.lexsort((comp,) + tuple(off.T[::-1]) + (r_of,))  # by class, then offset, then component
    r_of, off, comp, w = r_of[tap_order], off[tap_order], comp[tap_order], w[tap_order]
    # the padded lattice (reach R on every axis), components first; positions outside -> -1
    P = n_nodes + 2 * R
    grids = np.meshgrid(*[np.arange(p) - R for p in P], indexing="ij")
    inside = np.ones(P, bool)
    idx = []
    for a in range(d):
        g = grids[a]
        if per[a]:
            g = g % cells[a]
        else:
            inside &= (g >= 0) & (g < n_nodes[a])
            g = np.clip(g, 0, n_nodes[a] - 1)
        idx.append(g)
    node_at = np.full(tuple(n_nodes), -1, np.int64)
    node_at[tuple(vel_index.T)] = np.arange(vel_index.shape[0])
    nd = node_at[tuple(idx)]
    nd[~inside] = -1
    gidx = np.where(nd[None] >= 0, nd[None] * d + np.arange(d).reshape((d,) + (1,) * d), -1).reshape(-1)
    ptot = int(np.prod(P))
    strides = np.array([int(np.prod(P[a + 1:])) for a in range(d)])
    # the lines of rows along the last periodic axis (every row of a line is of one class)
    line_axis = int(np.flatnonzero(per)[-1])
    L = int(cells[line_axis] // 2)
    others = [a for a in range(d) if a != line_axis]
    pc = p_index // 2  # the pressure nodes' indices on T_2h
    if L < 1 or (p_index % 2).any():
        return None, "a pressure dof off the nodes of T_2h"
    line_key = (np.ravel_multi_index(pc[:, others].T, [int(np.max(pc[:, a])) + 1 for a in others])
                if others else np.zeros(pc.shape[0], np.int64))
    order = np.lexsort((pc[:, line_axis], line_key))
    n_lines = pc.shape[0] // L
    if n_lines * L != pc.shape[0] or not (pc[order, line_axis].reshape(n_lines, L) == np.arange(L)).all():
        return None, "the pressure nodes do not fill whole lines"
    line_rows = order.reshape(n_lines, L)
    first_rows = line_rows[:, 0]
    line_base = ((p_index[first_rows] + R) * strides).sum(axis=1)
    line_cls = cls_of_row[first_rows]
    tap_off = (off * strides).sum(axis=1) + comp * ptot
    tap_start = np.concatenate([[0], np.cumsum(np.bincount(r_of, minlength=n_cls))])
    div = LatticeDivergence(gidx, P, R, n_nodes, per, line_axis, line_base, line_cls, line_rows, tap_start,
                            tap_off, w, B.shape[0], B.shape[1])
    rng = np.random.default_rng(5)
    for _ in range(2):
        u, p = rng.standard_normal(B.shape[1]), rng.standard_normal(B.shape[0])
        for got, ref in ((div.mult(u), B @ u), (div.mult_transpose(p), B.T @ p)):
            err = np.abs(got - ref).max() / np.abs(ref).max()
            if not err <= rtol:
                return None, f"the stencil differs from the sparse product by {err:.1e}"
    return div, f"lattice stencil ({n_cls} classes, {div.taps} taps, reach {R})"
