"""Imposed flows by geometry (rbc_fem.fluid.flows): the plane channel reproduces the simulation's
flow conditions, steady velocity and references bit for bit; the rectangular duct's conditions,
series and start-up double series; the u_max <-> G mapping; bad kinds refused."""

from types import SimpleNamespace

import numpy as np
import pytest

from rbc_fem.domain import box, rectangle
from rbc_fem.effects import Effect, ImposedFlow
from rbc_fem.fluid import BodyForce, FlowConditions, FluidSystem, GoAndStop, LieSplitting, Ramp, Wall
from rbc_fem.fluid import parabolic_profile
from rbc_fem.fluid.exact import (couette, couette_startup, duct_poiseuille, duct_poiseuille_mean,
                                 duct_poiseuille_startup, poiseuille, poiseuille_startup)
from rbc_fem.fluid.flows import FlowGeometry, PlaneChannel, RectangularDuct, flow_geometry
from rbc_fem.fluid.spaces import owned_dof_coordinates
from rbc_fem.params import FluidParameters

from conftest import rates

FLUID = FluidParameters()
MU, RHO = FLUID.mu, FLUID.rho


def _effects(moving=False, stop=False, body=False):
    return {"moving_walls": Effect("moving_walls", moving, ""), "go_and_stop": Effect("go_and_stop", stop, ""),
            "body_force": Effect("body_force", body, "")}


def _flows(W):
    """(ImposedFlow, effects, t_stop, the flows.py call's keywords) for each kind a scene can give."""
    g, um = 500.0, 2.5e-2
    G = 8.0 * MU * um / W**2
    shear = ImposedFlow("shear", W, shear_rate=g, wall_speed=g * W / 2.0)
    return [
        (ImposedFlow("rest", W), _effects(), None, dict(kind="rest")),
        (shear, _effects(moving=True), None, dict(kind="shear", wall_speed=shear.wall_speed)),
        (shear, _effects(moving=True, stop=True), 3e-3,
         dict(kind="shear", wall_speed=shear.wall_speed, schedule=GoAndStop(3e-3))),
        (ImposedFlow("poiseuille", W, shear_rate=4 * um / W, u_max=um, pressure_gradient=G), _effects(body=True),
         None, dict(kind="poiseuille", pressure_gradient=G)),
    ]


@pytest.mark.parametrize("dim", [2, 3])
def test_channel_conditions_equal_the_simulations(dim):
    """Periodic x (and z), walls ymax at +U then ymin at -U (shear, on the go-and-stop schedule when
    given), one no-slip wall pair otherwise, the body force G e_x only for Poiseuille flow."""
    dom = rectangle(8, 4, 0.5) if dim == 2 else box((2, 4, 2), 0.5)
    geo = flow_geometry(dom, "channel")
    assert isinstance(geo, FlowGeometry) and geo.flow_axis == 0 and geo.wall_axes == (1,)
    W = dom.lengths[1]
    assert geo.width == 4 * 1e-6 == W and geo.widths == (W,)   # today's width: size_um[1] * 1e-6
    assert geo.periodic == ((0,) if dim == 2 else (0, 2))
    zero = [0.0] * (dim - 1)
    for flow, effects, t_stop, call in _flows(W):
        got = geo.conditions(**call)
        U, G = flow.wall_speed, flow.pressure_gradient
        sched = {"schedule": GoAndStop(t_stop)} if t_stop else {}
        walls = ([Wall(("ymax",), [U] + zero, **sched), Wall(("ymin",), [-U] + zero, **sched)] if U
                 else [Wall(("ymin", "ymax"))])
        expected = FlowConditions(periodic=geo.periodic, walls=walls,
                                  body_forces=[BodyForce([G] + zero)] if G else [])
        assert got == expected, call
        speeds = [v for w in got.walls if w.velocity for v in w.velocity]
        assert all(type(v) is float for v in speeds) and len(speeds) == (2 * dim if U else 0)


@pytest.mark.parametrize("dim", [2, 3])
def test_channel_steady_velocity_bit_for_bit(dim):
    dom = rectangle(8, 4, 0.25) if dim == 2 else box((2, 4, 2), 0.25)
    geo = flow_geometry(dom, "channel")
    x = dom.fine.geometry.x.T.copy()
    W = geo.width
    for flow, _, _, call in _flows(W):
        kw = {"shear": dict(shear_rate=flow.shear_rate), "poiseuille": dict(u_max=flow.u_max), "rest": {}}[flow.kind]
        v = geo.steady_velocity(flow.kind, **kw)(x)
        assert v.shape == (dim, x.shape[1]) and not v[1:].any()
        y = x[1]
        inline = {"rest": 0 * y, "shear": flow.shear_rate * (y - W / 2),
                  "poiseuille": 4.0 * flow.u_max * y * (W - y) / W**2}[flow.kind]
        assert np.array_equal(v[0], inline), flow.kind
    # the same parabola from G and μ, to round-off
    um = 2.5e-2
    a = geo.steady_velocity("poiseuille", pressure_gradient=geo.pressure_gradient_of(um, MU), mu=MU)(x)[0]
    b = geo.steady_velocity("poiseuille", u_max=um)(x)[0]
    assert np.abs(a - b).max() < 4e-16 * um and abs(b.max() - um) < 1e-15 * um


def test_channel_references_equal_todays():
    """exact(kind, from_rest): the same calls of rbc_fem.fluid.exact as the simulation's reference
    (walls at y = 0, W), bit for bit; None at rest and for schedules without one."""
    dom = rectangle(2, 10, 0.25)
    geo = flow_geometry(dom, "channel")
    W = geo.width
    x = owned_dof_coordinates(FluidSystem(dom, FLUID, geo.conditions("rest")).V).T
    y, t = x[1], 0.01 * W**2 / FLUID.nu
    U, um = 2.5e-3, 2.5e-2
    G = 8.0 * MU * um / W**2
    cases = [
        (dict(kind="shear", wall_speed=U), False, couette(y, 0.0, W, -U, U)),
        (dict(kind="shear", wall_speed=U), True, couette_startup(y, t, 0.0, W, -U, U, MU / RHO)),
        (dict(kind="poiseuille", u_max=um, pressure_gradient=G), False, 4 * um * y * (W - y) / W**2),
        (dict(kind="poiseuille", u_max=um, pressure_gradient=G), True, poiseuille_startup(y, t, 0.0, W, G, MU, RHO)),
    ]
    for call, from_rest, expected in cases:
        ref = geo.exact(from_rest=from_rest, mu=MU, rho=RHO, **call)
        assert np.array_equal(ref(x, t), expected), (call, from_rest)
    assert geo.exact("rest", False, mu=MU, rho=RHO) is None
    assert geo.exact("shear", True, mu=MU, rho=RHO, wall_speed=U, schedule=Ramp(1e-3)) is None
    # the 3D channel: the same plane profiles across y
    g3 = flow_geometry(box((2, 10, 2), 1.0), "channel")
    x3 = np.vstack([np.full_like(y, 1e-6), y, np.full_like(y, 2e-6)])
    assert np.array_equal(g3.exact("poiseuille", False, mu=MU, rho=RHO, u_max=um)(x3, t), cases[2][2])


def test_go_and_stop_reference_is_the_decaying_even_modes():
    """Steady Couette flow whose walls stop at t_stop: afterwards
    u = Σ_{n even} -4U/(nπ) sin(nπy/W) exp(-n²π²ν(t-t_stop)/W²) (as tests/test_exact_flows.py checks
    against the Lie scheme), Couette before."""
    geo = PlaneChannel(2, (0.0, 0.0), (2e-6, 10e-6))
    W, U, ts = geo.width, 5e-3, 1e-3
    tw = W**2 / FLUID.nu
    ref = geo.exact("shear", False, mu=MU, rho=RHO, wall_speed=U, schedule=GoAndStop(ts))
    y = np.linspace(0.0, W, 101)
    x = np.vstack([0 * y, y])
    assert np.array_equal(ref(x, 0.5 * ts), couette(y, 0.0, W, -U, U))
    n = np.arange(2, 800, 2)[:, None]
    t = ts + 0.02 * tw
    even = (-4 * U / (n * np.pi) * np.sin(n * np.pi * y / W) * np.exp(-(n**2) * np.pi**2 * (t - ts) / tw)).sum(axis=0)
    assert np.abs(ref(x, t) - even).max() < 1e-12 * U
    # from rest: the start-up, then the walls' share switched off; at rest long after
    r2 = geo.exact("shear", True, mu=MU, rho=RHO, shear_rate=2 * U / W, schedule=GoAndStop(ts))
    assert np.array_equal(r2(x, 0.5 * ts), couette_startup(y, 0.5 * ts, 0.0, W, -U, U, FLUID.nu))
    assert np.abs(r2(x, ts + 3 * tw)).max() < 1e-12 * U


def test_parabolic_profile_and_poiseuille_are_one_definition():
    """bcs.parabolic_profile and exact.poiseuille(u_max=...) keep the former expression bit for bit,
    and exact.poiseuille(G, μ) its own."""
    rng = np.random.default_rng(1)
    lo, hi, um, G = 0.7e-6, 4.3e-6, 1e-3, 3e4
    x = np.vstack([rng.uniform(0, 1e-5, 1000), rng.uniform(lo, hi, 1000), np.zeros(1000)])
    y = x[1]
    v = parabolic_profile(0, 1, lo, hi, um, 2)(x)
    assert np.array_equal(v[0], 4.0 * um * (y - lo) * (hi - y) / (hi - lo) ** 2) and not v[1].any()
    assert np.array_equal(poiseuille(y, lo, hi, G, MU), G * (y - lo) * (hi - y) / (2.0 * MU))
    assert np.abs(poiseuille(y, lo, hi, G, MU) - poiseuille(y, lo, hi, u_max=G * (hi - lo) ** 2 / (8 * MU))).max() \
        < 1e-15 * G * (hi - lo) ** 2 / MU
    with pytest.raises(ValueError, match="not both"):
        poiseuille(y, lo, hi, G, MU, u_max=um)
    with pytest.raises(ValueError, match="give G and mu"):
        poiseuille(y, lo, hi, G)


def test_duct_conditions():
    dom = box((10, 5, 2), 0.5, origin_um=(-5, -2.5, 0))
    geo = flow_geometry(dom, "duct")
    assert isinstance(geo, FlowGeometry) and geo.flow_axis == 2 and geo.periodic == (2,)
    assert geo.wall_axes == (0, 1) and np.allclose(geo.width, (10e-6, 5e-6), rtol=1e-15)
    c = geo.conditions("poiseuille", pressure_gradient=1e5)
    assert c == FlowConditions(periodic=(2,), walls=[Wall(("xmin", "xmax", "ymin", "ymax"))],
                               body_forces=[BodyForce([0.0, 0.0, 1e5])])
    assert len(c.named_boundaries()) == 4 and set(c.named_boundaries().values()) == {"wall"}
    assert geo.conditions("rest").body_forces == []
    assert geo.conditions("poiseuille", pressure_gradient=0.0).body_forces == []
    stop = geo.conditions("poiseuille", pressure_gradient=1e5, schedule=GoAndStop(1e-3))
    assert stop.body_forces[0].schedule == GoAndStop(1e-3)
    along_x = RectangularDuct(dom.lower, dom.upper, axis=0)
    assert along_x.conditions("poiseuille", pressure_gradient=2.0) == FlowConditions(
        periodic=(0,), walls=[Wall(("ymin", "ymax", "zmin", "zmax"))], body_forces=[BodyForce([2.0, 0.0, 0.0])])


def test_duct_lie_run_converges_to_the_series():
    """Rectangular duct (-5, 5) × (-2.5, 2.5) µm, periodic in z, driven by G along z: the Lie scheme's
    steady state against the series, second order in h (moved here from tests/test_exact_flows.py)."""
    G = 1e5
    hs, errs = [5 / 4, 5 / 8, 5 / 16], []
    for h in hs:
        dom = box((10, 5, 2 * h * 2), h, origin_um=(-5, -2.5, 0))
        geo = flow_geometry(dom, "duct")
        s = FluidSystem(dom, FLUID, geo.conditions("poiseuille", pressure_gradient=G))
        ls = LieSplitting(s, 0.2 * geo.widths[1] ** 2 / FLUID.nu, advection=False)
        for _ in range(40):
            ls.step()
        x = owned_dof_coordinates(s.V)
        uz = s.to_function(ls.u).x.array[: 3 * x.shape[0]].reshape(-1, 3)[:, 2]
        exact = geo.exact("poiseuille", False, mu=MU, rho=RHO, pressure_gradient=G)(x.T, ls.t)
        series = duct_poiseuille(x[:, 0], x[:, 1], 5e-6, 2.5e-6, G, MU)  # 200 terms: O(1e-7) of u_max
        assert np.abs(exact - series).max() < 1e-6 * exact.max()
        errs.append(np.abs(uz - exact).max() / np.abs(exact).max())
    # the steady velocity from u_max is the same series
    v = geo.steady_velocity("poiseuille", u_max=geo.u_max_of(G, MU))(x.T)
    assert not v[:2].any() and np.abs(v[2] - exact).max() < 1e-13 * exact.max()
    print("duct max nodal errors", errs, "rates", rates(hs, errs))
    assert errs[-1] < 0.01 and rates(hs, errs)[-1] >= 1.8


def test_duct_lie_startup_converges_to_the_double_series():
    """The duct from rest (§4.4: G switched on at t = 0): the Lie scheme against the start-up double
    series at t = 0.02 and 0.1 W²/ν (W the short side), with dt ∝ h: the error falls at least at first order."""
    G = 1e5
    hs, errs = [5 / 8, 5 / 16], []
    for h in hs:
        dom = box((10, 5, 2 * h * 2), h, origin_um=(-5, -2.5, 0))
        geo = flow_geometry(dom, "duct")
        s = FluidSystem(dom, FLUID, geo.conditions("poiseuille", pressure_gradient=G))
        tw = geo.widths[1] ** 2 / FLUID.nu
        ls = LieSplitting(s, 3.2e-3 * tw * h, advection=False)
        ref = geo.exact("poiseuille", True, mu=MU, rho=RHO, pressure_gradient=G)
        x = owned_dof_coordinates(s.V)
        worst = 0.0
        for t_check in (0.02 * tw, 0.1 * tw):
            while ls.t < t_check - 1e-9 * ls.dt:
                ls.step()
            uz = s.to_function(ls.u).x.array[: 3 * x.shape[0]].reshape(-1, 3)[:, 2]
            worst = max(worst, np.abs(uz - ref(x.T, ls.t)).max() / geo.u_max_of(G, MU))
        errs.append(worst)
    print("duct start-up errors / u_max", errs, "rates", rates(hs, errs))
    assert errs[-1] < 5e-3 and rates(hs, errs)[-1] >= 0.9


def test_u_max_and_pressure_gradient_round_trip():
    """Plane channel: u_max = G W²/(8μ); the duct: the series' centre value, golden for the square
    (u_max = 0.29469 G a²/μ, half side a; u_max/U_ave = 2.0963), and the Reynolds numbers ρ H u_max/μ
    of §4.4 (a 20 µm wide duct, heights 20, 15, 10 µm: 0.0409, 0.0220, 0.0079 at G = 1e5 Pa/m)."""
    ch = PlaneChannel(3, (0.0, 0.0, 0.0), (8e-6, 10e-6, 4e-6))
    for G in (1.0, 1e5, 3.7e7):
        um = ch.u_max_of(G, MU)
        assert um == G * 1e-10 / (8 * MU) or abs(um / (G * 1e-10 / (8 * MU)) - 1) < 1e-15
        assert abs(ch.pressure_gradient_of(um, MU) / G - 1) < 1e-15
        assert abs(ch.mean_velocity_of(G, MU) / um - 2 / 3) < 1e-15
    assert ch.u_max_of(1e5, MU) == 1e5 * ch.width**2 / (8.0 * MU)        # effects.imposed_flow's order
    assert ch.pressure_gradient_of(2.5e-2, MU) == 8.0 * MU * 2.5e-2 / ch.width**2
    assert ch.wall_speed_of(500.0) == 500.0 * ch.width / 2.0 and ch.shear_rate_of(1e-3) == 2.0 * 1e-3 / ch.width
    a = 5e-6
    square = RectangularDuct((-a, -a, 0.0), (a, a, 1e-6))
    assert abs(square.u_max_of(1.0, 1.0) / a**2 - 0.2946854) < 1e-6
    assert abs(square.u_max_of(1e5, MU) / square.mean_velocity_of(1e5, MU) - 2.0963) < 1e-4
    for G in (1.0, 1e5, 3.7e7):
        assert abs(square.pressure_gradient_of(square.u_max_of(G, MU), MU) / G - 1) < 1e-15
        u = square.steady_velocity("poiseuille", pressure_gradient=G, mu=MU)(np.zeros((3, 1)))[2, 0]
        assert abs(u / square.u_max_of(G, MU) - 1) < 1e-10    # the steady series' centre: u_max
    for H, Re in ((20, 0.0409), (15, 0.0220), (10, 0.0079)):
        duct = RectangularDuct((0.0, 0.0, 0.0), (20e-6, H * 1e-6, 40e-6))
        assert abs(RHO * H * 1e-6 * duct.u_max_of(1e5, MU) / MU / Re - 1) < 2.5e-3, H
    # the mean speed: the series integrated over the cross-section (Gauss-Legendre, 48 x 48 points)
    b = 0.75 * a
    g, w = np.polynomial.legendre.leggauss(48)
    P, Q = np.meshgrid(a * g, b * g, indexing="ij")
    mean = (np.outer(w, w) * duct_poiseuille(P, Q, a, b, 1e5, MU, terms=2000)).sum() / 4
    assert abs(duct_poiseuille_mean(a, b, 1e5, MU) / mean - 1) < 1e-9


def test_duct_startup_series_solves_the_heat_equation():
    """duct_poiseuille_startup: u_t = ν Δu + G/ρ (centred differences, second order away from the
    corners, where the steady flow's r² log r singularity is), zero on the walls, G t/ρ in the core
    at early times, the steady series late, and the plane start-up in the middle of a wide duct."""
    a, b, G = 10e-6, 7.5e-6, 1e5
    nu = FLUID.nu
    tw = (2 * a) ** 2 / nu
    t = 0.02 * tw
    residuals = []
    for N in (41, 81):
        p, q = np.linspace(-a, a, N), np.linspace(-b, b, (3 * N) // 4 + 1)
        P, Q = np.meshgrid(p, q, indexing="ij")
        dt = 1e-4 * t

        def u(t):
            return duct_poiseuille_startup(P, Q, t, a, b, G, MU, RHO)

        un = u(t)
        u_t = (u(t + dt) - u(t - dt)) / (2 * dt)
        dp, dq = p[1] - p[0], q[1] - q[0]
        lap = ((un[2:, 1:-1] - 2 * un[1:-1, 1:-1] + un[:-2, 1:-1]) / dp**2
               + (un[1:-1, 2:] - 2 * un[1:-1, 1:-1] + un[1:-1, :-2]) / dq**2)
        res = u_t[1:-1, 1:-1] - nu * lap - G / RHO
        corner = (a - np.abs(P[1:-1, 1:-1]) < 0.2 * a) & (b - np.abs(Q[1:-1, 1:-1]) < 0.2 * a)
        residuals.append(np.abs(res[~corner]).max() / (G / RHO))
    print("heat-equation residuals (relative, away from the corners)", residuals)
    assert residuals[-1] < 2e-3 and rates([1, 0.5], residuals)[0] > 1.8
    assert np.abs(un[[0, -1], :]).max() < 1e-15 * G * a**2 / MU and np.abs(un[:, [0, -1]]).max() < 1e-15 * G * a**2 / MU
    early = duct_poiseuille_startup(np.zeros(1), np.zeros(1), 1e-4 * tw, a, b, G, MU, RHO)[0]
    assert abs(early / (G / RHO * 1e-4 * tw) - 1) < 1e-4
    steady = duct_poiseuille(P.ravel(), Q.ravel(), a, b, G, MU, terms=2000).reshape(P.shape)
    assert np.abs(duct_poiseuille_startup(P, Q, 3 * tw, a, b, G, MU, RHO) - steady).max() < 1e-13 * steady.max()
    # a duct 20 times wider than high: its middle is the plane start-up across x
    x = np.linspace(-a, a, 41)
    wide = duct_poiseuille_startup(x, 0 * x, t, a, 20 * a, G, MU, RHO)
    plane = poiseuille_startup(x, t, -a, a, G, MU, RHO)
    assert np.abs(wide - plane).max() < 1e-6 * plane.max()
    # through the duct geometry: from rest, and go-and-stop (the drive's start-up subtracted after t_stop)
    duct = RectangularDuct((-a, -b, 0.0), (a, b, 1e-6))
    X = np.vstack([P.ravel(), Q.ravel(), 0 * P.ravel()])
    ref = duct.exact("poiseuille", True, mu=MU, rho=RHO, pressure_gradient=G)
    assert np.array_equal(ref(X, t), duct_poiseuille_startup(P, Q, t, a, b, G, MU, RHO).ravel())
    stop = duct.exact("poiseuille", True, mu=MU, rho=RHO, pressure_gradient=G, schedule=GoAndStop(t))
    assert np.abs(stop(X, t + 3 * tw)).max() < 1e-13 * steady.max()
    # continuous at t_stop to the double series' truncation at t - t_stop -> 0 (slow there)
    assert np.abs(stop(X, t * (1 + 1e-9)) - ref(X, t)).max() < 1e-5 * steady.max()
    assert np.array_equal(stop(X, 0.5 * t), ref(X, 0.5 * t))


def test_bad_kinds_and_values_are_refused():
    dom2, dom3 = rectangle(8, 4, 0.5), box((2, 4, 2), 1.0)
    with pytest.raises(ValueError, match=r"flow geometry 'pipe' is not known; accepted: 'channel', 'duct'"):
        flow_geometry(dom2, "pipe")
    with pytest.raises(ValueError, match=r"'duct' needs a 3D domain; this domain is 2D"):
        flow_geometry(dom2, "duct")
    ch, duct = flow_geometry(dom2, "channel"), flow_geometry(dom3, "duct")
    with pytest.raises(ValueError, match=r"flow kind 'sheer' is not a flow of the plane channel; accepted: "
                                         r"'rest', 'shear', 'poiseuille'"):
        ch.conditions("sheer", shear_rate=1.0)
    with pytest.raises(ValueError, match=r"'shear' is not a flow of the rectangular duct; "
                                         r"accepted: 'rest', 'poiseuille'"):
        duct.conditions("shear", wall_speed=1e-3)
    with pytest.raises(ValueError, match=r"'shear' is not a flow"):
        duct.exact("shear", False, mu=MU, rho=RHO)
    with pytest.raises(ValueError, match=r"pressure_gradient = 5.0 does not apply to 'shear' flow"):
        ch.conditions("shear", wall_speed=1e-3, pressure_gradient=5.0)
    with pytest.raises(ValueError, match=r"exactly one of shear_rate, wall_speed; got shear_rate = 1.0, wall_speed"):
        ch.conditions("shear", shear_rate=1.0, wall_speed=1e-3)
    with pytest.raises(ValueError, match=r"wall_speed = inf: must be a finite number"):
        ch.conditions("shear", wall_speed=float("inf"))
    with pytest.raises(ValueError, match=r"u_max = nan: must be a finite number"):
        duct.exact("poiseuille", True, mu=MU, rho=RHO, u_max=float("nan"))
    with pytest.raises(ValueError, match=r"needs exactly one of pressure_gradient; got none"):
        ch.conditions("poiseuille")
    with pytest.raises(ValueError, match=r"needs u_max, or pressure_gradient and mu"):
        duct.steady_velocity("poiseuille", pressure_gradient=1e5)
    with pytest.raises(ValueError, match=r"flow_axis = wall_axis = 1"):
        PlaneChannel(2, dom2.lower, dom2.upper, flow_axis=1)
    with pytest.raises(ValueError, match=r"wall_axis = 2: must be an axis 0..1"):
        PlaneChannel(2, dom2.lower, dom2.upper, wall_axis=2)
    with pytest.raises(ValueError, match=r"lower < upper"):
        RectangularDuct((0, 0, 0), (1e-6, 0, 1e-6))
    fake = SimpleNamespace(gdim=3, lower=dom3.lower, upper=dom3.upper,
                           boundary_ids={"xmin": 1, "xmax": 2, "ymin": 3, "ymax": 4})
    with pytest.raises(ValueError, match=r"needs the wall boundaries \['zmin', 'zmax'\]; the domain has"):
        flow_geometry(fake, "channel", wall_axis=2)
