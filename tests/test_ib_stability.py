"""The explicit IB time-step estimate is on the safe side of the measured blow-up threshold."""

import numpy as np

from rbc_fem.domain import rectangle
from rbc_fem.fluid import FlowConditions, FluidSystem, LieSplitting, Wall
from rbc_fem.ib.explicit import ExplicitIB
from rbc_fem.ib.stability import explicit_dt_estimate, membrane_stiffness
from rbc_fem.membrane import Ring2DParameters, get_rest_shape
from rbc_fem.params import FluidParameters


def test_estimate_is_stable_and_three_times_it_is_not():
    fluid = FluidParameters()
    rest = get_rest_shape(Ring2DParameters(alpha=0.0), 0.481)
    model = rest.model()
    X0 = rest.X * np.array([1.05, 1 / 1.05])
    lam = membrane_stiffness(model, X0)
    assert abs(lam / (4 * 5e-8 / rest.l0**2) - 1) < 0.01  # the alternating stretching mode
    s = FluidSystem(rectangle(16, 12, 0.125, origin_um=(-8, -6)), fluid,
                    FlowConditions(periodic=(0,), walls=[Wall(("ymin", "ymax"))]))
    est = explicit_dt_estimate(lam, 0.125e-6, fluid.rho, fluid.mu, 2)
    out = {}
    for factor in (1.0, 3.0):
        ib = ExplicitIB(LieSplitting(s, factor * est, advection=False), model, X0)
        for _ in range(1500):
            ib.step()
            if not np.all(np.isfinite(ib.X)) or np.abs(ib.X).max() > 1e-4:
                break
        out[factor] = np.all(np.isfinite(ib.X)) and abs(model.area(ib.X) / model.area(X0) - 1) < 1e-3
    print("estimate", est, "stable at 1x, 3x:", out)
    assert out[1.0] and not out[3.0]
