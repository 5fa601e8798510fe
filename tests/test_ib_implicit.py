"""Semi-implicit IB coupling: consistent with the explicit scheme, stable far beyond its limit."""

import numpy as np
import pytest

from rbc_fem.domain import rectangle
from rbc_fem.fluid import FlowConditions, FluidSystem, LieSplitting, Wall
from rbc_fem.ib.implicit import SemiImplicitIB
from rbc_fem.membrane import Ring2DParameters, SpringRing2D, get_rest_shape, signed_area
from rbc_fem.params import FluidParameters

from conftest import rates, semi_implicit_vs_explicit, serial_and_two_ranks

R0 = 2.8e-6
DT_EXPLICIT = 3.3e-8  # the explicit limit measured at h = 1/8 µm with midpoint off (issue 5; the scenes' midpoint on: 2.3e-8 s, benchmarks/stable_dt.py)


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
    dts = [2.5e-8, 1.25e-8, 6.25e-9]
    errs = semi_implicit_vs_explicit(s, m, X0, 2e-6, 2.5e-9, dts, rtol=1e-8)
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


DT_LIMIT_QUARTER = 4.18e-8  # largest stable explicit Δt at h = 1/4 µm, γ̇ = 500 1/s (benchmarks/stable_dt.py)


def _cell_in_shear(fluid_step: str, dt: float, steps: int):
    """The biconcave cell (α = 1) from 45° in shear at γ̇ = 500 1/s (Ca = 0.455), 24 × 12 µm,
    h = 1/4 µm: the final θ (rad) and the largest area and perimeter errors on the way."""
    from rbc_fem.analysis.angles import inclination_angle
    from rbc_fem.fluid.monolithic import MonolithicStokes

    g = 500.0
    dom = rectangle(24, 12, 0.25, origin_um=(-12, -6))
    uw = g * 6e-6
    s = FluidSystem(dom, FluidParameters(),
                    FlowConditions(periodic=(0,), walls=[Wall(("ymax",), (uw, 0)), Wall(("ymin",), (-uw, 0))]))
    rest = get_rest_shape(Ring2DParameters(alpha=1.0), 0.481)
    m = rest.model()
    c, sn = np.cos(np.pi / 4), np.sin(np.pi / 4)
    X0 = rest.X @ np.array([[c, sn], [-sn, c]])
    fluid = LieSplitting(s, dt, advection=False) if fluid_step == "lie" else MonolithicStokes(s, dt)
    fluid.set_velocity(lambda x: np.vstack([g * x[1], 0 * x[0]]))
    ib = SemiImplicitIB(fluid, m, X0)
    area = perim = 0.0
    for _ in range(steps):
        ib.step()
        area = max(area, abs(m.area(ib.X) / m.area(X0) - 1))
        perim = max(perim, abs(m.perimeter(ib.X) / m.perimeter(X0) - 1))
    return inclination_angle(ib.X), area, perim


def test_cell_in_shear_stable_at_1000x_the_explicit_limit():
    """The scenes' default (monolithic step, direct solve) at 1000× the measured explicit limit,
    Δt = 4.18e-5 s, for a strain of 1 (48 steps): area within 0.1 % and perimeter within 0.5 %
    (§3.1.1's bounds) all the way, and θ within 0.1° of the run at 100× (measured 0.048°: first order).
    The Lie step with GMRES at 650× (Δt = 2.7e-5 s, 1000× the a-priori estimate; at 4.18e-5 s its
    GMRES reaches the iteration cap): the same bounds, θ within 2° (the splitting error at this Δt:
    1.77° measured)."""
    dt, n = 1000 * DT_LIMIT_QUARTER, 48
    theta, area, perim = _cell_in_shear("monolithic", dt, n)
    theta_100, area_100, perim_100 = _cell_in_shear("monolithic", dt / 10, 10 * n)
    dt_lie = 2.7e-5
    theta_lie, area_lie, perim_lie = _cell_in_shear("lie", dt_lie, round(n * dt / dt_lie))
    print(f"1000x: theta {np.degrees(theta):.4f} deg (100x {np.degrees(theta_100):.4f}), area {area:.2e}, "
          f"perimeter {perim:.2e}; Lie 650x: theta {np.degrees(theta_lie):.4f}, area {area_lie:.2e}, perimeter {perim_lie:.2e}")
    assert max(area, area_100, area_lie) < 1e-3 and max(perim, perim_100, perim_lie) < 5e-3
    assert np.degrees(np.pi / 4 - theta_100) > 10  # it turned (45° -> 28°)
    assert abs(np.degrees(theta - theta_100)) < 0.1
    assert abs(np.degrees(theta_lie - theta_100)) < 2.0


SCRIPT = r'''
import json, sys, numpy as np
from rbc_fem._dolfinx import MPI, PETSc
PETSc.Options()["rbc_diffusion_ksp_rtol"] = 1e-14
from rbc_fem.domain import rectangle
from rbc_fem.fluid import FlowConditions, FluidSystem, LieSplitting, Wall
from rbc_fem.fluid.monolithic import MonolithicStokes
from rbc_fem.ib.implicit import SemiImplicitIB
from rbc_fem.membrane import Ring2DParameters, get_rest_shape
from rbc_fem.params import FluidParameters
s = FluidSystem(rectangle(16, 12, 0.25, origin_um=(-8, -6)), FluidParameters(),
                FlowConditions(periodic=(0,), walls=[Wall(("ymin",), (-3e-3, 0)), Wall(("ymax",), (3e-3, 0))]))
rest = get_rest_shape(Ring2DParameters(alpha=0.5), 0.481)
fluid = LieSplitting(s, 2e-6) if sys.argv[1] == "lie" else MonolithicStokes(s, 2e-5)
ib = SemiImplicitIB(fluid, rest.model(), rest.X * np.array([1.02, 0.98]), rtol=1e-10, rtol_velocity=1e-10)
for _ in range(5):
    ib.step()
if MPI.COMM_WORLD.rank == 0:
    json.dump(ib.X.tolist(), open(f"X_{MPI.COMM_WORLD.size}.json", "w"))
'''


@pytest.mark.mpi
@pytest.mark.parametrize("fluid", ["lie", "monolithic"])
def test_semi_implicit_serial_equals_two_ranks(tmp_path, fluid):
    a, b = serial_and_two_ranks(SCRIPT, tmp_path, args=(fluid,))
    d = np.abs(a - b).max() / R0
    print("max position difference / R0", d)
    assert d < 1e-9


def test_semi_implicit_with_a_dlm_obstacle():
    """A cell next to a disc obstacle (DLM), semi-implicit at 100x the explicit limit: stable, area
    kept, the fluid held at rest at the obstacle's points, the cell kept out of the disc."""
    from rbc_fem.fluid.dlm import PointConstraints
    from rbc_fem.fluid.obstacles import Disc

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


@pytest.mark.heavy  # 38 s; the Krylov route's results are also checked by the restart and 2-rank tests
def test_gmres_tolerance_resolves_the_change_of_the_node_velocity(tmp_path, monkeypatch):
    """In Poiseuille flow the node velocity is mostly the cell's translation. The default test
    (start Uⁿ; residual below 1e-2 of the start's and 1e-3 of ‖U₀ - Ū₀‖) follows a tightly
    converged run (rtol 1e-8) closely; PETSc's default test (zero start, 1e-3 of ‖U₀‖, the old
    setting) does not (negative control). Measured after 600 steps: 5.4e-4 R0 against 1.6e-2 R0
    (5.6e-5 R0 with the lagged start, 2026-12-20).
    The §3.5 quick scene (α = 0.05, Δt = 2.5e-6 s), coarsened to h = 1/2 µm, 600 steps (1.5 ms),
    on the Krylov route (the quick profile's direct solve has no tolerance)."""
    from rbc_fem._dolfinx import PETSc
    from rbc_fem.ib.mobility import KrylovMobility
    from rbc_fem.runs import run_case

    def final_X(tag, **cell):
        ov = {"cell": {"alpha": 0.05, "implicit_solve": "krylov", **cell}, "domain": {"h_um": 0.5},
              "time": {"dt": 2.5e-6}, "output": {"every": 600, "xdmf": False, "plots": False}}
        r = run_case("ch3_5_poiseuille", tmp_path / tag, profile="quick", overrides=ov, steps=600)
        assert r.summary["status"] == "completed", r.summary["status"]
        return np.load(r.out / "checkpoint.npz")["r0/X"]

    X_ref = final_X("ref", rtol=1e-8)
    err_default = np.abs(final_X("default") - X_ref).max() / R0

    def petsc_default(self, ksp, its, rnorm):  # ‖B r‖ < 1e-3 ‖B b‖ from a zero start
        if its == 0:
            self._ttol = 1e-3 * rnorm
        return (PETSc.KSP.ConvergedReason.CONVERGED_RTOL if rnorm <= self._ttol
                else PETSc.KSP.ConvergedReason.ITERATING)

    monkeypatch.setattr(KrylovMobility, "_converged", petsc_default)
    err_old = np.abs(final_X("old", implicit_start="zero") - X_ref).max() / R0
    assert err_default < 1e-3, err_default
    assert err_old > 10 * err_default, (err_old, err_default)


def test_convergence_test_criteria_and_its_round_off_floor():
    """The stopping tolerance is min(rtol ‖r₀‖, rtol_velocity ‖B(U₀ - Ū₀)‖), floored at
    1e-10 ‖B U₀‖: a uniform U₀ (pure translation) must not demand a residual of zero."""
    from rbc_fem._dolfinx import PETSc

    s = _quiescent(0.5)
    rest = get_rest_shape(Ring2DParameters(alpha=1.0), 0.481)
    ib = SemiImplicitIB(LieSplitting(s, 1e-6, advection=False), rest.model(), rest.X).mobility  # the Krylov route
    ib._pc.inverse = np.eye(ib.n * ib.d)
    it, ok = PETSc.KSP.ConvergedReason.ITERATING, PETSc.KSP.ConvergedReason.CONVERGED_RTOL
    U = np.zeros((ib.n, ib.d))
    U[:, 0] = 2.0                                   # uniform: ‖U₀ - Ū₀‖ = 0
    ib._rhs.array[:] = U.reshape(-1)
    assert ib._converged(None, 0, 1.0) == it
    floor = 1e-10 * np.linalg.norm(U)
    assert ib._ttol == pytest.approx(floor)
    assert ib._converged(None, 1, 0.5 * floor) == ok
    U[:, 1] = np.linspace(-1.0, 1.0, ib.n)          # a deviation: ‖U₀ - Ū₀‖ = ‖linspace‖
    ib._rhs.array[:] = U.reshape(-1)
    dev = np.linalg.norm(np.linspace(-1.0, 1.0, ib.n))
    ib._converged(None, 0, 1.0)
    assert ib._ttol == pytest.approx(min(1e-2 * 1.0, 1e-3 * dev))  # the change-relative criterion
    ib._converged(None, 0, 1e3)
    assert ib._ttol == pytest.approx(1e-3 * dev)                    # a poor start: the cap
    # the norms are those of the residual GMRES monitors: the true one by default (right
    # preconditioning), the preconditioned one when the side is set to left
    ib._pc.inverse = 3.0 * np.eye(ib.n * ib.d)
    assert ib.ksp.getPCSide() == PETSc.PC.Side.RIGHT
    ib._converged(None, 0, 1e3)
    assert ib._ttol == pytest.approx(1e-3 * dev)
    ib.ksp.setNormType(PETSc.KSP.NormType.PRECONDITIONED)
    ib.ksp.setPCSide(PETSc.PC.Side.LEFT)
    ib._converged(None, 0, 1e3)
    assert ib._ttol == pytest.approx(3e-3 * dev)


def test_a_fluid_step_without_batched_responses_gets_its_columns_one_by_one():
    """HasBatchedResponses is optional: a fluid step without it (here the Lie step behind a wrapper
    that offers only the FluidStep members) has its preconditioner's mobility columns taken one
    homogeneous response at a time, costed at one solve each — the same run, bit for bit."""
    from rbc_fem.fluid.base import FluidStep, HasBatchedResponses

    class Unbatched:  # every FluidStep member, delegated; no homogeneous_responses, no batched_cost
        final_response_is_homogeneous = False

        def __init__(self, inner):
            self.inner, self.sys, self.dt, self.timings, self.obstacle_forces = inner, inner.sys, inner.dt, {}, None

        t = property(lambda self: self.inner.t)
        n = property(lambda self: self.inner.n)
        u = property(lambda self: self.inner.u)
        p = property(lambda self: self.inner.p)

    for name in ("set_velocity", "step", "begin_step", "explicit_step", "homogeneous_response", "correct",
                 "end_step", "state", "set_state"):
        setattr(Unbatched, name, lambda self, *a, _n=name, **k: getattr(self.inner, _n)(*a, **k))

    s = _quiescent(0.5)
    X0, m = _ellipse()
    runs = {}
    for wrap in (False, True):
        ls = LieSplitting(s, 100 * DT_EXPLICIT, advection=False)
        fluid = Unbatched(ls) if wrap else ls
        assert isinstance(fluid, FluidStep) and isinstance(fluid, HasBatchedResponses) is not wrap
        ib = SemiImplicitIB(fluid, m, X0, precondition_every=2)
        for _ in range(3):
            ib.step()
        runs[wrap] = (ib.X.copy(), ib.mobility_products, ib.mobility.schedule.cost)
    assert np.abs(runs[False][0] - X0).max() > 1e-9  # the ellipse relaxes
    assert np.array_equal(runs[True][0], runs[False][0]) and runs[True][1] == runs[False][1]
    assert runs[True][2] == 2 * 76 == runs[False][2]  # d·n columns at one solve each (Lie: batched_cost 1)


def test_the_rebuild_schedule_keeps_the_mean_cost_per_step_least():
    """The preconditioner is rebuilt after the step whose iterations reach the cycle's mean cost
    per step, (cost + iterations) / steps: a steady 2 iterations after the rebuild's 1 (Δt =
    1e-5 s on the 64³ box) never triggers it, the first 3 does; iterations rising 2, 3, 4, 6, 8
    at a cost of 13.3 solves (the §4.3 quick case's table) trigger it after the 8 (mean 7.26);
    ``every`` bounds the lag; the counters round-trip (checkpoints)."""
    from rbc_fem.ib.mobility import RebuildSchedule

    s = RebuildSchedule()
    assert s.due  # nothing built yet
    s.rebuilt(3.2)
    for its in (1,) + (2,) * 10:
        s.record(its)
        assert not s.due
    s.record(3)  # 3 * 12 >= 3.2 + 24
    assert s.due and (s.since, s.total, s.last) == (12, 24, 3)
    s.rebuilt(13.3)
    due = []
    for its in (2, 3, 4, 6, 8):
        s.record(its)
        due.append(s.due)
    assert due == [False, False, False, False, True]  # 6 * 4 < 13.3 + 15; 8 * 5 >= 13.3 + 23
    counters, cost = s.counters()
    assert list(counters) == [5, 23, 8] and float(cost) == 13.3
    r = RebuildSchedule(every=3)
    r.set_counters(counters, float(cost))
    assert (r.since, r.total, r.last, r.cost) == (5, 23, 8, 13.3) and r.due
    r.rebuilt(100.0)
    for k in range(3):
        assert not r.due
        r.record(1)
    assert r.due  # every = 3 steps
    r.reset()
    assert list(r.counters()[0]) == [-1, 0, -1] and float(r.counters()[1]) == -1.0
