"""Semi-implicit immersed-boundary coupling: the membrane's stiff forces solved with the fluid step.

The explicit scheme (2.71)-(2.73) is stable only for Δt of order 1e-8 s with the dissertation's
k_l (:mod:`.stability`). Here the membrane force at the end of the step is linearised,
F(Xⁿ⁺¹) ≈ F(Xⁿ) - Δt K U, with K a positive semi-definite (Gauss–Newton) Hessian of the stiff
terms (area penalty included: the interpolated velocity is not exactly area preserving), and
the node velocity U is solved for with the fluid, through the hooks of
:class:`~rbc_fem.fluid.base.FluidStep` (the monolithic step by default, or the Lie splitting):

1. ``begin_step``, ``explicit_step``: the step with the explicit force F(Xⁿ) spread at the
   predicted midpoint X̃ = Xⁿ + (Δt/2) U^{n-1}, giving the divergence-free velocity u₀;
2. U₀ = J u₀ (interpolation at X̃);
3. (I + Δt M K) U = U₀, M = J A⁻¹ Jᵀ the mobility, by :mod:`.mobility`: ``solve="direct"``
   (exact M from a held block of the saddle inverse, dense LU; one rank, monolithic step) or
   ``"krylov"`` (GMRES on mobility products); the direct route falls back to Krylov where it is
   not available and says why in ``solve_note``;
4. ``correct``: uⁿ⁺¹ = u₀ - Δt A⁻¹ Jᵀ K U (on the monolithic step combined from GMRES's own
   products, no solve), and Xⁿ⁺¹ = Xⁿ + Δt U.

Any membrane plugs in (the coupling asks only ``forces(X)`` and ``hessian_parts(X, terms, psd=True)``;
a global term's rank-one part stays factored, :mod:`rbc_fem.membrane.stiffness`)
provided K U = 0 for rigid motions. Why each choice, with measurements: ``docs/semi_implicit.md``.
"""

from __future__ import annotations

import time
from typing import Mapping

import numpy as np

from ..fluid.base import FluidStep, state_array
from ..membrane.stiffness import stiffness_operator
from .coupling import LatticeCoupling
from .mobility import INITIAL_GUESSES, DirectMobility, KrylovMobility, Mobility

__all__ = ["SemiImplicitIB"]


class SemiImplicitIB:
    """A fluid step (monolithic or Lie) and a membrane advanced with linearised implicit membrane forces.

    ``solve``: "krylov" (:class:`.mobility.KrylovMobility`: GMRES with ``rtol``,
    ``rtol_velocity``, ``initial_guess``, the lagged preconditioner rebuilt when it has paid for
    itself or every ``precondition_every`` steps, options prefix ``prefix``) or "direct"
    (:class:`.mobility.DirectMobility`: the exact mobility from a block held on the footprint
    dilated by ``margin`` lattice spacings, at most ``max_block`` dofs, ``translate``d along
    periodic axes; falls back to "krylov" where not available, see ``solve_note``). The class
    defaults to "krylov", the route every fluid step supports; scenes default to "direct"
    (``cell.implicit_solve``)."""

    fluid: FluidStep  # the fluid step (its semi-implicit hooks)
    membrane: object  # forces(X) and hessian_parts(X, terms, psd)
    coupling: LatticeCoupling  # spreading and interpolation on the lattice
    X: np.ndarray  # node positions (n, d), m
    U: np.ndarray  # node velocities of the last step (n, d), m/s
    F: np.ndarray  # the linearised implicit force that acted in the last step (n, d)
    n: int  # membrane nodes
    d: int  # dimension
    hessian_terms: tuple[str, ...]  # the membrane terms linearised in K
    solve: str  # the route that runs: "direct" or "krylov"
    solve_note: str  # why it runs ("" for the direct solve)
    mobility: DirectMobility | KrylovMobility  # the strategy that runs
    iterations: int  # GMRES iterations of the last step (0 on the direct route)
    corrections_reused: int  # corrections combined from GMRES's products (no solve)
    # wall time of the explicit fluid step, of (I + Δt M K) U = U₀ (GMRES, or the direct solve's
    # dense LU), of the preconditioner/block builds, and of the correction
    timings: dict[str, float]
    _op: Mobility  # the mobility's products and their counts, shared by the strategies
    _krylov: dict  # the Krylov strategy's options (also for a fallback)
    __slots__ = (*__annotations__, "__weakref__")

    def __init__(self, fluid: FluidStep, membrane, X0: np.ndarray, *, rtol: float = 1e-2,
                 rtol_velocity: float = 1e-3, precondition_every: int | None = None,
                 hessian_terms=("stretch", "bend", "area"), coupling: LatticeCoupling | None = None,
                 prefix: str = "rbc_implicit_", initial_guess: str = "previous", solve: str = "krylov",
                 margin: float = 1.0, max_block: int = 6000, translate: bool = True,
                 preconditioner: str = "auto"):
        if not isinstance(fluid, FluidStep):
            raise TypeError(f"fluid = {fluid!r}: expected a fluid step (rbc_fem.fluid.base.FluidStep: "
                            "MonolithicStokes or LieSplitting)")
        if solve not in ("krylov", "direct"):
            raise ValueError(f"solve = {solve!r}; accepted: 'krylov', 'direct'")
        if not 0 < margin <= 4:
            raise ValueError(f"margin = {margin!r}; accepted: a number of lattice spacings in (0, 4]")
        if initial_guess not in INITIAL_GUESSES:
            raise ValueError(f"initial_guess = {initial_guess!r}; accepted: {', '.join(map(repr, INITIAL_GUESSES))}")
        self.fluid, self.membrane = fluid, membrane
        self.coupling = coupling if coupling is not None else LatticeCoupling(fluid.sys)
        self.X = np.array(X0, dtype=float, copy=True)
        n, d = self.X.shape
        if d != fluid.sys.d:
            raise ValueError(f"membrane positions have shape {self.X.shape}; expected (n, {fluid.sys.d})")
        self.n, self.d = n, d
        self.U = np.zeros_like(self.X)
        self.F = np.zeros_like(self.X)
        self.hessian_terms = tuple(hessian_terms)
        self.iterations = self.corrections_reused = 0
        self.timings = {"fluid": 0.0, "membrane_solve": 0.0, "preconditioner": 0.0, "correction": 0.0}
        self._op = Mobility(fluid, self.coupling, n, d, self.timings)
        self._krylov = dict(rtol=rtol, rtol_velocity=rtol_velocity, precondition_every=precondition_every,
                            initial_guess=initial_guess, max_block=max_block, prefix=prefix,
                            preconditioner=preconditioner)
        self.solve = solve
        if solve == "krylov":
            self.mobility, self.solve_note = KrylovMobility(self._op, **self._krylov), "GMRES on mobility products"
        elif self._op.blocks:
            self.mobility = DirectMobility(self._op, margin=margin, max_block=max_block, translate=translate)
            self.solve_note = ""
        else:
            self._fall_back("it needs one rank and a fluid step with homogeneous_block (monolithic)")

    def _fall_back(self, why: str, krylov: KrylovMobility | None = None) -> None:
        self.solve = "krylov"
        self.solve_note = f"direct solve not available ({why}): GMRES on mobility products"
        self.mobility = krylov if krylov is not None else KrylovMobility(self._op, **self._krylov)

    # -- what other code reads -------------------------------------------------------------------
    @property
    def t(self) -> float:
        return self.fluid.t

    @property
    def mobility_products(self) -> int:
        """Fluid solves (columns) for the mobility, besides the explicit step's."""
        return self._op.products

    @property
    def inverse_blocks(self) -> int:
        """Blocks of the saddle inverse taken (selected inverse entries, no solves)."""
        return self._op.inverse_blocks

    @property
    def blocks_held(self) -> int:
        """Direct solve: blocks held on a dilated footprint."""
        return self._op.blocks_held

    @property
    def blocks_extended(self) -> int:
        """Of :attr:`blocks_held`: from the previous block and the new dofs' columns."""
        return self._op.blocks_extended

    @property
    def blocks_shifted(self) -> int:
        """Direct solve: steps that found their footprint in the held block translated."""
        return self._op.blocks_shifted

    # -- one step -------------------------------------------------------------------------------
    def step(self) -> None:
        ls, dt, op = self.fluid, self.fluid.dt, self._op
        t1 = ls.t + dt
        c0 = time.perf_counter()
        ls.begin_step(t1)  # Lie: projection and advection, u^{n+2/3}; monolithic: nothing
        Xm = self.X + 0.5 * dt * self.U  # predicted midpoint: kernel weights
        op.stencil = self.coupling.stencil(Xm)
        self.F = self.membrane.forces(self.X)
        op.K = stiffness_operator(*self.membrane.hessian_parts(self.X, terms=self.hessian_terms, psd=True))
        # "lagged" start: the explicit step takes the linearised implicit force at U = Uⁿ, and GMRES
        # solves for U - Uⁿ from zero (its start's residual then costs no mobility product)
        lagged = self.mobility.lagged_start
        force = self.F - dt * (op.K @ self.U.reshape(-1)).reshape(self.n, self.d) if lagged else self.F
        op.load.zeroEntries()
        self.coupling.spread(force, None, op.load, op.stencil)
        u0 = ls.explicit_step(op.load, t1)  # the step with the explicit force (obstacles held)
        U0 = self.coupling.interpolate(u0, None, op.stencil)
        self.timings["fluid"] += time.perf_counter() - c0

        if lagged:
            dU = self.mobility.solve_increment(U0 - self.U, U0, Xm)
            U = self.U + dU
        else:
            U = dU = self.mobility.solve(U0, self.X, Xm, self.U)
            if U is None:  # the direct route ended (footprint too large, no block)
                self._fall_back(self.mobility.failure)
                U = dU = self.mobility.solve(U0, self.X, Xm, self.U)
        self.iterations = self.mobility.iterations

        c2 = time.perf_counter()  # u^{n+1} = u₀ - Δt A⁻¹ Jᵀ K dU (Lie: on u_D, before its projection)
        if self.mobility.combine(dU, op.resp):
            self.corrections_reused += 1  # from GMRES's own products: no solve
            ls.correct(op.resp, -dt)
        else:
            ls.correct(op.response((op.K @ dU.reshape(-1)).reshape(self.n, self.d), final=True), -dt)
        self.timings["correction"] += time.perf_counter() - c2

        self.F = self.F - dt * (op.K @ U.reshape(-1)).reshape(self.n, self.d)  # the linearised force that acted
        self.X = self.X + dt * U
        self.U = U
        ls.end_step(t1)

    def costs(self) -> dict:
        """The route that ran and its costs, for the run summary (``cell.implicit``)."""
        m = self.mobility
        pc = ({"preconditioner": m.preconditioner, "preconditioner_from": m.last_source,
               "tables_built": m.table.builds} if isinstance(m, KrylovMobility) else {})
        return {"solve": self.solve, "route": self.solve_note, **pc, "mobility_products": self.mobility_products,
                "inverse_blocks": self.inverse_blocks, "blocks_held": self.blocks_held,
                "blocks_extended": self.blocks_extended, "blocks_shifted": self.blocks_shifted,
                "timings_s": dict(self.timings)}

    # -- state ----------------------------------------------------------------------------------
    def state(self) -> dict[str, np.ndarray]:
        """``X``, ``U``, ``F`` (copies); the Krylov route's ``pc_inverse``, ``pc_counters``,
        ``pc_cost`` (those before any solve on the direct route); with a held block ``held_dofs``,
        ``held_block``, ``held_shift``, ``held_centroid``. The dense blocks are shared, not copied
        (see :meth:`.mobility.KrylovMobility.state`)."""
        s = {"X": self.X.copy(), "U": self.U.copy(), "F": self.F.copy()}
        m = self.mobility
        s.update(m.state() if isinstance(m, KrylovMobility) else KrylovMobility.fresh_state())
        if isinstance(m, DirectMobility):
            s.update(m.state())
        return s

    def set_state(self, state: Mapping[str, np.ndarray], strict: bool = True) -> None:
        """Restore :meth:`state` (copies; keys it does not know are ignored). ``strict=False``
        takes X, U and F only: the solver history (preconditioner, held block) is rebuilt. A
        strict state with the Krylov route's history on a direct coupling is that of a run that
        had fallen back: this one falls back too."""
        X, U, F = (state_array(state, k, self.X.shape, "SemiImplicitIB") for k in ("X", "U", "F"))
        if not strict:
            self.mobility.reset()
        elif isinstance(self.mobility, DirectMobility) and "pc_counters" in state \
                and int(np.asarray(state["pc_counters"]).reshape(-1)[0]) >= 0:
            krylov = KrylovMobility(self._op, **self._krylov)
            krylov.set_state(state)  # (a refused state changes nothing)
            self._fall_back("the run this state comes from had fallen back to GMRES", krylov)
        else:
            self.mobility.set_state(state)
        self.X, self.U, self.F = X.copy(), U.copy(), F.copy()
