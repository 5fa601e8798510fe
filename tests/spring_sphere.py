"""A test double of a 3D membrane, shared by the 3D coupling and stability tests.

Linear springs on the edges of a subdivided icosahedron, E = ½ k Σ (|e| - L)², with rest lengths
those of the sphere (a triangulated convex polyhedron is rigid, so its only convex rest states
are the sphere's rigid motions), and the box the tests put it in. It stands in for the 3D
membrane of Chapter 4, which does not exist yet: the coupling asks a membrane only for
``forces(X)`` and ``hessian(X, terms, psd)``.
"""

import numpy as np
import scipy.sparse as sp

from rbc_fem.domain import box
from rbc_fem.fluid import FlowConditions, FluidSystem, Wall
from rbc_fem.params import FluidParameters

__all__ = ["icosphere", "EdgeSprings", "shear_box", "enclosed_volume", "RADIUS"]

#: the sphere of the 3D tests (an icosahedron subdivided twice: 162 nodes, edges 0.38-0.49 µm < h =
#: 1/2 µm; not the dissertation's level 2 of §4.1, which starts from a 14-node mesh: 194 nodes); its footprint
#: (4.2 k dofs) fits the direct solve
RADIUS = 1.5e-6


def icosphere(level: int, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (n, 3) and triangles (m, 3) of an icosahedron subdivided ``level`` times onto the sphere."""
    p = (1 + 5**0.5) / 2
    V = np.array([[-1, p, 0], [1, p, 0], [-1, -p, 0], [1, -p, 0], [0, -1, p], [0, 1, p], [0, -1, -p],
                  [0, 1, -p], [p, 0, -1], [p, 0, 1], [-p, 0, -1], [-p, 0, 1]], dtype=float)
    T = np.array([[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4],
                  [11, 10, 2], [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8],
                  [3, 8, 9], [4, 9, 5], [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]])
    for _ in range(level):
        e = np.sort(np.concatenate([T[:, [0, 1]], T[:, [1, 2]], T[:, [2, 0]]]), axis=1)
        edges, inv = np.unique(e, axis=0, return_inverse=True)
        mid = V.shape[0] + inv.reshape(3, -1).T  # midpoints of (01), (12), (20) of each triangle
        V = np.vstack([V, 0.5 * (V[edges[:, 0]] + V[edges[:, 1]])])
        a, b, c = T.T
        ab, bc, ca = mid.T
        T = np.concatenate([np.stack(t, axis=1) for t in ([a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca])])
    V *= radius / np.linalg.norm(V, axis=1, keepdims=True)
    return V, T


class EdgeSprings:
    """Test double of a 3D membrane: E = ½ k Σ_e (|x_j - x_i| - L_e)² over the edges (i, j)."""

    terms = stiff_terms = ("stretch",)  # (rbc_fem.membrane.base.Membrane: its one energy term)

    def __init__(self, edges: np.ndarray, rest_lengths: np.ndarray, k: float):
        self.edges, self.L, self.k = edges, rest_lengths, k
        self.n = int(edges.max()) + 1

    @classmethod
    def on_sphere(cls, X: np.ndarray, T: np.ndarray, k: float) -> "EdgeSprings":
        e = np.unique(np.sort(np.concatenate([T[:, [0, 1]], T[:, [1, 2]], T[:, [2, 0]]]), axis=1), axis=0)
        return cls(e, np.linalg.norm(X[e[:, 1]] - X[e[:, 0]], axis=1), k)

    def _geometry(self, X):
        d = X[self.edges[:, 1]] - X[self.edges[:, 0]]
        l = np.linalg.norm(d, axis=1)
        return d, l

    def energy(self, X) -> float:
        _, l = self._geometry(X)
        return 0.5 * self.k * float(np.sum((l - self.L) ** 2))

    def forces(self, X) -> np.ndarray:
        d, l = self._geometry(X)
        f = (self.k * (l - self.L) / l)[:, None] * d  # pulls i towards j when stretched
        F = np.zeros_like(X)
        np.add.at(F, self.edges[:, 0], f)
        np.add.at(F, self.edges[:, 1], -f)
        return F

    def hessian_parts(self, X, terms=("stretch",), psd: bool = False):
        """:meth:`hessian` with an empty low-rank part (the Membrane interface)."""
        H = self.hessian(X, terms, psd)
        return H, np.zeros((H.shape[0], 0)), np.zeros(0)

    def hessian(self, X, terms=("stretch",), psd: bool = False) -> sp.csr_array:
        """∂²E/∂X² in the dof order (x_0, y_0, z_0, x_1, ...): per edge k[ttᵀ + (1 - L/l)(I - ttᵀ)]
        in the pattern [[H, -H], [-H, H]]; ``psd``: the Gauss–Newton part k ttᵀ only, as
        :meth:`rbc_fem.membrane.SpringRing2D.hessian` does (``terms`` ignored: one term)."""
        d, l = self._geometry(X)
        t = d / l[:, None]
        tt = t[:, :, None] * t[:, None, :]
        g = np.zeros_like(l) if psd else 1.0 - self.L / l
        H = self.k * (tt + g[:, None, None] * (np.eye(3)[None] - tt))
        blocks = np.einsum("pq,nab->npaqb", np.array([[1.0, -1.0], [-1.0, 1.0]]), H).reshape(-1, 6, 6)
        dofs = np.concatenate([3 * self.edges[:, [0]] + np.arange(3), 3 * self.edges[:, [1]] + np.arange(3)], axis=1)
        rows = np.repeat(dofs, 6, axis=1).ravel()
        cols = np.tile(dofs, (1, 6)).ravel()
        return sp.coo_array((blocks.ravel(), (rows, cols)), shape=(3 * self.n, 3 * self.n)).tocsr()


def shear_box(h=0.5, shear_rate=0.0):
    """8 µm cube, periodic in x and z, walls at y = ±4 µm moving at ±γ̇·4 µm along x."""
    uw = shear_rate * 4e-6
    walls = [Wall(("ymax",), (uw, 0.0, 0.0)), Wall(("ymin",), (-uw, 0.0, 0.0))]
    return FluidSystem(box((8, 8, 8), h, origin_um=(-4, -4, -4)), FluidParameters(),
                       FlowConditions(periodic=(0, 2), walls=walls))


def enclosed_volume(X, T):
    """The volume enclosed by the outward-oriented triangles T of the surface X."""
    return float(np.einsum("ij,ij->i", X[T[:, 0]], np.cross(X[T[:, 1]], X[T[:, 2]])).sum() / 6)
