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

__all__ = ["TabulatedMobility", "half_lattice_filter", "node_filter"]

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
    """Multilinear interpolation of ``table`` (m, *shape) at fractional indices q (p, d): (p, m);
    wrapped along periodic axes, zero outside along the others."""
    shape = np.array(table.shape[1:])
    d = shape.size
    flat = table.reshape(table.shape[0], -1)
    strides = np.array([int(np.prod(shape[a + 1:])) for a in range(d)], dtype=np.int64)
    base = np.floor(q).astype(np.int64)
    t = q - base
    out = np.zeros((q.shape[0], table.shape[0]))
    for corner in np.ndindex(*([2] * d)):
        idx = base + np.array(corner)
        w = np.prod(np.where(np.array(corner) == 1, t, 1.0 - t), axis=1)
        for a in range(d):
            if periodic[a]:
                idx[:, a] %= shape[a]
            else:
                w = np.where((idx[:, a] >= 0) & (idx[:, a] < shape[a]), w, 0.0)
                idx[:, a] = np.clip(idx[:, a], 0, shape[a] - 1)
        out += w[:, None] * flat[:, idx @ strides].T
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
    far_tables: dict  # class key (d,) -> node-to-node table, (d·d, *grid)
    terms: int  # window terms summed by the last matrix() (its cost: see KrylovMobility)
    max_classes: int  # the most near-field source classes one membrane may need (sets near_stride)
    near_stride: int  # near-field classes along the non-invariant axes every this many nodes (1: exact)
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
            self.far_tables[tuple(int(k) for k in key)] = table.reshape(d * d, *cp.grid)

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
            for kv in np.unique(k, axis=0):
                sel = np.all(k == kv, axis=1)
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
        others); then 7^d window terms per pair and class combination. ``keys_only``: the set of
        source classes the sum needs, nothing summed (the kernel weights are non-negative, so a
        combination's weights vanish exactly where one axis's correlation does)."""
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
        if keys_only:
            need = set()
            for combo in np.ndindex(*[c.shape[1] for c in corr]):
                live = np.logical_and.reduce([nonzero[ax][:, combo[ax]] for ax in range(d)])
                keys = np.stack([cls[ax][live, combo[ax]] for ax in range(d)], 1)
                need.update(tuple(int(v) for v in key) for key in np.unique(keys, axis=0))
            return need
        k = np.stack(np.meshgrid(*([np.arange(-3, 4)] * d), indexing="ij"), -1).reshape(-1, d)
        flat = np.ravel_multi_index(np.moveaxis(shift[:, None, :] + k[None, :, :] + W, -1, 0), [2 * W + 1] * d)
        out = np.zeros((m, d * d))
        self.terms += m * int(np.prod([c.shape[1] for c in corr])) * k.shape[0]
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
                    out[pairs[sub]] += w[mine, None] * _multilinear(self.far_tables[key], src + r[sub], cp.periodic)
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
