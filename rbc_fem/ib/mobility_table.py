"""An approximate mobility from a few fluid solves: the lattice Green's function, tabulated.

M = J A⁻¹ Jᵀ couples membrane points a, b by the velocity at X_a that a unit force at X_b produces
in one homogeneous step. Along periodic axes without obstacles A⁻¹ commutes with lattice
translations, and Peskin's kernel makes spreading and interpolation nearly invariant under
sub-lattice shifts (Σ_j φ(r-j)² = 3/8 for every r), so M_ab ≈ g(X_a - X_b; σ(X_b)) with

    g(r; σ)[c, e] = (J A⁻¹ Jᵀ e_e at the source node x_σ)(x_σ + r)_c,

the interpolated response to a unit force at a lattice node x_σ. Along axes without that symmetry
(walls, and every axis near obstacles) g depends on where the source is: :class:`TabulatedMobility`
takes the d responses of a source node on a coarse grid of such positions (every ``stride``
nodes, built when a membrane point first needs it) and interpolates multilinearly between them.
Each source's responses are interpolated exactly at the lattice offsets (φ at the integer offsets
is (¼, ½, ¼)) for the far field and at the half offsets too ((2-√2)/8, (2+√2)/8, (2+√2)/8,
(2-√2)/8) within ``near`` spacings, then looked up multilinearly at the pairs' separations
(minimum image along periodic axes).

It is the preconditioner of :class:`.mobility.KrylovMobility` where the exact block is out of
reach (3D footprints of 10⁴ dofs): d solves per source position instead of d·n per column build,
and none per rebuild. Measurements: ``docs/semi_implicit.md``.
"""

from __future__ import annotations

import numpy as np

from .._dolfinx import MPI
from .delta import peskin4

__all__ = ["TabulatedMobility", "half_lattice_filter", "node_filter", "near_kernel"]

#: the near sum of :meth:`TabulatedMobility._near` in 3D, compiled (:func:`rbc_fem.fluid.ckernels.compiled`):
#: per pair, per class combination of the three axes with no zero correlation, the 7³ window terms
#: w = c₀(i) c₁(j) c₂(k) times the class table's 9 entries at the pair's shift + (i, j, k) − 3
_NEAR_SOURCE = r"""
static int zero7(const double *w) {
    for (int i = 0; i < 7; ++i) if (w[i] != 0.0) return 0;
    return 1;
}
void rbc_near3(long m, long n0, long n1, long n2, const double *c0, const double *c1, const double *c2,
               const long *k0, const long *k1, const long *k2, const long *lut, long l1, long l2,
               const long *shift, long W, const double *T, double *out)
{
    const long S = 2 * W + 1, S3 = S * S * S;
    for (long p = 0; p < m; ++p) {
        double acc[9] = {0, 0, 0, 0, 0, 0, 0, 0, 0};
        const long s0 = shift[3 * p] + W - 3, s1 = shift[3 * p + 1] + W - 3, s2 = shift[3 * p + 2] + W - 3;
        for (long a = 0; a < n0; ++a) {
            const double *w0 = c0 + (p * n0 + a) * 7;
            if (zero7(w0)) continue;
            for (long b = 0; b < n1; ++b) {
                const double *w1 = c1 + (p * n1 + b) * 7;
                if (zero7(w1)) continue;
                for (long c = 0; c < n2; ++c) {
                    const double *w2 = c2 + (p * n2 + c) * 7;
                    if (zero7(w2)) continue;
                    const long t = lut[(k0[p * n0 + a] * l1 + k1[p * n1 + b]) * l2 + k2[p * n2 + c]];
                    const double *Tt = T + t * S3 * 9;
                    for (int i = 0; i < 7; ++i) {
                        if (w0[i] == 0.0) continue;
                        for (int j = 0; j < 7; ++j) {
                            const double wij = w0[i] * w1[j];
                            if (wij == 0.0) continue;
                            const double *g = Tt + (((s0 + i) * S + (s1 + j)) * S + s2) * 9;
                            for (int k = 0; k < 7; ++k) {
                                const double w = wij * w2[k];
                                for (int e = 0; e < 9; ++e) acc[e] += w * g[9 * k + e];
                            }
                        }
                    }
                }
            }
        }
        for (int e = 0; e < 9; ++e) out[9 * p + e] = acc[e];
    }
}
/* the far pairs: multilinear interpolation of a node-to-node table (n0, n1, n2, 9) at fractional
   indices q (p, 3), wrapped along periodic axes, zero outside along the others (_multilinear) */
void rbc_multilinear3(long np_, const double *q, const long *shape, const int *periodic,
                      const double *table, double *out)
{
    for (long p = 0; p < np_; ++p) {
        long base[3]; double t[3];
        for (int a = 0; a < 3; ++a) {
            const double f = __builtin_floor(q[3 * p + a]);
            base[a] = (long) f;
            t[a] = q[3 * p + a] - f;
        }
        double acc[9] = {0, 0, 0, 0, 0, 0, 0, 0, 0};
        for (int corner = 0; corner < 8; ++corner) {
            double w = 1.0;
            long flat = 0;
            int outside = 0;
            for (int a = 0; a < 3; ++a) {
                const int up = (corner >> (2 - a)) & 1;
                long i = base[a] + up;
                w *= up ? t[a] : 1.0 - t[a];
                if (periodic[a]) {
                    i %= shape[a];
                    if (i < 0) i += shape[a];
                } else if (i < 0 || i >= shape[a]) {
                    outside = 1;
                }
                flat = flat * shape[a] + i;
            }
            if (outside) continue;
            for (int e = 0; e < 9; ++e) acc[e] += w * table[9 * flat + e];
        }
        for (int e = 0; e < 9; ++e) out[9 * p + e] = acc[e];
    }
}
"""
_NEAR_CDEF = """void rbc_near3(long m, long n0, long n1, long n2, const double *c0, const double *c1, const double *c2,
               const long *k0, const long *k1, const long *k2, const long *lut, long l1, long l2,
               const long *shift, long W, const double *T, double *out);
void rbc_multilinear3(long np_, const double *q, const long *shape, const int *periodic,
                      const double *table, double *out);"""


def near_kernel():
    """The compiled 3D near sum (a cffi module, built into the cache on first use), or None with
    the reason where it cannot be built (no compiler, unwritable cache): numpy then sums."""
    global _NEAR_MODULE
    if _NEAR_MODULE is None:
        try:
            from ..fluid.ckernels import compiled

            _NEAR_MODULE = (compiled("_rbc_fem_near_table", _NEAR_SOURCE, _NEAR_CDEF), "")
        except Exception as exc:  # (the numpy sum is the same sum)
            _NEAR_MODULE = (None, f"{type(exc).__name__}: {exc}")
    return _NEAR_MODULE


_NEAR_MODULE = None

_S2 = np.sqrt(2.0)
#: φ of (2.68) at the integer offsets -1, 0, 1 and at the half offsets -3/2, -1/2, 1/2, 3/2
_PHI_NODE = np.array([0.25, 0.5, 0.25])
_PHI_HALF = np.array([2.0 - _S2, 2.0 + _S2, 2.0 + _S2, 2.0 - _S2]) / 8.0
#: the correlation of the node weights (¼, ½, ¼) with themselves: two points on nodes
_PAIR_NODE = np.array([1.0, 4.0, 6.0, 4.0, 1.0]) / 16.0
#: the diagonal sums of a 4 × 4 outer product, k = i - j + 3 (the 1D stencil correlation)
_DIAGONALS = np.zeros((16, 7))
for _i in range(4):
    for _j in range(4):
        _DIAGONALS[_i * 4 + _j, _i - _j + 3] = 1.0


def _taps(f: np.ndarray, weights: np.ndarray, offsets, periodic: bool, count: int) -> np.ndarray:
    """Σ_k w_k f[i + o_k] along axis 0 for i < count (periodic: wrapped; else zero beyond the ends)."""
    if periodic:
        return sum(w * np.roll(f, -o, axis=0)[:count] for w, o in zip(weights, offsets))
    pad = np.concatenate([np.zeros((2, *f.shape[1:])), f, np.zeros((2, *f.shape[1:]))])
    return sum(w * pad[2 + o:2 + o + count] for w, o in zip(weights, offsets))


def node_filter(f: np.ndarray, axis: int, periodic: bool) -> np.ndarray:
    """Peskin interpolation of a lattice field ``f`` along ``axis`` at its own nodes."""
    g = np.moveaxis(f, axis, 0)
    return np.moveaxis(_taps(g, _PHI_NODE, (-1, 0, 1), periodic, g.shape[0]), 0, axis)


def half_lattice_filter(f: np.ndarray, axis: int, periodic: bool) -> np.ndarray:
    """Peskin interpolation of a lattice field ``f`` along ``axis`` at the nodes and the half
    offsets, interleaved: index 2i is node i, 2i+1 the point i + ½. Periodic (n nodes): 2n values;
    between walls (n nodes, the kernel's taps beyond them dropped as the coupling drops them):
    2n - 1 values."""
    g = np.moveaxis(f, axis, 0)
    n = g.shape[0]
    node = _taps(g, _PHI_NODE, (-1, 0, 1), periodic, n)
    half = _taps(g, _PHI_HALF, (-1, 0, 1, 2), periodic, n if periodic else n - 1)
    out = np.empty((node.shape[0] + half.shape[0], *g.shape[1:]))
    out[0::2], out[1::2] = node, half
    return np.moveaxis(out, 0, axis)


def _multilinear(table: np.ndarray, q: np.ndarray, periodic: np.ndarray) -> np.ndarray:
    """Multilinear interpolation of ``table`` (*shape, m) at fractional indices q (p, d): (p, m);
    wrapped along periodic axes, zero outside along the others."""
    shape = np.array(table.shape[:-1])
    d = shape.size
    flat = table.reshape(-1, table.shape[-1])
    strides = np.array([int(np.prod(shape[a + 1:])) for a in range(d)], dtype=np.int64)
    base = np.floor(q).astype(np.int64)
    t = q - base
    out = np.zeros((q.shape[0], table.shape[-1]))
    for corner in np.ndindex(*([2] * d)):
        idx = base + np.array(corner)
        w = np.prod(np.where(np.array(corner) == 1, t, 1.0 - t), axis=1)
        for a in range(d):
            if periodic[a]:
                idx[:, a] %= shape[a]
            else:
                w = np.where((idx[:, a] >= 0) & (idx[:, a] < shape[a]), w, 0.0)
                idx[:, a] = np.clip(idx[:, a], 0, shape[a] - 1)
        out += w[:, None] * flat[idx @ strides]
    return out


class TabulatedMobility:
    """M̃ ≈ J A⁻¹ Jᵀ from tabulated responses G to unit loads at single lattice nodes.

    A source class is a node's parity along the translation-invariant axes (the pressure lattice
    T_2h repeats every two nodes) and its index along the others (``invariant`` false: walls, and
    every axis with obstacles). Near pairs (stencil bases at most ``near`` nodes apart) are summed
    exactly, Σ_{p ∈ S_a, q ∈ S_b} w_a(p) w_b(q) G_class(q)(p - q), from the raw responses of the
    classes of S_b's nodes; far pairs from the node-to-node table of the sources every ``stride``
    nodes along the non-invariant axes, multilinear in the separation and in the source position.
    Tables are taken (d solves each) on first use and kept. ``matrix(X)``: M̃ (symmetrised)."""

    op: object  # the shared Mobility (fluid step, coupling, product count)
    stride: int  # far-field source spacing (nodes) along the axes without translation invariance
    near: int  # pairs whose stencil bases are at most this many nodes apart are summed exactly
    invariant: np.ndarray  # (d,) axes along which A⁻¹ is translation invariant
    tables: dict  # class key (d,) -> raw window of G, (d·d, (2 near + 7)^d)
    far_tables: dict  # class key (d,) -> node-to-node table, (*grid, d·d)
    terms: int  # window terms summed by the last matrix() (its cost: see KrylovMobility)
    max_classes: int  # the most near-field source classes one membrane may need (sets near_stride)
    near_stride: int  # near-field classes along the non-invariant axes every this many nodes (1: exact)
    compiled: bool  # the 3D near sums by the compiled kernel (:func:`near_kernel`), else numpy
    _packed: tuple | None  # (keys, tables (n, S³, d·d), class look-up) for the kernel, while no table is added
    __slots__ = tuple(__annotations__)
    #: the most entries of M̃ for which several ranks share its far pairs (one Allreduce of M̃)
    MAX_SHARED = 2**24

    def __init__(self, op, invariant_axes: np.ndarray | None = None, stride: int = 2, near: int = 4,
                 max_classes: int = 160):
        if stride < 1 or near < 1 or max_classes < 1:
            raise ValueError(f"stride = {stride!r}, near = {near!r}, max_classes = {max_classes!r}; accepted: "
                             "stride >= 1, near >= 1 (lattice spacings), max_classes >= 1")
        self.op, self.stride, self.near, self.max_classes = op, int(stride), int(near), int(max_classes)
        self.near_stride = 0  # set by the first matrix(): the membrane's extent against max_classes
        cp = op.coupling
        self.invariant = (np.asarray(cp.periodic, dtype=bool).copy() if invariant_axes is None
                          else np.asarray(invariant_axes, dtype=bool))
        self.tables, self.far_tables, self.terms = {}, {}, 0
        self.compiled, self._packed = op.coupling.d == 3 and near_kernel()[0] is not None, None

    @property
    def builds(self) -> int:
        """Source classes taken (d fluid solves each)."""
        return len(self.tables)

    def sources(self) -> np.ndarray:
        """The class keys held, (builds, d), far ones flagged by a last column of 1, after a first
        row holding ``near_stride``: for checkpoints."""
        d = self.op.coupling.d
        rows = [(self.near_stride, *([-1] * d))] + [(*k, int(k in self.far_tables)) for k in sorted(self.tables)]
        return np.array(rows, dtype=np.int64).reshape(-1, d + 1)

    def restore(self, rows: np.ndarray) -> None:
        """Take again the tables of :meth:`sources` (d solves each)."""
        rows = np.asarray(rows, dtype=np.int64).reshape(-1, self.op.coupling.d + 1)
        if rows.shape[0]:
            self.near_stride = int(rows[0, 0])
        for row in rows[1:]:
            key = tuple(int(v) for v in row[:-1])
            if key not in self.tables or (row[-1] and key not in self.far_tables):
                self.build(key, far=bool(row[-1]))

    # -- the tables ------------------------------------------------------------------------------
    def build(self, key: tuple[int, ...], far: bool = False) -> None:
        """The d homogeneous responses G to unit loads at the source node ``key`` (a lattice index:
        along the invariant axes 0 or 1, the parity): kept raw within ``near`` + 3 nodes and, with
        ``far``, filtered by the kernels' node-to-node correlation (1, 4, 6, 4, 1)/16 per axis (the
        mobility of two points on nodes) on the whole lattice."""
        op, cp, d = self.op, self.op.coupling, self.op.coupling.d
        src = np.asarray(key, dtype=np.int64)
        flat = np.empty(cp.n_local_nodes, dtype=np.int64)
        have = cp.lookup >= 0
        flat[cp.lookup[have]] = np.nonzero(have)[0]
        node = int(cp.lookup[np.ravel_multi_index(src, cp.grid)])  # -1 where another rank owns it
        load, resp = op.fluid.sys.new_velocity(), op.fluid.sys.new_velocity()
        W = self.near + 3
        table = np.empty((d, d, *cp.grid)) if far else None
        raw = np.empty((d, d, *([2 * W + 1] * d)))
        for e in range(d):
            load.zeroEntries()
            if node >= 0:
                load.array[node * d + e] = 1.0
            op.fluid.homogeneous_response(load, resp)
            op.products += 1
            local = np.zeros((int(np.prod(cp.grid)), d))
            local[flat] = resp.getArray(readonly=True).reshape(-1, d)
            full = np.empty_like(local)
            cp.comm.Allreduce(local, full, op=MPI.SUM)
            G = np.moveaxis(full.reshape(*cp.grid, d), -1, 0)  # (d_target, *grid)
            if far:
                f = G
                for a in range(d):
                    f = np.moveaxis(_taps(np.moveaxis(f, a + 1, 0), _PAIR_NODE, (-2, -1, 0, 1, 2),
                                          bool(cp.periodic[a]), f.shape[a + 1]), 0, a + 1)
                table[:, e] = f
            win = G  # the offsets -W..W of the source (wrapped along periodic axes, zero beyond walls)
            for a in range(d):
                idx = src[a] + np.arange(-W, W + 1)
                n = win.shape[a + 1]
                if cp.periodic[a]:
                    win = np.take(win, idx % n, axis=a + 1)
                else:
                    mask = ((idx >= 0) & (idx < n)).reshape([-1 if b == a + 1 else 1 for b in range(d + 1)])
                    win = np.where(mask, np.take(win, np.clip(idx, 0, n - 1), axis=a + 1), 0.0)
            raw[:, e] = win
        self.tables[tuple(int(k) for k in key)] = raw.reshape(d * d, -1)
        if far:
            # (each node's d·d entries together: the far pairs' look-ups read one cache line per corner)
            self.far_tables[tuple(int(k) for k in key)] = np.ascontiguousarray(np.moveaxis(table.reshape(d * d, *cp.grid), 0, -1))

    # -- the matrix ------------------------------------------------------------------------------
    def _far_corners(self, sb: np.ndarray):
        """For source positions sb (p, d) in lattice coordinates: the far tables' class keys and
        the weights of the multilinear interpolation over the sources every ``stride`` nodes
        along the non-invariant axes (clipped to 2 nodes inside the walls)."""
        cp = self.op.coupling
        axes = np.nonzero(~self.invariant)[0]
        key0 = np.zeros(cp.d, dtype=np.int64)
        if axes.size == 0:
            return [(tuple(key0), np.ones(sb.shape[0]))]
        lo = np.array([0 if cp.periodic[a] else 2 for a in axes])
        hi = np.array([cp.grid[a] if cp.periodic[a] else cp.grid[a] - 3 for a in axes])
        sig = np.clip(sb[:, axes], lo, hi) / self.stride
        base = np.floor(sig).astype(np.int64)
        t = sig - base
        out = {}
        for corner in np.ndindex(*([2] * axes.size)):
            k = (base + np.array(corner)) * self.stride
            for j, a in enumerate(axes):
                k[:, j] = k[:, j] % cp.grid[a] if cp.periodic[a] else np.clip(k[:, j], lo[j], hi[j])
            w = np.prod(np.where(np.array(corner) == 1, t, 1.0 - t), axis=1)
            dims = [cp.grid[a] for a in axes]
            uniq, group = np.unique(np.ravel_multi_index(tuple(k.T), dims), return_inverse=True)
            for g, kv in enumerate(np.array(np.unravel_index(uniq, dims)).T):
                sel = group == g
                key = key0.copy()
                key[axes] = kv
                acc = out.setdefault(tuple(int(v) for v in key), np.zeros(sb.shape[0]))
                acc[sel] += w[sel]
        return list(out.items())

    def _near(self, sa: np.ndarray, sb: np.ndarray, shift: np.ndarray, keys_only: bool = False):
        """Σ_{p ∈ S_a, q ∈ S_b} w_a(p) w_b(q) G_class(q)(p - q) for point pairs (lattice coordinates
        sa, sb (m, d)) whose stencil bases are ``shift`` nodes apart (min image). Per axis, the
        correlation c_v(k) = Σ_{i - j = k, class(q_j) = v} φ_a(i) φ_b(j), k = -3..3, split by the
        class v of the source node q_j (2 parities along invariant axes, 4 indices along the
        others); then 7^d window terms per pair and class combination (in 3D by the compiled
        kernel, :func:`near_kernel`, where it built). ``keys_only``: the set of source classes the
        sum needs, nothing summed (the kernel weights are non-negative, so a combination's weights
        vanish exactly where one axis's correlation does)."""
        cp, d = self.op.coupling, sa.shape[1]
        W = self.near + 3
        m = sa.shape[0]
        offs = np.arange(-1, 3)
        corr, cls = [], []  # per axis: (m, n_class, 7) and the classes' node indices (m, n_class)
        for ax in range(d):
            ba, bb = np.floor(sa[:, ax]).astype(np.int64), np.floor(sb[:, ax]).astype(np.int64)
            pa = peskin4(sa[:, ax, None] - (ba[:, None] + offs))  # (m, 4)
            pb = peskin4(sb[:, ax, None] - (bb[:, None] + offs))
            q = bb[:, None] + offs  # the source nodes along this axis
            if not cp.periodic[ax]:
                pb = np.where((q >= 0) & (q < cp.grid[ax]), pb, 0.0)
            outer = pa[:, :, None] * pb[:, None, :]  # (m, i, j)
            if self.invariant[ax]:
                par = q % 2  # (m, 4)
                c = np.stack([(outer * (par == v)[:, None, :]).reshape(m, 16) @ _DIAGONALS for v in (0, 1)], 1)
                corr.append(c)
                cls.append(np.broadcast_to(np.array([0, 1]), (m, 2)))
            else:
                c = np.stack([(outer * (np.arange(4) == j)[None, None, :]).reshape(m, 16) @ _DIAGONALS
                              for j in range(4)], 1)
                corr.append(c)
                ns = self.near_stride
                qc = ns * np.rint(q / ns).astype(np.int64)  # the class: the nearest node of the near grid
                cls.append(qc % cp.grid[ax] if cp.periodic[ax] else np.clip(qc, 0, ns * ((cp.grid[ax] - 1) // ns)))
        nonzero = [np.abs(c).max(axis=2) > 0 for c in corr]  # (m, n_class) per axis
        if self.compiled and not keys_only:
            for kt in self._missing(corr, cls, nonzero):
                self.build(kt, far=self._is_far_key(kt))
            self.terms += m * int(np.prod([c.shape[1] for c in corr])) * 7 ** d
            return self._near_compiled(corr, cls, shift)
        if keys_only:
            return self._needed(corr, cls, nonzero)
        self.terms += m * int(np.prod([c.shape[1] for c in corr])) * 7 ** d
        k = np.stack(np.meshgrid(*([np.arange(-3, 4)] * d), indexing="ij"), -1).reshape(-1, d)
        flat = np.ravel_multi_index(np.moveaxis(shift[:, None, :] + k[None, :, :] + W, -1, 0), [2 * W + 1] * d)
        out = np.zeros((m, d * d))
        for combo in np.ndindex(*[c.shape[1] for c in corr]):
            weights = corr[0][:, combo[0]]
            for ax in range(1, d):
                weights = (weights[:, :, None] * corr[ax][:, combo[ax]][:, None, :]).reshape(m, -1)
            keys = np.stack([cls[ax][:, combo[ax]] for ax in range(d)], 1)
            live = np.flatnonzero(np.logical_and.reduce([nonzero[ax][:, combo[ax]] for ax in range(d)]))
            uniq, group = np.unique(keys[live], axis=0, return_inverse=True)
            order = np.argsort(group, kind="stable")
            bounds = np.searchsorted(group[order], np.arange(uniq.shape[0] + 1))
            for g, key in enumerate(uniq):
                sel = live[order[bounds[g]:bounds[g + 1]]]
                kt = tuple(int(v) for v in key)
                if kt not in self.tables:
                    self.build(kt, far=self._is_far_key(kt))
                out[sel] += np.einsum("mk,cmk->mc", weights[sel], self.tables[kt][:, flat[sel]])
        return out

    def _class_dims(self) -> np.ndarray:
        """The range of the class values per axis: 2 parities along invariant axes, the nodes along the others."""
        return np.where(self.invariant, 2, np.asarray(self.op.coupling.grid, dtype=np.int64))

    def _pack(self) -> tuple:
        """The class tables stacked for the kernel, (n, S³, d·d), and the look-up from a class key
        (flat over :meth:`_class_dims`) to its row (-1: not held); rebuilt when tables were added."""
        if self._packed is None or len(self._packed[0]) != len(self.tables):
            keys = sorted(self.tables)
            dims = self._class_dims()
            T = np.ascontiguousarray(np.stack([self.tables[k].T for k in keys]))
            lut = np.full(int(np.prod(dims)), -1, dtype=np.int64)
            lut[np.ravel_multi_index(np.array(keys).T, dims)] = np.arange(len(keys))
            self._packed = (keys, T, lut, dims)
        return self._packed

    @staticmethod
    def _needed(corr: list, cls: list, nonzero: list) -> set:
        """The source classes whose correlations are not all zero for some pair."""
        need = set()
        for combo in np.ndindex(*[c.shape[1] for c in corr]):
            live = np.logical_and.reduce([nonzero[ax][:, combo[ax]] for ax in range(len(corr))])
            keys = np.stack([cls[ax][live, combo[ax]] for ax in range(len(corr))], 1)
            need.update(tuple(int(v) for v in key) for key in np.unique(keys, axis=0))
        return need

    def _missing(self, corr: list, cls: list, nonzero: list) -> list:
        """The source classes that a near sum needs and that are not held yet (sorted): through the
        packed look-up once tables are held (no row-wise unique), else :meth:`_needed`."""
        if not self.tables:
            return sorted(self._needed(corr, cls, nonzero))
        _, _, lut, dims = self._pack()
        need = set()
        for combo in np.ndindex(*[c.shape[1] for c in corr]):
            live = np.logical_and.reduce([nonzero[ax][:, combo[ax]] for ax in range(len(corr))])
            flat = np.ravel_multi_index(tuple(cls[ax][live, combo[ax]] for ax in range(len(corr))), dims)
            gone = flat[lut[flat] < 0]
            need.update(tuple(int(v) for v in np.unravel_index(f, dims)) for f in np.unique(gone))
        return sorted(need)

    def _near_compiled(self, corr: list, cls: list, shift: np.ndarray) -> np.ndarray:
        """:meth:`_near`'s sum by the compiled kernel (3D; every class table it needs held)."""
        _, T, lut, dims = self._pack()
        mod = near_kernel()[0]
        ffi = mod.ffi
        m = shift.shape[0]
        c = [np.ascontiguousarray(x, dtype=np.float64) for x in corr]
        k = [np.ascontiguousarray(x, dtype=np.int64) for x in cls]
        sh = np.ascontiguousarray(shift, dtype=np.int64)
        out = np.empty((m, 9))
        dp = lambda a: ffi.cast("double *", a.ctypes.data)  # noqa: E731
        lp = lambda a: ffi.cast("long *", a.ctypes.data)  # noqa: E731
        mod.lib.rbc_near3(m, c[0].shape[1], c[1].shape[1], c[2].shape[1], dp(c[0]), dp(c[1]), dp(c[2]),
                          lp(k[0]), lp(k[1]), lp(k[2]), lp(lut), int(dims[1]), int(dims[2]), lp(sh),
                          self.near + 3, dp(T), dp(out))
        return out

    def _far_values(self, table: np.ndarray, q: np.ndarray) -> np.ndarray:
        """:func:`_multilinear` of a far table at fractional indices q, by the compiled kernel in 3D."""
        if not self.compiled:
            return _multilinear(table, q, self.op.coupling.periodic)
        mod = near_kernel()[0]
        ffi = mod.ffi
        q = np.ascontiguousarray(q, dtype=np.float64)
        shape = np.ascontiguousarray(table.shape[:-1], dtype=np.int64)
        per = np.ascontiguousarray(self.op.coupling.periodic, dtype=np.int32)
        tab = np.ascontiguousarray(table, dtype=np.float64)
        out = np.empty((q.shape[0], 9))
        mod.lib.rbc_multilinear3(q.shape[0], ffi.cast("double *", q.ctypes.data), ffi.cast("long *", shape.ctypes.data),
                                 ffi.cast("int *", per.ctypes.data), ffi.cast("double *", tab.ctypes.data),
                                 ffi.cast("double *", out.ctypes.data))
        return out

    def choose_near_stride(self, s: np.ndarray) -> int:
        """The smallest near-field class spacing along the non-invariant axes at which the membrane
        (lattice coordinates s), widened by its stencils and a margin of 4 nodes for its motion,
        needs at most ``max_classes`` classes (1 along one wall axis for a level-2 to 4 cell in the
        20 µm box: exact; coarser in a duct, and with obstacles, where every axis counts)."""
        axes = ~self.invariant
        extent = np.ptp(s, axis=0)[axes] + 8.0
        parities = 2 ** int(self.invariant.sum())
        ns = 1
        while parities * np.prod(np.ceil(extent / ns)) > self.max_classes and ns < 64:
            ns += 1
        return ns

    def _is_far_key(self, key: tuple[int, ...]) -> bool:
        k = np.asarray(key)
        return bool(np.all(k[self.invariant] == 0) and np.all(k[~self.invariant] % self.stride == 0))

    def matrix(self, X: np.ndarray, chunk: int = 50_000, near_chunk: int = 4_000) -> np.ndarray:
        """M̃ (d·n)², M̃[a·d + c, b·d + e] ≈ M_ab[c, e] for a unit force at X_b: near pairs summed
        exactly (:meth:`_near`), the others from the far tables; symmetrised."""
        cp, d = self.op.coupling, self.op.coupling.d
        n = X.shape[0]
        h = np.broadcast_to(np.asarray(cp.h, dtype=float), (d,))
        s = (X - cp.origin) / h  # lattice coordinates
        if not self.near_stride:
            self.near_stride = self.choose_near_stride(s)
        base = np.floor(s).astype(np.int64)
        out = np.zeros((n * n, d * d))
        near_pairs, near_shift, self.terms = [], [], 0
        comm = cp.comm
        # several ranks share the far pairs too where the whole matrix is small enough to sum
        # (level 3: 5 M entries; level 4's 85 M stay replicated)
        mine = slice(comm.rank, None, comm.size) if 1 < comm.size and out.size <= self.MAX_SHARED else slice(None)
        for c0 in range(0, n * n, chunk):
            pairs = np.arange(c0, min(c0 + chunk, n * n))
            a, b = np.divmod(pairs, n)
            r, shift = s[a] - s[b], base[a] - base[b]
            for ax in range(d):
                if cp.periodic[ax]:
                    wrap = np.rint(shift[:, ax] / cp.grid[ax]).astype(np.int64) * cp.grid[ax]
                    r[:, ax] -= wrap
                    shift[:, ax] -= wrap
            close = np.all(np.abs(shift) <= self.near, axis=1)
            near_pairs.append(pairs[close])
            near_shift.append(shift[close])
            far = np.flatnonzero(~close)
            if far.size:
                sub = far[mine]  # (each pair's terms in the same order as on one rank)
                for key, w in self._far_corners(s[b[far]]):
                    if key not in self.far_tables:
                        self.build(key, far=True)
                    src = np.asarray(key, dtype=float)
                    out[pairs[sub]] += w[mine, None] * self._far_values(self.far_tables[key], src + r[sub])
        pairs, shift = np.concatenate(near_pairs), np.concatenate(near_shift)
        if mine != slice(None):  # each far pair on one rank, zero on the others (and every near pair zero)
            comm.Allreduce(MPI.IN_PLACE, out, op=MPI.SUM)
        chunks = list(range(0, pairs.size, near_chunk))  # (the 7^d window terms of each near pair: ~25 kB)
        if comm.size > 1:  # the ranks share the near sums: their tables first, taken together
            need = set()
            for c0 in chunks:
                a, b = np.divmod(pairs[c0:c0 + near_chunk], n)
                need |= self._near(s[a], s[b], shift[c0:c0 + near_chunk], keys_only=True)
            for kt in sorted(need - set(self.tables)):
                self.build(kt, far=self._is_far_key(kt))
            chunks = chunks[comm.rank::comm.size]
            near = np.zeros((pairs.size, d * d))
        for c0 in chunks:
            p, sh = pairs[c0:c0 + near_chunk], shift[c0:c0 + near_chunk]
            a, b = np.divmod(p, n)
            values = self._near(s[a], s[b], sh)
            if comm.size > 1:
                near[c0:c0 + p.size] = values
            else:
                out[p] = values
        if comm.size > 1:  # each pair summed on one rank, zero on the others: the sum is exact
            comm.Allreduce(MPI.IN_PLACE, near, op=MPI.SUM)
            out[pairs] = near
            self.terms = comm.allreduce(self.terms)
        M = out.reshape(n, n, d, d).transpose(0, 2, 1, 3).reshape(n * d, n * d)
        del out
        np.add(M, M.T, out=M)  # (numpy buffers the overlapping operand: one temporary, not three)
        M *= 0.5
        return M
