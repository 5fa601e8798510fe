"""Benchmark: the largest stable time step of the explicit IB coupling, measured against the estimate.

A 2D cell (dissertation k_l, k_b, k_s, N = 76; the s* = 0.481 rest shape stretched by 5 %) in
fluid at rest; a run is *stable* if it stays finite and the area error stays below 1e-3 for
``--steps`` steps. The threshold is bracketed by bisection on log Δt. Prints a Markdown table
with the a-priori estimate (:func:`rbc_fem.ib.stability.explicit_dt_estimate`), the measured
threshold, their ratio, ms per step and the peak memory.

    python benchmarks/ib_stable_dt.py --h 0.125 0.25
"""

from __future__ import annotations

import argparse
import resource
import time

import numpy as np

from rbc_fem.domain import rectangle
from rbc_fem.fluid import FlowConditions, FluidSystem, LieSplitting, Wall
from rbc_fem.ib.explicit import ExplicitIB
from rbc_fem.ib.stability import explicit_dt_estimate, membrane_stiffness
from rbc_fem.membrane import Ring2DParameters, get_rest_shape
from rbc_fem.params import FluidParameters


def stable(system, model, X0, dt, steps, area0):
    ib = ExplicitIB(LieSplitting(system, dt, advection=False), model, X0)
    for _ in range(steps):
        ib.step()
        if not np.all(np.isfinite(ib.X)):
            return False
    return abs(model.area(ib.X) / area0 - 1) < 1e-3


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--h", type=float, nargs="+", default=[0.125, 0.25])
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--alpha", type=float, default=0.0)
    args = ap.parse_args()
    fluid = FluidParameters()
    rest = get_rest_shape(Ring2DParameters(alpha=args.alpha), 0.481)
    model = rest.model()
    X0 = rest.X * np.array([1.05, 1 / 1.05])
    lam = membrane_stiffness(model, X0)
    print(f"# membrane stiffness λ_max = {lam:.3e} N/m² (4 k_l/l0² = {4 * 5e-8 / rest.l0**2:.3e}); "
          f"{args.steps} steps per trial")
    print("| h µm | estimate s | measured stable | measured unstable | estimate / measured | ms/step | peak RSS MiB |")
    print("|---|---|---|---|---|---|---|")
    for h_um in args.h:
        system = FluidSystem(rectangle(16, 12, h_um, origin_um=(-8, -6)), fluid,
                             FlowConditions(periodic=(0,), walls=[Wall(("ymin", "ymax"))]))
        est = explicit_dt_estimate(lam, h_um * 1e-6, fluid.rho, fluid.mu, 2)
        lo, hi = est / 4, est * 8
        t0 = time.perf_counter()
        runs = 0
        assert stable(system, model, X0, lo, args.steps, model.area(X0))
        while hi / lo > 1.15:
            mid = np.sqrt(lo * hi)
            runs += 1
            if stable(system, model, X0, mid, args.steps, model.area(X0)):
                lo = mid
            else:
                hi = mid
        ms = 1e3 * (time.perf_counter() - t0) / ((runs + 1) * args.steps)
        rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        print(f"| {h_um} | {est:.2e} | {lo:.2e} | {hi:.2e} | {est / lo:.2f} | {ms:.2f} | {rss:.0f} |", flush=True)


if __name__ == "__main__":
    main()
