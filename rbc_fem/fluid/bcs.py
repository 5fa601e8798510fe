"""Flow conditions: periodic axes, walls (fixed or moving on a schedule), inflow, outflow, body forces.

Everything is SI (m/s, N/m³). A *schedule* is a function of time ``s(t)`` multiplying a fixed
spatial datum, so that the boundary data and body forces are assembled once and only rescaled in
the time loop (shear flow that starts at t = 0, the go-and-stop scenes that stop the walls at
``t_stop``, a ramp). Time-dependent data with several separable parts (a manufactured solution)
is a sum of such terms.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

from .exact import poiseuille

__all__ = [
    "Always", "GoAndStop", "Ramp", "Wall", "Inflow", "Outflow", "BodyForce", "FlowConditions",
    "parabolic_profile",
]

Schedule = Callable[[float], float]


@dataclass(frozen=True)
class Always:
    """s(t) = 1."""

    def __call__(self, t: float) -> float:
        return 1.0


@dataclass(frozen=True)
class GoAndStop:
    """s(t) = 1 for t < t_stop, then 0: the walls stop suddenly (§3.1.2, §4.2.3)."""

    t_stop: float

    def __call__(self, t: float) -> float:
        return 1.0 if t < self.t_stop else 0.0


@dataclass(frozen=True)
class Ramp:
    """s(t) = min(t / t_ramp, 1): a smooth start for inflow benchmarks."""

    t_ramp: float

    def __call__(self, t: float) -> float:
        return min(max(t / self.t_ramp, 0.0), 1.0)


Datum = Sequence[float] | Callable[[np.ndarray], np.ndarray]


def _evaluate(datum: Datum, x: np.ndarray, d: int) -> np.ndarray:
    """Vector datum at points x (3, n) -> (d, n)."""
    if callable(datum):
        v = np.asarray(datum(x), dtype=float)
        if v.shape != (d, x.shape[1]):
            raise ValueError(f"a boundary/force function returned shape {v.shape}; expected ({d}, n)")
        return v
    v = np.asarray(datum, dtype=float)
    if v.shape != (d,):
        raise ValueError(f"a constant vector datum {tuple(v)} has {v.size} components; the domain is {d}D")
    return np.repeat(v[:, None], x.shape[1], axis=1)


@dataclass(frozen=True)
class Wall:
    """Dirichlet velocity ``u = s(t) · velocity`` on the named boundaries (no-slip by default)."""

    boundaries: tuple[str, ...]
    velocity: Datum | None = None  # None: no-slip
    schedule: Schedule = Always()

    def values(self, x: np.ndarray, d: int) -> np.ndarray:
        return np.zeros((d, x.shape[1])) if self.velocity is None else _evaluate(self.velocity, x, d)


@dataclass(frozen=True)
class Inflow:
    """Prescribed velocity profile ``u = s(t) · profile(x)``; its nodes form Γ⁻ of the advection step."""

    boundaries: tuple[str, ...]
    profile: Datum
    schedule: Schedule = Always()

    def values(self, x: np.ndarray, d: int) -> np.ndarray:
        return _evaluate(self.profile, x, d)


@dataclass(frozen=True)
class Outflow:
    """Traction-free outflow (natural condition); the pressure then has no null space."""

    boundaries: tuple[str, ...]


@dataclass(frozen=True)
class BodyForce:
    """Body force density ``f = s(t) · density(x)`` in N/m³ (a pressure gradient: ``-∇p``)."""

    density: Datum | None = None
    schedule: Schedule = Always()
    expression: Callable | None = None  # x (ufl.SpatialCoordinate) -> UFL vector, instead of density

    def __post_init__(self):
        if (self.density is None) == (self.expression is None):
            raise ValueError("BodyForce needs exactly one of `density` (vector or numpy callable) and `expression` (UFL)")


def parabolic_profile(axis_flow: int, axis_across: int, lo: float, hi: float, u_max: float, d: int):
    """The plane-Poiseuille inflow ``u_flow = 4 u_max (y - lo)(hi - y) / (hi - lo)²``
    (:func:`rbc_fem.fluid.exact.poiseuille`)."""

    def profile(x):
        v = np.zeros((d, x.shape[1]))
        v[axis_flow] = poiseuille(x[axis_across], lo, hi, u_max=u_max)
        return v

    return profile


@dataclass
class FlowConditions:
    """All boundary conditions and body forces of a flow.

    Every boundary of the domain must be periodic, a wall, an inflow or an outflow; nothing is
    assumed silently.
    """

    periodic: tuple[int, ...] = ()
    walls: list[Wall] = field(default_factory=list)
    inflows: list[Inflow] = field(default_factory=list)
    outflows: list[Outflow] = field(default_factory=list)
    body_forces: list[BodyForce] = field(default_factory=list)

    @property
    def dirichlet(self) -> list[Wall | Inflow]:
        return [*self.walls, *self.inflows]

    def named_boundaries(self) -> dict[str, str]:
        """Boundary name -> kind, raising on a name given twice."""
        kinds: dict[str, str] = {}
        for kind, items in (("wall", self.walls), ("inflow", self.inflows), ("outflow", self.outflows)):
            for item in items:
                if isinstance(item.boundaries, str):
                    raise TypeError(f"{kind} boundaries must be a tuple of names, got the string {item.boundaries!r}")
                for name in item.boundaries:
                    if name in kinds:
                        raise ValueError(f"boundary {name!r} is given twice (as {kinds[name]} and as {kind})")
                    kinds[name] = kind
        return kinds
