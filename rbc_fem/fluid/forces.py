"""Forces and torques on tagged boundaries, and velocity and pressure at arbitrary points.

Force of the fluid on a boundary Γ (a facet tag of a gmsh mesh, a lattice wall), two ways:

* ``residual``: the consistent (reaction) form. With the momentum residual r = K u + N(u) - Bᵀp - F
  of :func:`.steady.momentum_residual` (zero at free dofs) and the test function v = e_i φ_Γ
  (φ_Γ: 1 at the nodes of Γ, the P1 hat functions' sum), the weak form gives
  ∫_Γ (μ ∂u/∂n - p n)·e_i = Σ_{j ∈ Γ} r_{j,i}, so F_i = -Σ_{j ∈ Γ} r_{j,i} and the torque about x₀
  T = Σ_{j ∈ Γ} (x_j - x₀) × (-r_j). Exact for the discrete solution: it inherits the velocity's
  accuracy (Babuška–Miller); at a no-slip wall μ ∂u/∂n - p n = σ n.
* ``surface``: -∫_Γ σ(u_h, p_h) n ds with σ = -p I + μ(∇u + ∇uᵀ) and n the fluid's outward normal,
  on the P1 fields: first order (the gradient of P1).

Where Γ meets another Dirichlet boundary (a corner) the residual form counts the shared nodes to
Γ; on closed bodies and on walls whose ends are periodic it is exact. :class:`PointValues`
evaluates u and p at arbitrary points: the rank owning a point computes, an allreduce gathers
(the location is :class:`.points.PointEvaluator`'s; the pressure is read through the exact
prolongation P: P1(T_2h) ⊂ P1(T_h)).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
import ufl

from .._dolfinx import MPI, PETSc, dolfinx
from ..domain.core import UM
from .points import PointEvaluator
from .steady import Convection, momentum_residual
from .system import FluidSystem

__all__ = ["BoundaryForce", "ForceResult", "PointValues", "fine_pressure"]

fem = dolfinx.fem


@dataclass(frozen=True)
class ForceResult:
    """Force (d,) of the fluid on the boundary (N in 3D, N/m in 2D) and torque about ``centre``
    (3D: (3,) N·m; 2D: the z component, N)."""

    force: np.ndarray
    torque: np.ndarray | float
    centre: np.ndarray  # m


def _cross(r: np.ndarray, F: np.ndarray) -> np.ndarray | float:
    if r.shape[-1] == 2:
        return float(np.sum(r[:, 0] * F[:, 1] - r[:, 1] * F[:, 0]))
    return np.cross(r, F).sum(axis=0)


def fine_pressure(system: FluidSystem, p: PETSc.Vec, coarse: fem.Function, fine: fem.Function) -> fem.Function:
    """The reduced pressure ``p`` as a P1 function on T_h (``fine``, ghosts updated), through the
    prolongation P, exact because P1(T_2h) ⊂ P1(T_h); ``coarse`` is work space on T_2h."""
    system.pressure_function(p, coarse)
    system.spaces.P.mult(coarse.x.petsc_vec, fine.x.petsc_vec)
    fine.x.scatter_forward()
    return fine


class BoundaryForce:
    """Force and torque of the fluid on the named boundaries of a :class:`.system.FluidSystem`.

    Args:
        system: the fluid system.
        boundaries: a boundary name or names (``domain.boundary_ids``; their union is Γ).
        torque_about_um: the torque's centre (µm); default the centroid of Γ. (Torques on a
            boundary that crosses a periodic seam use the nodes' reduced positions: choose a
            centre that makes sense there, or none.)
    """

    def __init__(self, system: FluidSystem, boundaries: str | Sequence[str], torque_about_um=None):
        s = self.sys = system
        names = (boundaries,) if isinstance(boundaries, str) else tuple(boundaries)
        dom = s.domain
        if not names:
            raise ValueError("boundaries = (): name at least one boundary")
        for n in names:
            if n not in dom.boundary_ids:
                raise ValueError(f"boundary {n!r} is not a boundary of the domain; it has {sorted(dom.boundary_ids)}")
        self.names = names
        d = s.d
        fdim = d - 1
        facets = np.concatenate([dom.facets(n) for n in names]).astype(np.int32)
        nodes = fem.locate_dofs_topological(s.V, fdim, facets)  # local nodes, owned and ghost
        # indicator of Γ's nodes, summed onto the owners (a ghost node may be seen on a rank whose
        # facets hold it while its owner sees none), then on the reduced space (periodic copies)
        im = s.V.dofmap.index_map
        ind = dolfinx.la.vector(im, 1, dtype=np.float64)
        ind.array[:] = 0.0
        ind.array[nodes] = 1.0
        ind.scatter_reverse(dolfinx.la.InsertMode.add)
        full = s.Ru.create_full_vec()
        full.array[:] = np.repeat((ind.array[: im.size_local] > 0.5).astype(float), d)
        red = s.reduce(full)
        self.mask = red.getArray(readonly=True).reshape(-1, d)[:, 0] > 0.5  # reduced nodes on Γ
        self.n_nodes = s.comm.allreduce(int(self.mask.sum()))
        if self.n_nodes == 0:
            raise ValueError(f"boundaries {names}: no velocity nodes on them")
        self.x = s.node_coordinates()[self.mask]  # (n_local_Γ, d) m
        ds = ufl.Measure("ds", domain=dom.fine, subdomain_data=dom.facet_tags)
        self._ds = sum((ds(dom.boundary_ids[n]) for n in names[1:]), ds(dom.boundary_ids[names[0]]))
        if torque_about_um is None:  # the centroid of Γ, ∫_Γ x ds / |Γ|
            x = ufl.SpatialCoordinate(dom.fine)
            m = [s.comm.allreduce(fem.assemble_scalar(fem.form(f * self._ds)), op=MPI.SUM)
                 for f in (1.0 + 0 * x[0], *[x[i] for i in range(d)])]
            self.centre = np.array(m[1:]) / m[0]
        else:
            c = np.asarray(torque_about_um, dtype=float).reshape(-1)
            if c.shape != (d,) or not np.all(np.isfinite(c)):
                raise ValueError(f"torque_about_um = {torque_about_um!r}: expected {d} finite coordinates (µm)")
            self.centre = c * UM
        self._surface_forms = None
        self._convection: Convection | None = None

    # -- the consistent form --------------------------------------------------------------------
    def from_residual(self, r: PETSc.Vec) -> ForceResult:
        """The force and torque from a reduced momentum residual ``r`` (K u + N(u) - Bᵀp - F, or
        an unsteady step's, with its ρ/Δt m (u - uⁿ) term): F = -Σ_Γ r, T = Σ_Γ (x - x₀) × (-r)."""
        s = self.sys
        Fn = -r.getArray(readonly=True).reshape(-1, s.d)[self.mask]
        F = np.asarray(s.comm.allreduce(Fn.sum(axis=0)))
        T = _cross(self.x - self.centre, Fn)
        T = s.comm.allreduce(T)
        return ForceResult(F, np.asarray(T) if s.d == 3 else float(T), self.centre)

    def residual(self, u: PETSc.Vec, p: PETSc.Vec, *, convection: bool = True, t: float = 0.0,
                 load: PETSc.Vec | None = None, u_old: PETSc.Vec | None = None,
                 dt: float | None = None) -> ForceResult:
        """The consistent force of a steady solution (reduced u, p; ``convection``: include
        N(u) — False for Stokes flow; ``load``: the extra load the solve had, if any). With
        ``u_old`` and ``dt``, of a backward-Euler step (:class:`.monolithic.MonolithicStokes`,
        ``convection=False``): the residual gains (ρ/Δt) M (u - u_old), M the system's consistent
        mass if it has one, else the lumped m, as in :class:`.stokes.StokesSolver`."""
        s = self.sys
        conv = None
        if convection:
            if self._convection is None:
                self._convection = Convection(s)
            conv = self._convection
        r = momentum_residual(s, u, p, convection=conv, t=t, load=load)
        if (u_old is None) != (dt is None):
            raise ValueError(f"u_old and dt go together (got u_old {'set' if u_old is not None else 'None'}, dt = {dt!r})")
        if u_old is not None:
            if not dt > 0:
                raise ValueError(f"dt = {dt!r}: the time step must be a positive number of seconds")
            du = u.copy()
            du.axpy(-1.0, u_old)
            w = s.new_velocity()
            if s.M is not None:
                s.M.mult(du, w)
            else:
                w.pointwiseMult(du, s.m)
            r.axpy(s.fluid.rho / dt, w)
        return self.from_residual(r)

    # -- the surface integral -------------------------------------------------------------------
    def surface(self, u: PETSc.Vec, p: PETSc.Vec) -> ForceResult:
        """-∫_Γ σ n ds and -∫_Γ (x - x₀) × σ n ds on the P1 fields (first order in h)."""
        s = self.sys
        d = s.d
        if self._surface_forms is None:
            self._uf, self._pf = fem.Function(s.V), fem.Function(s.spaces.Vh_scalar)
            self._qc = fem.Function(s.Q)
            msh = s.domain.fine
            n = ufl.FacetNormal(msh)
            x = ufl.SpatialCoordinate(msh)
            sigma = -self._pf * ufl.Identity(d) + s.fluid.mu * (ufl.grad(self._uf) + ufl.grad(self._uf).T)
            tr = -ufl.dot(sigma, n)
            c = [float(v) for v in self.centre]
            r = [x[i] - c[i] for i in range(d)]
            forms = [tr[i] * self._ds for i in range(d)]
            if d == 2:
                forms.append((r[0] * tr[1] - r[1] * tr[0]) * self._ds)
            else:
                forms += [(r[(k + 1) % 3] * tr[(k + 2) % 3] - r[(k + 2) % 3] * tr[(k + 1) % 3]) * self._ds
                          for k in range(3)]
            self._surface_forms = [fem.form(f) for f in forms]
        s.to_function(u, self._uf)
        fine_pressure(s, p, self._qc, self._pf)
        vals = np.array([s.comm.allreduce(fem.assemble_scalar(f), op=MPI.SUM) for f in self._surface_forms])
        F = vals[:d]
        T = float(vals[d]) if d == 2 else vals[d:]
        return ForceResult(F, T, self.centre)


class PointValues:
    """u and p at fixed points (m), located once on T_h; serial and under MPI.

    ``velocity(u)`` -> (n, d), ``pressure(p)`` -> (n,), ``__call__(u, p)`` -> both, on every rank;
    NaN at points outside the mesh (``found`` False there). The rank that owns a point (the lowest
    whose owned cells hold it) evaluates it, an allreduce gathers.
    """

    def __init__(self, system: FluidSystem, points):
        s = self.sys = system
        X = np.asarray(points, dtype=float)
        if X.ndim == 1:
            X = X.reshape(1, -1)
        if X.ndim != 2 or X.shape[1] != s.d or not np.all(np.isfinite(X)):
            raise ValueError(f"points of shape {np.shape(points)}: expected (n, {s.d}) finite coordinates in m")
        self.points = X
        self.evaluator = PointEvaluator(s, X)
        self.found = self.evaluator.found
        Vs = s.spaces.Vh_scalar
        if not np.array_equal(np.asarray(Vs.dofmap.list), np.asarray(s.V.dofmap.list)):
            raise RuntimeError("PointValues: the scalar and vector P1 dofmaps of T_h differ; the shared "
                               "point location cannot be used for the pressure")
        self._qc = fem.Function(s.Q)
        self._qf = fem.Function(Vs)

    def velocity(self, u: PETSc.Vec) -> np.ndarray:
        return self.evaluator.values(u)

    def pressure(self, p: PETSc.Vec) -> np.ndarray:
        s, ev = self.sys, self.evaluator
        q = fine_pressure(s, p, self._qc, self._qf).x.array
        local = np.zeros(ev.n)
        local[ev.mine] = np.einsum("kj,kj->k", ev.lam, q[ev.dofs])
        out = np.empty_like(local)
        s.comm.Allreduce(local, out, op=MPI.SUM)
        out[~ev.found] = np.nan
        return out

    def __call__(self, u: PETSc.Vec, p: PETSc.Vec) -> tuple[np.ndarray, np.ndarray]:
        return self.velocity(u), self.pressure(p)
