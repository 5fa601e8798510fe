"""The explicit coupling's kinematics: forward Euler (2.70) against the predicted midpoint."""

import numpy as np
import pytest

from rbc_fem.domain import rectangle
from rbc_fem.fluid import FlowConditions, FluidSystem, LieSplitting, Wall
from rbc_fem.ib.explicit import ExplicitIB
from rbc_fem.membrane import signed_area
from rbc_fem.params import FluidParameters


class NoForces:
    def forces(self, X):
        return np.zeros_like(X)


@pytest.mark.parametrize("midpoint", [False, True])
def test_area_drift_in_rotational_flow(midpoint):
    """A passive ring in solid-body rotation ω = γ̇/2 (the flow inside a tank-treading cell):
    forward Euler grows the area by (ωΔt)² per step, the midpoint rule by (ωΔt)⁴/4."""
    s = FluidSystem(rectangle(16, 16, 0.25), FluidParameters(),
                    FlowConditions(walls=[Wall(("xmin", "xmax", "ymin", "ymax"))]))
    gamma = 1e5  # 1/s, a large shear rate
    omega, dt = gamma / 2, 1e-7
    c = 8e-6
    u = s.from_callable(lambda x: np.vstack([-omega * (x[1] - c), omega * (x[0] - c)]))
    th = np.linspace(0, 2 * np.pi, 76, endpoint=False)
    X0 = np.stack([c + 3e-6 * np.cos(th), c + 3e-6 * np.sin(th)], axis=1)
    ib = ExplicitIB(LieSplitting(s, dt), NoForces(), X0, midpoint=midpoint)
    n = 200
    for _ in range(n):
        ib._membrane_update(u)
    growth = signed_area(ib.X) / signed_area(X0) - 1
    expected = n * ((omega * dt) ** 4 / 4 if midpoint else (omega * dt) ** 2)
    print("midpoint" if midpoint else "euler", "area growth", growth, "expected", expected)
    assert growth == pytest.approx(expected, rel=0.02)
