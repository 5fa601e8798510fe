"""Benchmark: the cost of one step of a 3D cell in shear, per coupling, route and Δt.

The §4.2.3 setting: a level-``--level`` cell (§4.1 rest shape) at the centre of the 20 µm box at
h = 5/16 µm (64³ lattice, walls in y, periodic in x and z), shear at Ca = 1.1 (Ca = μ K a / G_s,
§4.2.2). For the explicit coupling on the Lie step (the dissertation's Δt = 1e-7 s) and the
semi-implicit coupling on the monolithic step (Δt = 1e-5 s and larger) it runs ``--steps`` steps
after ``--warm`` untimed ones and prints a row per configuration: set-up time, ms per step, fluid
solves per step (the explicit step's plus the mobility's), GMRES iterations per step, the
preconditioner's source and the peak resident memory (max over ranks; rows run in turn in one
process, so a row's peak includes the rows before it). ``--box 4.2.2`` takes the §4.2.2 box
6.4a × 5a × 5a at h = 1/4 µm instead (a = 2.8 µm; 18 × 14 × 14 µm: T_2h needs whole cells of 2h). ::

    python benchmarks/cell3d_step.py                          # level 2, both couplings
    python benchmarks/cell3d_step.py --level 3 --dt 1e-5 --no-explicit
    python benchmarks/cell3d_step.py --no-explicit --fft-workers 2   # serial, transforms on 2 threads
    mpiexec -n 2 python benchmarks/cell3d_step.py --no-explicit
"""

from __future__ import annotations

import argparse
import gc
import resource
import time

import numpy as np

from rbc_fem._dolfinx import MPI, PETSc
from rbc_fem.ib.implicit import SemiImplicitIB
from rbc_fem.scene import validate
from rbc_fem.simulation import Simulation


def scene(level: int, coupling: str, dt: float, box: str, ca: float, preconditioner: str, solve: str,
          fft_workers: int = 1, start: str = "auto") -> dict:
    if box == "20um":
        size, h = [20.0, 20.0, 20.0], 5 / 16
    else:  # §4.2.2: 6.4a x 5a x 5a, a = 2.8 um, h = 1/4 um (17.92 rounded to 18: whole coarse cells of 2h)
        size, h = [18.0, 5 * 2.8, 5 * 2.8], 0.25
    cell = {"model": "network3d", "level": level, "center_um": [0.5 * s for s in size],
            "coupling": coupling, "axis": [0.0, 0.0, 1.0]}
    if coupling == "semi-implicit":
        cell.update(implicit_solve=solve, implicit_preconditioner=preconditioner, implicit_start=start)
    return {"domain": {"kind": "box", "size_um": size, "h_um": h},
            "flow": {"kind": "shear", "capillary_number": ca},
            "cell": cell, "time": {"dt": dt, "t_end": 1.0}, "numerics": {"fft_workers": fft_workers},
            "output": {"every": 1000000, "plots": False, "xdmf": False}}


def peak_rss_mib(comm) -> float:
    return comm.allreduce(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, op=MPI.MAX)


def run_row(doc: dict, steps: int, warm: int, comm) -> dict:
    t0 = time.perf_counter()
    sim = Simulation(validate(doc, "cell3d_step"), comm=comm)
    setup = time.perf_counter() - t0
    cell = sim.cell
    implicit = isinstance(cell, SemiImplicitIB)
    for _ in range(warm):
        sim.step()
    p0 = cell.mobility_products if implicit else 0
    its, t1, c1 = 0, time.perf_counter(), time.process_time()
    for _ in range(steps):
        sim.step()
        its += cell.iterations if implicit else 0
    wall = comm.allreduce(time.perf_counter() - t1, op=MPI.MAX) / steps
    cpu = comm.allreduce(time.process_time() - c1, op=MPI.MAX) / steps
    products = (cell.mobility_products - p0) / steps if implicit else 0.0
    costs = cell.costs() if implicit else {}
    row = {"coupling": type(cell).__name__, "dt": sim.fluid.dt, "setup_s": setup, "ms_per_step": 1e3 * wall,
           "cpu_ms_per_step": 1e3 * cpu,
           "solves_per_step": 1.0 + products, "gmres_per_step": its / steps,
           "route": costs.get("preconditioner_from", "-") or costs.get("solve", "-"),
           "peak_mib": peak_rss_mib(comm), "volume_error": float(sim.record().get("volume_error", np.nan))}
    del sim, cell
    gc.collect()
    PETSc.garbage_cleanup(comm)  # (parallel PETSc objects are freed only here: the next row's peak)
    return row


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--level", type=int, default=2)
    ap.add_argument("--dt", type=float, nargs="+", default=[1e-5, 4e-5])
    ap.add_argument("--explicit-dt", type=float, default=1e-7)
    ap.add_argument("--no-explicit", action="store_true")
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--warm", type=int, default=2)
    ap.add_argument("--box", choices=("20um", "4.2.2"), default="20um")
    ap.add_argument("--ca", type=float, default=1.1)
    ap.add_argument("--preconditioner", default="auto")
    ap.add_argument("--solve", default="direct")
    ap.add_argument("--start", default="auto", help="cell.implicit_start: GMRES's start (auto = lagged)")
    ap.add_argument("--fft-workers", type=int, default=1, help="threads for the lattice transforms (serial runs)")
    a = ap.parse_args()
    comm = MPI.COMM_WORLD
    rows = []
    if not a.no_explicit:
        rows.append(run_row(scene(a.level, "explicit", a.explicit_dt, a.box, a.ca, a.preconditioner, a.solve,
                                  a.fft_workers, a.start), a.steps, a.warm, comm))
    for dt in a.dt:
        rows.append(run_row(scene(a.level, "semi-implicit", dt, a.box, a.ca, a.preconditioner, a.solve,
                                  a.fft_workers, a.start), a.steps, a.warm, comm))
    if comm.rank == 0:
        print(f"level {a.level}, box {a.box}, Ca = {a.ca}, {comm.size} rank(s) x {a.fft_workers} FFT thread(s), "
              f"{a.steps} timed steps after {a.warm}")
        print("| coupling | Δt (s) | set-up (s) | ms/step | CPU ms/step | fluid solves/step | GMRES its/step "
              "| M_lag from | volume error | peak RSS (MiB) |")
        print("|---|---|---|---|---|---|---|---|---|---|")
        for r in rows:
            print(f"| {r['coupling']} | {r['dt']:.0e} | {r['setup_s']:.1f} | {r['ms_per_step']:.0f} | "
                  f"{r['cpu_ms_per_step']:.0f} | "
                  f"{r['solves_per_step']:.1f} | {r['gmres_per_step']:.1f} | {r['route']} | {r['volume_error']:.1e} "
                  f"| {r['peak_mib']:.0f} |")


if __name__ == "__main__":
    main()
