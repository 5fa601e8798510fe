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

__all__ = ["TabulatedMobility", "half_lattice_filter", "node_filter"]

_S2 = np.sqrt(2.0)
#: φ of (2.68) at the integer offsets -1, 0, 1 and at the half offsets -3/2, -1/2, 1/2, 3/2
_PHI_NODE = np.array([0.25, 0.5, 0.25])
_PHI_HALF = np.array([2.0 - _S2, 2.0 + _S2, 2.0 + _S2, 2.0 - _S2]) / 8.0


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
    """M̃ ≈ J A⁻¹ Jᵀ from tabulated responses to unit forces at lattice nodes.

    ``matrix(X)`` is M̃ on the d·n membrane dofs (symmetrised); the source positions it needs are
    taken (d solves each) on first use and kept. ``invariant``: the axes along which A⁻¹ is
    translation invariant (periodic axes without obstacles); along the others the sources lie
    every ``stride`` nodes. ``near``: the half-lattice table's reach, in lattice spacings."""

    op: object  # the shared Mobility (fluid step, coupling, product count)
    stride: int  # source grid spacing (nodes) along the axes without translation invariance
    near: int  # reach of the half-lattice table (lattice spacings)
    invariant: np.ndarray  # (d,) axes along which A⁻¹ is translation invariant
    tables: dict  # source key -> (far table (d·d, *grid), near table (d·d, (4 near + 1)^d))
    __slots__ = tuple(__annotations__)

    def __init__(self, op, invariant_axes: np.ndarray | None = None, stride: int = 2, near: int = 6):
        if stride < 1 or near < 2:
            raise ValueError(f"stride = {stride!r}, near = {near!r}; accepted: stride >= 1, near >= 2 (lattice spacings)")
        self.op, self.stride, self.near = op, int(stride), int(near)
        cp = op.coupling
        self.invariant = (np.asarray(cp.periodic, dtype=bool).copy() if invariant_axes is None
                          else np.asarray(invariant_axes, dtype=bool))
        self.tables = {}

    @property
    def builds(self) -> int:
        """Source positions taken (d fluid solves each)."""
        return len(self.tables)

    def sources(self) -> np.ndarray:
        """The keys of the tables held, (builds, number of non-invariant axes): for checkpoints."""
        k = int((~self.invariant).sum())
        return np.array(sorted(self.tables), dtype=np.int64).reshape(-1, k)

    # -- the tables ------------------------------------------------------------------------------
    def _source_node(self, key: tuple[int, ...]) -> np.ndarray:
        cp = self.op.coupling
        node = np.zeros(cp.d, dtype=np.int64)
        node[~self.invariant] = key
        return node

    def build(self, key: tuple[int, ...]) -> None:
        """The d homogeneous responses to unit forces at the source node of ``key`` (its indices
        along the non-invariant axes), interpolated at the lattice and half-lattice offsets."""
        op, cp, d = self.op, self.op.coupling, self.op.coupling.d
        src = self._source_node(key)
        x0 = (cp.origin + src * cp.h)[None, :]
        flat = np.empty(cp.n_local_nodes, dtype=np.int64)
        have = cp.lookup >= 0
        flat[cp.lookup[have]] = np.nonzero(have)[0]
        load, resp = op.fluid.sys.new_velocity(), op.fluid.sys.new_velocity()
        R = self.near
        far = np.empty((d, d, *cp.grid))
        near = np.empty((d, d, *([4 * R + 1] * d)))
        for e in range(d):
            load.zeroEntries()
            cp.spread(np.eye(d)[e][None, :], x0, load)
            op.fluid.homogeneous_response(load, resp)
            op.products += 1
            local = np.zeros((int(np.prod(cp.grid)), d))
            local[flat] = resp.getArray(readonly=True).reshape(-1, d)
            full = np.empty_like(local)
            cp.comm.Allreduce(local, full, op=MPI.SUM)
            u = np.moveaxis(full.reshape(*cp.grid, d), -1, 0)  # (d_target, *grid)
            f, fh = u, u
            for a in range(d):
                f = node_filter(f, a + 1, bool(cp.periodic[a]))
                fh = half_lattice_filter(fh, a + 1, bool(cp.periodic[a]))
            far[:, e] = f
            # the half-lattice window 2·src ± 2R (wrapped along periodic axes, zero beyond walls)
            win = fh
            for a in range(d):
                idx = 2 * src[a] + np.arange(-2 * R, 2 * R + 1)
                n2 = win.shape[a + 1]
                if cp.periodic[a]:
                    win = np.take(win, idx % n2, axis=a + 1)
                else:
                    inside = (idx >= 0) & (idx < n2)
                    win = np.take(win, np.clip(idx, 0, n2 - 1), axis=a + 1)
                    mask = inside.reshape([-1 if b == a + 1 else 1 for b in range(d + 1)])
                    win = np.where(mask, win, 0.0)
            near[:, e] = win
        self.tables[tuple(int(k) for k in key)] = (far.reshape(d * d, *cp.grid), near.reshape(d * d, *near.shape[2:]))

    # -- the matrix ------------------------------------------------------------------------------
    def _corners(self, sb: np.ndarray):
        """For source positions sb (p, d) in lattice spacings: the source keys and weights of the
        multilinear interpolation over the source grid (clipped to 2 nodes inside the walls)."""
        cp = self.op.coupling
        axes = np.nonzero(~self.invariant)[0]
        if axes.size == 0:
            return [((), np.ones(sb.shape[0]))]
        lo = np.array([2 if not cp.periodic[a] else 0 for a in axes])
        hi = np.array([cp.grid[a] - 3 if not cp.periodic[a] else cp.grid[a] for a in axes])
        sig = np.clip(sb[:, axes], lo, hi) / self.stride
        base = np.floor(sig).astype(np.int64)
        t = sig - base
        out = {}
        for corner in np.ndindex(*([2] * axes.size)):
            k = (base + np.array(corner)) * self.stride
            for j, a in enumerate(axes):
                k[:, j] = k[:, j] % cp.grid[a] if cp.periodic[a] else np.clip(k[:, j], lo[j], hi[j])
            w = np.prod(np.where(np.array(corner) == 1, t, 1.0 - t), axis=1)
            for key in np.unique(k, axis=0):
                sel = np.all(k == key, axis=1)
                kk = tuple(int(v) for v in key)
                acc = out.setdefault(kk, np.zeros(sb.shape[0]))
                acc[sel] += w[sel]
        return list(out.items())

    def matrix(self, X: np.ndarray, chunk: int = 400_000) -> np.ndarray:
        """M̃ (d·n)², M̃[a·d + c, b·d + e] ≈ g(X_a - X_b; σ(X_b))[c, e], symmetrised."""
        cp, d = self.op.coupling, self.op.coupling.d
        n = X.shape[0]
        h = np.broadcast_to(np.asarray(cp.h, dtype=float), (d,))
        s = (X - cp.origin) / h  # lattice coordinates
        R = self.near
        out = np.zeros((n * n, d * d))
        for c0 in range(0, n * n, chunk):
            pairs = np.arange(c0, min(c0 + chunk, n * n))
            a, b = np.divmod(pairs, n)
            r = s[a] - s[b]
            for ax in range(d):
                if cp.periodic[ax]:
                    r[:, ax] -= cp.grid[ax] * np.rint(r[:, ax] / cp.grid[ax])
            close = np.all(np.abs(r) <= R - 0.5, axis=1)
            for key, w in self._corners(s[b]):
                use = w > 0
                if not use.any():
                    continue
                if key not in self.tables:
                    self.build(key)
                far, near = self.tables[key]
                src = self._source_node(key)
                vals = np.zeros((pairs.size, d * d))
                m_near, m_far = use & close, use & ~close
                if m_near.any():
                    vals[m_near] = _multilinear(near, 2 * R + 2 * r[m_near], np.zeros(d, bool))
                if m_far.any():
                    vals[m_far] = _multilinear(far, src + r[m_far], cp.periodic)
                out[pairs] += w[:, None] * vals
        M = out.reshape(n, n, d, d).transpose(0, 2, 1, 3).reshape(n * d, n * d)
        return 0.5 * (M + M.T)
