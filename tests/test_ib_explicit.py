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


def test_state_round_trip_continues_bit_for_bit():
    """LieSplitting and ExplicitIB: their state() taken mid-run and set on freshly built objects
    continues the run bit for bit (the checkpoint's route); a state of another size is refused
    with the key and both shapes."""
    from rbc_fem.membrane import Ring2DParameters, get_rest_shape

    s = FluidSystem(rectangle(16, 12, 0.5, origin_um=(-8, -6)), FluidParameters(),
                    FlowConditions(periodic=(0,), walls=[Wall(("ymax",), (1.5e-3, 0)), Wall(("ymin",), (-1.5e-3, 0))]))
    rest = get_rest_shape(Ring2DParameters(alpha=1.0), 0.481)
    X0 = rest.X * np.array([1.05, 1 / 1.05])  # stretched: the membrane forces act from the start

    def build():
        ls = LieSplitting(s, 2e-8)
        return ls, ExplicitIB(ls, rest.model(), X0, midpoint=True)

    ls, ib = build()
    for _ in range(5):
        ib.step()
    fluid_state, cell_state = ls.state(), ib.state()
    assert sorted(fluid_state) == ["n", "p", "t", "u"] and sorted(cell_state) == ["F", "U", "X"]
    for _ in range(5):
        ib.step()
    ls2, ib2 = build()
    ls2.set_state(fluid_state)
    ib2.set_state(cell_state)
    assert ls2.n == 5 and ls2.t == fluid_state["t"]
    for _ in range(5):
        ib2.step()
    assert np.abs(ib.X - X0).max() > 1e-12  # the membrane moved
    assert np.array_equal(ib2.X, ib.X) and np.array_equal(ib2.F, ib.F)
    assert np.array_equal(ls2.u.getArray(), ls.u.getArray()) and np.array_equal(ls2.p.getArray(), ls.p.getArray())
    assert ls2.t == ls.t and ls2.n == ls.n == 10
    with pytest.raises(ValueError, match=r"state\['u'\] has shape \(3,\), expected \(\d+,\)"):
        ls2.set_state({**fluid_state, "u": np.zeros(3)})
    with pytest.raises(ValueError, match=r"state\['X'\] has shape \(75, 2\), expected \(76, 2\)"):
        ib2.set_state({**cell_state, "X": np.zeros((75, 2))})
    assert np.array_equal(ib2.X, ib.X)  # a refused state changes nothing
