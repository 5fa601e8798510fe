"""Benchmark: what the semi-implicit coupling's GMRES tolerance buys and costs (the Krylov route).

The 2D dissertation grid (80 × 20 µm, h = 1/8 µm), shear at γ̇ = 500 1/s, the α = 1 cell of
``semi_implicit_tumbling.py`` at 45°, Δt = 1e-5 s, ``--steps`` steps, on the Lie step (default,
the fluid step on which the Krylov route is the only one) or the monolithic step. Each row: the
start of GMRES and its stopping test (:meth:`rbc_fem.ib.mobility.KrylovMobility._converged`:
below ``rtol`` × the start's residual *and* ``rtol_velocity`` × ‖U₀ - Ū₀‖; 1e300 switches the
second off, the first only nearly: PETSc takes rtol < 1), the largest node distance from a run
converged to 1e-10 (R0), the mobility products per step (GMRES iterations plus the preconditioner rebuilds' d·n columns, amortised),
ms per step and the process's peak memory. Prints a Markdown table.

    python benchmarks/gmres_tolerance.py                  # Lie step, 150 steps
    python benchmarks/gmres_tolerance.py --fluid monolithic
"""

from __future__ import annotations

import argparse
import resource
import time

import numpy as np

import semi_implicit_tumbling as bench

OFF = 1e300
#: (label, initial guess, rtol, rtol_velocity)
CASES = [
    ("zero start, the default tolerances", "zero", 1e-2, 1e-3),
    ("Uⁿ, 1e-2 of the start's residual only", "previous", 1e-2, OFF),
    ("Uⁿ, 1e-3 of the start's residual only", "previous", 1e-3, OFF),
    ("Uⁿ, 1e-3 of ‖U₀ - Ū₀‖ (and below the start's residual)", "previous", 0.999, 1e-3),
    ("Uⁿ, the default (both criteria)", "previous", 1e-2, 1e-3),
]


def run(system, model, X0, fluid, dt, steps, guess, rtol, rtol_velocity):
    ib = bench.coupling("semi-implicit", system, model, X0, dt, fluid, "krylov",
                        initial_guess=guess, rtol=rtol, rtol_velocity=rtol_velocity)
    t0 = time.perf_counter()
    for _ in range(steps):
        ib.step()
    wall = time.perf_counter() - t0
    return ib.X.copy(), ib.mobility_products / steps, 1e3 * wall / steps


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--fluid", choices=("lie", "monolithic"), default="lie")
    ap.add_argument("--dt", type=float, default=1e-5)
    ap.add_argument("--steps", type=int, default=150)
    args = ap.parse_args()
    if args.steps < 1:
        ap.error(f"--steps {args.steps}: accepted: a whole number of steps >= 1")
    system, model, X0 = bench.setup()
    X_ref, p_ref, ms_ref = run(system, model, X0, args.fluid, args.dt, args.steps, "previous", 1e-10, 1e-10)
    print(f"# {system.domain.description}; {args.fluid} step, Δt = {args.dt:g} s, {args.steps} steps, "
          f"GMRES right-preconditioned; reference: rtol = rtol_velocity = 1e-10 ({p_ref:.1f} products/step, "
          f"{ms_ref:.0f} ms/step)")
    print("| start, tolerance | max \\|X - X_ref\\| / R0 | mobility products / step | ms/step |")
    print("|---|---|---|---|")
    for label, guess, rtol, rv in CASES:
        X, products, ms = run(system, model, X0, args.fluid, args.dt, args.steps, guess, rtol, rv)
        err = np.abs(X - X_ref).max() / bench.R0
        print(f"| {label} | {err:.1e} | {products:.1f} | {ms:.0f} |", flush=True)
    print(f"# peak RSS {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MiB")


if __name__ == "__main__":
    main()
