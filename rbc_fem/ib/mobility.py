"""The two ways the semi-implicit coupling solves (I + Δt M K) U = U₀ for the node velocity U.

M = J A⁻¹ Jᵀ, the mobility (spreading, one homogeneous fluid step, interpolation), is dense on
the membrane's d·n dofs, and each product costs a fluid solve. :class:`DirectMobility` knows M
exactly from a block of the saddle inverse held on a dilated footprint (one rank, a fluid step
with :class:`~rbc_fem.fluid.base.HasHomogeneousBlock`) and solves by dense LU, with no tolerance;
:class:`KrylovMobility` runs GMRES on products of M with a lagged dense preconditioner, on every
fluid step and rank count. Both take their products from, and count their costs in, the shared
:class:`Mobility`; their solver state is declared below and goes through ``state()`` /
``set_state()`` (the checkpoint keys). Measurements: ``docs/semi_implicit.md``.
"""

from __future__ import annotations

import time
import weakref
from typing import TYPE_CHECKING, Mapping

import numpy as np
import scipy.linalg

from .._dolfinx import MPI, PETSc
from ..fluid.base import FluidStep, HasBatchedResponses, HasHomogeneousBlock, state_array
from ..fluid.linalg import make_ksp
from .mobility_table import TabulatedMobility

if TYPE_CHECKING:
    from scipy.sparse import csr_matrix

    from .coupling import LatticeCoupling, Stencil

__all__ = ["DirectMobility", "KrylovMobility", "Mobility", "PRECONDITIONERS", "RebuildSchedule"]

#: where the Krylov route's lagged mobility comes from (:class:`KrylovMobility`)
PRECONDITIONERS = ("auto", "columns", "table")
#: GMRES's start: Uⁿ, zero, or the lagged preconditioner's solution P U₀
#: GMRES's starts: Uⁿ; zero; the lagged preconditioner's (I + Δt M_lag K)⁻¹ U₀; and "lagged": Uⁿ with
#: the start's product merged into the explicit step (its force F(Xⁿ) - Δt K Uⁿ; the coupling then
#: solves for U - Uⁿ from zero, :meth:`KrylovMobility.solve_increment`: one fluid solve fewer per step)
INITIAL_GUESSES = ("previous", "zero", "preconditioned", "lagged")
#: the tabulated mobility's rebuild, in fluid solves of its lattice (docs/semi_implicit.md, measured
#: 2026-12-21 on the 40³ and 64³ boxes, levels 2 and 3): a solve costs about 0.4 µs per lattice
#: node; the rebuild 6 µs per point pair (the far pairs' look-ups and the bookkeeping), 1.7 ns per
#: near-field window term (the compiled sum; numpy's 75 ns), 0.16 ns per (d·n)³ of the dense inverse.
#: These are the costs in lattice-node solves: per pair, per term (compiled, numpy), per size³.
TABLE_NODES_PER_PAIR = 15.0
TABLE_NODES_PER_TERM = (0.0043, 0.19)
TABLE_NODES_PER_SIZE3 = 4e-4


class Mobility:
    """M = J A⁻¹ Jᵀ at one step's kernel weights, shared by the two strategies, with its costs.

    A product is one ``homogeneous_response`` of the fluid step between spreading and
    interpolation at the same weights, so M is symmetric positive semi-definite (spreading is
    the exact transpose of interpolation) and I + Δt M K a well-conditioned perturbation of I.
    """

    fluid: FluidStep  # A⁻¹: the fluid step's homogeneous response
    coupling: LatticeCoupling  # J (interpolation) and Jᵀ (spreading) on the lattice
    n: int  # membrane nodes
    d: int  # dimension
    stencil: Stencil | None  # the step's kernel weights (at the predicted midpoint)
    K: csr_matrix | None  # the step's positive semi-definite Hessian of the stiff terms, (d·n)²
    batched: bool  # the fluid step solves many right-hand sides at once (HasBatchedResponses)
    blocks: bool  # one rank and a fluid step with selected inverse entries (HasHomogeneousBlock)
    products: int  # fluid solves (columns) for the mobility, besides the explicit step's
    inverse_blocks: int  # blocks of the saddle inverse taken (selected inverse entries, no solves)
    blocks_held: int  # direct solve: blocks held on a dilated footprint
    blocks_extended: int  # of blocks_held: from the previous block and the new dofs' columns
    blocks_shifted: int  # direct solve: steps that found their footprint in the block translated
    timings: dict[str, float]  # the coupling's wall times; "membrane_solve", "preconditioner" here
    load: PETSc.Vec  # node forces spread to the velocity space
    resp: PETSc.Vec  # the last response (the monolithic correction is combined into it)
    __slots__ = tuple(__annotations__)

    def __init__(self, fluid: FluidStep, coupling: LatticeCoupling, n: int, d: int, timings: dict[str, float]):
        self.fluid, self.coupling, self.n, self.d, self.timings = fluid, coupling, n, d, timings
        self.stencil = self.K = None
        self.batched = isinstance(fluid, HasBatchedResponses)
        self.blocks = coupling.comm.size == 1 and isinstance(fluid, HasHomogeneousBlock)
        self.products = self.inverse_blocks = self.blocks_held = self.blocks_extended = self.blocks_shifted = 0
        self.load, self.resp = fluid.sys.new_velocity(), fluid.sys.new_velocity()

    def response(self, V: np.ndarray, final: bool = False) -> PETSc.Vec:
        """The fluid velocity that node forces V (n, d) alone produce in one step (the fluid
        step's ``homogeneous_response``: divergence free, or with ``final=True`` the part that
        the step's velocity is corrected by)."""
        self.load.zeroEntries()
        self.coupling.spread(V, None, self.load, self.stencil)
        self.fluid.homogeneous_response(self.load, self.resp, final=final)
        self.products += 1
        return self.resp

    def columns(self, chunk: int = 64) -> np.ndarray:
        """M, one homogeneous response per membrane dof (batched where the fluid step offers it)."""
        size, cp = self.n * self.d, self.coupling
        M = np.empty((size, size))
        for c0 in range(0, size, chunk):
            dofs = np.arange(c0, min(c0 + chunk, size))
            loads = cp.spread_columns(self.stencil, dofs)
            M[:, dofs] = cp.interpolate_columns(self._responses(loads), self.stencil)
        self.products += size
        return M

    def _responses(self, loads: np.ndarray) -> np.ndarray:
        if self.batched:
            return self.fluid.homogeneous_responses(loads)
        load, resp = self.fluid.sys.new_velocity(), self.fluid.sys.new_velocity()
        out = np.empty_like(loads)
        for j in range(loads.shape[1]):
            load.array[:] = loads[:, j]
            out[:, j] = self.fluid.homogeneous_response(load, resp).getArray(readonly=True)
        return out

    def column_cost(self) -> float:
        """Cost of one column of :meth:`columns` in single solves."""
        return self.fluid.batched_cost if self.batched else 1.0


# ------------------------------------------------------------------------------------------------
# the Krylov route
# ------------------------------------------------------------------------------------------------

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
            raise RuntimeError("the KrylovMobility of this operator was freed") from None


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
    (``final_response_is_homogeneous``, the monolithic step)."""

    limit: int  # the most products kept (one fluid velocity each: the memory cap)
    z: list[np.ndarray]  # the vectors the products were taken of
    r: list[np.ndarray]  # their fluid responses A⁻¹ Jᵀ K z
    active: bool  # recording (this solve's products fit under the limit)
    __slots__ = tuple(__annotations__)

    def __init__(self, limit: int = 40):
        self.limit, self.z, self.r, self.active = limit, [], [], False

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


def _identity_plus_inverse(dt: float, M: np.ndarray, K) -> np.ndarray:
    """(I + Δt M K)⁻¹ for a dense M and a sparse K, in two dense (d·n)² arrays besides M: M K as
    (Kᵀ Mᵀ)ᵀ by the sparse product, its LU and inverse in place (LAPACK getrf/getri)."""
    A = np.asarray(K.T @ M.T).T  # M K (Fortran order: LAPACK's, no copy)
    A *= dt
    A[np.diag_indices_from(A)] += 1.0
    return scipy.linalg.inv(A, overwrite_a=True, check_finite=False)


class _DensePC:
    """Python PC applying a dense inverse (the lagged preconditioner)."""

    def __init__(self):
        self.inverse = None

    def apply(self, pc, x, y):
        y.array[:] = self.inverse @ x.getArray(readonly=True)


class RebuildSchedule:
    """When to rebuild the lagged preconditioner: before the step after one whose GMRES iterations
    reached the rebuild cycle's mean cost per step, (``cost`` + the iterations since the rebuild)
    / steps since the rebuild (``cost`` in single solves), or after ``every`` steps. While the
    iterations do not fall within a cycle, this keeps the mean cost per step least (a step's
    solves besides GMRES's cancel out). The rule it replaces (2026-12-21) rebuilt once the
    iterations beyond those of the rebuild's first step added up to ``cost``; but that step has
    M_lag = M (1 iteration at Δt = 1e-5 s on the 64³ box, 2 on every later step), so the table
    was rebuilt every 5 steps for nothing."""

    every: int | None  # rebuild at least this often (steps)
    since: int | None  # steps since the rebuild (None: not built yet)
    total: int  # GMRES iterations since the rebuild, its own step included
    last: int  # of the last step
    cost: float | None  # of the last rebuild, in single solves
    __slots__ = tuple(__annotations__)

    def __init__(self, every: int | None = None):
        self.every = every
        self.reset()

    def reset(self) -> None:
        self.since, self.total, self.last, self.cost = None, 0, 0, None

    @property
    def due(self) -> bool:
        if self.since is None or self.cost is None:
            return True
        if self.every is not None and self.since >= self.every:
            return True
        return self.since > 0 and self.last * self.since >= self.cost + self.total

    def rebuilt(self, cost: float) -> None:
        self.since, self.total, self.last, self.cost = 0, 0, 0, float(cost)

    def record(self, iterations: int) -> None:
        """One solve's GMRES ``iterations``."""
        self.since += 1
        self.total += int(iterations)
        self.last = int(iterations)

    def counters(self) -> tuple[np.ndarray, np.ndarray]:
        """(steps since the rebuild, iterations since, the last step's), -1 for none, and the cost
        (-1: none)."""
        return (np.array([-1, 0, -1] if self.since is None else [self.since, self.total, self.last]),
                np.array(-1.0 if self.cost is None else self.cost))

    def set_counters(self, counters, cost: float) -> None:
        a, b, c = (int(v) for v in counters)
        self.since, self.total, self.last = (None if a < 0 else a), b, max(c, 0)
        self.cost = None if cost < 0 else float(cost)


class KrylovMobility:
    """GMRES on (I + Δt M K) U = U₀, one mobility product per iteration.

    Right-preconditioned (the stopping test reads the true residual) by the dense
    (I + Δt M_lag K)⁻¹, M_lag the mobility at the stencil of the step it was built in
    (``preconditioner``): "columns", exact, column by column (d·n solves); "table", the
    tabulated lattice Green's function (:class:`.mobility_table.TabulatedMobility`: d solves per
    table, none per rebuild); "auto": the fluid step's exact block on the kernels' footprint
    where it has one and the footprint has at most ``max_block`` dofs, else "columns" in 2D and
    "table" in 3D. Rebuilt when it has paid for itself or after
    ``precondition_every`` steps (:class:`RebuildSchedule`). GMRES starts from Uⁿ
    (``initial_guess="previous"``) and stops by :meth:`_converged`. Options prefix ``prefix``.
    """

    op: Mobility  # the products and their counts
    rtol: float  # stop below rtol times the start's residual ...
    rtol_velocity: float  # ... and below rtol_velocity times ‖U₀ - Ū₀‖
    schedule: RebuildSchedule  # when the preconditioner is rebuilt
    initial_guess: str  # "previous" (Uⁿ), "zero", "preconditioned" (P U₀) or "lagged" (see INITIAL_GUESSES)
    max_block: int  # the largest footprint (dofs) the preconditioner is taken from as a block
    preconditioner: str  # "auto", "columns" or "table": where M_lag comes from
    table: TabulatedMobility  # the tabulated mobility ("table", "auto" in 3D)
    last_source: str  # what the last rebuild took M_lag from: "block", "columns", "table"
    iterations: int  # GMRES iterations of the last solve
    ksp: PETSc.KSP  # GMRES on the shell matrix
    _mat: PETSc.Mat  # the shell matrix I + Δt M K (context: _Operator)
    _pc: _DensePC  # the lagged preconditioner (I + Δt M_lag K)⁻¹
    _rhs: PETSc.Vec  # U₀
    _sol: PETSc.Vec  # U
    _record: _ResponseRecord | None  # the products' responses, for the correction (monolithic)
    _ttol: float  # the stopping tolerance of the current solve
    _scale: np.ndarray | None  # the node velocities that scale the stopping test (None: the right-hand side)
    __slots__ = (*__annotations__, "__weakref__")

    def __init__(self, op: Mobility, *, rtol: float = 1e-2, rtol_velocity: float = 1e-3,
                 precondition_every: int | None = None, initial_guess: str = "previous",
                 max_block: int = 6000, prefix: str = "rbc_implicit_", preconditioner: str = "auto",
                 table_stride: int = 2):
        if initial_guess not in INITIAL_GUESSES:
            raise ValueError(f"initial_guess = {initial_guess!r}; accepted: {', '.join(map(repr, INITIAL_GUESSES))}")
        if preconditioner not in PRECONDITIONERS:
            raise ValueError(f"preconditioner = {preconditioner!r}; accepted: {', '.join(map(repr, PRECONDITIONERS))}")
        self.preconditioner, self.last_source = preconditioner, ""
        self.table = TabulatedMobility(op, stride=table_stride,
                                       invariant_axes=None if op.fluid.obstacle_forces is None else np.zeros(op.d, bool))
        self.op, self.rtol_velocity, self.schedule = op, rtol_velocity, RebuildSchedule(precondition_every)
        self.initial_guess, self.max_block, self.iterations, self._ttol = initial_guess, int(max_block), 0, 0.0
        self._scale = None
        size = op.n * op.d
        self._mat = PETSc.Mat().createPython([size, size], context=_Operator(self), comm=MPI.COMM_SELF)
        self._mat.setUp()
        self._pc = _DensePC()
        self.ksp = make_ksp(MPI.COMM_SELF, self._mat, prefix,
                            {"ksp_type": "gmres", "ksp_rtol": rtol, "ksp_max_it": 400, "ksp_gmres_restart": 400,
                             "pc_type": "python", "ksp_pc_side": "right"},
                            pc_context=self._pc, setup=False)
        self.rtol = self.ksp.getTolerances()[0]
        self.ksp.setConvergenceTest(_weak_method(self._converged))
        self._rhs, self._sol = self._mat.createVecs()
        self._record = _ResponseRecord() if op.fluid.final_response_is_homogeneous else None
        self.reset()

    @property
    def n(self) -> int:
        return self.op.n

    @property
    def d(self) -> int:
        return self.op.d

    def reset(self) -> None:
        """Forget the preconditioner: the next solve builds it afresh."""
        self._pc.inverse = None
        self.schedule.reset()

    def _converged(self, ksp, its, rnorm):
        """Stop when the residual (the true one: right preconditioning) is below rtol times the
        start's residual *and* below rtol_velocity times the right-hand side's deviation from its
        mean (the cell's translation removed): the step's change of U is resolved, and a poor start
        (U changing fast) cannot loosen the tolerance beyond that of a zero start. Floored at
        1e-10 of the right-hand side (round-off: a uniform U₀)."""
        if its == 0:
            b = (self._rhs.getArray(readonly=True) if self._scale is None else self._scale).reshape(self.op.n, self.op.d)
            dev = (b - b.mean(axis=0)).reshape(-1)
            # the norms of the residual GMRES monitors: the true one (right preconditioning, the
            # default) or the preconditioned one (left)
            P = (lambda v: v) if self.ksp.getPCSide() == PETSc.PC.Side.RIGHT else (lambda v: self._pc.inverse @ v)
            bnorm = float(np.linalg.norm(P(dev)))
            floor = 1e-10 * float(np.linalg.norm(P(b.reshape(-1))))
            self._ttol = max(min(self.rtol * rnorm, self.rtol_velocity * bnorm), floor)
        if rnorm <= self._ttol:
            return PETSc.KSP.ConvergedReason.CONVERGED_RTOL
        return PETSc.KSP.ConvergedReason.ITERATING

    def apply_operator(self, x: np.ndarray) -> np.ndarray:
        """(I + Δt M K) x (one homogeneous fluid step); the response is recorded for the correction."""
        op = self.op
        resp = op.response((op.K @ x).reshape(op.n, op.d))
        if self._record is not None:
            self._record.add(x, resp)
        return x + op.fluid.dt * op.coupling.interpolate(resp, None, op.stencil).reshape(-1)

    def _rebuild_preconditioner(self, Xm: np.ndarray, chunk: int = 64) -> None:
        """M_lag at the current stencil (midpoint positions ``Xm``) and the dense inverse of
        I + Δt M_lag K, M_lag from ``preconditioner`` (see the class)."""
        op = self.op
        t0 = time.perf_counter()
        size = op.n * op.d
        self._pc.inverse = None  # its memory is the new one's (level 4: (d·n)² = 9222², 680 MB)
        M = None
        # (the footprint's size first: its dense L is ~10⁴ × d·n in 3D, 13-540 ms to form and drop)
        if self.preconditioner == "auto" and op.blocks and op.coupling.footprint_size(op.stencil) <= self.max_block:
            dofs, L = op.coupling.footprint(op.stencil)
            block = op.fluid.homogeneous_block(dofs)
            if block is not None:  # M = Lᵀ A⁻¹[S, S] L from MUMPS's selected inverse entries
                M = L.T @ block @ L
                M = 0.5 * (M + M.T)
                op.inverse_blocks += 1
                cost, self.last_source = op.fluid.block_cost(dofs.size), "block"
        if M is None and (self.preconditioner == "table" or (self.preconditioner == "auto" and op.d == 3)):
            M = self.table.matrix(Xm)
            # (the next rebuild's cost: the tables this one took are held, so not counted; until
            # 2026-12-21 they were, and the first rebuild after the start waited ~10 steps while
            # GMRES went from 2 to 76 iterations per step)
            cost = self.table_rebuild_cost(op.n, size, self.table.terms, int(np.prod(op.coupling.grid)),
                                           self.table.compiled)
            self.last_source = "table"
        if M is None:
            M = op.columns(chunk)
            cost, self.last_source = op.column_cost() * size, "columns"
        self._pc.inverse = _identity_plus_inverse(op.fluid.dt, M, op.K)
        self.schedule.rebuilt(cost)
        op.timings["preconditioner"] += time.perf_counter() - t0

    @staticmethod
    def table_rebuild_cost(points: int, size: int, terms: int, nodes: int, compiled: bool = True) -> float:
        """A table rebuild in fluid solves of the lattice of ``nodes`` nodes: the ``points``² point
        pairs, the near-field window ``terms`` (compiled or numpy) and the dense inverse of ``size``
        dofs, by the measured costs above. A model, not a timing, so that runs are reproducible."""
        pairs = float(points) ** 2
        per_term = TABLE_NODES_PER_TERM[0 if compiled else 1]
        return 0.5 + (TABLE_NODES_PER_PAIR * pairs + per_term * terms + TABLE_NODES_PER_SIZE3 * size ** 3) / nodes

    @property
    def lagged_start(self) -> bool:
        """The coupling merges the start's product into its explicit step (``initial_guess="lagged"``)
        and calls :meth:`solve_increment` instead of :meth:`solve`: where the explicit step's
        response to a load is the mobility's (the monolithic step). The Lie splitting's mobility
        projects the load first (P A⁻¹ P), its explicit step does not: there "lagged" is "previous"."""
        return self.initial_guess == "lagged" and self.op.fluid.final_response_is_homogeneous

    def solve(self, U0: np.ndarray, X: np.ndarray, Xm: np.ndarray, U: np.ndarray) -> np.ndarray:
        """U by GMRES from ``U`` (Uⁿ), the preconditioner rebuilt first (at the midpoint ``Xm``)
        when it has paid for itself (``X``: unused here). With ``initial_guess="lagged"`` (a
        coupling that did not merge the start, e.g. after a fallback) it starts from Uⁿ."""
        start = self.initial_guess != "zero"
        x0 = (U.reshape(-1) if self.initial_guess in ("previous", "lagged")
              else None if not start else "preconditioned")
        return self._gmres(U0.reshape(-1), x0, None, Xm)

    def solve_increment(self, R0: np.ndarray, V0: np.ndarray, Xm: np.ndarray) -> np.ndarray:
        """δ = U - Uⁿ from (I + Δt M K) δ = R0 by GMRES from zero, where R0 = J u₀' - Uⁿ and u₀' is
        the explicit step's velocity under the force F(Xⁿ) - Δt K Uⁿ: R0 is the residual of the
        start Uⁿ, obtained without a mobility product. The iterates are those of :meth:`solve`
        from Uⁿ (the same Krylov space of the same residual); ``V0`` = J u₀' scales the stopping
        test in U₀'s place."""
        return self._gmres(R0.reshape(-1), None, V0.reshape(-1), Xm)

    def _gmres(self, b: np.ndarray, x0, scale: np.ndarray | None, Xm: np.ndarray) -> np.ndarray:
        """GMRES on (I + Δt M K) x = b from ``x0`` (None: zero; "preconditioned": P b)."""
        op = self.op
        if self.schedule.due:
            self._rebuild_preconditioner(Xm)
        c1 = time.perf_counter()
        self._rhs.array[:] = b
        self._scale = scale
        self.ksp.setInitialGuessNonzero(x0 is not None)
        if isinstance(x0, str):  # from the lagged mobility's solution (I + Δt M_lag K)⁻¹ U₀
            self._sol.array[:] = self._pc.inverse @ b
        elif x0 is not None:  # rtol is relative to this start's residual
            self._sol.array[:] = x0
        self.ksp.setOperators(self._mat)
        if self._record is not None:
            self._record.start()
        self.ksp.solve(self._rhs, self._sol)
        self._scale = None
        if self.ksp.getConvergedReason() < 0:
            raise RuntimeError(f"semi-implicit GMRES diverged (reason {self.ksp.getConvergedReason()})")
        self.iterations = its = self.ksp.getIterationNumber()
        op.timings["membrane_solve"] += time.perf_counter() - c1
        self.schedule.record(its)
        return self._sol.getArray(readonly=True).reshape(op.n, op.d).copy()

    def combine(self, U: np.ndarray, out: PETSc.Vec) -> bool:
        """The correction's response to K U combined from this solve's products into ``out``
        (no solve), where the fluid step allows it and U lies in their span."""
        return self._record is not None and self._record.combine(U.reshape(-1), out)

    # -- state ----------------------------------------------------------------------------------
    @staticmethod
    def fresh_state() -> dict[str, np.ndarray]:
        """:meth:`state` before any solve (also that of a coupling on the direct route)."""
        return {"pc_inverse": np.zeros((0, 0)), "pc_counters": np.array([-1, 0, -1]), "pc_cost": np.array(-1.0),
                "table_sources": np.zeros((0, 0), dtype=np.int64)}

    def state(self) -> dict[str, np.ndarray]:
        """``pc_inverse`` (shared, not copied: it is replaced, never written into), ``pc_counters``
        and ``pc_cost`` (:meth:`RebuildSchedule.counters`; before 2026-12-21 the counters meant
        (steps, excess, baseline), so an older checkpoint resumes with another rebuild timing) and
        ``table_sources`` (the tabulated mobility's source positions: a restored run takes their
        tables again, d solves each)."""
        counters, cost = self.schedule.counters()
        return {"pc_inverse": np.zeros((0, 0)) if self._pc.inverse is None else self._pc.inverse,
                "pc_counters": counters, "pc_cost": cost, "table_sources": self.table.sources()}

    def set_state(self, state: Mapping[str, np.ndarray]) -> None:
        """Restore :meth:`state` (copies); a state without ``pc_inverse`` resets the preconditioner."""
        if "pc_inverse" not in state:
            self.reset()
            return
        size = self.op.n * self.op.d
        inv = state_array(state, "pc_inverse", (-1, -1), "KrylovMobility")
        if inv.size and inv.shape != (size, size):
            raise ValueError(f"KrylovMobility: state['pc_inverse'] has shape {inv.shape}, expected ({size}, {size})"
                             " or (0, 0)")
        counters = state_array(state, "pc_counters", (3,), "KrylovMobility")
        cost = float(state_array(state, "pc_cost", (), "KrylovMobility")) if "pc_cost" in state else -1.0
        self._pc.inverse = inv.copy(order="K") if inv.size else None  # (its memory order too: the products bit for bit)
        self.schedule.set_counters(counters, cost)
        rows = np.asarray(state.get("table_sources", np.zeros((0, 0))), dtype=np.int64)
        if rows.size and (rows.ndim != 2 or rows.shape[1] != self.op.d + 1):
            raise ValueError(f"KrylovMobility: state['table_sources'] has shape {rows.shape}, "
                             f"expected (m, {self.op.d + 1})")
        self.table.restore(rows)


# ------------------------------------------------------------------------------------------------
# the direct route
# ------------------------------------------------------------------------------------------------

class DirectMobility:
    """M = J A⁻¹ Jᵀ = Lᵀ A⁻¹[S, S] L exactly, from a block of the saddle inverse, and dense LU.

    The block is held on a dilated footprint S⁺ ⊇ S (the footprints of the midpoint positions
    shifted by ±``margin``·h per axis) and taken again only when a step's footprint leaves S⁺:
    then only the columns of the new dofs are computed where at most half are new (A⁻¹ is
    symmetric; the rest is copied), and along periodic axes the block is first tried translated
    with the cell (``translate``): the lattice and T_2h repeat every two lattice nodes, so A⁻¹ is
    invariant under such shifts. A footprint beyond ``max_block`` dofs, or a fluid solver without
    selected inverse entries, ends the route: :meth:`solve` returns None and ``failure`` says why.
    """

    op: Mobility  # the products and their counts
    margin: float  # the dilation of the held footprint, in lattice spacings (0, 4]
    max_block: int  # the largest footprint (dofs) held; beyond it the route ends
    translate: bool  # reuse the block for a footprint translated along periodic axes
    iterations: int  # 0: no iterations
    failure: str  # why the route ended ("" while it goes on)
    held_dofs: np.ndarray | None  # S⁺: the sorted velocity dofs of the held block
    held_block: np.ndarray | None  # A⁻¹[S⁺, S⁺]
    held_shift: np.ndarray | None  # lattice nodes from the held block's frame to the current one
    held_centroid: np.ndarray | None  # the membrane's centroid when the block was taken
    _node_ij: np.ndarray | None  # lattice index of every local reduced node (translations)
    __slots__ = tuple(__annotations__)

    #: along periodic axes the lattice and T_2h repeat every 2 lattice nodes, so A⁻¹ is invariant
    #: under shifts by 2 nodes (by 1 node the pressure mesh T_2h does not repeat)
    TRANSLATION_PERIOD = 2

    def __init__(self, op: Mobility, *, margin: float = 1.0, max_block: int = 6000, translate: bool = True):
        if not 0 < margin <= 4:
            raise ValueError(f"margin = {margin!r}; accepted: a number of lattice spacings in (0, 4]")
        self.op, self.margin, self.max_block, self.translate = op, float(margin), int(max_block), bool(translate)
        self.iterations, self.failure, self._node_ij = 0, "", None
        self.reset()

    def reset(self) -> None:
        """Drop the held block: the next solve takes one afresh."""
        self.held_dofs = self.held_block = self.held_shift = self.held_centroid = None

    def _dilated_footprint(self, Xm: np.ndarray) -> np.ndarray:
        """S⁺: the sorted velocity dofs under the kernels of every point of Xm moved by
        s·margin·h, s ∈ {-1, 0, 1}^d. Since a kernel's support is 4h wide and margin ≤ 4h, this
        holds the footprint of every set of positions within margin·h (per axis) of Xm."""
        cp, d = self.op.coupling, self.op.d
        h = np.asarray(cp.h, dtype=float)
        shifts = np.stack(np.meshgrid(*([np.array([-1.0, 0.0, 1.0])] * d), indexing="ij"), axis=-1).reshape(-1, d)
        rows = []
        for s in shifts:
            st = cp.stencil(Xm + s * self.margin * h)
            node = st.node[st.node >= 0]
            rows.append((node[:, None] * d + np.arange(d)).reshape(-1))
        return np.unique(np.concatenate(rows))

    def _translate(self, dofs: np.ndarray, shift: np.ndarray) -> np.ndarray:
        """The velocity dofs moved by ``shift`` lattice nodes (periodic axes only, wrapped)."""
        cp, d = self.op.coupling, self.op.d
        if self._node_ij is None:
            flat = np.empty(cp.n_local_nodes, dtype=np.int64)
            have = cp.lookup >= 0
            flat[cp.lookup[have]] = np.nonzero(have)[0]
            self._node_ij = np.stack(np.unravel_index(flat, cp.grid), axis=1)
        node, c = np.divmod(dofs, d)
        ij = (self._node_ij[node] + shift) % cp.grid
        return cp.lookup[np.ravel_multi_index(ij.T, cp.grid)] * d + c

    def _lattice_shift(self, X: np.ndarray) -> np.ndarray:
        """The membrane's displacement since the block was taken, in lattice nodes rounded to
        the translation period along periodic axes (zero along walls)."""
        cp, d = self.op.coupling, self.op.d
        h = np.broadcast_to(np.asarray(cp.h, dtype=float), (d,))
        p = self.TRANSLATION_PERIOD
        move = (X.mean(axis=0) - self.held_centroid) / h
        return np.where(cp.periodic, p * np.round(move / p), 0).astype(np.int64)

    def _locate(self, dofs: np.ndarray, X: np.ndarray) -> np.ndarray | None:
        """Positions of the footprint ``dofs`` in the held block — in its frame as held, or moved by
        the membrane's lattice displacement (a translation of the periodic lattice) — or None."""
        held = self.held_dofs
        if held is None:
            return None
        shifts = [self.held_shift]
        if self.translate and self.op.coupling.periodic.any():
            cand = self._lattice_shift(X)
            if not np.array_equal(cand, self.held_shift):
                shifts.append(cand)
        for shift in shifts:
            mapped = self._translate(dofs, -shift) if shift.any() else dofs
            pos = np.minimum(np.searchsorted(held, mapped), held.size - 1)
            if np.array_equal(held[pos], mapped):
                if shift is not shifts[0]:
                    self.op.blocks_shifted += 1
                self.held_shift = shift
                return pos
        return None

    def _hold_block(self, X: np.ndarray, Xm: np.ndarray) -> bool:
        """Hold A⁻¹[S⁺, S⁺] on the dilated footprint (MUMPS's selected inverse entries); False
        (``failure`` set) where the block is unavailable or too large."""
        op = self.op
        t0 = time.perf_counter()
        dofs = self._dilated_footprint(Xm)
        if dofs.size > self.max_block:
            self.failure = f"the footprint has {dofs.size} dofs, more than max_block = {self.max_block}"
            return False
        block = self._extended_block(dofs, X)
        if block is None:
            block = op.fluid.homogeneous_block(dofs)
        if block is None:
            why = op.fluid.block_note or "no MUMPS factorisation"
            self.failure = f"the fluid solver has no selected inverse entries: {why}"
            return False
        self.held_dofs, self.held_block = dofs, block
        self.held_shift, self.held_centroid = np.zeros(op.d, dtype=np.int64), X.mean(axis=0)
        op.blocks_held += 1
        op.inverse_blocks += 1
        op.timings["preconditioner"] += time.perf_counter() - t0
        return True

    def _extended_block(self, dofs: np.ndarray, X: np.ndarray) -> np.ndarray | None:
        """A⁻¹[dofs, dofs] from the held block and the columns of the dofs it lacks only (A⁻¹ is
        symmetric: the new rows are those columns' transpose), or None where more than half the
        dofs are new (then the whole block is cheaper to take afresh)."""
        if self.held_dofs is None:
            return None
        held, order = self.held_dofs, None  # the held dofs in the current frame (translated)
        shift = (self._lattice_shift(X) if self.translate and self.op.coupling.periodic.any()
                 else self.held_shift)
        if shift.any():
            moved = self._translate(held, shift)
            order = np.argsort(moved)
            held = moved[order]
        new = np.setdiff1d(dofs, held, assume_unique=True)
        if new.size == 0 or new.size > dofs.size // 2:
            return None
        cols = self.op.fluid.homogeneous_block(dofs, new)
        if cols is None:
            return None
        old = np.intersect1d(dofs, held, assume_unique=True)
        i_old, j_old = np.searchsorted(dofs, old), np.searchsorted(held, old)
        if order is not None:
            j_old = order[j_old]  # rows of the held block as stored
        i_new = np.searchsorted(dofs, new)
        block = np.empty((dofs.size, dofs.size))
        block[np.ix_(i_old, i_old)] = self.held_block[np.ix_(j_old, j_old)]
        block[:, i_new] = cols
        block[i_new, :] = cols.T
        self.op.blocks_extended += 1
        return block

    def mobility(self, X: np.ndarray, Xm: np.ndarray) -> np.ndarray | None:
        """M = Lᵀ A⁻¹[S, S] L on the current footprint S, from the held block (a new block when
        S leaves S⁺), or None when the route has ended."""
        dofs, L = self.op.coupling.footprint(self.op.stencil, sparse=True)
        idx = self._locate(dofs, X)
        if idx is None:
            if not self._hold_block(X, Xm):
                return None
            idx = np.searchsorted(self.held_dofs, dofs)
        T = (L.T @ self.held_block[np.ix_(idx, idx)]).T  # sparse x dense: 4^d entries per column
        M = np.asarray(L.T @ T)
        return 0.5 * (M + M.T)

    @property
    def lagged_start(self) -> bool:
        """The direct solve takes U₀ itself: no start to merge into the explicit step."""
        return False

    def solve(self, U0: np.ndarray, X: np.ndarray, Xm: np.ndarray, U: np.ndarray) -> np.ndarray | None:
        """U = (I + Δt M K)⁻¹ U₀ with the exact mobility (dense LU on the d·n membrane dofs), or
        None when the route has ended (``X``: positions, ``Xm``: the predicted midpoint; ``U``:
        unused here). The block's time is booked under "preconditioner", the rest under
        "membrane_solve"."""
        op = self.op
        c1, blocks = time.perf_counter(), op.timings["preconditioner"]
        M = self.mobility(X, Xm)
        if M is None:
            return None
        U = np.linalg.solve(np.eye(op.n * op.d) + op.fluid.dt * M @ op.K.toarray(), U0.reshape(-1))
        op.timings["membrane_solve"] += time.perf_counter() - c1 - (op.timings["preconditioner"] - blocks)
        return U.reshape(op.n, op.d)

    def combine(self, U: np.ndarray, out: PETSc.Vec) -> bool:
        """False: no products to combine the correction from (it costs one solve)."""
        return False

    # -- state ----------------------------------------------------------------------------------
    def state(self) -> dict[str, np.ndarray]:
        """With a held block: ``held_dofs`` and ``held_block`` (shared, not copied: they are
        replaced, never written into), ``held_shift`` and ``held_centroid``."""
        if self.held_dofs is None:
            return {}
        return {"held_dofs": self.held_dofs, "held_block": self.held_block,
                "held_shift": self.held_shift.copy(), "held_centroid": self.held_centroid.copy()}

    def set_state(self, state: Mapping[str, np.ndarray]) -> None:
        """Restore :meth:`state` (copies); a state without a held block drops the held one."""
        if "held_dofs" not in state:
            self.reset()
            return
        d, who = self.op.d, "DirectMobility"
        dofs = state_array(state, "held_dofs", (-1,), who)
        block = state_array(state, "held_block", (dofs.size, dofs.size), who)
        shift, centroid = state_array(state, "held_shift", (d,), who), state_array(state, "held_centroid", (d,), who)
        self.held_dofs, self.held_block = dofs.copy(), block.copy()
        self.held_shift, self.held_centroid = shift.copy(), centroid.copy()
