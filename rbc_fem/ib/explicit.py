"""Explicit immersed-boundary coupling: the fractional steps (2.71)-(2.73).

One time step, in the dissertation's order:

1. projection (2.71): uⁿ → u^{n+1/3};
2. membrane update (2.69)-(2.70): Xⁿ⁺¹ = Xⁿ + Δt U(Xⁿ), U interpolated from u^{n+1/3};
3. advection (2.72) (if the scene has it);
4. membrane forces F(Xⁿ⁺¹) (2.9)/(2.22), spread to the load f_B (2.66)-(2.68);
5. diffusion (2.73) with f = f_p + f_B.

``midpoint=True`` evaluates the kinematics at the predicted midpoint X̃ = Xⁿ + (Δt/2) U(Xⁿ):
Xⁿ⁺¹ = Xⁿ + Δt U(X̃), and the forces and kernel weights at X̃. Forward Euler (2.70) inflates the
enclosed area of a cell in rotational flow by about (γ̇/2)² Δt per unit time (a rotation by ωΔt
scales radii by √(1 + (ωΔt)²)); the midpoint rule removes that first-order drift.

The membrane is any object with ``forces(X) -> (n, d)`` (SI: N, or N/m per unit thickness in
2D): the 2D spring ring and the 3D triangulated membrane plug in unchanged.
"""

from __future__ import annotations

from typing import Mapping

import numpy as np

from .._dolfinx import PETSc
from ..fluid.base import FluidStep, state_array
from .coupling import LatticeCoupling

__all__ = ["ExplicitIB"]


class ExplicitIB:
    """A fluid (Lie splitting) and an immersed membrane advanced together, explicitly."""

    fluid: FluidStep  # the fluid step: ``step(between=...)`` runs the membrane update inside it
    membrane: object  # forces(X)
    midpoint: bool  # kinematics and forces at the predicted midpoint X̃
    coupling: LatticeCoupling  # spreading and interpolation on the lattice
    X: np.ndarray  # node positions (n, d), m
    U: np.ndarray  # node velocities of the last step (n, d), m/s
    F: np.ndarray  # membrane forces spread in the last step (n, d)
    _load: PETSc.Vec  # the spread forces
    __slots__ = (*__annotations__, "__weakref__")
    #: no iterative solve (the semi-implicit coupling's GMRES iterations; None: no diagnostics column)
    iterations = None

    def __init__(self, fluid: FluidStep, membrane, X0: np.ndarray, *, midpoint: bool = False,
                 coupling: LatticeCoupling | None = None):
        if not isinstance(fluid, FluidStep):
            raise TypeError(f"fluid = {fluid!r}: expected a fluid step (rbc_fem.fluid.base.FluidStep: "
                            "LieSplitting or MonolithicStokes)")
        self.fluid, self.membrane, self.midpoint = fluid, membrane, midpoint
        self.coupling = coupling if coupling is not None else LatticeCoupling(fluid.sys)
        self.X = np.array(X0, dtype=float, copy=True)
        if self.X.ndim != 2 or self.X.shape[1] != fluid.sys.d:
            raise ValueError(f"membrane positions have shape {self.X.shape}; expected (n, {fluid.sys.d})")
        self.F = np.zeros_like(self.X)
        self.U = np.zeros_like(self.X)
        self._load = fluid.sys.new_velocity()

    @property
    def t(self) -> float:
        return self.fluid.t

    def _membrane_update(self, u_third):
        """Steps 2 and 4: move the membrane with u^{n+1/3}, spread its forces; returns the load."""
        dt, cpl = self.fluid.dt, self.coupling
        U = cpl.interpolate(u_third, self.X)
        if self.midpoint:
            Xf = self.X + 0.5 * dt * U
            st = cpl.stencil(Xf)
            U = cpl.interpolate(u_third, Xf, st)
            X_new = self.X + dt * U
        else:
            X_new = self.X + dt * U
            Xf, st = X_new, None
        self.F = self.membrane.forces(Xf)
        self._load.zeroEntries()
        cpl.spread(self.F, Xf, self._load, st)
        self.X, self.U = X_new, U
        return self._load

    def step(self) -> None:
        self.fluid.step(between=self._membrane_update)

    #: GMRES iterations of the last step: none, nothing is solved for the membrane
    iterations = None

    def costs(self) -> dict:
        """The membrane solve's route and costs for the run summary: none here."""
        return {}

    def costs(self) -> dict:
        """The solver costs a run summary reports: none (the explicit coupling solves nothing)."""
        return {}

    def state(self) -> dict[str, np.ndarray]:
        """``X``, ``U``, ``F`` (copies): all the next step needs besides the fluid's state."""
        return {"X": self.X.copy(), "U": self.U.copy(), "F": self.F.copy()}

    def set_state(self, state: Mapping[str, np.ndarray], strict: bool = True) -> None:
        """Restore :meth:`state` (copies; other keys are ignored; ``strict`` changes nothing here)."""
        X, U, F = (state_array(state, k, self.X.shape, "ExplicitIB") for k in ("X", "U", "F"))
        self.X, self.U, self.F = X.copy(), U.copy(), F.copy()
