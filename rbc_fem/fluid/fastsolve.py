"""A FISHPAK-like fast solver for the diffusion step on uniform lattices (serial).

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
"""

from __future__ import annotations

import numpy as np
import scipy.fft as sfft

from .._dolfinx import PETSc

__all__ = ["LatticeHelmholtz", "lattice_helmholtz"]


class LatticeHelmholtz:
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

    def solve_array(self, b: np.ndarray) -> np.ndarray:
        g = np.empty(int(np.prod(self.shape)))
        g[self.perm] = b
        g = g.reshape(self.shape)
        f = g[self.inner]
        if self.dax:
            f = sfft.dstn(f, type=1, axes=self.dax)
        if self.pax:
            f = sfft.rfftn(f, axes=self.pax)
            f *= self.inv_lam
            f = sfft.irfftn(f, s=[self.ishape[a] for a in self.pax], axes=self.pax)
        else:
            f = f * self.inv_lam
        if self.dax:
            f = sfft.idstn(f, type=1, axes=self.dax)
        out = g.copy()  # Dirichlet rows are identity rows: x = b there
        out[self.inner] = f
        return out.reshape(-1)[self.perm]

    # petsc4py python-PC protocol
    def apply(self, pc, x: PETSc.Vec, y: PETSc.Vec) -> None:
        y.array[:] = self.solve_array(x.getArray(readonly=True))


def lattice_helmholtz(system, As: PETSc.Mat, alpha: float, dirichlet_scalar: np.ndarray):
    """A verified :class:`LatticeHelmholtz` for the scalar diffusion matrix ``As``, or None."""
    s = system
    dom = s.domain
    if dom.kind != "lattice" or s.comm.size > 1 or s.M is not None:
        return None
    d, lat = dom.gdim, dom.lattice
    coords = s.from_callable(lambda x: x[:d]).getArray(readonly=True).reshape(-1, d)
    idx = np.rint((coords - lat.origin) / lat.spacing).astype(np.int64)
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
    solver = LatticeHelmholtz(perm, shape, periodic, dax, lat.spacing, alpha, s.fluid.mu, d, is_dir)
    x = As.createVecRight()
    x.array[:] = np.random.default_rng(7).standard_normal(x.getLocalSize())
    b = As.createVecLeft()
    As.mult(x, b)
    err = np.abs(solver.solve_array(b.getArray(readonly=True)) - x.getArray(readonly=True)).max()
    return solver if err < 1e-8 else None
