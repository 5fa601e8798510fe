"""Semi-implicit immersed-boundary coupling: the membrane's stiff forces solved with the fluid step.

The explicit scheme (2.71)-(2.73) is stable only for Δt of order 1e-8 s with the dissertation's
k_l (see :mod:`.stability`). Here the membrane force at the end of the step is linearised,
F(Xⁿ⁺¹) ≈ F(Xⁿ) - Δt K U, with K a positive semi-definite (Gauss–Newton) Hessian of the stiff
terms, and the node velocity U is solved for together with the fluid. K includes the area
penalty by default: incompressibility would block the area mode in the continuum, but the
discrete interpolated velocity is not exactly area preserving, and with Γ_s explicit a cell in
shear (γ̇ = 500 1/s, h = 1/4 µm) lost 1.5 % of its area in 4 steps at Δt = 3e-6 s; with it
implicit the same cell is stable up to Δt = 3e-5 s (1000× the explicit limit).

The fluid step is a black box with four hooks (:class:`.fluid.monolithic.MonolithicStokes`, the
default under the semi-implicit coupling in Stokes flow, or :class:`.fluid.splitting.LieSplitting`):

1. ``begin_step`` and ``explicit_step``: the fluid step with the explicit force F(Xⁿ) spread at
   the predicted midpoint X̃ = Xⁿ + (Δt/2) U^{n-1}, giving the divergence-free velocity u₀
   (monolithic: one saddle-point solve; Lie: projection, advection, diffusion to u_D, then the
   projection of u_D);
2. U₀ = J u₀ (interpolation at X̃);
3. (I + Δt M K) U = U₀ by GMRES, where M = J A⁻¹ Jᵀ is the *mobility*: one application is one
   ``homogeneous_response`` (the velocity a load alone produces in one step, factorisations
   reused: monolithic, the velocity block of the saddle-point inverse; Lie, diffusion then
   projection of the projected force density) between spreading and interpolation at the same
   weights;
4. ``correct``: uⁿ⁺¹ = u₀ - Δt A⁻¹ Jᵀ K U (Lie: on u_D, so that the next projection yields exactly
   the field whose interpolation is U), and the nodes move, Xⁿ⁺¹ = Xⁿ + Δt U. On the monolithic
   step A⁻¹ Jᵀ K U costs no solve: it is combined from the fluid responses of GMRES's own
   products (:class:`_ResponseRecord`; equal to a fresh solve to round-off, 7e-14 R0 in X and
   8e-12 relative in u over 30 steps, ``tests/test_monolithic.py``).

Why the monolithic step: at the Δt this coupling allows (νΔt/h² ~ 10²-10³) the Lie splitting's
error is of order one and does not decrease with Δt. Measured (cell in shear, γ̇ = 500 1/s,
h = 1/4 µm, 1 ms, node positions, ``tests/test_monolithic.py``): semi-implicit on the monolithic
step converges at first order (errors 5.6e-4, 2.6e-4, 1.1e-4 R0 at Δt = 4e-5, 2e-5, 1e-5 s
against Δt = 2.5e-6 s) and its Δt = 2.5e-6 s run lies 9.1e-4 and 4.6e-4 R0 from the explicit
scheme at Δt = 2e-8 and 1e-8 s (the explicit run converging onto it at first order); on the Lie
step the errors against its own Δt = 2.5e-6 s run are 3.5e-2, 6.7e-3, 8.0e-3 R0 at Δt = 2e-5, 1e-5,
5e-6 s, and that run lies 3.5e-2 R0 from the explicit reference.

GMRES (a PETSc shell matrix, options prefix ``rbc_implicit_``) is
preconditioned by the dense (I + Δt M_lag K)⁻¹, where M_lag is the mobility at the stencil of
the step it was built in, and rebuilt when it has paid for itself: once the GMRES iterations spent
beyond those of the first step after the last rebuild add up to its cost in single solves, or after
``precondition_every`` steps, if given. Two routes build it:

* on one rank with the monolithic step, M_lag = Lᵀ A⁻¹[S, S] L, the block of the saddle inverse
  on the footprint S of the kernels (≈ 1200 velocity dofs for N = 76 at h = 1/8 µm) from MUMPS's
  selected inverse entries (:func:`rbc_fem.fluid.mumps_inverse.selected_inverse`; cost
  ``MonolithicStokes.block_cost``: 6 solves on the 2D dissertation grid, 0.46 s);
* otherwise one homogeneous solve per membrane degree of freedom (d·n columns, batched where
  the fluid step solves many right-hand sides at once; cost d·n times ``batched_cost``: Lie 1,
  monolithic 1/4 to 1 by solver, MUMPS with many right-hand sides 12 against 71 ms per column
  there).

M is symmetric positive semi-definite because spreading is the exact transpose of interpolation,
so the operator is a well-conditioned perturbation of the identity.

Any membrane plugs in (2D ring, 3D triangulated surface: the coupling asks only ``forces(X)`` and
``hessian(X, terms, psd=True)``), provided its K leaves rigid motions alone, K U = 0 for
translations and rotations: the Gauss–Newton part JᵀWJ of rotation-invariant quantities
(lengths, angles, areas, volume) does. A geometric term kept for stretched springs only,
k(1 - L/l)(I - ttᵀ) where l > L, is positive semi-definite too but brakes a rotating membrane
under tension: a stiff sphere in 3D shear spun 8.5 % slower at Δt = 1.05e-5 s (γ̇Δt = 0.02)
than at 1.05e-6 s (``tests/test_ib_implicit_3d.py``, which checks the property for both membranes and runs
the coupling in 3D).

**The direct solve** (``solve="direct"``, scene key ``cell.implicit_solve``): on one rank with the
monolithic step, the mobility is known *exactly* from a block of the saddle inverse,
M = J A⁻¹ Jᵀ = Lᵀ A⁻¹[S, S] L on the current footprint S. The block is held on a dilated
footprint S⁺ ⊇ S (the footprints of the midpoint positions shifted by ±``margin``·h per axis:
S⁺ holds the footprint of every position within margin·h of them) and taken again only when a
step's footprint leaves S⁺; then (I + Δt M K) U = U₀ is solved by dense LU on the d·n membrane
dofs, and the correction costs one solve. Two solves per step in all, against 1 + (GMRES
products) for the Krylov route, and no tolerance: equal to GMRES converged to 1e-12 within
8e-11 R0 (``tests/test_monolithic.py``). Measured in the §3.4 quick scene (24 × 20 µm,
h = 1/4 µm, γ̇ = 4850 1/s, γ̇Δt = 0.02, 300 steps, idle machine): 14.5 ms per step against 29.1 ms
(margin 0.5 / 1 / 2 h: 3 / 1 / 1 blocks, 15.9 / 14.5 / 14.7 ms; a block on S⁺ of ≈ 1000 dofs
takes ≈ 0.1 s). When the footprint leaves S⁺, only the columns of the new dofs are computed
(A⁻¹ is symmetric; the rest is copied), and along periodic axes the block is first tried
*translated* with the cell: the lattice and T_2h repeat every two lattice nodes, so A⁻¹ is
invariant under such shifts (blocks equal to 4e-15 relative; under one-node shifts they differ by
12 %). A cell carried along the channel (§3.5 quick, ≈ h per step) then needs a new block only when
its shape or lateral position changes: 3 blocks in 300 steps, 8.5 ms per step against 19.5 ms for
GMRES. Elsewhere (several ranks, the split step, a footprint beyond ``max_block`` dofs) it falls
back to the Krylov route and says so in ``solve_note``. In 3D footprints grow fast: a sphere of
R = 1.5 µm at h = 1/2 µm has 4.2 k dofs (direct), of R = 2 µm 6.2 k (Krylov); the dissertation's
cell (area ≈ 135 µm², h = 1/4 µm) ≈ 38 k (a shell 6h thick), a 12 GB block.

GMRES (right-preconditioned, so that it monitors the *true* residual) starts from the previous
step's node velocity Uⁿ and stops when the residual is below both ``rtol`` (1e-2) times the
start's residual and ``rtol_velocity`` (1e-3)
times the right-hand side's deviation from its mean, ‖U₀ - Ū₀‖ (:meth:`_converged`). The first
measures the step's *change* of U; the second, Galilean invariant, keeps a poor start (U changing
fast, e.g. an ellipse relaxing at 100x the explicit limit: 46 iterations in its second step)
from loosening the tolerance beyond that of a zero start. A tolerance relative to ‖U₀‖, PETSc's
default, measures the error against the whole node velocity, which in Poiseuille flow is mostly
the cell's translation (2.4 cm/s, against deformation and tank-treading speeds of ~1 mm/s):
measured in the §3.5 quick scene (α = 0.05, Δt = 2.5e-6 s), the old default (zero start, 1e-3
of ‖U₀‖) left the converged trajectory within 10 ms (y_c off by 0.35 µm, θ by 7°) and went on to
a different motion; the default here stays within 5e-4 µm of a rtol = 1e-6 run over 29 ms. On
the dissertation grid in shear (80 × 20 µm, h = 1/8 µm, γ̇ = 500 1/s, Δt = 1e-5 s, 150 steps, the
Lie step), the node positions against a run converged to 1e-10 and the mobility products per step
(GMRES iterations plus the amortised d·n-product preconditioner rebuilds; the reference took
28.0), right-preconditioned (``python benchmarks/gmres_tolerance.py``; 2026-12-15, the other core
busy):

======================================================  ==================  ====================
start, tolerance                                        max |X - X_ref|/R0  products per step
======================================================  ==================  ====================
zero, the default tolerances                            2.2e-6              16.5
Uⁿ, 1e-2 of the start's residual only                   3.3e-5              12.6
Uⁿ, 1e-3 of the start's residual only                   8.4e-7              16.5
Uⁿ, 1e-3 of ‖U₀ - Ū₀‖ (and below the start's residual)  1.0e-5              13.2
Uⁿ, the default (both criteria)                         1.0e-5              13.2
======================================================  ==================  ====================

(The velocity criterion is the one that stops the default here; 263 ms per step against 558 for
the reference. With left preconditioning, before 2026-12-15, the default gave 7.1e-5 at 11.1
products and the old default, a zero start and 1e-3 of ‖U₀‖, 4.8e-4 at 12.2.)

Why the true residual: with left preconditioning GMRES's test reads (I + Δt M_lag K)⁻¹ r, which
measures the error of U only while M_lag is close to the current mobility. A lagged
preconditioner is built at an older stencil, and its stiff modes then misjudge the error.
Measured on the monolithic step (``tests/test_monolithic.py``: 24 × 10 µm, h = 1/4 µm, γ̇ = 500
1/s, Δt = 4e-5 s, 100 steps), node positions against the direct solve, at the default tolerances:

===============================================  ===================  =====================
GMRES                                            max |X - X_dir|/R0   products per step
===============================================  ===================  =====================
left preconditioning (earlier default)           1.4e-3               8.5
left, tolerances 1e-4 / 1e-5                     2.0e-6               12.7
right preconditioning (the default)              1.3e-5               11.6
same, cell 1.5 µm above the centre, γ̇ = 2000     left 1.0e-2,         left 23.6,
1/s, 25 steps (drifting ≈ 0.8 h per step)        right 2.2e-3         right 27.9
===============================================  ===================  =====================

The direct solve has no tolerance and is the accurate route where it is available.
"""

from __future__ import annotations

import time
import weakref

import numpy as np

from .._dolfinx import MPI, PETSc
from ..fluid.linalg import make_ksp
from ..fluid.monolithic import MonolithicStokes
from ..fluid.splitting import LieSplitting
from .coupling import LatticeCoupling

__all__ = ["SemiImplicitIB"]


class _Operator:
    """Shell matrix of I + Δt M K on the membrane's d·n degrees of freedom.

    It holds its owner weakly: PETSc keeps the context (and the KSP the convergence test) in C,
    where Python's garbage collector cannot see the cycle owner → KSP → context → owner, so a
    strong reference kept every finished coupling with its fluid solver alive (0.7 GiB per run on
    the 2D dissertation grid, growing with each case of a task farm)."""

    def __init__(self, owner):
        self.o = weakref.proxy(owner)

    def mult(self, mat, x, y):
        try:
            y.array[:] = self.o.apply_operator(x.getArray(readonly=True))
        except ReferenceError:
            raise RuntimeError("the SemiImplicitIB of this operator was freed") from None


def _weak_method(method):
    """``method`` without a strong reference to its object (see :class:`_Operator`)."""
    ref, name = weakref.WeakMethod(method), method.__qualname__  # (not `method`: it holds its object)

    def call(*args):
        bound = ref()
        if bound is None:
            raise RuntimeError(f"the object of {name} was freed")
        return bound(*args)

    return call


class _ResponseRecord:
    """The mobility products of one GMRES solve, kept so that the correction needs no solve.

    The correction's fluid velocity A⁻¹ Jᵀ K U is linear in U, and GMRES's solution U lies in the
    span of the vectors z_j its products were taken of (the start Uⁿ and the Krylov directions),
    whose responses r_j = A⁻¹ Jᵀ K z_j the products computed already. So U = Σ a_j z_j (least
    squares on the d·n membrane dofs, checked) gives the correction Σ a_j r_j exactly up to
    round-off. Used where the fluid step's final response is the mobility's
    (``final_response_is_homogeneous``, the monolithic step); ``limit`` caps the memory (one
    fluid velocity per product)."""

    def __init__(self, limit: int = 40):
        self.limit = limit
        self.z: list[np.ndarray] = []
        self.r: list[np.ndarray] = []
        self.active = False

    def start(self) -> None:
        self.z.clear()
        self.r.clear()
        self.active = True

    def add(self, z: np.ndarray, r: PETSc.Vec) -> None:
        if not self.active:
            return
        if len(self.z) >= self.limit:
            self.active = False
            self.z.clear()
            self.r.clear()
            return
        self.z.append(np.array(z, copy=True))
        self.r.append(r.getArray(readonly=True).copy())

    def combine(self, U: np.ndarray, out: PETSc.Vec, tol: float = 1e-10) -> bool:
        """out = Σ a_j r_j with U = Σ a_j z_j; False (out untouched) if U is not in the span
        to ``tol`` or the combination would lose more than ~1e-6 to cancellation."""
        was_active, self.active = self.active, False
        unorm = float(np.linalg.norm(U))
        if not was_active or not self.z or unorm == 0.0:
            if was_active and unorm == 0.0:
                out.zeroEntries()
                return True
            return False
        Z = np.stack(self.z, axis=1)
        a = np.linalg.lstsq(Z, U, rcond=None)[0]
        if np.linalg.norm(Z @ a - U) > tol * unorm:
            return False
        if float(np.abs(a) @ np.linalg.norm(Z, axis=0)) > 1e6 * unorm:
            return False
        arr = out.array
        arr[:] = 0.0
        for aj, rj in zip(a, self.r):
            arr += aj * rj
        return True


class _DensePC:
    """Python PC applying a dense inverse (the lagged preconditioner)."""

    def __init__(self):
        self.inverse = None

    def apply(self, pc, x, y):
        y.array[:] = self.inverse @ x.getArray(readonly=True)


class SemiImplicitIB:
    """A fluid step (monolithic or Lie) and a membrane advanced with linearised implicit membrane forces.

    ``solve``: "krylov" (GMRES with ``rtol``, ``rtol_velocity``, the lagged preconditioner rebuilt
    when it has paid for itself or every ``precondition_every`` steps) or "direct" (the exact
    mobility from a block held on the footprint dilated by ``margin`` lattice spacings, at most
    ``max_block`` dofs, ``translate``d along periodic axes; falls back to "krylov" where not
    available, see ``solve_note``). See the module docstring for both. The class defaults to
    "krylov", the route every fluid step supports; scenes default to "direct"
    (``cell.implicit_solve``)."""

    def __init__(self, fluid: MonolithicStokes | LieSplitting, membrane, X0: np.ndarray, *, rtol: float = 1e-2,
                 rtol_velocity: float = 1e-3,
                 precondition_every: int | None = None,
                 hessian_terms=("stretch", "bend", "area"), coupling: LatticeCoupling | None = None,
                 prefix: str = "rbc_implicit_", initial_guess: str = "previous", solve: str = "krylov",
                 margin: float = 1.0, max_block: int = 6000, translate: bool = True):
        self.fluid, self.membrane = fluid, membrane
        if solve not in ("krylov", "direct"):
            raise ValueError(f"solve = {solve!r}; accepted: 'krylov', 'direct'")
        if not 0 < margin <= 4:
            raise ValueError(f"margin = {margin!r}; accepted: a number of lattice spacings in (0, 4]")
        self.solve, self.margin, self.max_block = solve, float(margin), int(max_block)
        self.translate = bool(translate)  # direct solve: reuse the block for a translated footprint
        self.solve_note = "GMRES on mobility products" if solve == "krylov" else ""
        self._held_dofs = None  # direct solve: the held footprint S⁺ and the block A⁻¹[S⁺, S⁺]
        self._held_block = None
        self._held_shift = None  # lattice nodes from the held block's frame to the current one
        self._held_centroid = None  # the membrane's centroid when the block was taken
        self._node_ij = None  # lattice index of every local reduced node (translations)
        self.blocks_shifted = 0  # steps that found their footprint in the block by a translation
        self.blocks_held = 0
        self.blocks_extended = 0  # of blocks_held: from the previous block and the new dofs' columns
        if initial_guess not in ("previous", "zero"):
            raise ValueError(f"initial_guess = {initial_guess!r}; accepted: 'previous', 'zero'")
        self.initial_guess = initial_guess
        self.coupling = coupling if coupling is not None else LatticeCoupling(fluid.sys)
        self.X = np.array(X0, dtype=float, copy=True)
        n, d = self.X.shape
        if d != fluid.sys.d:
            raise ValueError(f"membrane positions have shape {self.X.shape}; expected (n, {fluid.sys.d})")
        self.n, self.d = n, d
        self.U = np.zeros_like(self.X)
        self.F = np.zeros_like(self.X)
        self.hessian_terms = tuple(hessian_terms)
        self.precondition_every = precondition_every
        self._excess = 0  # GMRES iterations beyond the fresh preconditioner's, since the rebuild
        self._fresh_iterations = None
        self._rebuild_cost = None  # of the last rebuild, in mobility products
        self._load = fluid.sys.new_velocity()
        self._resp = fluid.sys.new_velocity()
        self._record = _ResponseRecord() if getattr(fluid, "final_response_is_homogeneous", False) else None
        self.corrections_reused = 0
        self._st = None
        self._K = None
        self._since_rebuild = None
        self.iterations = 0
        self.mobility_products = 0  # fluid solves (columns) for the mobility, besides the explicit step's
        self.inverse_blocks = 0  # preconditioner rebuilds by selected inverse entries (no solves)
        # wall time of the explicit fluid step, of (I + Δt M K) U = U₀ (GMRES, or the direct solve's
        # dense LU with its blocks), of the preconditioner/block builds, and of the correction
        self.timings: dict[str, float] = {"fluid": 0.0, "membrane_solve": 0.0, "preconditioner": 0.0, "correction": 0.0}
        size = n * d
        self._mat = PETSc.Mat().createPython([size, size], context=_Operator(self), comm=MPI.COMM_SELF)
        self._mat.setUp()
        self._pc = _DensePC()
        self.ksp = make_ksp(MPI.COMM_SELF, self._mat, prefix,
                            {"ksp_type": "gmres", "ksp_rtol": rtol, "ksp_max_it": 400, "ksp_gmres_restart": 400,
                             "pc_type": "python", "ksp_pc_side": "right"},
                            pc_context=self._pc, setup=False)
        self.rtol, self.rtol_velocity = self.ksp.getTolerances()[0], rtol_velocity
        self.ksp.setConvergenceTest(_weak_method(self._converged))
        self._rhs, self._sol = self._mat.createVecs()
        if solve == "direct" and not (self.coupling.comm.size == 1 and hasattr(fluid, "homogeneous_block")):
            self._fall_back("it needs one rank and a fluid step with homogeneous_block (monolithic)")

    def _fall_back(self, why: str) -> None:
        self.solve = "krylov"
        self.solve_note = f"direct solve not available ({why}): GMRES on mobility products"

    def _converged(self, ksp, its, rnorm):
        """Stop when the residual (the true one: right preconditioning) is below rtol times the
        start's residual *and* below rtol_velocity times the right-hand side's deviation from its
        mean (the cell's translation removed): the step's change of U is resolved, and a poor start
        (U changing fast) cannot loosen the tolerance beyond that of a zero start."""
        if its == 0:
            b = self._rhs.getArray(readonly=True).reshape(self.n, self.d)
            dev = (b - b.mean(axis=0)).reshape(-1)
            # the norms of the residual GMRES monitors: the true one (right preconditioning, the
            # default) or the preconditioned one (left)
            P = (lambda v: v) if self.ksp.getPCSide() == PETSc.PC.Side.RIGHT else (lambda v: self._pc.inverse @ v)
            bnorm = float(np.linalg.norm(P(dev)))
            floor = 1e-10 * float(np.linalg.norm(P(b.reshape(-1))))  # round-off: a uniform U₀
            self._ttol = max(min(self.rtol * rnorm, self.rtol_velocity * bnorm), floor)
        if rnorm <= self._ttol:
            return PETSc.KSP.ConvergedReason.CONVERGED_RTOL
        return PETSc.KSP.ConvergedReason.ITERATING

    @property
    def t(self) -> float:
        return self.fluid.t

    # -- the mobility M = J A⁻¹ Jᵀ -----------------------------------------------------------
    def _response(self, V: np.ndarray, final: bool = False) -> PETSc.Vec:
        """The fluid velocity that node forces V (n, d) alone produce in one step (the fluid
        scheme's ``homogeneous_response``: divergence free, or with ``final=True`` the part that
        the step's velocity is corrected by)."""
        self._load.zeroEntries()
        self.coupling.spread(V, None, self._load, self._st)
        self.fluid.homogeneous_response(self._load, self._resp, final=final)
        self.mobility_products += 1
        return self._resp

    def apply_operator(self, x: np.ndarray) -> np.ndarray:
        """(I + Δt M K) x, M = J A⁻¹ Jᵀ the mobility (one homogeneous fluid step); the monolithic
        step's response is kept for the correction."""
        KU = (self._K @ x).reshape(self.n, self.d)
        resp = self._response(KU)
        if self._record is not None:
            self._record.add(x, resp)
        return x + self.fluid.dt * self.coupling.interpolate(resp, None, self._st).reshape(-1)

    def _rebuild_preconditioner(self, chunk: int = 64) -> None:
        """M_lag = J A⁻¹ Jᵀ at the current stencil and the dense inverse of I + Δt M_lag K: from the
        fluid step's ``homogeneous_block`` on the kernels' footprint where it has one (one rank,
        monolithic) and the footprint has at most ``max_block`` dofs (the direct solve's memory
        guard: 3D footprints exceed it), else column by column (one homogeneous response per
        membrane dof, batched where the fluid scheme solves many right-hand sides at once).
        Measured on an 18 x 14 x 14 µm box at h = 1/2 µm (a 162-node sphere, footprint 10.7 k
        dofs): the block route first factored MUMPS (19 s) and declined; the columns take 3.8 s."""
        t0 = time.perf_counter()
        size = self.n * self.d
        block = None
        if self.coupling.comm.size == 1 and hasattr(self.fluid, "homogeneous_block"):
            dofs, L = self.coupling.footprint(self._st)
            if dofs.size <= self.max_block:
                block = self.fluid.homogeneous_block(dofs)
        if block is not None:  # M = Lᵀ A⁻¹[S, S] L from MUMPS's selected inverse entries
            M = L.T @ block @ L
            M = 0.5 * (M + M.T)
            self.inverse_blocks += 1
        else:
            M = np.empty((size, size))
            for c0 in range(0, size, chunk):
                dofs = np.arange(c0, min(c0 + chunk, size))
                loads = self.coupling.spread_columns(self._st, dofs)
                M[:, dofs] = self.coupling.interpolate_columns(self.fluid.homogeneous_responses(loads), self._st)
            self.mobility_products += size
        self._rebuild_cost = (self.fluid.block_cost(dofs.size) if block is not None
                              else self.fluid.batched_cost * size)
        self.M_lag = M
        self._pc.inverse = np.linalg.inv(np.eye(size) + self.fluid.dt * M @ self._K.toarray())
        self._since_rebuild = 0
        self._excess, self._fresh_iterations = 0, None
        self.timings["preconditioner"] += time.perf_counter() - t0

    # -- the direct solve: the exact mobility from a held block -----------------------------
    def _dilated_footprint(self, Xm: np.ndarray) -> np.ndarray:
        """S⁺: the sorted velocity dofs under the kernels of every point of Xm moved by
        s·margin·h, s ∈ {-1, 0, 1}^d. Since a kernel's support is 4h wide and margin ≤ 4h, this
        holds the footprint of every set of positions within margin·h (per axis) of Xm."""
        h, d = np.asarray(self.coupling.h, dtype=float), self.d
        shifts = np.stack(np.meshgrid(*([np.array([-1.0, 0.0, 1.0])] * d), indexing="ij"), axis=-1).reshape(-1, d)
        rows = []
        for s in shifts:
            st = self.coupling.stencil(Xm + s * self.margin * h)
            node = st.node[st.node >= 0]
            rows.append((node[:, None] * d + np.arange(d)).reshape(-1))
        return np.unique(np.concatenate(rows))

    # translations: along periodic axes the lattice and T_2h repeat every 2 lattice nodes, so A⁻¹
    # is invariant under shifts by 2 nodes (measured: blocks equal to 4e-15 relative; by 1 node
    # they differ by 12 %, the pressure mesh T_2h does not repeat)
    TRANSLATION_PERIOD = 2

    def _translate(self, dofs: np.ndarray, shift: np.ndarray) -> np.ndarray:
        """The velocity dofs moved by ``shift`` lattice nodes (periodic axes only, wrapped)."""
        cp, d = self.coupling, self.d
        if self._node_ij is None:
            flat = np.empty(cp.n_local_nodes, dtype=np.int64)
            have = cp.lookup >= 0
            flat[cp.lookup[have]] = np.nonzero(have)[0]
            self._node_ij = np.stack(np.unravel_index(flat, cp.grid), axis=1)
        node, c = np.divmod(dofs, d)
        ij = (self._node_ij[node] + shift) % cp.grid
        return cp.lookup[np.ravel_multi_index(ij.T, cp.grid)] * d + c

    def _lattice_shift(self) -> np.ndarray:
        """The membrane's displacement since the block was taken, in lattice nodes rounded to
        the translation period along periodic axes (zero along walls)."""
        h = np.broadcast_to(np.asarray(self.coupling.h, dtype=float), (self.d,))
        p = self.TRANSLATION_PERIOD
        move = (self.X.mean(axis=0) - self._held_centroid) / h
        return np.where(self.coupling.periodic, p * np.round(move / p), 0).astype(np.int64)

    def _locate(self, dofs: np.ndarray) -> np.ndarray | None:
        """Positions of the footprint ``dofs`` in the held block — in its frame as held, or moved by
        the membrane's lattice displacement (a translation of the periodic lattice) — or None."""
        held = self._held_dofs
        if held is None:
            return None
        shifts = [self._held_shift]
        if self.translate and self.coupling.periodic.any():
            cand = self._lattice_shift()
            if not np.array_equal(cand, self._held_shift):
                shifts.append(cand)
        for shift in shifts:
            mapped = self._translate(dofs, -shift) if shift.any() else dofs
            pos = np.minimum(np.searchsorted(held, mapped), held.size - 1)
            if np.array_equal(held[pos], mapped):
                if shift is not shifts[0]:
                    self.blocks_shifted += 1
                self._held_shift = shift
                return pos
        return None

    def _hold_block(self, Xm: np.ndarray) -> bool:
        """Hold A⁻¹[S⁺, S⁺] on the dilated footprint (MUMPS's selected inverse entries); False
        (and the Krylov route from then on) where the block is unavailable or too large."""
        t0 = time.perf_counter()
        dofs = self._dilated_footprint(Xm)
        if dofs.size > self.max_block:
            self._fall_back(f"the footprint has {dofs.size} dofs, more than max_block = {self.max_block}")
            return False
        block = self._extended_block(dofs)
        if block is None:
            block = self.fluid.homogeneous_block(dofs)
        if block is None:
            why = getattr(self.fluid, "block_note", "") or "no MUMPS factorisation"
            self._fall_back(f"the fluid solver has no selected inverse entries: {why}")
            return False
        self._held_dofs, self._held_block = dofs, block
        self._held_shift, self._held_centroid = np.zeros(self.d, dtype=np.int64), self.X.mean(axis=0)
        self.blocks_held += 1
        self.inverse_blocks += 1
        self.timings["preconditioner"] += time.perf_counter() - t0
        return True

    def _extended_block(self, dofs: np.ndarray) -> np.ndarray | None:
        """A⁻¹[dofs, dofs] from the held block and the columns of the dofs it lacks only (A⁻¹ is
        symmetric: the new rows are those columns' transpose), or None where more than half the
        dofs are new (then the whole block is cheaper to take afresh)."""
        if self._held_dofs is None:
            return None
        held, order = self._held_dofs, None  # the held dofs in the current frame (translated)
        shift = (self._lattice_shift() if self.translate and self.coupling.periodic.any()
                 else self._held_shift)
        if shift.any():
            moved = self._translate(held, shift)
            order = np.argsort(moved)
            held = moved[order]
        new = np.setdiff1d(dofs, held, assume_unique=True)
        if new.size == 0 or new.size > dofs.size // 2:
            return None
        cols = self.fluid.homogeneous_block(dofs, new)
        if cols is None:
            return None
        old = np.intersect1d(dofs, held, assume_unique=True)
        i_old, j_old = np.searchsorted(dofs, old), np.searchsorted(held, old)
        if order is not None:
            j_old = order[j_old]  # rows of the held block as stored
        i_new = np.searchsorted(dofs, new)
        block = np.empty((dofs.size, dofs.size))
        block[np.ix_(i_old, i_old)] = self._held_block[np.ix_(j_old, j_old)]
        block[:, i_new] = cols
        block[i_new, :] = cols.T
        self.blocks_extended += 1
        return block

    def _direct_mobility(self, Xm: np.ndarray) -> np.ndarray | None:
        """M = J A⁻¹ Jᵀ = Lᵀ A⁻¹[S, S] L exactly (S the current footprint, taken from the held
        block; a new block when S leaves S⁺), or None when the route has fallen back."""
        dofs, L = self.coupling.footprint(self._st, sparse=True)
        idx = self._locate(dofs)
        if idx is None:
            if not self._hold_block(Xm):
                return None
            idx = np.searchsorted(self._held_dofs, dofs)
        T = (L.T @ self._held_block[np.ix_(idx, idx)]).T  # sparse x dense: 4^d entries per column
        M = np.asarray(L.T @ T)
        return 0.5 * (M + M.T)

    # -- one step -------------------------------------------------------------------------------
    def _direct_solve(self, U0: np.ndarray, Xm: np.ndarray) -> np.ndarray | None:
        """U = (I + Δt M K)⁻¹ U₀ with the exact mobility (dense LU on the d·n membrane dofs), or
        None when the direct route has fallen back to Krylov."""
        c1, blocks = time.perf_counter(), self.timings["preconditioner"]
        M = self._direct_mobility(Xm)
        if M is None:
            return None
        U = np.linalg.solve(np.eye(self.n * self.d) + self.fluid.dt * M @ self._K.toarray(), U0.reshape(-1))
        self.iterations = 0  # the block's time is booked under "preconditioner", the rest here
        self.timings["membrane_solve"] += time.perf_counter() - c1 - (self.timings["preconditioner"] - blocks)
        return U.reshape(self.n, self.d)

    def _krylov_solve(self, U0: np.ndarray) -> np.ndarray:
        """U by GMRES from Uⁿ on the mobility products, with the lagged dense preconditioner
        (rebuilt when it has paid for itself)."""
        if (self._since_rebuild is None or self._rebuild_cost is None or self._excess >= self._rebuild_cost
                or (self.precondition_every is not None and self._since_rebuild >= self.precondition_every)):
            self._rebuild_preconditioner()
        c1 = time.perf_counter()
        self._rhs.array[:] = U0.reshape(-1)
        previous = self.initial_guess == "previous"
        self.ksp.setInitialGuessNonzero(previous)
        if previous:  # start from U^n; rtol is relative to this start's residual
            self._sol.array[:] = self.U.reshape(-1)
        self.ksp.setOperators(self._mat)
        if self._record is not None:
            self._record.start()
        self.ksp.solve(self._rhs, self._sol)
        if self.ksp.getConvergedReason() < 0:
            raise RuntimeError(f"semi-implicit GMRES diverged (reason {self.ksp.getConvergedReason()})")
        self.iterations = self.ksp.getIterationNumber()
        self.timings["membrane_solve"] += time.perf_counter() - c1
        return self._sol.getArray(readonly=True).reshape(self.n, self.d).copy()

    def step(self) -> None:
        ls, dt = self.fluid, self.fluid.dt
        t1 = ls.t + dt
        c0 = time.perf_counter()
        ls.begin_step(t1)  # Lie: projection and advection, u^{n+2/3}; monolithic: nothing
        Xm = self.X + 0.5 * dt * self.U  # predicted midpoint: kernel weights
        self._st = self.coupling.stencil(Xm)
        self.F = self.membrane.forces(self.X)
        self._load.zeroEntries()
        self.coupling.spread(self.F, None, self._load, self._st)
        u0 = ls.explicit_step(self._load, t1)  # the step with the explicit force (obstacles held)
        U0 = self.coupling.interpolate(u0, None, self._st)
        self.timings["fluid"] += time.perf_counter() - c0

        self._K = self.membrane.hessian(self.X, terms=self.hessian_terms, psd=True).tocsr()
        U = self._direct_solve(U0, Xm) if self.solve == "direct" else None
        krylov = U is None
        if krylov:
            U = self._krylov_solve(U0)

        c2 = time.perf_counter()  # u^{n+1} = u₀ - Δt A⁻¹ Jᵀ K U (Lie: on u_D, before its projection)
        KU = (self._K @ U.reshape(-1)).reshape(self.n, self.d)
        if krylov and self._record is not None and self._record.combine(U.reshape(-1), self._resp):
            self.corrections_reused += 1  # from GMRES's own products: no solve
            ls.correct(self._resp, -dt)
        else:
            ls.correct(self._response(KU, final=True), -dt)
        self.timings["correction"] += time.perf_counter() - c2

        self.F = self.F - dt * KU  # the linearised implicit force that acted
        self.X = self.X + dt * U
        self.U = U
        ls.end_step(t1)
        if krylov:
            self._since_rebuild += 1
            if self._fresh_iterations is None:
                self._fresh_iterations = self.iterations
            self._excess += max(self.iterations - self._fresh_iterations, 0)
