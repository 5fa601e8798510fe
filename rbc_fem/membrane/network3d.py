"""The 3D triangulated spring network with shape memory of the dissertation, §2.2, eqs. (2.17)-(2.22).

The membrane is a closed triangulated surface: nodes X (n, 3) in metres, triangles (m, 3) oriented
so that (X_b - X_a) × (X_c - X_a) points outwards, N_s edges (springs) and, for each edge, a hinge
(i, j, k, l): the edge from i to j, k the third node of the triangle (i, j, k), l that of the
triangle (j, i, l) on the other side. The energies (J) are

* stretching (2.17): E_l = k_l/2 [Σ_i (l_i - l^S_i)² + α Σ_i (l_i - l^0_i)²],
* bending (2.18): E_b = C [Σ_i l_i tan²(θ_i/2) + α Σ_i l_i tan²((θ_i - θ^0_i)/2)],
  C = k_b N_s / (2 Σ_i l^S_i),
* local area (2.19): E_a = k_a/2 Σ_j ((A_j - A^0_j)/A^0_j)² A^0_j,
* global area (2.20): E_A = k_A/2 ((Σ_j A_j - A^0)/A^0)² A^0,
* volume (2.21): Γ_V = k_V/2 ((V - V_t)/V_t)² V_t, V = Σ_j X_a · (X_b × X_c)/6 (V_t: the
  ``volume_reference``, by default the target volume),

and the force on node i is F_i = -∂W/∂X_i, W their sum (2.22).

Choices where the text is open (stated here once):

* θ_i is the angle between the outward normals n_1 = (X_j - X_i) × (X_k - X_i) and
  n_2 = (X_i - X_j) × (X_l - X_j) of the two triangles sharing edge i, signed:
  θ = atan2((n_1 × n_2) · ê, n_1 · n_2), ê = (X_j - X_i)/|X_j - X_i|, so θ = 0 for a flat pair,
  θ > 0 where the surface is convex (a sphere has θ ≈ l/(√3 R) > 0 everywhere) and θ < 0 in a
  concave fold (the dimples). With this sign tan²((θ - θ⁰)/2) tells a dimple from a bulge.
* The prefactor C = k_b N_s/(2 Σ l^S) is a constant of the reference (the sphere's lengths l^S),
  not of the instantaneous lengths: it is not differentiated. It makes E_b of a given shape
  nearly independent of the mesh level (1/(2 l̄^S) times Σ l θ², which scales as l̄).
* α multiplies the memory sums of (2.17)-(2.18) as written (1 and α, not 1 - α and α as in the
  2D (2.7)); α ≥ 0. The memory (l^0, θ^0) defaults to (l^S, 0); :meth:`with_memory` sets it from
  a shape (the rest shape, §4.1).
* A^0_j and A^0 are the sphere's ("the reference local/global area are set to be the values from
  sphere shape", §2.2), also after the memory is set: so the rest shape, an equilibrium of the
  α = 0 energy with these areas, stays one for every α (the α-sums are stationary there). The
  reference sphere is scaled so that its triangulated area is the sphere area (135 µm²).

Derivatives are analytic and vectorised over edges, hinges and triangles (sparse scatter
matrices, no loops over nodes). Every energy is a sum of scalar functions of element quantities
q (l, θ, A_j, ΣA_j, V). Hessians (dof order x_0, y_0, z_0, x_1, ...):

* exact: Σ f''(q) ∇q∇qᵀ + Σ f'(q) ∇²q; the element Hessians ∇²q by complex-step differentiation
  of the analytic element gradients (exact to round-off: no subtraction, step 1e-20 of a length);
* Gauss–Newton (psd=True): Σ f''(q)∇q∇qᵀ for stretching and areas (every f'' > 0) and, for
  bending, the least-squares form E_b = Σ r² with residuals r = √(C l) tan(θ/2) (and
  √(αCl) tan((θ-θ⁰)/2)): 2 Σ ∇r∇rᵀ. Symmetric positive semi-definite and zero on rigid motions.

The global terms (2.20)-(2.21) couple every node: their f''∇q∇qᵀ is a dense rank-one matrix.
:meth:`SpringNetwork3D.hessian_parts` returns it factored (sparse part + U diag(w) Uᵀ);
:meth:`SpringNetwork3D.hessian` adds it densely only when those terms are asked for, and they
are not among the ``stiff_terms`` a semi-implicit coupling assembles.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
import scipy.sparse as sp

from .ring2d import _check_real, _describe

__all__ = ["Network3DParameters", "SpringNetwork3D", "TERMS_3D", "STIFF_TERMS_3D",
           "orient_hinges", "triangle_edges"]

#: Names of the energy terms: (2.17), (2.18), (2.19), (2.20), (2.21).
TERMS_3D = ("stretch", "bend", "local_area", "global_area", "volume")
#: The terms with sparse Hessians, which a semi-implicit coupling treats implicitly.
STIFF_TERMS_3D = ("stretch", "bend", "local_area")


# --------------------------------------------------------------------------------------------
# parameters
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Network3DParameters:
    """Parameters of the 3D network, §2.2 (SI units). Defaults are the dissertation's values.

    k_l:   stretching constant of (2.17), N/m, 7.5e-6.
    k_b:   bending constant of (2.18), N m, 60e-19.
    k_A:   global area modulus of (2.20), N/m, 5e-3.
    k_a:   local area modulus of (2.19), N/m, 1e-2.
    k_V:   volume penalty of (2.21), N/m², 50.
    V_t:   target volume of (2.21), m³, 94 µm³.
    sphere_area: area of the reference sphere (the triangulated one), m², 135 µm².
    alpha: shape-memory coefficient α ≥ 0 of (2.17)-(2.18) (0: uniform natural state; the
           dissertation's largest is 1).
    """

    k_l: float = 7.5e-6
    k_b: float = 6e-18
    k_A: float = 5e-3
    k_a: float = 1e-2
    k_V: float = 50.0
    V_t: float = 94e-18
    sphere_area: float = 135e-12
    alpha: float = 0.0

    def __post_init__(self):
        own, inf = "Network3DParameters", math.inf
        for name, lo_open, unit in (("k_l", True, "N/m"), ("k_b", False, "N m"),
                                    ("k_A", False, "N/m"), ("k_a", False, "N/m"),
                                    ("k_V", False, "N/m²"), ("V_t", True, "m³"),
                                    ("sphere_area", True, "m²"), ("alpha", False, "")):
            object.__setattr__(self, name, _check_real(own, name, getattr(self, name), 0.0, inf,
                                                       lo_open, True, unit))

    def replace(self, **changes) -> "Network3DParameters":
        """A copy with some fields changed (validated again)."""
        return replace(self, **changes)

    @property
    def sphere_radius(self) -> float:
        """Radius of the smooth sphere of area ``sphere_area`` (m): √(A/4π), 3.278 µm."""
        return math.sqrt(self.sphere_area / (4.0 * math.pi))


# --------------------------------------------------------------------------------------------
# topology
# --------------------------------------------------------------------------------------------

def triangle_edges(triangles: np.ndarray) -> np.ndarray:
    """The directed edges (a, b), (b, c), (c, a) of every triangle, (3m, 2)."""
    T = np.asarray(triangles)
    return np.concatenate([T[:, [0, 1]], T[:, [1, 2]], T[:, [2, 0]]])


def orient_hinges(triangles: np.ndarray, edges: np.ndarray, opposite: np.ndarray) -> np.ndarray:
    """Hinges (N_s, 4) = (i, j, k, l) with (i, j, k) and (j, i, l) triangles in their orientation.

    ``edges`` (N_s, 2) and ``opposite`` (N_s, 2) are the bending stencil as
    :func:`rbc_fem.membrane.sphere.hinges` gives it (the two nodes opposite each edge, in either
    order); raises ValueError if the triangles are not a consistently oriented closed surface.
    """
    T = np.asarray(triangles, dtype=np.int64)
    E = np.asarray(edges, dtype=np.int64)
    O = np.asarray(opposite, dtype=np.int64)
    n = int(T.max()) + 1
    d = triangle_edges(T)
    third = np.concatenate([T[:, 2], T[:, 0], T[:, 1]])
    D = sp.coo_array((third + 1, (d[:, 0], d[:, 1])), shape=(n, n)).tocsr()
    if D.nnz != len(d) or D.data.max() > n:  # a directed edge twice: inconsistent orientation
        raise ValueError("triangles: a directed edge occurs twice (orientation not consistent)")
    k = np.asarray(D[E[:, 0], E[:, 1]]).ravel() - 1
    l = np.asarray(D[E[:, 1], E[:, 0]]).ravel() - 1
    if np.any(k < 0) or np.any(l < 0):
        raise ValueError("triangles: an edge without a triangle on each side (not a closed, "
                         "consistently oriented surface)")
    ok = ((k == O[:, 0]) & (l == O[:, 1])) | ((k == O[:, 1]) & (l == O[:, 0]))
    if not np.all(ok):
        raise ValueError(f"opposite: {int(np.sum(~ok))} hinges do not match the triangles")
    return np.column_stack([E[:, 0], E[:, 1], k, l])


def _default_hinges(triangles):
    from .sphere import hinges  # the bending stencil of the sphere meshes (§4.1)

    return hinges(triangles)


# --------------------------------------------------------------------------------------------
# element kernels (numpy, real or complex: complex for the complex-step Hessians)
# --------------------------------------------------------------------------------------------

def _dot(a, b):
    return np.einsum("...i,...i->...", a, b)


def _cross(a, b):
    return np.stack([a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1],
                     a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
                     a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]], axis=-1)


def _cross3(a, b):
    """a × b of (3, m) component arrays."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


def _edge_grad(Xe):
    """l and ∇l over (m, 2, 3) edge coordinates: (m,), (m, 2, 3)."""
    e = Xe[:, 1] - Xe[:, 0]
    l = np.sqrt(_dot(e, e))
    t = e / l[:, None]
    return l, np.stack([-t, t], axis=1)


def _tri_grad(Xt):
    """A and ∇A over (m, 3, 3) triangle coordinates: ∂A/∂X_a = ½ n̂ × (X_c - X_b), cyclic."""
    a, b, c = Xt[:, 0], Xt[:, 1], Xt[:, 2]
    n = _cross(b - a, c - a)
    nn = np.sqrt(_dot(n, n))
    u = n / nn[:, None]
    return 0.5 * nn, 0.5 * np.stack([_cross(u, c - b), _cross(u, a - c), _cross(u, b - a)], axis=1)


def _vol_grad(Xt):
    """V_j = X_a · (X_b × X_c)/6 and its gradient (1/6)(X_b × X_c, X_c × X_a, X_a × X_b)."""
    a, b, c = Xt[:, 0], Xt[:, 1], Xt[:, 2]
    bc = _cross(b, c)
    return _dot(a, bc) / 6.0, np.stack([bc, _cross(c, a), _cross(a, b)], axis=1) / 6.0


def _hinge_geometry(Xh):
    """tan(θ/2), l and ∇θ, ∇l over (m, 4, 3) hinge coordinates (i, j, k, l).

    tan(θ/2) = s/(|n_1||n_2| + c), s = (n_1 × n_2)·ê, c = n_1·n_2 (no atan2: complex-safe).
    ∂θ/∂X_k = -|e| n_1/|n_1|², ∂θ/∂X_l = -|e| n_2/|n_2|²; the edge nodes take the
    out-of-plane share of each: ∂θ/∂X_i = -(1-a_1) ∂θ/∂X_k - (1-a_2) ∂θ/∂X_l,
    ∂θ/∂X_j = -a_1 ∂θ/∂X_k - a_2 ∂θ/∂X_l, a_{1,2} = (X_{k,l} - X_i)·e/|e|².
    """
    xi, xj, xk, xl = Xh[:, 0], Xh[:, 1], Xh[:, 2], Xh[:, 3]
    e = xj - xi
    ee = _dot(e, e)
    le = np.sqrt(ee)
    n1 = _cross(e, xk - xi)
    n2 = _cross(xi - xj, xl - xj)
    q1, q2 = _dot(n1, n1), _dot(n2, n2)
    s = _dot(_cross(n1, n2), e) / le
    c = _dot(n1, n2)
    t = s / (np.sqrt(q1 * q2) + c)
    gk = -(le / q1)[:, None] * n1
    gl = -(le / q2)[:, None] * n2
    a1 = (_dot(xk - xi, e) / ee)[:, None]
    a2 = (_dot(xl - xi, e) / ee)[:, None]
    gth = np.stack([-(1.0 - a1) * gk - (1.0 - a2) * gl, -a1 * gk - a2 * gl, gk, gl], axis=1)
    u = e / le[:, None]
    gle = np.stack([-u, u, np.zeros_like(u), np.zeros_like(u)], axis=1)
    return t, le, gth, gle


def _memory_tan(t, t0):
    """tan((θ - θ⁰)/2) from t = tan(θ/2), t0 = tan(θ⁰/2)."""
    return (t - t0) / (1.0 + t * t0)


# --------------------------------------------------------------------------------------------
# sparse assembly
# --------------------------------------------------------------------------------------------

class _Pattern:
    """The CSR pattern of the Hessians (the hinge stencils contain every edge and triangle) and,
    per element type, where each entry of its element blocks lands in the CSR data."""

    def __init__(self, n: int, stencils: dict[str, np.ndarray]):
        self.n = n
        N = 3 * n
        dofs = {name: (3 * nodes[:, :, None] + np.arange(3)).reshape(len(nodes), -1)
                for name, nodes in stencils.items()}
        keys = []
        for d in dofs.values():
            k = d.shape[1]
            keys.append((np.repeat(d, k, axis=1) * N + np.tile(d, (1, k))).ravel())
        ukeys = np.unique(np.concatenate(keys))
        self.indptr = np.searchsorted(ukeys // N, np.arange(N + 1)).astype(np.int64)
        self.indices = (ukeys % N).astype(np.int32)
        self.nnz = len(ukeys)
        self.where = {name: np.searchsorted(ukeys, key) for name, key in zip(dofs, keys)}
        # scatter matrices: node values of the element nodes (m*k rows) summed onto the nodes
        self.scatter = {}
        for name, nodes in stencils.items():
            flat = nodes.ravel()
            self.scatter[name] = sp.csr_array((np.ones(len(flat)), (flat, np.arange(len(flat)))),
                                              shape=(n, len(flat)))

    def assemble(self, blocks: dict[str, np.ndarray]) -> sp.csr_array:
        data = np.zeros(self.nnz)
        for name, B in blocks.items():
            data += np.bincount(self.where[name], weights=B.ravel(), minlength=self.nnz)
        N = 3 * self.n
        return sp.csr_array((data, self.indices, self.indptr), shape=(N, N))


def _outer(g, w):
    """w_m g_m g_mᵀ for element gradients g (m, k, 3): blocks (m, 3k, 3k)."""
    v = g.reshape(len(g), -1)
    return w[:, None, None] * v[:, :, None] * v[:, None, :]


def _complex_step_blocks_T(kernel, nodes, h):
    """Element Hessian blocks (M, 3k, 3k) by complex steps of an element-gradient ``kernel``:
    ``nodes`` k arrays (3, M), ``kernel(batched, d)`` takes the k nodes' (3, d·M) arrays with
    dof b (node b // 3, component b % 3) stepped by i h in batch b and returns the k gradient
    arrays; exact to round-off (no subtraction), symmetrised."""
    k, M = len(nodes), nodes[0].shape[1]
    d = 3 * k
    batched = []
    for a, x in enumerate(nodes):
        z = np.tile(x.astype(complex), (1, d))
        for c in range(3):
            b = 3 * a + c
            z[c, b * M:(b + 1) * M] += 1j * h
        batched.append(z)
    G = np.stack(kernel(batched, d)).reshape(d, d, M).imag / h   # [row dof, column dof, element]
    B = np.transpose(G, (2, 0, 1))
    return 0.5 * (B + np.transpose(B, (0, 2, 1)))


# --------------------------------------------------------------------------------------------
# the model
# --------------------------------------------------------------------------------------------

class SpringNetwork3D:
    """Energies (2.17)-(2.21), forces (2.22) and Hessians of the 3D spring network (the
    :class:`rbc_fem.membrane.base.Membrane` interface, dim = 3).

    Parameters
    ----------
    X_sphere:
        the reference sphere's nodes (n, 3), m; scaled here about its centroid so that its
        triangulated area is ``params.sphere_area``. It gives l^S, A^0_j, A^0 and C of (2.18).
    triangles:
        (m, 3) node indices, outward oriented.
    params:
        :class:`Network3DParameters`.
    l0, theta0:
        the memory (l^0_i, θ^0_i) per edge of (2.17)-(2.18), in the order of :attr:`edges`;
        default l^S and 0 (see :meth:`with_memory`).
    hinges:
        (N_s, 4) oriented hinges (i, j, k, l); default from :func:`rbc_fem.membrane.sphere.hinges`
        oriented by :func:`orient_hinges`.
    volume_penalty:
        False drops Γ_V (2.21).
    volume_reference:
        the volume in (2.21) in place of V_t (m³; default ``params.V_t``): the rest shape of
        :mod:`rbc_fem.membrane.rest_shape3d` sets it so that the penalty's equilibrium volume is
        V_t itself (with V_t in (2.21) and k_V = 50 N/m² the cell settles ~1 % above V_t).
    """

    dim: int = 3
    terms: tuple[str, ...] = TERMS_3D
    stiff_terms: tuple[str, ...] = STIFF_TERMS_3D

    def __init__(self, X_sphere, triangles, params: Network3DParameters | None = None,
                 l0=None, theta0=None, hinges=None, volume_penalty: bool = True,
                 volume_reference: float | None = None):
        self.params = Network3DParameters() if params is None else params
        if not isinstance(self.params, Network3DParameters):
            raise ValueError(f"params = {params!r}: expected a Network3DParameters")
        T = np.asarray(triangles)
        if T.ndim != 2 or T.shape[1] != 3 or not np.issubdtype(T.dtype, np.integer):
            raise ValueError(f"triangles = {_describe(triangles)}: expected (m, 3) node indices")
        Xs = np.asarray(X_sphere, dtype=float)
        n = int(T.max()) + 1
        if Xs.shape != (n, 3) or not np.all(np.isfinite(Xs)):
            raise ValueError(f"X_sphere = {_describe(X_sphere)}: expected ({n}, 3) finite positions")
        self.triangles = T.astype(np.int64)
        if hinges is None:
            e, o = _default_hinges(self.triangles)
            hinges = orient_hinges(self.triangles, e, o)
        H = np.asarray(hinges, dtype=np.int64)
        if H.ndim != 2 or H.shape[1] != 4:
            raise ValueError(f"hinges = {_describe(hinges)}: expected (N_s, 4) node indices")
        self.hinges = H
        self.edges = H[:, :2]
        if 2 * len(H) != 3 * len(T):
            raise ValueError(f"{len(H)} hinges for {len(T)} triangles: a closed surface has "
                             "3m/2 edges")
        c = Xs.mean(axis=0)
        A = float(np.sum(_tri_grad(Xs[self.triangles])[0]))
        self.X_sphere = c + (Xs - c) * math.sqrt(self.params.sphere_area / A)
        self.l_S = _edge_grad(self.X_sphere[self.edges])[0]
        self.A0_local = _tri_grad(self.X_sphere[self.triangles])[0]
        self.A0 = float(np.sum(self.A0_local))
        self.C_bend = self.params.k_b * len(H) / (2.0 * float(np.sum(self.l_S)))
        self.volume_penalty = bool(volume_penalty)
        self.volume_reference = (self.params.V_t if volume_reference is None else
                                 _check_real("SpringNetwork3D", "volume_reference", volume_reference,
                                             0.0, math.inf, True, True, "m³"))
        ns = len(H)
        self.l0 = self._edge_values("l0", self.l_S if l0 is None else l0, ns, positive=True)
        self.theta0 = self._edge_values("theta0", np.zeros(ns) if theta0 is None else theta0, ns)
        if np.any(np.abs(self.theta0) >= np.pi):
            raise ValueError(f"theta0 = {_describe(theta0)}: accepted range (-π, π) rad")
        self._t0 = np.tan(0.5 * self.theta0)
        self._pattern = _Pattern(n, {"edge": self.edges, "hinge": H, "tri": self.triangles})
        self._h = 1e-20 * float(np.mean(self.l_S))
        self._scatter_index = np.concatenate([H[:, 0], H[:, 1], H[:, 2], H[:, 3],
                                              self.triangles[:, 0], self.triangles[:, 1],
                                              self.triangles[:, 2]])

    @staticmethod
    def _edge_values(name, v, ns, positive=False):
        a = np.asarray(v, dtype=float) if not isinstance(v, (str, bytes)) else None
        ok = a is not None and a.shape == (ns,) and np.all(np.isfinite(a))
        if ok and positive:
            ok = bool(np.all(a > 0))
        if not ok:
            raise ValueError(f"{name} = {_describe(v)}: expected {ns} finite "
                             f"{'positive ' if positive else ''}values, one per edge")
        return a.copy()

    # ---- variants ---------------------------------------------------------------------------
    def _copy(self, params=None, l0=None, theta0=None, volume_reference=None):
        return SpringNetwork3D(self.X_sphere, self.triangles, self.params if params is None else params,
                               self.l0 if l0 is None else l0, self.theta0 if theta0 is None else theta0,
                               self.hinges, self.volume_penalty,
                               self.volume_reference if volume_reference is None else volume_reference)

    def with_volume_reference(self, volume: float) -> "SpringNetwork3D":
        """The same network with another reference volume in (2.21) (m³)."""
        return self._copy(volume_reference=volume)

    def with_alpha(self, alpha: float) -> "SpringNetwork3D":
        """The same network (and memory) with another shape-memory coefficient α."""
        return self._copy(params=self.params.replace(alpha=alpha))

    def with_memory(self, X) -> "SpringNetwork3D":
        """The network whose memory (l^0, θ^0) of (2.17)-(2.18) is the shape X (the rest shape)."""
        return self._copy(l0=self.lengths(X), theta0=self.angles(X))

    @property
    def alpha(self) -> float:
        return self.params.alpha

    # ---- Membrane protocol: description ----------------------------------------------------------
    @property
    def n_nodes(self) -> int:
        return len(self.X_sphere)

    @property
    def cells(self) -> np.ndarray:
        """The triangles (m, 3)."""
        return self.triangles

    @property
    def bending_modulus(self) -> float:
        """B = E_b(reference sphere, α = 0)/(8π) (N m): the Helfrich modulus of the smooth surface
        whose sphere stores the network's sphere energy (8πB); ≈ k_b/(8√3) for an equilateral mesh."""
        t, le, _, _ = _hinge_geometry(self.X_sphere[self.hinges])
        return float(self.C_bend * np.sum(le * t * t)) / (8.0 * math.pi)

    def energy_scale(self) -> float:
        """The energy of a 1 % uniform stretch of the reference sphere (stretching, local and
        global area terms; J)."""
        p, s = self.params, 0.01
        el = 0.5 * p.k_l * (1.0 + p.alpha) * float(np.sum((s * self.l_S) ** 2))
        da = (1.0 + s) ** 2 - 1.0
        return el + 0.5 * (p.k_a + p.k_A) * da * da * self.A0

    # ---- geometry ------------------------------------------------------------------------------
    def _positions(self, X):
        X = np.asarray(X, dtype=float)
        if X.shape != (self.n_nodes, 3):
            raise ValueError(f"positions X have shape {X.shape}: expected ({self.n_nodes}, 3)")
        return X

    def lengths(self, X) -> np.ndarray:
        """Spring lengths l_i (N_s,), m, in the order of :attr:`edges`."""
        return _edge_grad(self._positions(X)[self.edges])[0]

    def angles(self, X) -> np.ndarray:
        """Signed angles θ_i between neighbouring triangles' normals (N_s,), rad (> 0 convex)."""
        t = _hinge_geometry(self._positions(X)[self.hinges])[0]
        return 2.0 * np.arctan(t)

    def triangle_areas(self, X) -> np.ndarray:
        """A_j (m,), m²."""
        return _tri_grad(self._positions(X)[self.triangles])[0]

    def area(self, X) -> float:
        """Σ_j A_j, m²."""
        return float(np.sum(self.triangle_areas(X)))

    def volume(self, X) -> float:
        """The enclosed volume V = Σ_j X_a · (X_b × X_c)/6, m³."""
        return float(np.sum(_vol_grad(self._positions(X)[self.triangles])[0]))

    def invariants(self, X) -> dict[str, float]:
        """{"volume": V (m³), "area": Σ A_j (m²)}."""
        return {"volume": self.volume(X), "area": self.area(X)}

    # ---- scalar functions f(q): value, f', f'' ------------------------------------------------------
    def _stretch_f(self, l, l_S=None, l0=None):
        k, a = self.params.k_l, self.params.alpha
        d1 = l - (self.l_S if l_S is None else l_S)
        d2 = l - (self.l0 if l0 is None else l0)
        return (0.5 * k * (d1 * d1 + a * d2 * d2), k * (d1 + a * d2),
                np.full_like(l, k * (1.0 + a)))

    def _local_f(self, A):
        k, A0 = self.params.k_a, self.A0_local
        d = (A - A0) / A0
        return 0.5 * k * d * d * A0, k * d, k / A0

    def _global_f(self, A):
        k, A0 = self.params.k_A, self.A0
        d = (A - A0) / A0
        return 0.5 * k * d * d * A0, k * d, k / A0

    def _volume_f(self, V):
        if not self.volume_penalty:
            return 0.0, 0.0, 0.0
        k, Vt = self.params.k_V, self.volume_reference
        d = (V - Vt) / Vt
        return 0.5 * k * d * d * Vt, k * d, k / Vt

    def _bend_parts(self, t, le, t0=None):
        """Per hinge: E_b, ∂E_b/∂l and ∂E_b/∂θ (dt/dθ = (1 + t²)/2), from t = tan(θ/2), l and
        t0 = tan(θ⁰/2) (default the memory's)."""
        C, a = self.C_bend, self.params.alpha
        g = t * t
        dth = t * (1.0 + t * t)
        if a != 0.0:
            tm = _memory_tan(t, self._t0 if t0 is None else t0)
            g = g + a * tm * tm
            dth = dth + a * tm * (1.0 + tm * tm)
        return C * le * g, C * g, C * le * dth

    # ---- energies --------------------------------------------------------------------------------
    def energies(self, X) -> dict[str, float]:
        """Energies (J) of the terms 'stretch' (2.17), 'bend' (2.18), 'local_area' (2.19),
        'global_area' (2.20), 'volume' (2.21) and their sum 'total'."""
        X = self._positions(X)
        l = _edge_grad(X[self.edges])[0]
        t, le, _, _ = _hinge_geometry(X[self.hinges])
        XT = X[self.triangles]
        A = _tri_grad(XT)[0]
        V = float(np.sum(_vol_grad(XT)[0]))
        out = {"stretch": float(np.sum(self._stretch_f(l)[0])),
               "bend": float(np.sum(self._bend_parts(t, le)[0])),
               "local_area": float(np.sum(self._local_f(A)[0])),
               "global_area": float(self._global_f(float(np.sum(A)))[0]),
               "volume": float(self._volume_f(V)[0])}
        out["total"] = sum(out[k] for k in TERMS_3D)
        return out

    def energy(self, X) -> float:
        """W = E_l + E_b + E_a + E_A + Γ_V (J)."""
        return self.energies(X)["total"]

    # ---- gradients ---------------------------------------------------------------------------------
    def _element_gradients(self, X):
        """Per term the (name of the stencil, element gradient (m, k, 3)) of ∂W/∂X."""
        l, gl = _edge_grad(X[self.edges])
        t, le, gth, gle = _hinge_geometry(X[self.hinges])
        _, cl, cth = self._bend_parts(t, le)
        XT = X[self.triangles]
        A, gA = _tri_grad(XT)
        out = {"stretch": ("edge", self._stretch_f(l)[1][:, None, None] * gl),
               "bend": ("hinge", cl[:, None, None] * gle + cth[:, None, None] * gth),
               "local_area": ("tri", self._local_f(A)[1][:, None, None] * gA),
               "global_area": ("tri", self._global_f(float(np.sum(A)))[1] * gA)}
        if self.volume_penalty:
            V, gV = _vol_grad(XT)
            out["volume"] = ("tri", self._volume_f(float(np.sum(V)))[1] * gV)
        return out

    def _scatter(self, stencil, g):
        return self._pattern.scatter[stencil] @ g.reshape(-1, 3)

    def gradients_by_term(self, X) -> dict[str, np.ndarray]:
        """∂E/∂X of each term (n, 3), N."""
        X = self._positions(X)
        out = {name: np.zeros_like(X) for name in TERMS_3D}
        for name, (st, g) in self._element_gradients(X).items():
            out[name] = self._scatter(st, g)
        return out

    def forces_by_term(self, X) -> dict[str, np.ndarray]:
        """F = -∂E/∂X of each term and 'total', (n, 3) in N."""
        out = {k: -v for k, v in self.gradients_by_term(X).items()}
        out["total"] = sum(out[k] for k in TERMS_3D)
        return out

    def gradient(self, X) -> np.ndarray:
        """∂W/∂X (n, 3), N: every term in one pass over (3, m) component arrays, the edge
        terms folded into the hinges (same order), one bincount per component."""
        W = self._gradient_terms(self._positions(X).T)
        idx, n = self._scatter_index, self.n_nodes
        return np.column_stack([np.bincount(idx, weights=W[d], minlength=n) for d in range(3)])

    def hessian_vector(self, X, V) -> np.ndarray:
        """(∂²W/∂X²) V, (n, 3), of every term, exact to round-off: the complex step
        Im ∇W(X + i h V)/h (one complex gradient; no Hessian assembled)."""
        X, V = self._positions(X), self._positions(V)
        scale = float(np.max(np.abs(V)))
        if scale == 0.0:
            return np.zeros_like(X)
        h = self._h / scale
        W = self._gradient_terms((X + 1j * h * V).T).imag / h
        idx, n = self._scatter_index, self.n_nodes
        return np.column_stack([np.bincount(idx, weights=W[d], minlength=n) for d in range(3)])

    def _gradient_terms(self, P):
        """The element contributions (3, 4 N_s + 3 m) of ∂W/∂X at nodes (3, n) (real or complex),
        in the order of ``_scatter_index``."""
        Hn, T = self.hinges, self.triangles
        g = self._hinge_kernel([P[:, Hn[:, c]] for c in range(4)], (self._t0, self.l_S, self.l0),
                               1.0, 1.0)
        g += self._tri_kernel([P[:, T[:, c]] for c in range(3)], self.A0_local, 1.0, None, None)
        return np.concatenate(g, axis=1)

    def _hinge_kernel(self, x, ref, w_stretch, w_bend):
        """∂/∂(X_i, X_j, X_k, X_l) of w_stretch·(2.17) + w_bend·(2.18) per hinge, from the four
        nodes' (3, M) arrays (real or complex) and the hinges' (tan(θ⁰/2), l^S, l^0); four
        (3, M) arrays."""
        xi, xj, xk, xl = x
        t0, l_S, l0 = ref
        e = xj - xi
        ee = np.einsum("ij,ij->j", e, e)
        le = np.sqrt(ee)
        n1 = _cross3(e, xk - xi)
        n2 = _cross3(xl - xj, e)
        q1, q2 = np.einsum("ij,ij->j", n1, n1), np.einsum("ij,ij->j", n2, n2)
        s = np.einsum("ij,ij->j", _cross3(n1, n2), e) / le
        t = s / (np.sqrt(q1 * q2) + np.einsum("ij,ij->j", n1, n2))
        _, cl, cth = self._bend_parts(t, le, t0)
        cl = w_bend * cl + w_stretch * self._stretch_f(le, l_S, l0)[1]     # dW/dl
        cth = w_bend * cth
        gk = (-cth * le / q1) * n1
        gl = (-cth * le / q2) * n2
        a1 = np.einsum("ij,ij->j", xk - xi, e) / ee
        a2 = np.einsum("ij,ij->j", xl - xi, e) / ee
        u = (cl / le) * e
        return [-(1.0 - a1) * gk - (1.0 - a2) * gl - u, -a1 * gk - a2 * gl + u, gk, gl]

    def _tri_kernel(self, x, A0, w_local, c_global, c_volume):
        """∂/∂(X_a, X_b, X_c) of w_local·(2.19) + c_global A_j + c_volume V_j per triangle (the
        coefficients f' of (2.20)-(2.21); None: at this state); three (3, M) arrays."""
        a, b, c = x
        n = _cross3(b - a, c - a)
        nn = np.sqrt(np.einsum("ij,ij->j", n, n))
        A = 0.5 * nn
        if c_global is None:
            c_global = self._global_f(np.sum(A))[1]
        cA = w_local * self.params.k_a * (A - A0) / A0 + c_global
        w = (0.5 * cA / nn) * n
        ga, gb, gc = _cross3(w, c - b), _cross3(w, a - c), _cross3(w, b - a)
        if self.volume_penalty:
            bc, ca, ab = _cross3(b, c), _cross3(c, a), _cross3(a, b)
            if c_volume is None:
                c_volume = self._volume_f(np.einsum("ij,ij->", a, bc) / 6.0)[1]
            if not (np.isscalar(c_volume) and c_volume == 0.0):
                cV = c_volume / 6.0
                ga, gb, gc = ga + cV * bc, gb + cV * ca, gc + cV * ab
        return [ga, gb, gc]

    def forces(self, X) -> np.ndarray:
        """F_i = -∂W/∂X_i, eq. (2.22), (n, 3) in N."""
        return -self.gradient(X)

    # ---- Hessians ------------------------------------------------------------------------------------
    def _terms(self, terms):
        if terms is None:
            return self.stiff_terms
        if isinstance(terms, str):
            terms = TERMS_3D if terms == "all" else (terms,)
        bad = [t for t in terms if t not in TERMS_3D]
        if bad:
            raise ValueError(f"terms = {tuple(terms)!r}: accepted values {TERMS_3D} or 'all'")
        return tuple(terms)

    def hessian_parts(self, X, terms=None, psd: bool = False):
        """The Hessian of ``terms`` as H_s + U diag(w) Uᵀ: H_s sparse CSR (3n, 3n), U (3n, r)
        and w (r,) the rank-one parts f''∇q∇qᵀ of the global area (2.20) and volume (2.21).
        ``terms``: names of :attr:`terms`, 'all', or None (the stiff terms)."""
        X = self._positions(X)
        terms = self._terms(terms)
        p = self.params
        blocks = {}
        U, w = [], []
        XT = X[self.triangles]
        A, gA = _tri_grad(XT)
        if "global_area" in terms:
            _, fA1, fA2 = self._global_f(float(np.sum(A)))
            U.append(self._scatter("tri", gA).ravel())
            w.append(fA2)
        if "volume" in terms and self.volume_penalty:
            V, gV = _vol_grad(XT)
            _, fV1, fV2 = self._volume_f(float(np.sum(V)))
            U.append(self._scatter("tri", gV).ravel())
            w.append(fV2)
        ws = 1.0 if "stretch" in terms else 0.0
        wb = 1.0 if "bend" in terms else 0.0
        wl = 1.0 if "local_area" in terms else 0.0
        cg = fA1 if "global_area" in terms else 0.0
        cv = fV1 if ("volume" in terms and self.volume_penalty) else 0.0
        if psd:
            hb = []
            if ws or wb:
                XE = X[self.edges]
                l, gl = _edge_grad(XE)
                E = np.zeros((len(l), 12, 12))
                if ws:
                    E[:, :6, :6] = _outer(gl, self._stretch_f(l)[2])
                hb.append(E)
            if wb:
                t, le, gth, gle = _hinge_geometry(X[self.hinges])
                C, a = self.C_bend, p.alpha

                def residual_grad(tt):
                    return (np.sqrt(C / le) * 0.5 * tt)[:, None, None] * gle + \
                        (np.sqrt(C * le) * 0.5 * (1.0 + tt * tt))[:, None, None] * gth
                hb.append(_outer(residual_grad(t), np.full(len(t), 2.0)))
                if a != 0.0:
                    hb.append(_outer(residual_grad(_memory_tan(t, self._t0)),
                                     np.full(len(t), 2.0 * a)))
            if hb:
                blocks["hinge"] = sum(hb)
            if wl:
                blocks["tri"] = _outer(gA, self._local_f(A)[2])
        else:
            h, P = self._h, X.T
            if ws or wb:
                Hn, ref = self.hinges, (self._t0, self.l_S, self.l0)
                blocks["hinge"] = _complex_step_blocks_T(
                    lambda x, d: self._hinge_kernel(x, [np.tile(r, d) for r in ref], ws, wb),
                    [P[:, Hn[:, c]] for c in range(4)], h)
            if wl or cg or cv:
                T, A0 = self.triangles, self.A0_local
                blocks["tri"] = _complex_step_blocks_T(
                    lambda x, d: self._tri_kernel(x, np.tile(A0, d), wl, cg, cv),
                    [P[:, T[:, c]] for c in range(3)], h)
        Hs = self._pattern.assemble(blocks)
        Um = np.column_stack(U) if U else np.zeros((3 * self.n_nodes, 0))
        return Hs, Um, np.asarray(w, dtype=float)

    def hessian(self, X, terms=None, psd: bool = False) -> sp.csr_array:
        """∂²W/∂X² of ``terms`` (default the stiff terms), a (3n, 3n) CSR array in the dof order
        (x_0, y_0, z_0, x_1, ...), N/m; the Jacobian of :meth:`forces` is -H.

        psd=False: exact; psd=True: Gauss–Newton (positive semi-definite, zero on rigid motions).
        'global_area' and 'volume' add a dense rank-one matrix ((3n)² entries: for small meshes;
        :meth:`hessian_parts` keeps it factored)."""
        Hs, U, w = self.hessian_parts(X, terms, psd)
        if len(w):
            Hs = (Hs + sp.csr_array((U * w) @ U.T)).tocsr()
        return Hs
