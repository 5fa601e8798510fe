"""The constricted micro-channel of the dissertation §4.5: its dimensions and wall profile (4.4).

One definition, shared by the body-fitted gmsh builders (:mod:`rbc_fem.domain.gmsh_builders`) and
the fictitious-domain obstacle (:class:`rbc_fem.fluid.obstacles.ConstrictedChannel`); numpy only.
"""

from __future__ import annotations

import numpy as np

__all__ = ["CHANNEL_UM", "channel_wall_um"]

#: Geometry of the constricted channel of §4.5 (µm): half width, length, constriction z-range,
#: depth (3D: x in (-depth/2, depth/2)).
CHANNEL_UM = {"half_width": 5.0, "length": 50.0, "z_start": 10.0, "z_end": 40.0, "depth": 10.0}


def channel_wall_um(z_um):
    """Lower wall Y1(z) of the constricted channel (µm), eq. (4.4) of the dissertation, §4.5.

    ``Y1(z) = -(5/2) (1 + exp((5/2)(1 - z/10)))`` for 10 <= z <= 40 and -5 elsewhere; the upper wall
    is ``Y2 = -Y1``. Y1 is continuous at z = 10 (a kink) and jumps from about -2.5014 back to -5 at
    z = 40 (the abrupt step). Vectorised over ``z_um``.
    """
    z = np.asarray(z_um, dtype=float)
    curved = -2.5 * (1.0 + np.exp(2.5 * (1.0 - z / 10.0)))
    return np.where((z >= CHANNEL_UM["z_start"]) & (z <= CHANNEL_UM["z_end"]), curved, -5.0)
