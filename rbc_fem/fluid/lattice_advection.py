"""The advection step's two forms on a uniform lattice, by a compiled stencil kernel (serial).

The wave-like scheme (2.63)-(2.65) of :mod:`.advection` needs, at every sub-step, the action of

    C φ = ∫ ((U·∇)φ)·v,      A φ = ∫ ((U·∇)φ)·((U·∇)v)

for P1 fields U, φ on T_h. On the right-diagonal (2D) and Kuhn (3D) lattices every simplex is a
path x₀ → x₀ + h e_{p₁} → … → x₀ + h(1, …, 1) for a permutation p of the axes, so ∇φ is a difference
of neighbouring nodal values, ∂_{p_s} φ = (φ_s − φ_{s−1})/h, and ∇N_i ∈ {−e_{p₁}, e_{p_s} − e_{p_{s+1}},
e_{p_d}}/h. With G = ∇φ (constant on the simplex), w_k = G U_k, W = Σ_k w_k, g_{ki} = U_k·∇N_i and
S_i = Σ_k g_{ki}, the exact integrals (∫ N_k N_m = κ (1 + δ_km), κ = |T|/((d+1)(d+2))) are

    (C φ)_i = κ (w_i + W),      (A φ)_i = κ (Σ_k g_{ki} w_k + S_i W),

summed over the simplices at node i. The kernel evaluates c_C C φ + c_A A φ in one pass over the
lattice cubes, row by row (the rows' nodes gathered into contiguous buffers, so the compiler
vectorises along them), with periodic axes wrapped: the sum over periodic images that the reduced
vector's Rᵀ does. On several ranks each rank runs it on a block of planes of axis 0 plus the next
plane, gathered and added back by a PETSc VecScatter (:class:`PlanesAdvection`). Its C source is compiled once per machine by cffi (as FFCx compiles forms)
into the user's cache. :class:`~.advection.AdvectionStep` checks it against the assembled forms at
set-up and otherwise assembles them with DOLFINx, whose cell loop is the cost it removes
(docs/measurements.md).
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from .._dolfinx import PETSc
from .ckernels import compiled

__all__ = ["AdvectionKernel", "LatticeAdvection", "PlanesAdvection", "lattice_advection", "planes_advection",
           "kernel_module"]


class AdvectionKernel(Protocol):
    """What :class:`~.advection.AdvectionStep` asks of a kernel: the two forms on this rank's part
    of the reduced vectors."""

    def apply(self, phi: np.ndarray, U: np.ndarray, c_C: float, c_A: float, out: np.ndarray) -> np.ndarray:
        """out[:] = c_C C(U) φ + c_A A(U) φ."""

_CDEF = """
void rbc_gather(const double* x, const long* idx, long n, int d, double* out);
void rbc_adv2(const double* phi, const double* U, double* b, const long* lut, const long* shape,
              const int* periodic, double h, double cC, double cA);
void rbc_adv3(const double* phi, const double* U, double* b, const long* lut, const long* shape,
              const int* periodic, double h, double cC, double cA);
"""

_SOURCE = r"""
#include <stdlib.h>
#include <string.h>

#define BLOCK 128   /* cubes per row block: the buffers' compile-time length (stack, ~80 KB) */

/* out[d i + l] = x[d idx[i] + l]: the node permutations */
void rbc_gather(const double* x, const long* idx, long n, int d, double* out)
{
  if (d == 3)
    for (long i = 0; i < n; ++i) { const double* y = x + 3 * idx[i]; out[3 * i] = y[0]; out[3 * i + 1] = y[1]; out[3 * i + 2] = y[2]; }
  else
    for (long i = 0; i < n; ++i) for (int l = 0; l < d; ++l) out[d * i + l] = x[d * idx[i] + l];
}

/* b = cC C phi + cA A phi at the reduced nodes lut[lattice index] (components interleaved) */

#define D 2
void rbc_adv2(const double* phi, const double* U, double* b, const long* lut, const long* shape,
              const int* periodic, double h, double cC, double cA)
{
  const long n0 = shape[0], n1 = shape[1];
  const long m0 = periodic[0] ? n0 : n0 - 1, m1 = periodic[1] ? n1 : n1 - 1;
  const double ih = 1.0 / h, kappa = 0.5 * h * h / 12.0;
  double pr[2][D][BLOCK + 1], ur[2][D][BLOCK + 1]; /* the rows d0 of phi and U over one block */
  double out[4][D][BLOCK];                         /* the contributions to the corners (d0 d1) */
  long rowlut[2][BLOCK + 1];
  memset(b, 0, sizeof(double) * D * n0 * n1);
  for (long i0 = 0; i0 < m0; ++i0)
    for (long s0 = 0; s0 < m1; s0 += BLOCK) {
      const long nb = (m1 - s0 < BLOCK) ? m1 - s0 : BLOCK;
      for (int r = 0; r < 2; ++r) {
        long a0 = i0 + r;
        if (a0 == n0) a0 = 0;
        for (long j = 0; j <= nb; ++j) {
          const long i1 = s0 + j;
          const long node = lut[a0 * n1 + (i1 == n1 ? 0 : i1)];
          rowlut[r][j] = node;
          for (int l = 0; l < D; ++l) { pr[r][l][j] = phi[D * node + l]; ur[r][l][j] = U[D * node + l]; }
        }
      }
#define PH(c, l) pr[(c) >> 1][l][j + ((c) & 1)]
#define UU(c, l) ur[(c) >> 1][l][j + ((c) & 1)]
#define TRI(p1, p2, V1)                                                                          \
      {                                                                                          \
        const int v[3] = {0, V1, 3};                                                             \
        double G[D][D];                                                                          \
        for (int c = 0; c < D; ++c) {                                                            \
          G[c][p1] = (PH(v[1], c) - PH(v[0], c)) * ih;                                           \
          G[c][p2] = (PH(v[2], c) - PH(v[1], c)) * ih;                                           \
        }                                                                                        \
        double w[3][D], W[D] = {0.0, 0.0}, g[3][3], S[3] = {0.0, 0.0, 0.0};                      \
        for (int k = 0; k < 3; ++k) {                                                            \
          const double uu[2] = {UU(v[k], 0), UU(v[k], 1)};                                       \
          for (int c = 0; c < D; ++c) { w[k][c] = G[c][0] * uu[0] + G[c][1] * uu[1]; W[c] += w[k][c]; } \
          g[k][0] = -uu[p1] * ih; g[k][1] = (uu[p1] - uu[p2]) * ih; g[k][2] = uu[p2] * ih;       \
          for (int i = 0; i < 3; ++i) S[i] += g[k][i];                                           \
        }                                                                                        \
        for (int i = 0; i < 3; ++i)                                                              \
          for (int c = 0; c < D; ++c) {                                                          \
            double a = S[i] * W[c];                                                              \
            for (int k = 0; k < 3; ++k) a += g[k][i] * w[k][c];                                  \
            acc[v[i]][c] += kappa * (cC * (w[i][c] + W[c]) + cA * a);                            \
          }                                                                                      \
      }
      for (long j = 0; j < nb; ++j) {
        double acc[4][D] = {{0.0}};
        /* the two right-diagonal triangles: corner bits 2, 1 are the axes 0, 1 */
        TRI(0, 1, 2) TRI(1, 0, 1)
        for (int c = 0; c < 4; ++c)
          for (int l = 0; l < D; ++l) out[c][l][j] = acc[c][l];
      }
      for (int c = 0; c < 4; ++c) {
        const int r = c >> 1, s = c & 1;
        for (long j = 0; j < nb; ++j) {
          const long node = rowlut[r][j + s];
          for (int l = 0; l < D; ++l) b[D * node + l] += out[c][l][j];
        }
      }
#undef PH
#undef UU
    }
}
#undef D

#define D 3
void rbc_adv3(const double* phi, const double* U, double* b, const long* lut, const long* shape,
              const int* periodic, double h, double cC, double cA)
{
  const long n0 = shape[0], n1 = shape[1], n2 = shape[2];
  const long m0 = periodic[0] ? n0 : n0 - 1, m1 = periodic[1] ? n1 : n1 - 1, m2 = periodic[2] ? n2 : n2 - 1;
  const double ih = 1.0 / h, kappa = h * h * h / 6.0 / 20.0;
  double pr[4][D][BLOCK + 1], ur[4][D][BLOCK + 1]; /* the rows (d0, d1) of phi and U over one block */
  double out[8][D][BLOCK];                         /* the contributions to the corners (d0 d1 d2) */
  long rowlut[4][BLOCK + 1];
  memset(b, 0, sizeof(double) * D * n0 * n1 * n2);
  for (long i0 = 0; i0 < m0; ++i0)
    for (long i1 = 0; i1 < m1; ++i1)
      for (long s0 = 0; s0 < m2; s0 += BLOCK) {
        const long nb = (m2 - s0 < BLOCK) ? m2 - s0 : BLOCK;
        for (int r = 0; r < 4; ++r) {
          long a0 = i0 + ((r >> 1) & 1), a1 = i1 + (r & 1);
          if (a0 == n0) a0 = 0;
          if (a1 == n1) a1 = 0;
          const long base = (a0 * n1 + a1) * n2;
          for (long j = 0; j <= nb; ++j) {
            const long i2 = s0 + j;
            const long node = lut[base + (i2 == n2 ? 0 : i2)];
            rowlut[r][j] = node;
            for (int l = 0; l < D; ++l) { pr[r][l][j] = phi[D * node + l]; ur[r][l][j] = U[D * node + l]; }
          }
        }
#define PH(c, l) pr[(c) >> 1][l][j + ((c) & 1)]
#define UU(c, l) ur[(c) >> 1][l][j + ((c) & 1)]
#define TET(p1, p2, p3, V1, V2)                                                                  \
        {                                                                                        \
          const int v[4] = {0, V1, V2, 7};                                                       \
          double G[D][D];                                                                        \
          for (int c = 0; c < D; ++c) {                                                          \
            G[c][p1] = (PH(v[1], c) - PH(v[0], c)) * ih;                                         \
            G[c][p2] = (PH(v[2], c) - PH(v[1], c)) * ih;                                         \
            G[c][p3] = (PH(v[3], c) - PH(v[2], c)) * ih;                                         \
          }                                                                                      \
          double w[4][D], W[D] = {0.0, 0.0, 0.0}, g[4][4], S[4] = {0.0, 0.0, 0.0, 0.0};        \
          for (int k = 0; k < 4; ++k) {                                                          \
            const double uu[3] = {UU(v[k], 0), UU(v[k], 1), UU(v[k], 2)};                        \
            for (int c = 0; c < D; ++c) { w[k][c] = G[c][0] * uu[0] + G[c][1] * uu[1] + G[c][2] * uu[2]; W[c] += w[k][c]; } \
            g[k][0] = -uu[p1] * ih; g[k][1] = (uu[p1] - uu[p2]) * ih;                            \
            g[k][2] = (uu[p2] - uu[p3]) * ih; g[k][3] = uu[p3] * ih;                             \
            for (int i = 0; i < 4; ++i) S[i] += g[k][i];                                         \
          }                                                                                      \
          for (int i = 0; i < 4; ++i)                                                            \
            for (int c = 0; c < D; ++c) {                                                        \
              double a = S[i] * W[c];                                                            \
              for (int k = 0; k < 4; ++k) a += g[k][i] * w[k][c];                                \
              acc[v[i]][c] += kappa * (cC * (w[i][c] + W[c]) + cA * a);                          \
            }                                                                                    \
        }
        for (long j = 0; j < nb; ++j) {
          double acc[8][D] = {{0.0}};
          /* the six Kuhn tetrahedra: corner bits 4, 2, 1 are the axes 0, 1, 2 */
          TET(0, 1, 2, 4, 6) TET(0, 2, 1, 4, 5) TET(1, 0, 2, 2, 6) TET(1, 2, 0, 2, 3) TET(2, 0, 1, 1, 5) TET(2, 1, 0, 1, 3)
          for (int c = 0; c < 8; ++c)
            for (int l = 0; l < D; ++l) out[c][l][j] = acc[c][l];
        }
        for (int c = 0; c < 8; ++c) {
          const int r = c >> 1, s = c & 1;
          for (long j = 0; j < nb; ++j) {
            const long node = rowlut[r][j + s];
            for (int l = 0; l < D; ++l) b[D * node + l] += out[c][l][j];
          }
        }
#undef PH
#undef UU
      }
}
#undef D
"""

def kernel_module():
    """The compiled kernel (cffi module, :func:`.ckernels.compiled`), built into the cache on first use."""
    return compiled("_rbc_fem_advection", _SOURCE, _CDEF)


class LatticeAdvection:
    """out = c_C C(U) φ + c_A A(U) φ on the reduced velocity (nodes in the order ``lut`` gives).

    φ and U are gathered into lattice order first and the result gathered back (three passes over
    the nodes): in DOLFINx's node order the kernel's row gathers and corner scatters, twelve per node,
    miss the cache (docs/measurements.md)."""

    def __init__(self, lut: np.ndarray, shape: tuple[int, ...], periodic: tuple[bool, ...], h: float):
        self.d = len(shape)
        if self.d not in (2, 3):
            raise ValueError(f"lattice dimension {self.d}; accepted: 2 or 3")
        self.lut = np.ascontiguousarray(lut, dtype=np.int64)  # lattice index -> reduced node
        self._perm: np.ndarray | None = None  # reduced node -> lattice index (built by apply's first call)
        self._identity = np.arange(self.lut.size, dtype=np.int64)
        self.shape = np.ascontiguousarray(shape, dtype=np.int64)
        self.periodic = np.ascontiguousarray(periodic, dtype=np.int32)
        self.h = float(h)
        self.n = int(np.prod(shape)) * self.d
        self._work: list[np.ndarray] = []  # apply's buffers (PlanesAdvection's kernel never needs them)
        mod = kernel_module()
        self._ffi, self._lib, self._fn = mod.ffi, mod.lib, getattr(mod.lib, f"rbc_adv{self.d}")

    def _ptr(self, a: np.ndarray, kind: str = "double*"):
        return self._ffi.cast(kind, a.ctypes.data)

    def _gather(self, x: np.ndarray, idx: np.ndarray, out: np.ndarray) -> np.ndarray:
        self._lib.rbc_gather(self._ptr(x), self._ptr(idx, "long*"), idx.size, self.d, self._ptr(out))
        return out

    def apply(self, phi: np.ndarray, U: np.ndarray, c_C: float, c_A: float, out: np.ndarray) -> np.ndarray:
        """out[:] = c_C C(U) φ + c_A A(U) φ (all three reduced, float64, contiguous; out distinct)."""
        for name, a in (("phi", phi), ("U", U), ("out", out)):
            if a.dtype != np.float64 or a.size != self.n or not a.flags.c_contiguous:
                raise ValueError(f"{name}: a contiguous float64 array of {self.n} values expected, "
                                 f"got {a.dtype} of {a.size}")
        if out is phi or out is U:
            raise ValueError("out must not be phi or U")
        if not self._work:
            self._work = [np.empty(self.n) for _ in range(3)]
            self._perm = np.empty_like(self.lut)
            self._perm[self.lut] = np.arange(self.lut.size)
        p, u, b = self._work
        self._gather(phi, self.lut, p)
        if U is phi:
            u = p
        else:
            self._gather(U, self.lut, u)
        self.apply_in_lattice_order(p, u, c_C, c_A, b)
        return self._gather(b, self._perm, out)

    def apply_in_lattice_order(self, phi: np.ndarray, U: np.ndarray, c_C: float, c_A: float,
                               out: np.ndarray) -> np.ndarray:
        """:meth:`apply` for arrays already in lattice order (unchecked: the caller's buffers)."""
        self._fn(self._ptr(phi), self._ptr(U), self._ptr(out), self._ptr(self._identity, "long*"),
                 self._ptr(self.shape, "long*"), self._ptr(self.periodic, "int*"), self.h, float(c_C), float(c_A))
        return out


class PlanesAdvection:
    """The kernel on several ranks: each rank takes the cubes of a block of planes of axis 0, its
    nodes and the next plane's gathered by a PETSc VecScatter from the distributed reduced vector,
    and its result added back by the reverse scatter (the next rank's plane and this one's sum)."""

    def __init__(self, vec: PETSc.Vec, block_dofs: np.ndarray, shape: tuple[int, ...], periodic: tuple[bool, ...],
                 h: float):
        self.d = len(shape)
        self.kernel = LatticeAdvection(np.arange(int(np.prod(shape)), dtype=np.int64), shape, periodic, h)
        self.vec = vec.duplicate()
        self.local = PETSc.Vec().createSeq(block_dofs.size, comm=PETSc.COMM_SELF)
        src = PETSc.IS().createGeneral(block_dofs.astype(PETSc.IntType), comm=PETSc.COMM_SELF)
        self.scatter = PETSc.Scatter().create(self.vec, src, self.local, None)
        self._phi = np.empty(block_dofs.size)
        self._U = np.empty(block_dofs.size)
        self._b = np.empty(block_dofs.size)

    def _gather(self, values: np.ndarray, out: np.ndarray) -> np.ndarray:
        self.vec.array[:] = values
        self.scatter.scatter(self.vec, self.local, PETSc.InsertMode.INSERT_VALUES, PETSc.ScatterMode.FORWARD)
        out[:] = self.local.getArray(readonly=True)
        return out

    def apply(self, phi: np.ndarray, U: np.ndarray, c_C: float, c_A: float, out: np.ndarray) -> np.ndarray:
        """out[:] = c_C C(U) φ + c_A A(U) φ on this rank's part of the reduced vectors."""
        p = self._gather(phi, self._phi)
        u = p if U is phi else self._gather(U, self._U)
        self.kernel.apply_in_lattice_order(p, u, c_C, c_A, self._b)
        self.local.array[:] = self._b
        self.vec.set(0.0)
        self.scatter.scatter(self.local, self.vec, PETSc.InsertMode.ADD_VALUES, PETSc.ScatterMode.REVERSE)
        out[:] = self.vec.getArray(readonly=True)
        return out


def planes_advection(system, vec: PETSc.Vec):
    """(PlanesAdvection, why) on several ranks, or (None, why not)."""
    s, comm = system, system.comm
    d, lat = s.d, s.domain.lattice
    periodic = tuple(a in s.flow.periodic for a in range(d))
    idx = lat.index_of(s.node_coordinates())
    shape = tuple(n if periodic[a] else n + 1 for a, n in enumerate(lat.shape))
    for a in range(d):
        if periodic[a]:
            idx[:, a] %= shape[a]
    lin = np.ravel_multi_index(idx.T, shape)
    first = vec.getOwnershipRange()[0] // d
    lins = comm.allgather(lin)
    firsts = comm.allgather(first)
    node = np.full(int(np.prod(shape)), -1, dtype=np.int64)  # lattice index -> global reduced node
    for l_r, f_r in zip(lins, firsts):
        node[l_r] = f_r + np.arange(l_r.size)
    if np.any(node < 0) or sum(l_r.size for l_r in lins) != node.size:
        return None, "the reduced nodes are not the lattice's"
    # the axis cut into blocks of planes and the blocks' order over the ranks that leave most nodes
    # on their own rank (DOLFINx's partition is not in planes). The Kuhn and right-diagonal
    # triangulations are invariant under a permutation of the axes (not under a reflection), so the
    # chosen axis becomes the blocks' first axis, U's components permuted alike.
    best = None
    for ax in range(d):
        cubes = shape[ax] if periodic[ax] else shape[ax] - 1
        counts = np.array([cubes // comm.size + (r < cubes % comm.size) for r in range(comm.size)])
        if counts.min() < 1:
            continue
        for reverse in (False, True):
            slot = comm.size - 1 - comm.rank if reverse else comm.rank
            lo = int(counts[:slot].sum())
            own = comm.allreduce(int(((idx[:, ax] >= lo) & (idx[:, ax] < lo + counts[slot])).sum()))
            if best is None or own > best[0]:
                best = (own, ax, lo, int(counts[slot]))
    if best is None:
        return None, f"fewer planes of cubes than ranks ({comm.size}) along every axis"
    own, ax, lo, count = best
    order = [ax] + [a for a in range(d) if a != ax]
    planes = (lo + np.arange(count + 1)) % shape[ax]
    block = np.moveaxis(node.reshape(shape), ax, 0)[planes]
    dofs = (block.reshape(-1, 1) * d + np.asarray(order)).reshape(-1)
    local_shape = tuple(block.shape)
    local_periodic = (False,) + tuple(periodic[a] for a in order[1:])
    share = own / node.size
    return PlanesAdvection(vec, dofs, local_shape, local_periodic, lat.spacing), \
        f"lattice kernel, in planes of axis {ax} on {comm.size} ranks ({100 * share:.0f} % of the nodes on their rank)"


def lattice_advection(system) -> tuple[AdvectionKernel | None, str]:
    """The kernel of ``system``'s velocity, unchecked, and its route, or (None, why not): it needs a
    lattice (any boundaries: the forms are volume integrals); on several ranks :class:`PlanesAdvection`."""
    s = system
    dom = s.domain
    if dom.kind != "lattice":
        return None, "the mesh is not a lattice"
    if s.comm.size > 1:
        why = ""
        try:
            kernel_module()
        except Exception as exc:  # every rank learns of it before the collectives of planes_advection
            why = f"the C kernel did not build ({type(exc).__name__}: {exc})"
        whys = [w for w in s.comm.allgather(why) if w]
        if whys:
            return None, whys[0]
        return planes_advection(s, s.new_velocity())
    d, lat = dom.gdim, dom.lattice
    idx = lat.index_of(s.node_coordinates())
    periodic = tuple(a in s.flow.periodic for a in range(d))
    shape = tuple(n if periodic[a] else n + 1 for a, n in enumerate(lat.shape))
    if np.any(idx < 0) or np.any(idx >= np.asarray(shape)):
        return None, "the reduced nodes are not the lattice's"
    perm = np.ravel_multi_index(idx.T, shape)
    if np.unique(perm).size != perm.size or perm.size != int(np.prod(shape)):
        return None, "the reduced nodes are not the lattice's"
    lut = np.empty(perm.size, dtype=np.int64)
    lut[perm] = np.arange(perm.size)
    try:
        return LatticeAdvection(lut, shape, periodic, lat.spacing), "lattice kernel"
    except Exception as exc:  # no compiler, unwritable cache, ...: the DOLFINx assembly still works
        return None, f"the C kernel did not build ({type(exc).__name__}: {exc})"
