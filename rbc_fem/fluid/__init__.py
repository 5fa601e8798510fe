"""The fluid core: P1-iso-P2 / P1 Navier–Stokes by the Lie splitting (2.37)-(2.40)."""

from .bcs import (Always, BodyForce, FlowConditions, GoAndStop, Inflow, Outflow, Ramp, Wall,  # noqa: F401
                  parabolic_profile)
from .splitting import LieSplitting  # noqa: F401
from .system import FluidSystem  # noqa: F401

__all__ = ["Always", "BodyForce", "FlowConditions", "GoAndStop", "Inflow", "Outflow", "Ramp", "Wall",
           "parabolic_profile", "LieSplitting", "FluidSystem"]
