"""Benchmark: time to solution of one tumbling period, explicit versus semi-implicit coupling.

The 2D dissertation grid (80 × 20 µm, h = 1/8 µm, periodic in x), shear flow at γ̇ = 500 1/s
(Ca = 0.455, §3.2), the biconcave cell (s* = 0.481, N = 76, dissertation k_l, k_b, k_s) with α = 1,
starting at 45°. The semi-implicit runs cover one tumbling period (the long axis turns by 180°)
at each Δt; the explicit run (Δt below its stability limit: 1e-8 s, the dissertation's; 2e-8 s,
the a-priori estimate without its safety factor, grows unstable on this grid and was stopped by
the guard at step 4243) covers ``--explicit-steps`` steps, and its wall time for a whole period is
extrapolated (a window of a few thousand steps cannot show stability: the whole explicit period
is ``benchmarks/explicit_period_2d.toml``, run in legs). Shape error: the largest distance between
corresponding membrane points, relative to R0, against the finest semi-implicit run at the same
times, after removing position and orientation (so that it measures the shape, not the phase of
the rotation, which the period and θ columns show). Prints a Markdown table; peak memory included.

    python benchmarks/semi_implicit_tumbling.py --dt 4e-5 2e-5 1e-5
    mpiexec -n 2 python benchmarks/semi_implicit_tumbling.py --fluid lie --dt 2e-5 1e-5 5e-6

Under ``mpiexec -n P`` the semi-implicit runs (one per Δt, each on one process) are spread over the
ranks (:func:`rbc_fem.runs.run_cases`); wall times are per run, so uncontended only for P ≤ cores.
With ``--together`` every run (the explicit window too) uses all P ranks, one after the other: the
time to solution of one period on the whole machine.

    mpiexec -n 2 python benchmarks/semi_implicit_tumbling.py --together --dt 3e-5 1.5e-5

``--solve`` picks the semi-implicit solve: ``direct`` (default; the exact mobility from a held
block of the saddle inverse, one rank per run, monolithic step) or ``krylov`` (GMRES on mobility
products, the route before 2026-12-15 and the one of runs on several ranks).

The "estimated shape error" column is each run's error against dt → 0, from its difference to the
next finer run under first order in dt (the observed order is printed).
"""

from __future__ import annotations

import argparse
import math
import resource
import time

import numpy as np

from rbc_fem.analysis import inclination_angle, polygon_distance, time_to_turn, unwrap_axis_angle
from rbc_fem.domain import rectangle
from rbc_fem._dolfinx import MPI
from rbc_fem.fluid import FlowConditions, FluidSystem, LieSplitting, Wall
from rbc_fem.fluid.monolithic import MonolithicStokes
from rbc_fem.ib.explicit import ExplicitIB
from rbc_fem.ib.implicit import SemiImplicitIB
from rbc_fem.membrane import Ring2DParameters, get_rest_shape
from rbc_fem.runs import run_cases
from rbc_fem.params import FluidParameters

GAMMA = 500.0
R0 = 2.8e-6


def setup(comm=MPI.COMM_WORLD):
    dom = rectangle(80, 20, 0.125, origin_um=(-40, -10), comm=comm)
    uw = GAMMA * 10e-6
    flow = FlowConditions(periodic=(0,), walls=[Wall(("ymax",), (uw, 0.0)), Wall(("ymin",), (-uw, 0.0))])
    system = FluidSystem(dom, FluidParameters(), flow)
    rest = get_rest_shape(Ring2DParameters(alpha=1.0), 0.481)
    c, s = np.cos(np.pi / 4), np.sin(np.pi / 4)
    return system, rest.model(), rest.X @ np.array([[c, s], [-s, c]])


def coupling(kind, system, model, X0, dt, fluid="lie", solve="krylov", **options):
    """The benchmark's coupled step at ``dt``: the fluid step (``fluid``: "lie" or "monolithic") from
    the shear profile, with the semi-implicit coupling (``solve``; ``options`` go to
    :class:`SemiImplicitIB`) or the explicit one (midpoint kinematics)."""
    if fluid not in ("lie", "monolithic"):
        raise ValueError(f"fluid = {fluid!r}; accepted: 'lie', 'monolithic'")
    # Re = 0.04: advection is negligible here
    ls = (MonolithicStokes(system, dt) if fluid == "monolithic" else LieSplitting(system, dt, advection=False))
    ls.set_velocity(lambda x: np.vstack([GAMMA * x[1], 0 * x[0]]))
    if kind == "semi-implicit":
        return SemiImplicitIB(ls, model, X0, solve=solve, **options)
    if options:
        raise ValueError(f"options {sorted(options)} are for the semi-implicit coupling only")
    return ExplicitIB(ls, model, X0, midpoint=True)


def run(kind, system, model, X0, dt, t_end=None, steps=None, record_every_s=2e-4, fluid="lie", solve="krylov"):
    ib = coupling(kind, system, model, X0, dt, fluid, solve)
    rec = max(1, int(round(record_every_s / dt)))
    t, th, Xs = [0.0], [inclination_angle(X0)], [X0 - X0.mean(axis=0)]
    t0 = time.perf_counter()
    n = 0
    while True:
        ib.step()
        n += 1
        if not np.all(np.isfinite(ib.X)) or ib.t > 0.2:  # blew up, or no tumbling within 0.2 s
            raise RuntimeError(f"{kind} dt = {dt:g}: unstable or not tumbling at t = {ib.t:.3g} s")
        if n % rec == 0:
            t.append(ib.t)
            th.append(inclination_angle(ib.X))
            Xs.append(ib.X - ib.X.mean(axis=0))
            turned = abs(unwrap_axis_angle(np.array(th))[-1] - th[0])
            if t_end is None and steps is None and turned >= np.pi:
                break
        if steps is not None and n >= steps:
            break
        if t_end is not None and ib.t >= t_end - 1e-12:
            break
    wall = time.perf_counter() - t0
    fluid_solves = getattr(ib, "mobility_products", 0) / n + 1
    return dict(t=np.array(t), theta=np.array(th), X=np.array(Xs), wall=wall, steps=n,
                solve=getattr(ib, "solve", "-"), blocks=getattr(ib, "blocks_held", 0),
                extended=getattr(ib, "blocks_extended", 0),
                ms_per_step=1e3 * wall / n, fluid_solves=fluid_solves, area=model.area(ib.X) / model.area(X0) - 1)


def aligned(X, theta):
    """The shape with its centroid at 0 and its long axis along x (orientation removed)."""
    c, s = np.cos(-theta), np.sin(-theta)
    Y = X - X.mean(axis=0)
    return Y @ np.array([[c, s], [-s, c]])


def shape_error(r, ref):
    """Largest distance between the aligned shapes (orientation and position removed) over the
    common record times, relative to R0: the shape, not the phase of the rotation."""
    n = min(len(r["t"]), len(ref["t"]))
    assert np.allclose(r["t"][:n], ref["t"][:n], rtol=0, atol=1e-12), "records at different times"
    return max(polygon_distance(aligned(r["X"][k], r["theta"][k]), aligned(ref["X"][k], ref["theta"][k]))
               for k in range(n)) / R0


def observed_order(dts, d1, d2, lo=0.05, hi=6.0):
    """p with (dt₂ᵖ - dt₁ᵖ) / (dt₁ᵖ - dt₀ᵖ) = d2 / d1 for errors C dtᵖ (d_k = |X(dt_k) - X(dt_{k-1})|),
    by bisection (any spacing of the three dts); nan outside [lo, hi]."""
    a, b, c = dts

    def g(p):
        return (c ** p - b ** p) / (b ** p - a ** p) - d2 / d1

    if not (d1 > 0 and d2 > 0) or g(lo) * g(hi) > 0:
        return float("nan")
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if g(lo) * g(mid) > 0 else (lo, mid)
    return 0.5 * (lo + hi)


def period_of(t, theta):
    """The tumbling period: the time for the long axis to turn by 180°."""
    return time_to_turn(t, theta, np.pi)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dt", type=float, nargs="+", default=[2e-5, 1e-5, 5e-6])
    ap.add_argument("--explicit-dt", type=float, default=1e-8,
                    help="the explicit run's dt (1e-8 s, the dissertation's; 2e-8 s blows up on this grid after 4243 steps)")
    ap.add_argument("--explicit-steps", type=int, default=2000)
    ap.add_argument("--fluid", choices=("lie", "monolithic"), default="monolithic",
                    help="the fluid step of the semi-implicit runs: the monolithic unsteady-Stokes solve "
                         "(rbc_fem.fluid.monolithic, the default of scenes) or the Lie splitting (2.37)-(2.40), "
                         "whose splitting error at these dt does not converge")
    ap.add_argument("--solve", choices=("krylov", "direct"), default="direct",
                    help="the semi-implicit solve (rbc_fem.ib.implicit): the exact mobility from a held block "
                         "of the saddle inverse (one rank per run, monolithic step) or GMRES on mobility products")
    ap.add_argument("--together", action="store_true",
                    help="run each dt on all ranks in turn (default: one dt per rank)")
    args = ap.parse_args()
    comm = MPI.COMM_WORLD

    # every run records at the same times: a common multiple of all the dts, near 2e-4 s (the
    # shape and θ comparisons are made record by record)
    if any(not dt > 0 for dt in [*args.dt, args.explicit_dt]) or args.explicit_steps < 1:
        ap.error(f"--dt {args.dt}, --explicit-dt {args.explicit_dt}, --explicit-steps {args.explicit_steps}: "
                 "accepted: time steps > 0 s, a step count >= 1")
    ns = [int(round(dt * 1e9)) for dt in args.dt]
    if any(abs(n - dt * 1e9) > 1e-6 * n for n, dt in zip(ns, args.dt)):
        raise SystemExit(f"--dt {args.dt}: each dt must be a whole number of nanoseconds")
    common = math.lcm(*ns) * 1e-9
    record_every = common * max(1, round(2e-4 / common))

    def one(dt, case_comm):
        """One semi-implicit period (under mpiexec -n P: the dts are spread over the ranks)."""
        system, model, X0 = setup(case_comm)
        r = run("semi-implicit", system, model, X0, dt, fluid=args.fluid, record_every_s=record_every,
                solve=args.solve)
        print(f"# semi-implicit ({args.fluid}, {r['solve']} solve) dt = {dt:g}: period "
              f"{period_of(r['t'], r['theta']) * 1e3:.3f} ms, {r['steps']} steps, {r['wall']:.0f} s, "
              f"blocks held {r['blocks']} ({r['extended']} extended)", flush=True)
        return r

    dts = sorted(args.dt)
    if args.together:
        runs = {dt: one(dt, comm) for dt in dts}
        ex_comm = comm
    else:
        runs = dict(zip(dts, run_cases(one, dts, comm)))
        ex_comm = MPI.COMM_SELF
    # the peak of every rank after its runs (farmed: the other ranks stop here)
    rss_runs = comm.allreduce(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, op=MPI.MAX)
    if comm.rank != 0 and not args.together:
        return
    system, model, X0 = setup(ex_comm)
    finest = runs[min(runs)]
    ex = run("explicit", system, model, X0, args.explicit_dt, steps=args.explicit_steps, record_every_s=2e-6)
    T_ref = period_of(finest["t"], finest["theta"])
    rss = max(rss_runs, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)  # and the explicit window
    if args.together:  # every rank is here; farmed, only rank 0 is
        rss = comm.allreduce(rss, op=MPI.MAX)
        if comm.rank != 0:
            return
    print(f"# 80×20 µm, h = 1/8 µm, γ̇ = {GAMMA:g} 1/s (Ca = 0.455), α = 1, N = 76; reference: semi-implicit "
          f"dt = {min(runs):g} s, tumbling period {T_ref * 1e3:.3f} ms; peak RSS {rss:.0f} MiB per process; "
          f"{comm.size} rank(s), {'each run on all of them' if args.together else 'one run per rank'}")
    # The shape error of each run, estimated from the difference to the next finer run assuming
    # first order in dt (checked by the observed order printed below): e(dt_k) = d_k dt_k / (dt_k - dt_{k-1});
    # the finest run's from the difference of the two finest, e(dt_0) = d_1 dt_0 / (dt_1 - dt_0).
    dts = sorted(runs)
    diff = {dts[k]: shape_error(runs[dts[k]], runs[dts[k - 1]]) for k in range(1, len(dts))}
    est = {dt: diff[dt] * dt / (dt - dts[k - 1]) for k, dt in enumerate(dts) if k >= 1}
    if len(dts) >= 2:
        est[dts[0]] = diff[dts[1]] * dts[0] / (dts[1] - dts[0])
    if len(dts) >= 3:
        order = observed_order(dts[:3], diff[dts[1]], diff[dts[2]])
        print(f"# observed order of the shape difference in dt: {order:.2f}")
    print(f"# fluid step of the semi-implicit runs: {args.fluid}; solve: {finest['solve']} (asked: {args.solve})")
    print("| coupling | dt s | steps/period | fluid solves/step | ms/step | wall time per period | "
          "period ms | period vs ref | max shape error / R0 vs ref | estimated shape error / R0 | "
          "max θ difference deg | area change |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for dt, r in sorted(runs.items(), reverse=True):
        T = period_of(r["t"], r["theta"])
        n = min(len(r["t"]), len(finest["t"]))
        # compare at common record times (every run records at the same times, see record_every)
        shape = shape_error(r, finest)
        dth = np.degrees(np.abs(unwrap_axis_angle(r["theta"][:n]) - unwrap_axis_angle(finest["theta"][:n])).max())
        e = f"{est[dt]:.2e}" if dt in est else "–"
        print(f"| semi-implicit | {dt:g} | {r['steps']} | {r['fluid_solves']:.1f} | {r['ms_per_step']:.0f} | "
              f"{r['wall'] / 60:.1f} min | {T * 1e3:.3f} | {T / T_ref - 1:+.2%} | {shape:.2e} | {e} | {dth:.2f} | "
              f"{r['area']:.1e} |")
    steps_period = T_ref / args.explicit_dt
    # explicit vs reference over the explicit window: interpolate the reference angle
    th_ref = np.interp(ex["t"], finest["t"], unwrap_axis_angle(finest["theta"]))
    dth = np.degrees(np.abs(unwrap_axis_angle(ex["theta"]) - th_ref).max())
    print(f"| explicit (window of {ex['steps']} steps, {ex['t'][-1] * 1e3:.3f} ms) | {args.explicit_dt:g} | "
          f"{steps_period:.3g} | 1 | {ex['ms_per_step']:.1f} | {steps_period * ex['ms_per_step'] / 6e4:.0f} min "
          f"(extrapolated) | – | – | – | – | {dth:.2f} (window) | {ex['area']:.1e} |")


if __name__ == "__main__":
    main()
