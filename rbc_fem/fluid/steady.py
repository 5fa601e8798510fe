"""The steady Navier–Stokes problem on P1-iso-P2 / P1, solved by Newton or Picard through PETSc SNES.

Find reduced (u, p) (and multipliers λ where there are obstacles) with

    K u + N(u) - Bᵀ p - Cᵀ λ = F,      -B u = 0,      -C u = 0,      u = g on Γ_D,

K, B, F as in :mod:`.system` ((2.33)-(2.34) without the time derivative), N(u) = Rᵀ ∫ ρ (u·∇)u · v
the convective term of (2.1) in its convective form, C the DLM point constraints of §2.3.6
(:class:`.dlm.PointConstraints`, optional). Outflows are traction free in the sense of the weak
form (μ ∂u/∂n - p n = 0, "do nothing"); an extra load (a prescribed traction ∫_Γ t·v) can be given.

The Jacobian [[K + N'(u), -Bᵀ, -Cᵀ], [-B, 0, 0], [-C, 0, 0]] is assembled monolithically (AIJ, the
velocity block re-assembled at every Newton step; Picard keeps only ρ (u·∇)δu) and solved by MUMPS
by default. Options prefix ``rbc_steady_``: ``-rbc_steady_snes_*`` for the nonlinear solver,
``-rbc_steady_ksp_*`` / ``-rbc_steady_pc_*`` for the linear one; with ``-rbc_steady_pc_type
fieldsplit`` the fields ``u`` and ``p`` (and ``lambda``) are set on the PC. Dirichlet rows are
``c (u - g)`` (c the mean diagonal of K, so that they weigh like momentum rows), the pinned
pressure row (no outflow: the pressure's constant (2.32)) is ``c_p p``; the pressure is then
shifted into L²_0 as in the time steppers.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import ufl

from .._dolfinx import PETSc, dolfinx
from .linalg import clear_options, set_default_options
from .stokes import coupling_blocks
from .system import FluidSystem

__all__ = ["SteadyNavierStokes", "SteadyInfo", "Convection", "momentum_residual"]

fem = dolfinx.fem

METHODS = ("newton", "picard", "stokes")

DEFAULTS = {
    "snes_type": "newtonls", "snes_rtol": 1e-10, "snes_atol": 1e-50, "snes_stol": 0.0, "snes_max_it": 50,
    "ksp_type": "preonly", "pc_type": "lu", "pc_factor_mat_solver_type": "mumps",
}


class Convection:
    """The convective term N(u) = Rᵀ ∫ ρ (u·∇)u · v and its Jacobians on the reduced space.

    ``residual(u_red, out)`` adds nothing: it writes N(u) into ``out``; ``matrix(u_red, kind)``
    returns the reduced matrix of ``"newton"`` (K + N'(u): ρ(δu·∇)u + ρ(u·∇)δu) or ``"picard"``
    (K + ρ(u·∇)δu) or ``"stokes"`` (K), K = μ ∫ ∇δu : ∇v, as a fresh PETSc Mat with one fixed
    sparsity pattern.
    """

    def __init__(self, system: FluidSystem):
        s = system
        self.sys = s
        V = s.V
        self.uh = fem.Function(V, name="u_convecting")
        du, v = ufl.TrialFunction(V), ufl.TestFunction(V)
        rho, mu = s.fluid.rho, s.fluid.mu
        u = self.uh
        self.form_N = fem.form(rho * ufl.inner(ufl.grad(u) * u, v) * ufl.dx)
        visc = mu * ufl.inner(ufl.grad(du), ufl.grad(v)) * ufl.dx
        self.forms = {
            "newton": fem.form(visc + rho * ufl.inner(ufl.grad(du) * u + ufl.grad(u) * du, v) * ufl.dx),
            "picard": fem.form(visc + rho * ufl.inner(ufl.grad(du) * u, v) * ufl.dx),
            "stokes": fem.form(visc),
        }
        self._b = fem.petsc.create_vector(V)
        self._A = {}
        self.periodic = bool(s.flow.periodic)

    def residual(self, u: PETSc.Vec, out: PETSc.Vec) -> PETSc.Vec:
        """out = N(u) (reduced)."""
        self.sys.to_function(u, self.uh)
        b = self._b
        with b.localForm() as bl:
            bl.set(0.0)
        fem.petsc.assemble_vector(b, self.form_N)
        b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        return self.sys.reduce(b, out)

    def matrix(self, u: PETSc.Vec | None, kind: str) -> PETSc.Mat:
        """The reduced velocity block of the Jacobian at ``u`` (see the class docstring)."""
        if kind not in self.forms:
            raise ValueError(f"kind = {kind!r}: accepted are {tuple(self.forms)}")
        if u is not None:
            self.sys.to_function(u, self.uh)
        A = self._A.get(kind)
        if A is None:
            A = self._A[kind] = fem.petsc.create_matrix(self.forms[kind])
        A.zeroEntries()
        fem.petsc.assemble_matrix(A, self.forms[kind])
        A.assemble()
        if not self.periodic:  # R = I (no periodic axis): the full matrix is the reduced one
            return A
        C = A.PtAP(self.sys.Ru.R)
        D = C.copy()
        C.destroy()
        return D


def momentum_residual(system: FluidSystem, u: PETSc.Vec, p: PETSc.Vec, *, convection: Convection | None = None,
                      t: float = 0.0, load: PETSc.Vec | None = None, out: PETSc.Vec | None = None) -> PETSc.Vec:
    """r = K u + N(u) - Bᵀ p - F(t) - load on every reduced velocity dof, Dirichlet dofs included
    (no N without ``convection``): zero at the free dofs of a steady solution; at the nodes of a
    wall it is the nodal reaction, minus the force of the fluid on the wall (:mod:`.forces`)."""
    s = system
    r = out if out is not None else s.new_velocity()
    s.K.mult(u, r)
    w = s.new_velocity()
    s.B.multTranspose(p, w)
    r.axpy(-1.0, w)
    if convection is not None:
        r.axpy(1.0, convection.residual(u, w))
    w.zeroEntries()
    s.body_force(t, w)
    r.axpy(-1.0, w)
    if load is not None:
        r.axpy(-1.0, load)
    return r


@dataclass
class SteadyInfo:
    """What :meth:`SteadyNavierStokes.solve` did."""

    method: str  # "newton", "picard" or "stokes"
    iterations: int  # nonlinear iterations (SNES)
    residuals: list[float]  # ‖residual‖₂ before each iteration and after the last
    linear_iterations: list[int]  # KSP iterations per nonlinear iteration
    reason: str  # SNES's converged reason
    converged: bool
    seconds: float  # wall time of the solve (set-up of the SNES excluded)
    setup_seconds: float  # the constructor's
    divergence: float  # ‖B u‖∞ relative (FluidSystem.divergence_norm)
    unknowns: int  # size of the saddle-point system
    notes: list[str] = field(default_factory=list)


def _reason_name(reason: int) -> str:
    for name, value in vars(PETSc.SNES.ConvergedReason).items():
        if not name.startswith("_") and value == reason:
            return name
    return str(reason)


class SteadyNavierStokes:
    """Steady Navier–Stokes (or Stokes) flow on a :class:`.system.FluidSystem` by SNES.

    Args:
        system: the discrete fluid system (walls, inflows, outflows, periodicity, body forces).
        method: ``"newton"`` (default), ``"picard"`` (the Oseen linearisation, linear
            convergence, larger basin) or ``"stokes"`` (no convection: one linear solve).
        constraints: a :class:`.dlm.PointConstraints` for obstacles (their multipliers are
            written to ``constraints.lam``), or None.
        prefix: PETSc options prefix of the SNES (and its KSP/PC).
        rtol, max_it: defaults of ``snes_rtol`` / ``snes_max_it`` (options override them).
        pressure_regularisation: δ of the obstacles' pressure block (:class:`.stokes.StokesSolver`).

    ``solve(u0=None, load=None) -> (u, p, info)``: reduced vectors and a :class:`SteadyInfo`;
    raises RuntimeError when SNES does not converge (``check=False``: return anyway).
    """

    def __init__(self, system: FluidSystem, *, method: str = "newton", constraints=None,
                 prefix: str = "rbc_steady_", rtol: float = 1e-10, max_it: int = 50,
                 pressure_regularisation: float = 1e-10):
        c0 = time.perf_counter()
        if method not in METHODS:
            raise ValueError(f"method = {method!r}: accepted are {METHODS}")
        s = self.sys = system
        self.method, self.prefix, self.constraints = method, prefix, constraints
        if not (0 < rtol < 1) or int(max_it) < 1:
            raise ValueError(f"rtol = {rtol!r}, max_it = {max_it!r}: accepted are 0 < rtol < 1 and max_it >= 1")
        self.rtol, self.max_it = float(rtol), int(max_it)
        self.convection = Convection(s)
        kind = method
        A = self.convection.matrix(None, kind)  # u = 0: the pattern (values replaced each step)
        Bt, mB, Z, _ = coupling_blocks(s, constraints, pressure_regularisation)  # as StokesSolver's
        self._blocks = [[A, Bt], [mB, Z]]
        if constraints is not None:
            Cb = constraints.blocked_matrix()
            CbT = Cb.copy()
            CbT.transpose()
            CbT.scale(-1.0)
            Cb.scale(-1.0)
            nl_loc, nl_glob = Cb.getSizes()[0]
            Zl = PETSc.Mat().createAIJ([(nl_loc, nl_glob), (nl_loc, nl_glob)], nnz=1, comm=s.comm)
            zl = Cb.createVecLeft()
            zl.zeroEntries()
            Zl.setDiagonal(zl)
            Zl.assemble()
            self._blocks = [[A, Bt, CbT], [mB, Z, None], [Cb, None, Zl]]
        nest = PETSc.Mat().createNest(self._blocks, comm=s.comm)
        self.iss = nest.getNestISs()[0]
        self.isu, self.isp = self.iss[0], self.iss[1]
        self.J = nest.convert("aij")  # (in place: self.J is the converted nest)
        self.J.setOption(PETSc.Mat.Option.KEEP_NONZERO_PATTERN, True)
        self._lo = self.J.getOwnershipRange()[0]
        self._iu = self.isu.getIndices() - self._lo
        self._ip = self.isp.getIndices() - self._lo
        self._il = self.iss[2].getIndices() - self._lo if constraints is not None else None
        # row weights of the Dirichlet and pinned rows (momentum-like magnitudes)
        diag = s.K.getDiagonal()
        self.c_u = s.comm.allreduce(float(np.abs(diag.getArray(readonly=True)).sum())) / max(diag.getSize(), 1)
        self.c_u = self.c_u if self.c_u > 0 else 1.0
        self.pin = None
        if s.pressure_has_nullspace and s.comm.rank == 0 and self._ip.size:
            self.pin = int(self._ip[0])  # local position of the pinned pressure unknown
        fixed = [self._iu[s.dirichlet_local]]
        if self.pin is not None:
            fixed.append(np.array([self.pin]))
        self._fixed_local = np.concatenate(fixed).astype(np.int64)
        self._fixed_global = (self._fixed_local + self._lo).astype(PETSc.IntType)
        self._g = s.dirichlet_values(0.0).copy()
        self._zero_fixed_rows(self.J)
        self._u, self._p, self._r = s.new_velocity(), s.new_pressure(), s.new_velocity()
        self._load: PETSc.Vec | None = None
        self._f_hist: list[float] = []  # residual norms of the current solve (the convergence test's)
        self._stagnated = False  # whether the current solve stopped at the round-off floor
        self._rp = s.new_pressure()
        self._snes = self._make_snes()
        self.setup_seconds = time.perf_counter() - c0

    # -- SNES -----------------------------------------------------------------------------------
    @property
    def snes(self) -> PETSc.SNES:
        """The PETSc SNES (its KSP and PC: ``snes.getKSP()``), configured from the options prefix."""
        return self._snes

    def _make_snes(self) -> PETSc.SNES:
        s = self.sys
        defaults = {**DEFAULTS, "snes_rtol": self.rtol, "snes_max_it": self.max_it}
        if self.method == "picard":
            defaults["snes_linesearch_type"] = "basic"
        elif self.method == "stokes":
            defaults.update(snes_type="ksponly")
        else:
            defaults["snes_linesearch_type"] = "bt"
        if self.constraints is not None:
            defaults["mat_mumps_icntl_14"] = 200  # (see StokesSolver: pivoting needs workspace)
        inserted = set_default_options(self.prefix, defaults)
        try:
            snes = PETSc.SNES().create(s.comm)
            snes.setOptionsPrefix(self.prefix)
            self._F = self.J.createVecLeft()
            snes.setFunction(self._residual, self._F)
            snes.setJacobian(self._jacobian, self.J, self.J)
            snes.setConvergenceHistory(length=1000, reset=True)
            snes.setFromOptions()
            if self.method == "newton" and snes.getType() == "newtonls":
                snes.setConvergenceTest(self._converged)
            pc = snes.getKSP().getPC()
            if pc.getType() == "fieldsplit":
                names = ["u", "p", "lambda"]
                pc.setFieldSplitIS(*[(names[i], is_) for i, is_ in enumerate(self.iss)])
        finally:
            clear_options(inserted)
        return snes

    #: Newton stops when the residual, already below STAGNATION × its start, no longer halves: the
    #: round-off floor of the saddle point (a DLM cylinder at D/h = 20 reached 1.7e-10 of the initial
    #: residual in 5 steps, then 12 more steps at the same 1.1e-18 before snes_rtol = 1e-10 held)
    STAGNATION = 1e-8

    def _converged(self, snes, it: int, norms) -> int:
        """SNES's default test (``snes_rtol``, ``snes_atol``, ``snes_max_it``), plus the stagnation
        rule of :attr:`STAGNATION` (reported as ``"STAGNATED_AT_ROUNDOFF"``)."""
        _, _, fnorm = norms
        rtol, atol, _, max_it = snes.getTolerances()
        R = PETSc.SNES.ConvergedReason
        if it == 0:
            self._f_hist = [fnorm]
            self._stagnated = False
        else:
            self._f_hist.append(fnorm)
        f0 = self._f_hist[0]
        if not np.isfinite(fnorm):
            return R.DIVERGED_FNORM_NAN
        if fnorm <= atol:
            return R.CONVERGED_FNORM_ABS
        if it > 0 and fnorm <= rtol * f0:
            return R.CONVERGED_FNORM_RELATIVE
        if it > 1 and fnorm <= self.STAGNATION * f0 and fnorm > 0.5 * self._f_hist[-2]:
            self._stagnated = True
            return R.CONVERGED_ITS
        if it >= max_it:
            return R.DIVERGED_MAX_IT
        return R.ITERATING

    def _split(self, x: PETSc.Vec) -> None:
        a = x.getArray(readonly=True)
        self._u.array[:] = a[self._iu]
        self._p.array[:] = a[self._ip]

    def _residual(self, snes, x: PETSc.Vec, F: PETSc.Vec) -> None:
        s = self.sys
        self._split(x)
        conv = None if self.method == "stokes" else self.convection
        r = momentum_residual(s, self._u, self._p, convection=conv, load=self._load, out=self._r)
        s.B.mult(self._u, self._rp)
        xa = x.getArray(readonly=True)
        Fa = F.getArray()
        Fa[self._iu] = r.getArray(readonly=True)
        Fa[self._ip] = -self._rp.getArray(readonly=True)
        if self.constraints is not None:
            lam = PETSc.Vec().createWithArray(xa[self._il].copy(), comm=s.comm)
            Cb = self._blocks[2][0]  # -C
            wu = s.new_velocity()
            Cb.multTranspose(lam, wu)  # -Cᵀ λ
            Fa[self._iu] += wu.getArray(readonly=True)
            wl = Cb.createVecLeft()
            Cb.mult(self._u, wl)
            Fa[self._il] = wl.getArray(readonly=True)
            Zd = self._blocks[1][1].getDiagonal()  # pressure regularisation inside ω
            Fa[self._ip] += Zd.getArray(readonly=True) * xa[self._ip]
        dl = self._iu[s.dirichlet_local]
        Fa[dl] = self.c_u * (xa[dl] - self._g.getArray(readonly=True)[s.dirichlet_local])
        if self.pin is not None:
            Fa[self.pin] = self.c_u * xa[self.pin]
        del Fa

    def _jacobian(self, snes, x: PETSc.Vec, J: PETSc.Mat, P: PETSc.Mat) -> None:
        s = self.sys
        self._split(x)
        A = self.convection.matrix(None if self.method == "stokes" else self._u, self.method)
        blocks = [row[:] for row in self._blocks]
        blocks[0][0] = A
        nest = PETSc.Mat().createNest(blocks, comm=s.comm)
        Jn = nest.convert("aij")  # in place
        Jn.copy(J, structure=PETSc.Mat.Structure.SAME_NONZERO_PATTERN)
        Jn.destroy()
        if A is not self.convection._A.get(self.method):
            A.destroy()
        self._zero_fixed_rows(J)

    def _zero_fixed_rows(self, J: PETSc.Mat) -> None:
        J.zeroRows(self._fixed_global, diag=self.c_u)

    # -- the solve ------------------------------------------------------------------------------
    def solve(self, u0=None, load: PETSc.Vec | None = None, check: bool = True):
        """Solve from ``u0`` (reduced velocity, a callable ``f(x) -> (d, n)``, or None: zero; its
        Dirichlet values are replaced by the data g) with an optional extra load (reduced, e.g. a
        traction ∫_Γ t·v). Returns reduced (u, p) and a :class:`SteadyInfo`."""
        s = self.sys
        c0 = time.perf_counter()
        self._g = s.dirichlet_values(0.0).copy()
        self._load = load
        x = self.J.createVecRight()
        x.zeroEntries()
        if u0 is not None:
            u0v = s.from_callable(u0) if callable(u0) else u0
            if u0v.getLocalSize() != self._u.getLocalSize():
                raise ValueError(f"u0 has {u0v.getLocalSize()} local entries; the reduced velocity has "
                                 f"{self._u.getLocalSize()} (give a FluidSystem.new_velocity() vector or a callable)")
            x.array[self._iu] = u0v.getArray(readonly=True)
        x.array[self._iu[s.dirichlet_local]] = self._g.getArray(readonly=True)[s.dirichlet_local]
        snes = self._snes
        snes.setConvergenceHistory(length=1000, reset=True)
        snes.solve(None, x)
        reason = snes.getConvergedReason()
        res, lits = snes.getConvergenceHistory()
        res = list(res)
        if not res or snes.getType() == "ksponly":  # (ksponly keeps no history): the final residual
            F = self._F.duplicate()
            self._residual(snes, x, F)
            res = [*res, F.norm()]
        self._split(x)
        u, p = self._u.copy(), self._p.copy()
        if self.constraints is not None:
            self.constraints.lam[:] = x.getArray(readonly=True)[self._il].reshape(-1, s.d)
        s.remove_pressure_mean(p)
        reason_name = _reason_name(reason)
        if self._stagnated and reason > 0:
            reason_name = "STAGNATED_AT_ROUNDOFF"
        info = SteadyInfo(
            method=self.method, iterations=snes.getIterationNumber(), residuals=[float(v) for v in res],
            linear_iterations=[int(v) for v in lits], reason=reason_name, converged=reason > 0,
            seconds=time.perf_counter() - c0, setup_seconds=self.setup_seconds,
            divergence=s.divergence_norm(u), unknowns=self.J.getSize()[0],
        )
        if check and not info.converged:
            raise RuntimeError(
                f"steady {self.method} solve did not converge: {info.reason} after {info.iterations} iterations, "
                f"residuals {['%.3e' % v for v in info.residuals]} (options prefix {self.prefix!r}: e.g. "
                f"-{self.prefix}snes_max_it, method='picard', or continuation in the Reynolds number)")
        return u, p, info
