"""Semi-implicit IB coupling: consistent with the explicit scheme, stable far beyond its limit."""

import numpy as np
import pytest

from rbc_fem.domain import rectangle
from rbc_fem.fluid import FlowConditions, FluidSystem, LieSplitting, Wall
from rbc_fem.ib.explicit import ExplicitIB
from rbc_fem.ib.implicit import SemiImplicitIB
from rbc_fem.membrane import Ring2DParameters, SpringRing2D, get_rest_shape, signed_area
from rbc_fem.params import FluidParameters

from conftest import rates, serial_and_two_ranks

R0 = 2.8e-6
DT_EXPLICIT = 3.3e-8  # measured explicit limit at h = 1/8 µm, midpoint off (issue 5; benchmarks/stable_dt.py: 2.3e-8 with midpoint)


def _ellipse():
    th = np.linspace(0, 2 * np.pi, 76, endpoint=False)
    X0 = np.stack([3.5e-6 * np.cos(th), 2.0e-6 * np.sin(th)], axis=1)
    return X0, SpringRing2D(Ring2DParameters(alpha=1.0), theta0=np.zeros(76), area_target=signed_area(X0))


def _quiescent(h):
    return FluidSystem(rectangle(16, 12, h, origin_um=(-8, -6)), FluidParameters(),
                       FlowConditions(periodic=(0,), walls=[Wall(("ymin", "ymax"))]))


def test_reproduces_the_explicit_scheme_as_dt_goes_to_zero():
    """Node positions after T = 2 µs (the rest shape stretched by 5 %, α = 0.5, h = 1/4 µm) against
    an explicit run at Δt = 2.5e-9 s: first order in Δt once νΔt/h² << 1 (measured rates 0.75,
    0.85, 0.91, 0.98 from Δt = 1e-7 down to 6.25e-9 s)."""
    s = _quiescent(0.25)
    rest = get_rest_shape(Ring2DParameters(alpha=0.5), 0.481)
    m = rest.model()
    X0 = rest.X * np.array([1.05, 1 / 1.05])
    T = 2e-6
    ref = ExplicitIB(LieSplitting(s, 2.5e-9, advection=False), m, X0)
    for _ in range(int(round(T / 2.5e-9))):
        ref.step()
    dts, errs = [2.5e-8, 1.25e-8, 6.25e-9], []
    for dt in dts:
        ib = SemiImplicitIB(LieSplitting(s, dt, advection=False), m, X0, rtol=1e-8)
        for _ in range(int(round(T / dt))):
            ib.step()
        errs.append(np.abs(ib.X - ref.X).max() / np.abs(ref.X - X0).max())
    print("semi-implicit vs explicit, relative position errors", errs, "rates", rates(dts, errs))
    assert rates(dts, errs)[-1] >= 0.9 and errs[-1] < 0.01


def test_ellipse_relaxes_stably_at_100x_the_explicit_limit():
    s = _quiescent(0.125)
    X0, m = _ellipse()
    dt = 100 * DT_EXPLICIT
    ib = SemiImplicitIB(LieSplitting(s, dt, advection=False), m, X0)
    E = [m.energy(X0)]
    for _ in range(30):
        ib.step()
        E.append(m.energy(ib.X))
    area = signed_area(ib.X) / signed_area(X0) - 1
    perim = m.perimeter(ib.X) / m.perimeter(X0) - 1
    print(f"dt = {dt:.1e}: area {area:.2e}, perimeter {perim:.2e}, E/E0 {E[-1] / E[0]:.2e}, GMRES its {ib.iterations}")
    assert np.all(np.isfinite(ib.X)) and abs(area) < 1e-3 and E[-1] < 0.01 * E[0]


@pytest.mark.parametrize("factor", [100, 1000])
def test_cell_in_shear_stable_far_beyond_the_explicit_limit(factor):
    """The biconcave cell (α = 1) in shear at γ̇ = 500 1/s (Ca = 0.455), h = 1/4 µm, for 0.1 strain:
    area within 0.1 % and perimeter within 0.5 % (§3.1.1's bounds)."""
    g = 500.0
    dom = rectangle(24, 12, 0.25, origin_um=(-12, -6))
    uw = g * 6e-6
    s = FluidSystem(dom, FluidParameters(),
                    FlowConditions(periodic=(0,), walls=[Wall(("ymax",), (uw, 0)), Wall(("ymin",), (-uw, 0))]))
    rest = get_rest_shape(Ring2DParameters(alpha=1.0), 0.481)
    m = rest.model()
    c, sn = np.cos(np.pi / 4), np.sin(np.pi / 4)
    X0 = rest.X @ np.array([[c, sn], [-sn, c]])
    dt = factor * DT_EXPLICIT
    ls = LieSplitting(s, dt, advection=False)
    ls.set_velocity(lambda x: np.vstack([g * x[1], 0 * x[0]]))
    ib = SemiImplicitIB(ls, m, X0)
    for _ in range(int(np.ceil(0.1 / g / dt))):
        ib.step()
    area = m.area(ib.X) / m.area(X0) - 1
    perim = m.perimeter(ib.X) / m.perimeter(X0) - 1
    print(f"{factor}x: dt = {dt:.1e} s, area {area:.2e}, perimeter {perim:.2e}, GMRES its {ib.iterations}")
    assert abs(area) < 1e-3 and abs(perim) < 5e-3


SCRIPT = r'''
import json, numpy as np
from rbc_fem._dolfinx import MPI, PETSc
PETSc.Options()["rbc_diffusion_ksp_rtol"] = 1e-14
from rbc_fem.domain import rectangle
from rbc_fem.fluid import FlowConditions, FluidSystem, LieSplitting, Wall
from rbc_fem.ib.implicit import SemiImplicitIB
from rbc_fem.membrane import Ring2DParameters, get_rest_shape
from rbc_fem.params import FluidParameters
s = FluidSystem(rectangle(16, 12, 0.25, origin_um=(-8, -6)), FluidParameters(),
                FlowConditions(periodic=(0,), walls=[Wall(("ymin",), (-3e-3, 0)), Wall(("ymax",), (3e-3, 0))]))
rest = get_rest_shape(Ring2DParameters(alpha=0.5), 0.481)
ib = SemiImplicitIB(LieSplitting(s, 2e-6), rest.model(), rest.X * np.array([1.02, 0.98]), rtol=1e-10)
for _ in range(5):
    ib.step()
if MPI.COMM_WORLD.rank == 0:
    json.dump(ib.X.tolist(), open(f"X_{MPI.COMM_WORLD.size}.json", "w"))
'''


@pytest.mark.mpi
def test_semi_implicit_serial_equals_two_ranks(tmp_path):
    a, b = serial_and_two_ranks(SCRIPT, tmp_path)
    d = np.abs(a - b).max() / R0
    print("max position difference / R0", d)
    assert d < 1e-9


def test_semi_implicit_with_a_dlm_obstacle():
    """A cell next to a disc obstacle (DLM), semi-implicit at 100x the explicit limit: stable, area
    kept, the fluid held at rest at the obstacle's points, the cell kept out of the disc."""
    from rbc_fem.fluid.dlm import Disc, PointConstraints

    s = FluidSystem(rectangle(24, 12, 0.25, origin_um=(-12, -6)), FluidParameters(),
                    FlowConditions(periodic=(0,), walls=[Wall(("ymax",), (3e-3, 0)), Wall(("ymin",), (-3e-3, 0))]))
    cons = PointConstraints(s, [Disc((6.5, 0.0), 1.5)])
    rest = get_rest_shape(Ring2DParameters(alpha=1.0), 0.481)
    m = rest.model()
    ls = LieSplitting(s, 100 * DT_EXPLICIT, advection=False, constraints=cons)
    ib = SemiImplicitIB(ls, m, rest.X)
    for _ in range(40):
        ib.step()
    area = m.area(ib.X) / m.area(rest.X) - 1
    held = cons.C.createVecLeft()
    vals = []
    for c in range(2):
        comp = ls.diffusion._bs.duplicate()
        comp.array[:] = ls.u.getArray(readonly=True)[c::2]
        cons.C.mult(comp, held)
        vals.append(np.abs(held.getArray()).max(initial=0.0))
    umax = np.abs(ls.u.getArray()).max()
    print(f"area {area:.2e}, max |u| at DLM points / max |u| = {max(vals) / umax:.2e}")
    assert np.all(np.isfinite(ib.X)) and abs(area) < 1e-3
    assert max(vals) < 1e-8 * umax
    assert np.min(np.hypot(ib.X[:, 0] - 6.5e-6, ib.X[:, 1])) > 1.5e-6
