"""The run-time guard: stop a run that is going wrong, say why, keep what was written.

Checked every ``guard.every`` steps (:class:`Guard.check`), in this order:

1. non-finite values in the fluid velocity or the membrane positions;
2. a membrane particle outside the channel (crossing a wall) — the IB kernel would lose force;
3. membrane CFL: a particle moving more than one mesh cell h in a step (the kernel weights of
   the step no longer describe where it is);
4. membrane energy above ``guard.energy_growth`` × max(E(0), E_ref), E_ref the energy of a 1 %
   uniform stretch (a floor for cells that start at rest);
5. fluid speed above sqrt(``energy_growth``) × the reference speed (the imposed speed, or the
   initial largest speed) — kinetic-energy growth by that factor;
6. area and perimeter drift beyond ``guard.area_tolerance`` / ``guard.perimeter_tolerance``;

and a solver failing inside the step (the semi-implicit GMRES diverging) is turned into a stop
('solver') the same way.

On a failure :meth:`Guard.check` returns a :class:`GuardStop` naming the check, the likely cause
(for the explicit coupling above its a-priori limit: the IB stiffness limit) and a suggested
Δt; the state of the last passed check is kept in memory so the run can write it as a checkpoint.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from ._dolfinx import MPI

__all__ = ["Guard", "GuardStop"]


@dataclass
class GuardStop:
    step: int
    t: float
    check: str
    message: str
    suggested_dt: float

    def as_dict(self) -> dict:
        return asdict(self)


class Guard:
    def __init__(self, sim, options: dict):
        self.sim, self.opt = sim, options
        self.comm = sim.comm
        self._good = sim.state()
        self._good_step = sim.n
        m = sim.membrane
        if m is not None:
            X0 = sim.cell.X
            self.area0, self.perimeter0 = m.area(X0), m.perimeter(X0)
            floor = 0.5 * m.params.k_l * m.N * 1e-4  # (2.6) with (l - l0)/l0 = 1 % everywhere
            self.energy_ref = max(m.energy(X0), floor)
            self.estimate = None
            if sim.scene["cell"]["coupling"] == "explicit":
                from .ib.stability import explicit_dt_estimate, membrane_stiffness

                fp = sim.fluid_params
                self.estimate = explicit_dt_estimate(membrane_stiffness(m, X0), sim.domain.h, fp.rho, fp.mu,
                                                     sim.domain.gdim)
        self.speed_ref = max(sim.flow.speed, sim._max_speed())
        self.y_range = (sim.domain.lower[1], sim.domain.upper[1])

    # -------------------------------------------------------------------------------------------
    def _fail(self, check: str, what: str) -> GuardStop:
        sim = self.sim
        dt = sim.dt
        if sim.cell is not None and self.estimate is not None and dt > self.estimate:
            cause = (f"likely cause: the explicit immersed-boundary stiffness limit — dt = {dt:.3g} s exceeds the "
                     f"estimated stable dt = {self.estimate:.3g} s (ib.stability.explicit_dt_estimate)")
            suggested = 0.8 * self.estimate
            hint = f"; suggested dt = {suggested:.3g} s, or cell.coupling = 'semi-implicit'"
        elif sim.cell is not None and sim.scene["cell"]["coupling"] == "explicit":
            cause = "likely cause: dt too large for the explicit coupling in this flow"
            suggested = dt / 4
            hint = f"; suggested dt = {suggested:.3g} s, or cell.coupling = 'semi-implicit'"
        else:
            cause = "likely cause: dt too large for the membrane's deformation rate (or an unresolved cell)"
            suggested = dt / 4
            hint = f"; suggested dt = {suggested:.3g} s (or a finer mesh)"
        return GuardStop(sim.n, sim.t, check, f"{what}; {cause}{hint}", suggested)

    def check(self) -> GuardStop | None:
        sim = self.sim
        if sim.n % self.opt["every"]:
            return None
        u = sim.fluid.u.getArray(readonly=True)
        finite = self.comm.allreduce(bool(np.all(np.isfinite(u))), op=MPI.LAND)
        cell = sim.cell
        if cell is not None:
            finite = finite and bool(np.all(np.isfinite(cell.X)))
        if not finite:
            return self._fail("non-finite", "non-finite values (NaN or Inf) in the velocity or the membrane")
        if cell is not None:
            X, m, h = cell.X, sim.membrane, sim.domain.h
            y0, y1 = self.y_range
            if X[:, 1].min() <= y0 or X[:, 1].max() >= y1:
                return self._fail("wall", f"a membrane particle crossed a wall (y range of the membrane "
                                          f"[{X[:, 1].min() * 1e6:.4g}, {X[:, 1].max() * 1e6:.4g}] µm, channel "
                                          f"[{y0 * 1e6:.4g}, {y1 * 1e6:.4g}] µm)")
            step = float(np.abs(cell.U).max()) * sim.dt
            if step > h:
                return self._fail("cfl", f"membrane CFL violated: a particle moved {step / h:.3g} mesh cells "
                                         f"in one step (max |U| dt / h > 1)")
            E = m.energy(X)
            if E > self.opt["energy_growth"] * self.energy_ref:
                return self._fail("energy", f"membrane energy grew to {E / self.energy_ref:.3g} × its reference "
                                            f"(bound {self.opt['energy_growth']:g})")
        speed = sim._max_speed()
        if self.speed_ref > 0 and speed > np.sqrt(self.opt["energy_growth"]) * self.speed_ref:
            return self._fail("energy", f"fluid speed {speed:.3g} m/s is {speed / self.speed_ref:.3g} × the reference "
                                        f"(kinetic energy × {(speed / self.speed_ref) ** 2:.3g}, bound "
                                        f"{self.opt['energy_growth']:g})")
        if cell is not None:
            da = m.area(X) / self.area0 - 1
            dp = m.perimeter(X) / self.perimeter0 - 1
            if abs(da) > self.opt["area_tolerance"]:
                return self._fail("area", f"area drift {da:+.3%} beyond ±{self.opt['area_tolerance']:.3%}")
            if abs(dp) > self.opt["perimeter_tolerance"]:
                return self._fail("perimeter", f"perimeter drift {dp:+.3%} beyond ±{self.opt['perimeter_tolerance']:.3%}")
        self._good = sim.state()
        self._good_step = sim.n
        return None

    def solver_failure(self, error: Exception) -> GuardStop:
        """A stop for a solver that failed inside the step (its message kept)."""
        return self._fail("solver", f"a solver failed in step {self.sim.n + 1}: {error}")

    def restore_last_good(self) -> int:
        """Put the last state that passed the checks back into the simulation; its step."""
        self.sim.set_state(self._good)
        return self._good_step
