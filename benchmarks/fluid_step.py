"""Benchmark: cost of one fluid step on the dissertation grids: the Lie splitting (2.37)-(2.40)
and the monolithic unsteady-Stokes step (``--step monolithic``, :mod:`rbc_fem.fluid.monolithic`,
the semi-implicit coupling's fluid step; at the semi-implicit Δt = 4e-5 s).

Cases
-----
* ``2d``: the 2D dissertation grid, 80 × 20 µm, h = 1/8 µm on T_h (103 k velocity nodes), shear flow
  (walls at ±u_max, γ̇ = 500 s⁻¹ as at Ca = 0.455), periodic in x, dt = 1e-8 s.
* ``3d``: a 20 µm box, h = 5/16 µm (the 3D shear grid of §4.3), walls in y, periodic in x and z,
  dt = 1e-7 s.

For each solver choice it prints ms per step, each sub-step's share, set-up time and the peak
resident memory of the process so far (max over ranks; the rows run in turn in one process, so a
row's figure includes the rows before it: the first row's is that configuration's own). Run serially and under MPI::

    python benchmarks/fluid_step.py --case 2d
    mpiexec -n 2 python benchmarks/fluid_step.py --case 2d
    python benchmarks/fluid_step.py --case 3d --step monolithic
    python benchmarks/fluid_step.py --case 3d --steps 10 --advection-kernel both   # the lattice stencil vs DOLFINx
"""

from __future__ import annotations

import argparse
import resource
import time

import numpy as np

from rbc_fem._dolfinx import MPI
from rbc_fem.domain import box, rectangle
from rbc_fem.fluid import FlowConditions, FluidSystem, LieSplitting, Wall
from rbc_fem.fluid.monolithic import MonolithicStokes
from rbc_fem.params import FluidParameters


def shear_flow(case: str):
    if case == "2d":
        dom = rectangle(80, 20, 1 / 8)
        gamma, dt, periodic = 500.0, 1e-8, (0,)
    else:
        dom = box((20, 20, 20), 5 / 16)
        gamma, dt, periodic = 500.0, 1e-7, (0, 2)
    d = dom.gdim
    half = 0.5 * dom.lengths[1]
    u_max = gamma * half
    top = [u_max] + [0.0] * (d - 1)
    bottom = [-u_max] + [0.0] * (d - 1)
    flow = FlowConditions(periodic=periodic, walls=[Wall(("ymax",), top), Wall(("ymin",), bottom)])
    return dom, flow, dt, gamma


def peak_rss_mib(comm) -> float:
    return comm.allreduce(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, op=MPI.MAX)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--case", choices=("2d", "3d"), default="2d")
    ap.add_argument("--steps", type=int, default=50)
    ap.add_argument("--step", choices=("lie", "monolithic"), default="lie")
    ap.add_argument("--advection-kernel", choices=("auto", "dolfinx", "both"), default="auto",
                    help="how the advection's forms are applied (numerics.advection_kernel); both: a row each")
    args = ap.parse_args()
    if args.steps < 1:
        ap.error(f"--steps {args.steps}: accepted: a whole number of steps >= 1")
    comm = MPI.COMM_WORLD
    t0 = time.perf_counter()
    dom, flow, dt, gamma = shear_flow(args.case)
    system = FluidSystem(dom, FluidParameters(), flow)
    t_setup = time.perf_counter() - t0
    nu = system.fluid.nu
    nvel = system.Ru.n_reduced_global
    npres = system.Rp.n_reduced_global
    # linear shear plus a 5 % perturbation that the first projection makes divergence free, so
    # that every sub-step has real work (a steady linear shear would make them trivial)
    H, k = dom.lengths[1], 2 * np.pi / dom.lengths[0]

    def initial(x):
        y = x[1] - dom.lower[1]
        ux = gamma * (y - 0.5 * H) + 0.05 * gamma * H * np.sin(k * x[0]) * np.sin(np.pi * y / H)
        return np.vstack([ux] + [0 * x[0]] * (dom.gdim - 1))

    if args.step == "monolithic":
        monolithic(system, 4e-5, initial, args.steps, t_setup)
        return
    if comm.rank == 0:
        print(f"# {dom.description}; ranks = {comm.size}; velocity unknowns {nvel}, pressure {npres}; "
              f"dt = {dt:g} s, ν dt/h² = {nu * dt / dom.h**2:.3g}; system set-up {t_setup:.2f} s")
        print("| projection | advection | set-up s | ms/step | projection % | advection % | diffusion % | "
              "diffusion its/step | peak RSS so far MiB | advection forms |")
        print("|---|---|---|---|---|---|---|---|---|---|")

    kernels = ("auto", "dolfinx") if args.advection_kernel == "both" else (args.advection_kernel,)
    for route in ("schur", "uzawa"):
        for adv, kernel in [(True, k) for k in kernels] + [(False, "auto")]:
            t1 = time.perf_counter()
            ls = LieSplitting(system, dt, projection=route, advection=adv, advection_kernel=kernel)
            t_ls = time.perf_counter() - t1
            ls.set_velocity(initial)
            ls.step()  # warm-up (first KSP solves, JIT already done)
            ls.timings.clear()
            its = 0
            comm.Barrier()
            t2 = time.perf_counter()
            for _ in range(args.steps):
                ls.step()
                its += ls.diffusion.iterations
            comm.Barrier()
            wall = (time.perf_counter() - t2) / args.steps
            tot = sum(ls.timings.values()) or 1.0
            share = {k: 100 * v / tot for k, v in ls.timings.items()}
            rss = peak_rss_mib(comm)
            if comm.rank == 0:
                print(f"| {route} | {'on' if adv else 'off'} | {t_ls:.2f} | {1e3 * wall:.1f} | "
                      f"{share.get('projection', 0):.0f} | {share.get('advection', 0):.0f} | "
                      f"{share.get('diffusion', 0):.0f} | {its / args.steps:.1f} | {rss:.0f} | "
                      f"{ls.advection.route if adv else '-'} |", flush=True)


def monolithic(system, dt, initial, steps, t_setup):
    """ms per step of the monolithic step (one saddle-point solve; serial periodic lattices: the
    Fourier solvers of fastsolve.lattice_saddle, else MUMPS) and the peak memory."""
    comm = system.comm
    t1 = time.perf_counter()
    ms = MonolithicStokes(system, dt)
    t_ms = time.perf_counter() - t1
    ms.set_velocity(initial)
    ms.step()  # warm-up
    comm.Barrier()
    t2 = time.perf_counter()
    for _ in range(steps):
        ms.step()
    comm.Barrier()
    wall = (time.perf_counter() - t2) / steps
    rss = peak_rss_mib(comm)
    if comm.rank == 0:
        n = ms.stokes.K.getSize()[0]
        solver = f"Fourier ({type(ms.stokes.fast).__name__})" if ms.stokes.fast is not None else "MUMPS"
        print(f"# {system.domain.description}; ranks = {comm.size}; saddle point {n} unknowns; dt = {dt:g} s; "
              f"system set-up {t_setup:.2f} s")
        print("| step | solver | set-up s | ms/step | peak RSS MiB |")
        print("|---|---|---|---|---|")
        print(f"| monolithic | {solver} | {t_ms:.2f} | {1e3 * wall:.1f} | {rss:.0f} |", flush=True)


if __name__ == "__main__":
    main()
