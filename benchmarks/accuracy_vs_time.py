"""Accuracy versus time: one-knob-at-a-time sweeps on scenes, with CSV, Markdown and a Pareto plot.

    python benchmarks/accuracy_vs_time.py --study fluid         [--quick] [--out output/studies]
    python benchmarks/accuracy_vs_time.py --study obstacle      [--quick]
    python benchmarks/accuracy_vs_time.py --study tumbling      [--quick]
    python benchmarks/accuracy_vs_time.py --study inclination   [--quick]

Studies (knob lists go from the most accurate setting to the cheapest; the reference run takes
the first setting of every knob; see :mod:`rbc_fem.study`):

- ``fluid``: the start-up Poiseuille scene against its exact series solution — mesh size h, Δt,
  projection route, pressure scheme, Uzawa ε, diffusion KSP rtol, advection on/off.
- ``obstacle``: the drag on a DLM disc in Poiseuille flow (the pressure matters here, unlike in
  the parallel start-up flow) against the reference run — h, Δt, projection route, pressure
  scheme (dissertation, incremental, rotational), the obstacle in the projection too, Uzawa ε,
  DLM route, advection.
- ``tumbling``: the tumbling period of the α = 1 cell at Ca = 0.455 (γ̇ = 500 1/s) in the 20 µm
  channel, against the reference run — Δt, h, N, the mobility solve (direct, or GMRES to a
  tolerance), penalty-stiffness scale, the fluid step (monolithic or Lie, with or without advection). The explicit coupling is not in this study: at the
  Δt long runs need on the dissertation grid (1e-8 s; 2e-8 s grows unstable) one period is 2.6 M
  steps (6.6 h; see issue 5's benchmark, benchmarks/explicit_period_2d.toml).
- ``inclination``: the steady inclination angle of a tank-treading cell (α = 0, s* = 0.7,
  γ̇ = 1e4 1/s, Ca = 9.1) in a 10 µm channel — coupling (explicit at its estimated stable Δt, the
  reference scheme, versus semi-implicit), Δt, h, N, the mobility solve, penalty-stiffness scale.

Each study also reports the area and perimeter errors of the cell runs. Every run prints its
wall time; the peak memory of the whole study is printed at the end.
"""

from __future__ import annotations

import argparse
import resource
import time
from pathlib import Path

from rbc_fem._dolfinx import MPI
from rbc_fem.study import Study, run_study


#: the Lie step's pressure scheme (numerics.pressure_scheme); the dissertation's first, so that the
#: reference run (and every other knob's sweep) stays the dissertation's scheme
PRESSURE_SCHEMES = [{"numerics.pressure_scheme": v} for v in ("dissertation", "incremental", "rotational")]


def studies(quick: bool) -> dict[str, Study]:
    q = quick
    fluid = Study(
        "fluid", "poiseuille_startup_2d", "exact_error",
        base={"domain.h_um": 0.25, "time.dt": 1e-7, "time.t_end": 5e-5, "output.xdmf": False,
              "output.plots": False, "output.every": 10000, "guard.enabled": False},
        knobs={
            "h_um": [{"domain.h_um": v} for v in ((0.125, 0.25, 0.5) if q else (0.0625, 0.125, 0.25, 0.5, 1.0))],
            "dt": [{"time.dt": v} for v in ((5e-8, 1e-7, 2e-7) if q else (2.5e-8, 5e-8, 1e-7, 2e-7, 4e-7))],
            "projection": [{"numerics.projection": v} for v in ("schur", "uzawa")],
            "pressure_scheme": PRESSURE_SCHEMES,
            "uzawa_eps": [{"numerics.projection": "uzawa", "numerics.uzawa_eps": v}
                          for v in ((1e-16, 1e-6, 1e-2) if q else (1e-16, 1e-10, 1e-6, 1e-4, 1e-2))],
            "diffusion_rtol": [{"numerics.diffusion_rtol": v} for v in (1e-10, 1e-6, 1e-3)],
            "advection": [{"numerics.advection": v} for v in (True, False)],
        },
        description="start-up Poiseuille flow (10 µm channel, u_max = 2.5 cm/s) at t = 50 µs vs its series solution")
    obstacle = Study(
        "obstacle", "disc_in_channel_2d", "obstacle_drag",
        base={"output.xdmf": False, "output.plots": False, "output.every": 50, "guard.enabled": False},
        knobs={
            "h_um": [{"domain.h_um": v} for v in (0.125, 0.25, 0.5)],
            "dt": [{"time.dt": v} for v in ((2.5e-8, 1e-7, 4e-7) if q else (2.5e-8, 5e-8, 1e-7, 2e-7, 4e-7))],
            "projection": [{"numerics.projection": v} for v in ("uzawa", "schur")],
            "pressure_scheme": PRESSURE_SCHEMES,
            "constrained_projection": [{"numerics.constrained_projection": v} for v in (False, True)],
            "uzawa_eps": [{"numerics.projection": "uzawa", "numerics.uzawa_eps": v} for v in (1e-16, 1e-8, 1e-4)],
            "dlm_route": [{"numerics.dlm_route": v} for v in ("saddle", "uzawa")],
            "advection": [{"numerics.advection": v} for v in (True, False)],
        },
        description="drag on a disc (DLM) in Poiseuille flow, 20 × 10 µm channel, at t = 20 µs vs the reference run")
    cell_out = {"output.xdmf": False, "output.plots": False, "output.every": 20}
    tumbling = Study(
        "tumbling", "cell_tumbling_2d", "tumbling_period",
        base={"time.dt": 2e-5, "time.t_end": 0.03, **cell_out},
        knobs={
            "dt": [{"time.dt": v} for v in ((1e-5, 2e-5, 4e-5, 8e-5) if q else (5e-6, 1e-5, 2e-5, 4e-5, 8e-5))],
            "h_um": [{"domain.h_um": v} for v in (0.25, 0.5)],
            "n_particles": [{"cell.n_particles": v} for v in (76, 38)],
            # the mobility solve: exact (MUMPS selected inverse) or GMRES to cell.rtol; the Krylov
            # route is the one that runs on several ranks
            "solve": [{"cell.implicit_solve": "direct"}]
                     + [{"cell.implicit_solve": "krylov", "cell.rtol": v} for v in ((1e-2,) if q else (1e-4, 1e-2))],
            "stiffness": [{"cell.k_l": 5e-8 * s, "cell.k_s": 1e-5 * s} for s in (1.0, 0.1)],
            # the fluid step under the coupling: the monolithic unsteady-Stokes step, or the Lie
            # splitting (whose splitting error at these Δt is of order one; advection only there)
            "fluid_step": [{"numerics.fluid_step": "monolithic"}, {"numerics.fluid_step": "lie"}]
                          + ([] if q else [{"numerics.fluid_step": "lie", "numerics.advection": True}]),
        },
        extra_metrics=("area_error", "perimeter_error"),
        description="tumbling period of the α = 1 cell at Ca = 0.455 (γ̇ = 500 1/s), 40 × 20 µm channel, semi-implicit")
    inclination = Study(
        "inclination", "ch_study_inclination", "steady_inclination",
        base={"time.dt": 1e-6, **cell_out},
        knobs={
            "dt": [{"time.dt": v} for v in ((5e-7, 1e-6, 2e-6) if q else (2.5e-7, 5e-7, 1e-6, 2e-6, 4e-6))],
            "h_um": [{"domain.h_um": v} for v in (0.25, 0.5)],
            "n_particles": [{"cell.n_particles": v} for v in (76, 38)],
            "solve": [{"cell.implicit_solve": "direct"}, {"cell.implicit_solve": "krylov", "cell.rtol": 1e-2}],
            "stiffness": [{"cell.k_l": 5e-8 * s, "cell.k_s": 1e-5 * s} for s in (1.0, 0.1)],
            # last, so that the reference run takes the explicit scheme at its own stable Δt
            "coupling": [{"cell.coupling": "explicit", "time.dt": "auto"}, {"cell.coupling": "semi-implicit"}],
        },
        extra_metrics=("area_error", "perimeter_error"),
        description="steady inclination of a tank-treading cell (α = 0, s* = 0.7, γ̇ = 1e4 1/s), 24 × 10 µm channel")
    return {"fluid": fluid, "obstacle": obstacle, "tumbling": tumbling, "inclination": inclination}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--study", choices=["fluid", "obstacle", "tumbling", "inclination"], required=True)
    ap.add_argument("--quick", action="store_true", help="fewer settings per knob")
    ap.add_argument("--out", default="output/studies")
    args = ap.parse_args()
    comm = MPI.COMM_WORLD
    st = studies(args.quick)[args.study]
    out = Path(args.out) / (st.name + ("-quick" if args.quick else ""))
    t0 = time.perf_counter()
    rows = run_study(st, out, comm)
    out = Path(rows[0]["folder"])
    if comm.rank == 0:
        print((out / "study.md").read_text())
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        print(f"total {time.perf_counter() - t0:.1f} s, {len(rows)} runs, peak RSS {peak:.0f} MiB (rank 0); "
              f"files: {out}/study.csv, study.md, pareto.png")


if __name__ == "__main__":
    main()
