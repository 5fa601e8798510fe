"""Unit constants: the one place where the API's micrometres meet the package's SI units.

Lengths at the API are in µm (arguments and scene keys ending in ``_um``); everything inside the
package is SI (m, s, kg). Convert with ``x_um * UM`` (to metres) and ``x_m * UM_PER_M`` (to µm).
"""

from __future__ import annotations

__all__ = ["UM", "UM_PER_M"]

UM = 1.0e-6  # one micrometre in metres
UM_PER_M = 1.0 / UM  # micrometres per metre: exactly 1e6 in floating point (x * UM_PER_M == x * 1e6)
