"""The incremental pressure-correction routes of the Lie splitting against the steady solve.

The splitting is marched to its fixed point (from the steady solution, until the velocity changes by
less than 1e-12 per step) in a lid-driven cavity (a non-trivial pressure) and compared with
:class:`rbc_fem.fluid.steady.SteadyNavierStokes`: the incremental and rotational fixed points are the
discrete steady solution (Stokes; Navier–Stokes with the convection in the diffusion step), the
dissertation's carries a splitting error of first order in Δt, and so does the wave-like advection
sub-step's under any pressure scheme.
"""

import numpy as np
import pytest

from rbc_fem.domain import rectangle
from rbc_fem.fluid import FlowConditions, FluidSystem, Inflow, LieSplitting, Outflow, Wall, parabolic_profile
from rbc_fem.fluid.steady import SteadyNavierStokes
from rbc_fem.params import FluidParameters

FLUID = FluidParameters(rho=1.0, mu=1e-9)  # ν = 1e-9 m²/s: Re = 10 at U = 1 cm/s over 1 µm
H_UM = 0.125


def _cavity(U):
    flow = FlowConditions(walls=[Wall(("xmin", "xmax", "ymin")), Wall(("ymax",), velocity=(U, 0.0))])
    return FluidSystem(rectangle(1.0, 1.0, H_UM), FLUID, flow)


def _dt(ratio):
    """Δt with ν Δt / h² = ratio (the splitting error's parameter)."""
    return ratio * (H_UM * 1e-6) ** 2 / FLUID.nu


def _l2(a, w):
    return float(np.sqrt(np.sum(w * a * a)))


def _fixed_point_errors(s, steady, dt, advection, max_steps=3000, **kw):
    """March from the steady (u, p) until max|Δu| / max|u| < 1e-12; relative l²(m) errors of u, p."""
    us, ps = steady
    ls = LieSplitting(s, dt, advection=advection, **kw)
    ls.u.array[:] = us
    prev = us.copy()
    for _ in range(max_steps):
        ls.step()
        u = ls.u.getArray(readonly=True)
        change = np.abs(u - prev).max() / np.abs(u).max()
        prev[:] = u
        if change < 1e-12:
            break
    else:
        raise AssertionError(f"no fixed point in {max_steps} steps (change {change:.1e})")
    m, mp = s.m.getArray(readonly=True), s.mp.getArray(readonly=True)
    return (_l2(prev - us, m) / _l2(us, m), _l2(ls.p.getArray(readonly=True) - ps, mp) / _l2(ps, mp))


def _steady(s, method):
    u, p, _ = SteadyNavierStokes(s, method=method).solve()
    return u.getArray(readonly=True).copy(), p.getArray(readonly=True).copy()


@pytest.fixture(scope="module")
def stokes_cavity():
    s = _cavity(1e-4)
    return s, _steady(s, "stokes")


@pytest.fixture(scope="module")
def ns_cavity():
    s = _cavity(1e-2)
    return s, _steady(s, "newton")


@pytest.mark.parametrize("pressure", ["incremental", "rotational"])
def test_incremental_fixed_point_is_the_steady_stokes_solution(stokes_cavity, pressure):
    """At ν Δt / h² = 1 (where the dissertation's fixed point is 43 % off in u) the incremental
    fixed point equals the steady Stokes solve to solver tolerance."""
    s, steady = stokes_cavity
    eu, ep = _fixed_point_errors(s, steady, _dt(1.0), advection=False, pressure=pressure)
    print(pressure, eu, ep)
    assert eu < 1e-9 and ep < 1e-9


def test_dissertation_fixed_point_is_first_order_in_dt(stokes_cavity):
    """The non-incremental projection's steady state: first order as Δt → 0 (observed 0.88 at
    ν Δt / h² = 1/16 → 1/32; 7.2 % and 3.9 % in u)."""
    s, steady = stokes_cavity
    e = [_fixed_point_errors(s, steady, _dt(q), advection=False)[0] for q in (1 / 16, 1 / 32)]
    rate = np.log2(e[0] / e[1])
    print("dissertation fixed-point errors", e, "rate", rate)
    assert 0.04 < e[0] < 0.1 and 0.8 < rate < 1.1


@pytest.mark.parametrize("pressure", ["incremental", "rotational"])
def test_semi_implicit_convection_fixed_point_is_the_steady_navier_stokes_solution(ns_cavity, pressure):
    """Re = 10: with the convection in the step that ends the time step the fixed point is Newton's."""
    s, steady = ns_cavity
    eu, ep = _fixed_point_errors(s, steady, _dt(1.0), advection=True, pressure=pressure, convection="semi-implicit")
    print(pressure, eu, ep)
    assert eu < 1e-9 and ep < 1e-9


def test_wave_like_advection_fixed_point_is_first_order_in_dt(ns_cavity):
    """The wave-like sub-step (2.39) adds ½ ρ Δt (u·∇)²u at the fixed point: first order even with
    the incremental pressure (6.7e-3, 3.4e-3 in u)."""
    s, steady = ns_cavity
    e = [_fixed_point_errors(s, steady, _dt(q), advection=True, pressure="incremental")[0] for q in (1.0, 0.5)]
    rate = np.log2(e[0] / e[1])
    print("wave-like fixed-point errors", e, "rate", rate)
    assert 3e-3 < e[0] < 1.5e-2 and 0.95 < rate < 1.05


def test_semi_implicit_hooks_reproduce_the_step():
    """begin_step / explicit_step / end_step (the semi-implicit coupling's hooks) give step()'s
    velocity and pressure bit for bit under the incremental scheme (the look-ahead projection of
    explicit_step does not accumulate)."""
    s = _cavity(1e-2)
    a = LieSplitting(s, _dt(1.0), pressure="rotational")
    b = LieSplitting(s, _dt(1.0), pressure="rotational")
    for _ in range(4):
        a.step()
        t1 = b.t + b.dt
        b.begin_step(t1)
        b.explicit_step(None, t1)
        b.end_step(t1)
    assert np.array_equal(a.u.getArray(), b.u.getArray())
    assert np.array_equal(a.p.getArray(), b.p.getArray())
    assert np.abs(a.p.getArray()).max() > 0


def test_incremental_state_round_trip():
    """The accumulated pressure is the state's ``p``: a restart continues bit for bit."""
    s = _cavity(1e-2)
    a = LieSplitting(s, _dt(1.0), pressure="incremental", convection="semi-implicit")
    for _ in range(3):
        a.step()
    b = LieSplitting(s, _dt(1.0), pressure="incremental", convection="semi-implicit")
    b.set_state(a.state())
    a.step()
    b.step()
    assert np.array_equal(a.u.getArray(), b.u.getArray()) and np.array_equal(a.p.getArray(), b.p.getArray())


def test_obstacle_slip_incremental_against_dissertation():
    """A DLM disc in Stokes channel flow (ν Δt / h² = 1): the end-of-step velocity holds the
    constraints to round-off on both routes; the projected velocity u^{n+1/3}, which the next step
    advects and a membrane moves with, slips by 61 % of Ū under the dissertation's projection (drag
    50 % low) and by 8.4e-5 Ū after 1500 steps of the rotational scheme (drag 3.6e-6 off the steady
    solve's; both fall further as it settles: the pressure inside the disc, which only the
    multipliers see, converges slowly)."""
    from rbc_fem.fluid.dlm import PointConstraints
    from rbc_fem.fluid.obstacles import Disc

    h, um = 0.0625, 1e-4
    flow = FlowConditions(walls=[Wall(("ymin", "ymax"))], outflows=[Outflow(("xmax",))],
                          inflows=[Inflow(("xmin",), parabolic_profile(0, 1, 0.0, 1e-6, um, 2))])
    s = FluidSystem(rectangle(3.0, 1.0, h), FLUID, flow)
    disc = Disc((1.0, 0.5), 0.2)
    pc = PointConstraints(s, disc)
    u_s, _, _ = SteadyNavierStokes(s, method="stokes", constraints=pc).solve()
    drag = pc.hydrodynamic(None)[0][0][0]
    ubar = 2 * um / 3
    out = {}
    for pressure, steps in (("dissertation", 200), ("rotational", 1500)):
        c = PointConstraints(s, disc)
        ls = LieSplitting(s, (h * 1e-6) ** 2 / FLUID.nu, advection=False, constraints=c, pressure=pressure)
        ls.u.array[:] = u_s.getArray(readonly=True)
        for _ in range(steps):
            ls.step()
        w = ls.u.copy()
        ls.projection(w, ls.t, accumulate=False)
        out[pressure] = (c.max_violation(ls.u) / ubar, c.max_violation(w) / ubar,
                         c.hydrodynamic(None)[0][0][0] / drag - 1)
    print(out)
    assert out["dissertation"][0] < 1e-12 and out["rotational"][0] < 1e-12
    assert out["dissertation"][1] > 0.3 and abs(out["dissertation"][2]) > 0.3
    assert out["rotational"][1] < 2e-4 and abs(out["rotational"][2]) < 1e-5


def test_bad_scheme_names_are_refused():
    s = _cavity(1e-4)
    with pytest.raises(ValueError, match="pressure = 'incremantal'.*'dissertation', 'incremental', 'rotational'"):
        LieSplitting(s, 1e-6, pressure="incremantal")
    with pytest.raises(ValueError, match="convection = 'implicit'.*'wave', 'semi-implicit'"):
        LieSplitting(s, 1e-6, convection="implicit")
    with pytest.raises(ValueError, match="advection=False"):
        LieSplitting(s, 1e-6, advection=False, convection="semi-implicit")


def test_constrained_projection_holds_the_obstacle_at_every_step():
    """constrained_projection=True: the projected velocity u^{n+1/3} (divergence free) holds the
    DLM points to round-off at every step from rest, as does the end-of-step velocity; without it
    u^{n+1/3} slips by 18 % (rotational) to 62 % (dissertation) of Ū in the same 60 steps."""
    from rbc_fem.fluid.dlm import PointConstraints
    from rbc_fem.fluid.obstacles import Disc

    h, um = 0.0625, 1e-4
    flow = FlowConditions(walls=[Wall(("ymin", "ymax"))], outflows=[Outflow(("xmax",))],
                          inflows=[Inflow(("xmin",), parabolic_profile(0, 1, 0.0, 1e-6, um, 2))])
    s = FluidSystem(rectangle(3.0, 1.0, h), FLUID, flow)
    ubar = 2 * um / 3
    slip = {}
    for pressure, held in (("dissertation", False), ("dissertation", True), ("rotational", False), ("rotational", True)):
        c = PointConstraints(s, Disc((1.0, 0.5), 0.2))
        ls = LieSplitting(s, (h * 1e-6) ** 2 / FLUID.nu, advection=False, constraints=c, pressure=pressure,
                          constrained_projection=held)
        third, divergence = [], []

        def between(u):
            third.append(c.max_violation(u) / ubar)
            divergence.append(s.divergence_norm(u))

        for _ in range(60):
            ls.step(between=between)
        slip[pressure, held] = (max(third[5:]), c.max_violation(ls.u) / ubar, max(divergence))
    print(slip)
    for pressure in ("dissertation", "rotational"):
        assert slip[pressure, True][0] < 1e-12 and slip[pressure, True][1] < 1e-12
        assert slip[pressure, True][2] < 1e-12  # still divergence free
        assert slip[pressure, False][0] > 0.1
    with pytest.raises(ValueError, match="constrained_projection=True without constraints"):
        LieSplitting(s, 1e-6, constrained_projection=True)
    with pytest.raises(ValueError, match="route 'uzawa' with obstacles in the projection"):
        LieSplitting(s, 1e-6, projection="uzawa", constraints=PointConstraints(s, Disc((1.0, 0.5), 0.2)),
                     constrained_projection=True)


def test_steady_dlm_navier_stokes_is_the_fixed_point_of_the_held_split_step():
    """Re = 10 past a DLM disc: started from the steady Newton solve with its multipliers' flow
    (u, p), the rotational split step with the convection in the diffusion step and the obstacle in
    the projection stays there (drag and lift to 1e-8, slip of u^{n+1/3} at round-off; marched from
    it by 1500 steps its drag stays within 1.4e-9, measured); with the wave-like sub-step it drifts
    to another state (drag +4.2 %, lift +14 % at ν Δt / h² = 1)."""
    from rbc_fem.fluid.dlm import PointConstraints
    from rbc_fem.fluid.obstacles import Disc

    h, um = 0.0625, 0.015
    flow = FlowConditions(walls=[Wall(("ymin", "ymax"))], outflows=[Outflow(("xmax",))],
                          inflows=[Inflow(("xmin",), parabolic_profile(0, 1, 0.0, 1e-6, um, 2))])
    s = FluidSystem(rectangle(3.0, 1.0, h), FLUID, flow)
    disc = Disc((1.0, 0.5), 0.2)
    pc = PointConstraints(s, disc)
    u_s, p_s, _ = SteadyNavierStokes(s, constraints=pc).solve()
    force = pc.hydrodynamic(None)[0][0].copy()
    out = {}
    for convection, steps in (("semi-implicit", 20), ("wave", 150)):
        c = PointConstraints(s, disc)
        ls = LieSplitting(s, (h * 1e-6) ** 2 / FLUID.nu, constraints=c, pressure="rotational",
                          convection=convection, constrained_projection=True)
        ls.u.array[:] = u_s.getArray(readonly=True)
        ls.p.array[:] = p_s.getArray(readonly=True)
        for _ in range(steps):
            ls.step()
        w = ls.u.copy()
        ls.projection(w, ls.t, accumulate=False)
        f = c.hydrodynamic(None)[0][0]
        out[convection] = (np.abs(ls.u.getArray() - u_s.getArray()).max() / np.abs(u_s.getArray()).max(),
                           f[0] / force[0] - 1, f[1] / force[1] - 1, c.max_violation(w) / (2 * um / 3))
    print(out)
    eu, ed, el, slip = out["semi-implicit"]
    assert eu < 1e-7 and abs(ed) < 1e-8 and abs(el) < 1e-8 and slip < 1e-12
    assert out["wave"][1] > 0.01 and out["wave"][3] < 1e-12
