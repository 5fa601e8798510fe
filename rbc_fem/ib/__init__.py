"""The immersed boundary method (§2.3.5): discrete delta, spreading, interpolation."""

from .coupling import LatticeCoupling, Stencil  # noqa: F401
from .delta import peskin4  # noqa: F401

__all__ = ["LatticeCoupling", "Stencil", "peskin4"]
