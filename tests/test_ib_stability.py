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


def test_3d_estimate_is_stable_and_twice_it_is_not():
    """In 3D (the test membrane of spring_sphere.py: edge springs, k = 0.3 N/m, level 2, in shear
    at γ̇ = 2000 1/s, h = 1/2 µm, midpoint kinematics) the calibrated estimate is stable over 2000
    steps and twice it blows up (1.25-1.5x the estimate, 0.5-0.6 of the uncalibrated model's Δt,
    blew up at steps 300-440 or lost 16 % of the volume in 2000 steps; see rbc_fem.ib.stability)."""
    from spring_sphere import RADIUS as R, EdgeSprings, enclosed_volume, icosphere, shear_box

    fluid = FluidParameters()
    g = 2000.0
    s = shear_box(shear_rate=g)
    S, T = icosphere(2, R)
    model = EdgeSprings.on_sphere(S, T, 0.3)
    X0 = S * np.array([1.05, 1 / 1.05, 1.0])
    est = explicit_dt_estimate(membrane_stiffness(model, X0), s.domain.h, fluid.rho, fluid.mu, 3)
    out = {}
    for factor in (1.0, 2.0):
        ls = LieSplitting(s, factor * est, advection=False)
        ls.set_velocity(lambda x: np.vstack([g * x[1], 0 * x[0], 0 * x[0]]))
        ib = ExplicitIB(ls, model, X0, midpoint=True)
        for n in range(2000):
            ib.step()
            if not np.all(np.abs(ib.X) < 4e-6):  # left the box's 8 µm: blown up
                break
        vol = enclosed_volume(ib.X, T) / enclosed_volume(X0, T) - 1
        out[factor] = bool(np.all(np.abs(ib.X) < 4e-6) and abs(vol) < 1e-3)
        print(f"3D estimate {est:.3g} s, {factor}x: {n + 1} steps, volume {vol:.1e}, stable {out[factor]}")
    assert out[1.0] and not out[2.0]


def test_membrane_stiffness_is_the_same_at_every_call():
    """The largest Hessian eigenvalue (hence ``dt = "auto"``) is the same number at every call in a
    process and matches a dense eigensolver: a restart recomputes it and compares Δt to 1e-15."""
    import scipy.sparse as sp
    from spring_sphere import RADIUS as R, EdgeSprings, icosphere

    S, T = icosphere(2, R)
    model = EdgeSprings.on_sphere(S, T, 0.3)
    X0 = S * np.array([1.05, 1 / 1.05, 1.0])
    values = [membrane_stiffness(model, X0) for _ in range(4)]
    assert len(set(values)) == 1, values
    H = model.hessian(X0, terms=model.terms, psd=False)
    exact = np.linalg.eigvalsh(H.toarray() if sp.issparse(H) else H)[-1]
    assert abs(values[0] - exact) < 1e-10 * abs(exact)
