"""The assembled discrete fluid system: everything the splitting steps need, built once.

All operators act on *reduced* vectors (periodic restriction applied, see :mod:`.periodic`):

========  =====================================================  ========================
symbol    meaning                                                eq.
========  =====================================================  ========================
m         lumped velocity mass (trapezoidal rule), a vector      (2.45), (2.65)
M         consistent velocity mass (optional)                    (2.40)
K         μ ∫ ∇u : ∇v                                            (2.40)
B         ∫ q div u, q ∈ P1(T_2h): B = (P R_p)ᵀ B_h R_u          (2.34), (2.42)
L_p       ∫ ∇p · ∇q on T_2h (the Uzawa preconditioner)           (2.47), (2.52)
m_p       ∫ q on T_2h (mean-value functional of L²_0)            (2.28)
========  =====================================================  ========================

Dirichlet data ``g(t) = Σ_k s_k(t) G_k`` and body forces ``F(t) = Σ_k s_k(t) F_k`` are stored as
reduced vectors so that the time loop only rescales them.
"""

from __future__ import annotations

import numpy as np
import ufl

from .._dolfinx import MPI, PETSc, dolfinx
from ..domain import Domain
from ..params import FluidParameters
from .bcs import FlowConditions, Inflow, _evaluate
from .periodic import PeriodicMap, periodic_map
from .spaces import P1isoP2, owned_dof_coordinates

__all__ = ["FluidSystem"]


fem = dolfinx.fem


def _assemble_vec(form) -> PETSc.Vec:
    b = fem.petsc.assemble_vector(fem.form(form))
    b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
    return b


def _assemble_mat(form) -> PETSc.Mat:
    A = fem.petsc.assemble_matrix(fem.form(form))
    A.assemble()
    return A


def _product(C: PETSc.Mat) -> PETSc.Mat:
    """A plain copy of a matrix product: PETSc keeps the product's work data (for re-use) attached
    to the result, which doubles the memory of the large restricted operators (3D: ~0.5 GiB each)."""
    D = C.copy()
    C.destroy()
    return D


class FluidSystem:
    """Spaces, periodic maps, operators and boundary data of the P1-iso-P2 / P1 discretisation."""

    def __init__(self, domain: Domain, fluid: FluidParameters = FluidParameters(),
                 flow: FlowConditions | None = None, consistent_mass: bool = False):
        self.domain, self.fluid = domain, fluid
        self.flow = flow = flow if flow is not None else FlowConditions()
        self.comm = domain.comm
        self.d = d = domain.gdim
        self.spaces = sp = P1isoP2.build(domain)
        self.V, self.Q = sp.V, sp.Q
        self._check_boundaries()

        self.Ru: PeriodicMap = periodic_map(sp.V, domain, flow.periodic)
        self.Rp: PeriodicMap = periodic_map(sp.Q, domain, flow.periodic)
        R = self.Ru.R

        u, v = ufl.TrialFunction(sp.V), ufl.TestFunction(sp.V)
        p, q = ufl.TrialFunction(sp.Q), ufl.TestFunction(sp.Q)
        qh = ufl.TestFunction(sp.Vh_scalar)
        one = ufl.as_vector([1.0] * d)

        self.m = self.reduce(_assemble_vec(ufl.inner(one, v) * ufl.dx))
        self.K = _product(_assemble_mat(fluid.mu * ufl.inner(ufl.grad(u), ufl.grad(v)) * ufl.dx).PtAP(R))
        self.M = _product(_assemble_mat(ufl.inner(u, v) * ufl.dx).PtAP(R)) if consistent_mass else None

        Bh = _assemble_mat(qh * ufl.div(u) * ufl.dx)  # fine P1 x velocity
        PR = sp.P.matMult(self.Rp.R)  # fine P1 x reduced coarse P1
        self.B = _product(PR.transposeMatMult(Bh.matMult(R)))  # reduced coarse P1 x reduced velocity
        self.Lp = _product(_assemble_mat(ufl.inner(ufl.grad(p), ufl.grad(q)) * ufl.dx).PtAP(self.Rp.R))
        mp_full = _assemble_vec(q * ufl.dx)
        self.mp = self.Rp.create_reduced_vec()
        self.Rp.R.multTranspose(mp_full, self.mp)
        self.volume = self.mp.sum()
        self.pressure_has_nullspace = len(flow.outflows) == 0

        self._build_dirichlet()
        self._build_body_forces()
        self.u_full = fem.Function(sp.V, name="velocity")
        self.p_full = fem.Function(sp.Q, name="pressure")

    # -- reduced <-> full -------------------------------------------------------------------
    def reduce(self, b_full: PETSc.Vec, out: PETSc.Vec | None = None) -> PETSc.Vec:
        """Rᵀ b: a load on the full space as a load on the reduced space."""
        out = out if out is not None else self.Ru.create_reduced_vec()
        self.Ru.R.multTranspose(b_full, out)
        return out

    def to_function(self, u_red: PETSc.Vec, fn: fem.Function | None = None) -> fem.Function:
        """R u: a reduced velocity as a DOLFINx Function on T_h (ghosts updated)."""
        fn = fn if fn is not None else self.u_full
        self.Ru.R.mult(u_red, fn.x.petsc_vec)
        fn.x.scatter_forward()
        return fn

    def pressure_function(self, p_red: PETSc.Vec, fn: fem.Function | None = None) -> fem.Function:
        fn = fn if fn is not None else self.p_full
        self.Rp.R.mult(p_red, fn.x.petsc_vec)
        fn.x.scatter_forward()
        return fn

    def from_callable(self, f, space: str = "velocity") -> PETSc.Vec:
        """The nodal values of ``f(x) -> (d, n)`` (or (n,) for pressure) as a reduced vector."""
        if space == "velocity":
            fn, R = fem.Function(self.V), self.Ru
        else:
            fn, R = fem.Function(self.Q), self.Rp
        fn.interpolate(f)
        return R.restrict_values(fn.x.petsc_vec)

    def node_coordinates(self, space: str = "velocity") -> np.ndarray:
        """Coordinates (n, d) of the reduced dofs' nodes: one row per velocity node (its d
        components are consecutive dofs) or per pressure dof."""
        d = self.d
        if space == "velocity":
            return self.from_callable(lambda x: x[:d]).getArray(readonly=True).reshape(-1, d).copy()
        if space != "pressure":
            raise ValueError(f"space = {space!r}; accepted: 'velocity', 'pressure'")
        return np.column_stack([self.from_callable(lambda x, a=a: x[a], space="pressure").getArray(readonly=True)
                                for a in range(d)])

    def max_speed(self, u: PETSc.Vec) -> float:
        """The largest nodal speed |u| of a reduced velocity over all ranks (einsum: 4× faster
        than ``(u*u).sum(1)``; the guard and the advection's sub-step count ask every step)."""
        a = u.getArray(readonly=True).reshape(-1, self.d)
        return self.comm.allreduce(float(np.sqrt(np.einsum("ij,ij->i", a, a).max(initial=0.0))), op=MPI.MAX)

    def new_velocity(self) -> PETSc.Vec:
        return self.Ru.create_reduced_vec()

    def new_pressure(self) -> PETSc.Vec:
        return self.Rp.create_reduced_vec()

    # -- boundary data ------------------------------------------------------------------------
    def _check_boundaries(self):
        kinds = self.flow.named_boundaries()
        dom = self.domain
        for name in kinds:
            if name not in dom.boundary_ids:
                raise ValueError(
                    f"flow boundary {name!r} is not a boundary of the domain (it has {sorted(dom.boundary_ids)})"
                )
        lo, hi, tol = dom.lower, dom.upper, 1e-6 * dom.h
        fdim = dom.gdim - 1
        dom.fine.topology.create_connectivity(fdim, 0)
        for name in dom.boundary_ids:
            if name in kinds:
                continue
            facets = dom.facets(name)
            x = dolfinx.mesh.compute_midpoints(dom.fine, fdim, facets)
            on_periodic = np.zeros(x.shape[0], dtype=bool)
            for a in self.flow.periodic:
                on_periodic |= (np.abs(x[:, a] - lo[a]) < tol) | (np.abs(x[:, a] - hi[a]) < tol)
            if self.comm.allreduce(int((~on_periodic).sum())):
                raise ValueError(
                    f"boundary {name!r} has no condition: make it a wall, inflow or outflow, or its axis periodic"
                )

    def _build_dirichlet(self):
        dom, V, d = self.domain, self.V, self.d
        fdim = d - 1
        bs = d
        n_own_nodes = V.dofmap.index_map.size_local
        xnodes = owned_dof_coordinates(V).T
        count_full = self.Ru.create_full_vec()
        count_full.set(0.0)
        inflow_full = self.Ru.create_full_vec()
        inflow_full.set(0.0)
        terms = []
        for bc in self.flow.dirichlet:
            facets = np.concatenate([dom.facets(n) for n in bc.boundaries]).astype(np.int32)
            nodes = fem.locate_dofs_topological(V, fdim, facets)
            nodes = nodes[nodes < n_own_nodes]
            dofs = (nodes[:, None] * bs + np.arange(bs)).reshape(-1)
            g = self.Ru.create_full_vec()
            g.set(0.0)
            vals = bc.values(xnodes[:, nodes], d).T.reshape(-1)
            g.array[dofs] = vals
            count_full.array[dofs] += 1.0
            if isinstance(bc, Inflow):
                inflow_full.array[dofs] = 1.0
            terms.append((bc.schedule, g))
        count = self.reduce(count_full)
        cnt = count.array
        self.dirichlet_local = np.flatnonzero(cnt > 0.5).astype(PETSc.IntType)
        rstart = count.getOwnershipRange()[0]
        self.dirichlet_global = (self.dirichlet_local + rstart).astype(PETSc.IntType)
        inv = np.where(cnt > 0.5, 1.0 / np.maximum(cnt, 1.0), 0.0)
        self.dirichlet_terms = []
        for schedule, g in terms:
            G = self.reduce(g)
            G.array[:] *= inv
            self.dirichlet_terms.append((schedule, G))
        self.inflow_local = np.flatnonzero(self.reduce(inflow_full).array > 0.5).astype(PETSc.IntType)
        self.free_mask = np.ones(count.getLocalSize(), dtype=bool)
        self.free_mask[self.dirichlet_local] = False
        self._g = self.new_velocity()
        self._g_factors = None  # the schedules' values s(t) of the data held in self._g
        #: incremented whenever the shared g(t) of :meth:`dirichlet_values` is rebuilt, so that
        #: data derived from it (a solver's lifting K g) can be kept while it is unchanged
        self.dirichlet_version = getattr(self, "dirichlet_version", -1) + 1  # (never reused)

    def dirichlet_values(self, t: float, out: PETSc.Vec | None = None) -> PETSc.Vec:
        """g(t) = Σ s_i(t) G_i on the reduced space (zero away from Dirichlet dofs). Without ``out``
        the result is a shared vector, rebuilt only when a schedule's value s_i(t) changes (walls
        that move steadily: never after the first step): read it, do not write to it."""
        factors = tuple(schedule(t) for schedule, _ in self.dirichlet_terms)
        if out is None:
            if factors == self._g_factors:
                return self._g
            self._g_factors = factors
            self.dirichlet_version += 1
        out = out if out is not None else self._g
        out.zeroEntries()
        for s, (_, G) in zip(factors, self.dirichlet_terms):
            if s != 0.0:
                out.axpy(s, G)
        return out

    def apply_dirichlet(self, u: PETSc.Vec, t: float) -> None:
        """Overwrite the Dirichlet dofs of ``u`` with g(t)."""
        g = self.dirichlet_values(t)
        u.array[self.dirichlet_local] = g.array[self.dirichlet_local]

    def _build_body_forces(self):
        v = ufl.TestFunction(self.V)
        self.body_force_terms = []
        for bf in self.flow.body_forces:
            if bf.expression is not None:  # exact quadrature of a symbolic force (manufactured solutions)
                f = bf.expression(ufl.SpatialCoordinate(self.domain.fine))
            else:
                f = fem.Function(self.V)
                f.interpolate(lambda x, bf=bf: _evaluate(bf.density, x, self.d))
            self.body_force_terms.append((bf.schedule, self.reduce(_assemble_vec(ufl.inner(f, v) * ufl.dx))))

    def body_force(self, t: float, out: PETSc.Vec) -> PETSc.Vec:
        """Add ∫ f(t)·v to ``out`` (reduced)."""
        for schedule, F in self.body_force_terms:
            s = schedule(t)
            if s != 0.0:
                out.axpy(s, F)
        return out

    # -- diagnostics ----------------------------------------------------------------------------
    def divergence_norm(self, u: PETSc.Vec) -> float:
        """‖B u‖₂ relative to ‖B‖·‖u‖: the discrete divergence (2.34) of a reduced velocity."""
        r = self.new_pressure()
        self.B.mult(u, r)
        scale = self.B.norm(PETSc.NormType.INFINITY) * max(u.norm(PETSc.NormType.INFINITY), 1e-300)
        return r.norm(PETSc.NormType.INFINITY) / scale

    def kinetic_energy(self, u: PETSc.Vec) -> float:
        """½ ρ uᵀ m u with the lumped mass (J per unit length in 2D)."""
        w = u.copy()
        w.pointwiseMult(u, u)
        return 0.5 * self.fluid.rho * w.dot(self.m)

    def remove_pressure_mean(self, p: PETSc.Vec) -> None:
        """Shift p into L²_0 (2.28) when the pressure is only defined up to a constant."""
        if self.pressure_has_nullspace:
            p.shift(-p.dot(self.mp) / self.volume)
