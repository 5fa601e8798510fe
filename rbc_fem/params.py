"""Physical parameters of the dissertation (§2.1, §2.3) in SI units."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["FluidParameters"]


@dataclass(frozen=True)
class FluidParameters:
    """Newtonian fluid: density ρ (kg/m³) and dynamic viscosity μ (Pa·s).

    Defaults are the dissertation's plasma-like fluid, ρ = 1 g/cm³ and μ = 0.012 g/(cm·s).
    """

    rho: float = 1000.0
    mu: float = 1.2e-3

    def __post_init__(self):
        for name in ("rho", "mu"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and v > 0):
                raise ValueError(f"fluid.{name} = {v!r}: must be a positive number (SI units)")

    @property
    def nu(self) -> float:
        """Kinematic viscosity ν = μ/ρ (m²/s)."""
        return self.mu / self.rho
