"""Accuracy versus time: one-knob-at-a-time sweeps on scenes, with CSV, Markdown and a Pareto plot.

    python benchmarks/accuracy_vs_time.py --study fluid         [--quick] [--out output/studies]
    python benchmarks/accuracy_vs_time.py --study obstacle      [--quick]
    python benchmarks/accuracy_vs_time.py --study tumbling      [--quick]
    python benchmarks/accuracy_vs_time.py --study inclination   [--quick]
    python benchmarks/accuracy_vs_time.py --study cell3d        [--quick]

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
- ``cell3d``: the 3D level-2 cell (α = 0, Ca = 1.1, §4.1 rest shape, k_V = 50) in the 12 × 10 × 12 µm
  shear box of ``benchmarks/cell3d_vs_explicit.py`` over the 2 ms start-up from rest, against the
  reference run (level 3, h = 1/4 µm, the explicit coupling at 2e-7 s, 0.85 × its ``dt = "auto"``),
  at t = 2 ms: the marked (dimple) particle's distance and the largest difference of the cell's
  extents along x, y, z, in units of a = 2.8 µm (both defined whatever the membrane level) —
  membrane level, h, Δt, GMRES tolerance (``cell.rtol``), coupling; all on the monolithic step,
  the guard off (k_V = 50 loses ~1 % of the volume in 2 ms: the column says how much). Also
  written: the same runs' node distance to the explicit run on their own grid (the coupling's and
  Δt's part of the error; table in study.md, column of study.csv, ``pareto_same_grid.png``); its
  Pareto plots put CPU time, not wall time, on the x axis.

Each study also reports the area and perimeter errors of the cell runs. Every run prints its
wall time; the peak memory of the whole study is printed at the end.
"""

from __future__ import annotations

import argparse
import json
import resource
import time
from pathlib import Path

import numpy as np

from cell3d_vs_explicit import A_UM, steps_of
from rbc_fem._dolfinx import MPI
from rbc_fem.study import METRICS, Study, _plot, run_study


#: the Lie step's pressure scheme (numerics.pressure_scheme); the dissertation's first, so that the
#: reference run (and every other knob's sweep) stays the dissertation's scheme
PRESSURE_SCHEMES = [{"numerics.pressure_scheme": v} for v in ("dissertation", "incremental", "rotational")]

#: the 3D study's span (the start-up of cell3d_vs_explicit.py) and its explicit Δt: 0.85 × the
#: explicit dt = "auto" of the reference's level 3 at h = 1/4 µm (2.36e-7 s), so that 2 ms is a
#: whole number of steps of every Δt compared
CELL3D_SPAN, CELL3D_EXPLICIT_DT = 2e-3, 2e-7
CELL3D_ERROR = "max(marked-particle distance, extent difference) to the reference at 2 ms / a"


def _end_state(out: Path) -> tuple[np.ndarray, int]:
    """The final membrane positions of a run folder and its marked particle's index."""
    with np.load(out / "checkpoint.npz") as z:
        X = z["r0/X"]
    return X, int(json.loads((out / "summary.json").read_text())["cell"]["marked_particle"])


def _against_reference(r) -> tuple[float, float]:
    """(marked particle's distance, largest extent difference along x, y, z) at the end of the run,
    to the study's reference run (``run00``, the first run of :func:`rbc_fem.study.run_study`), in a."""
    X, m = _end_state(r.out)
    Xr, mr = _end_state(r.out.parent / "run00")
    ext = lambda Y: Y.max(axis=0) - Y.min(axis=0)  # noqa: E731
    a = A_UM * 1e-6
    return float(np.linalg.norm(X[m] - Xr[mr])) / a, float(np.abs(ext(X) - ext(Xr)).max()) / a


#: the run folder of each row of the 3D study, in row order (its metric is taken once per row, a
#: repeated setting's from the earlier run's folder)
CELL3D_FOLDERS: list[Path] = []


def _shape3d(r):
    CELL3D_FOLDERS.append(r.out)
    return max(_against_reference(r)), True


def same_grid_table(rows: list[dict], folders: list[Path], out: Path) -> str:
    """The time-discretisation part of the 3D study's error: for each row on the explicit run's
    grid (level and h: the same node count and lattice), the largest node distance at 2 ms to the
    coupling knob's explicit run, in a (as in benchmarks/cell3d_vs_explicit.py); a Markdown
    table, also appended to ``out/study.md`` and as column ``vs_explicit_same_grid`` of study.csv."""
    import csv

    k = next(i for i, row in enumerate(rows) if row["knob"] == "coupling" and "explicit" in row["setting"]
             and "semi" not in row["setting"])
    Xe, _ = _end_state(folders[k])
    grid = lambda f: json.loads((f / "summary.json").read_text())["domain"]  # noqa: E731
    lines = ["| knob | setting | max node distance at 2 ms to the explicit run on the same grid / a |", "|---|---|---|"]
    for row, f in zip(rows, folders):
        X, _ = _end_state(f)
        same = X.shape == Xe.shape and grid(f) == grid(folders[k])
        row["vs_explicit_same_grid"] = (float(np.linalg.norm(X - Xe, axis=1).max()) / (A_UM * 1e-6)
                                        if same else float("nan"))
        if same and row["knob"] != "reference":
            lines.append(f"| {row['knob']} | {row['setting']} | {row['vs_explicit_same_grid']:.3g} |")
    table = "\n".join(lines)
    md = out / "study.md"
    md.write_text(md.read_text() + f"\nThe same runs against the explicit run on their own grid (level 2, h = 1/2 µm, "
                  f"{CELL3D_EXPLICIT_DT:g} s): the coupling's and Δt's part of the error.\n\n{table}\n")
    with open(out / "study.csv", newline="") as fh:
        old = list(csv.DictReader(fh))
    with open(out / "study.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=[*old[0].keys(), "vs_explicit_same_grid"])
        w.writeheader()
        w.writerows({**o, "vs_explicit_same_grid": row["vs_explicit_same_grid"]} for o, row in zip(old, rows))
    return table


def plot_cell3d(study: Study, rows: list[dict], out: Path) -> None:
    """The 3D study's Pareto plots against CPU time (wall times on the shared machine mislead), the
    reference row left out (its error is 0 by definition): ``pareto.png`` the error against the
    fine reference, ``pareto_same_grid.png`` against the explicit run on the same grid."""
    runs = [r for r in rows if r["knob"] != "reference"]
    _plot(study, runs, out / "pareto.png", "vs the fine reference / a", cost_key="cpu_s")
    same = [{**r, "error": r["vs_explicit_same_grid"]} for r in runs
            if np.isfinite(r["vs_explicit_same_grid"]) and r["vs_explicit_same_grid"] > 0]
    _plot(study, same, out / "pareto_same_grid.png", "node distance to the explicit run, same grid / a",
          cost_key="cpu_s")


# the 3D study's metrics (rbc_fem.study.METRICS takes a run's value from its RunResult)
METRICS.update({
    "shape3d": _shape3d,
    "marked_distance": lambda r: (_against_reference(r)[0], True),
    "extent_error": lambda r: (_against_reference(r)[1], True),
    "volume_error": lambda r: (r.summary["cell"]["max_volume_error"], True),
    "local_area_error": lambda r: (r.summary["cell"]["max_local_area_error"], True),
    "fluid_solves_per_step": lambda r: (1.0 + r.summary["cell"].get("implicit", {}).get("mobility_products", 0)
                                        / max(r.summary["steps"], 1), False),
})


def cell3d_study(quick: bool) -> Study:
    """The 3D study of the module docstring (every Δt checked to divide the span before anything runs)."""
    dts = (1e-5, 2e-5, 4e-5, 8e-5) if quick else (5e-6, 1e-5, 2e-5, 4e-5, 8e-5)
    for dt in dts + (CELL3D_EXPLICIT_DT,):
        steps_of(CELL3D_SPAN, dt, "the 3D study's span")
    return Study(
        "cell3d", "ch4_2_2_tank_treading", "shape3d",
        base={"domain.size_um": [12.0, 10.0, 12.0], "domain.h_um": 0.5, "cell.center_um": [6.0, 5.0, 6.0],
              "cell.k_V": 50.0, "numerics.fluid_step": "monolithic", "time.dt": 2e-5, "time.t_end": CELL3D_SPAN,
              "guard.enabled": False, "output.every": 10**6, "output.xdmf": False, "output.plots": False},
        knobs={
            "level": [{"cell.level": v} for v in (3, 2)],
            "h_um": [{"domain.h_um": v} for v in (0.25, 0.5)],
            "dt": [{"time.dt": v} for v in dts],
            "rtol": [{"cell.rtol": v} for v in ((1e-6, 1e-2, 1e-1) if quick else (1e-6, 1e-4, 1e-2, 1e-1))],
            # last, so that the reference run takes the explicit scheme at its small Δt
            "coupling": [{"cell.coupling": "explicit", "time.dt": CELL3D_EXPLICIT_DT},
                         {"cell.coupling": "semi-implicit"}],
        },
        extra_metrics=("marked_distance", "extent_error", "volume_error", "local_area_error",
                       "fluid_solves_per_step"),
        description="3D level-2 cell (α = 0, Ca = 1.1, k_V = 50) in shear from rest, 12 × 10 × 12 µm box, "
                    "2 ms (2.1 strain units), vs the reference run (level 3, h = 1/4 µm, explicit at 2e-7 s)")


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
    return {"fluid": fluid, "obstacle": obstacle, "tumbling": tumbling, "inclination": inclination,
            "cell3d": cell3d_study(quick)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--study", choices=["fluid", "obstacle", "tumbling", "inclination", "cell3d"], required=True)
    ap.add_argument("--quick", action="store_true", help="fewer settings per knob")
    ap.add_argument("--out", default="output/studies")
    args = ap.parse_args()
    comm = MPI.COMM_WORLD
    st = studies(args.quick)[args.study]
    out = Path(args.out) / (st.name + ("-quick" if args.quick else ""))
    t0 = time.perf_counter()
    rows = run_study(st, out, comm)
    out = Path(rows[0]["folder"])
    if comm.rank == 0 and st.name == "cell3d":  # its error is against the reference run, not an exact solution
        md = out / "study.md"
        md.write_text(md.read_text().replace("error vs exact", CELL3D_ERROR))
        same_grid_table(rows, CELL3D_FOLDERS, out)
        plot_cell3d(st, rows, out)
    if comm.rank == 0:
        print((out / "study.md").read_text())
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        print(f"total {time.perf_counter() - t0:.1f} s, {len(rows)} runs, peak RSS {peak:.0f} MiB (rank 0); "
              f"files: {out}/study.csv, study.md, pareto.png")


if __name__ == "__main__":
    main()
