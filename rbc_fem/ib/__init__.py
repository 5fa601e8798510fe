"""The immersed boundary method (§2.3.5): discrete delta, spreading, interpolation, couplings."""

from .coupling import LatticeCoupling, Stencil  # noqa: F401
from .delta import peskin4  # noqa: F401
from .explicit import ExplicitIB  # noqa: F401
from .implicit import SemiImplicitIB  # noqa: F401
from .stability import explicit_dt_estimate, membrane_stiffness  # noqa: F401

__all__ = ["LatticeCoupling", "Stencil", "peskin4", "ExplicitIB", "SemiImplicitIB",
           "explicit_dt_estimate", "membrane_stiffness"]
