"""Benchmark: fictitious-domain obstacles (DLM, §2.3.6) against body-fitted meshes, matched h.

The §4.5 constricted channel, flow driven by a body force G = 1e5 N/m³ along the channel,
periodic along it, no-slip walls:

* ``2d``: (0, 50) × (-5, 5) µm with ω = {y < Y1(x)} ∪ {y > -Y1(x)}, eq. (4.4);
* ``3d``: (-5, 5) × (-5, 5) × (0, 50) µm with ω = {y < Y1(z)} ∪ {y > -Y1(z)}.

Methods at the same fine mesh size h: the uniform lattice with the point multipliers of
:mod:`rbc_fem.fluid.dlm` (routes ``saddle`` and ``uzawa``) and the body-fitted gmsh mesh
(:func:`rbc_fem.domain.constricted_channel_2d` / ``_3d``). For each it reports the set-up time
(system + multipliers + Lie stepper), the time per Lie step (2.37)-(2.40) (advection on), the
peak resident memory of that run (``ru_maxrss``, max over ranks; each method runs in its own
process), and the accuracy of the steady state (monolithic Stokes, with the multipliers for DLM):
relative errors of the flux through the section at s = 25 µm and of the centre-line maximum in
the throat, against a body-fitted solution at ``h_ref``.

    python benchmarks/dlm_vs_bodyfitted.py                   # 2D and 3D, serial
    python benchmarks/dlm_vs_bodyfitted.py --ranks 2         # each run under mpiexec -n 2
    python benchmarks/dlm_vs_bodyfitted.py --case 2d --h 0.25 0.125 --steps 50
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

UM = 1e-6
G = 1e5
DEFAULTS = {"2d": {"h": [0.25, 0.125], "h_ref": 0.0625, "dt": 1e-8},
            "3d": {"h": [1.25, 0.625], "h_ref": 0.5, "dt": 1e-7}}


def _flow(case: str, method: str):
    from rbc_fem.fluid import BodyForce, FlowConditions, Wall

    if case == "2d":
        walls = ("wall",) if method == "bodyfitted" else ("ymin", "ymax")
        return FlowConditions(periodic=(0,), walls=[Wall(walls)], body_forces=[BodyForce((G, 0.0))])
    walls = ("wall",) if method == "bodyfitted" else ("xmin", "xmax", "ymin", "ymax")
    return FlowConditions(periodic=(2,), walls=[Wall(walls)], body_forces=[BodyForce((0.0, 0.0, G))])


def _system(case: str, method: str, h: float):
    """(FluidSystem, PointConstraints | None) for a method at fine mesh size h (µm)."""
    from rbc_fem.domain import box, constricted_channel_2d, constricted_channel_3d, rectangle
    from rbc_fem.fluid import FluidSystem
    from rbc_fem.fluid.dlm import PointConstraints
    from rbc_fem.fluid.obstacles import ConstrictedChannel

    if method == "bodyfitted":
        dom = constricted_channel_2d(h) if case == "2d" else constricted_channel_3d(h)
        return FluidSystem(dom, flow=_flow(case, method)), None
    dom = rectangle(50, 10, h, origin_um=(0, -5)) if case == "2d" else box((10, 10, 50), h, origin_um=(-5, -5, 0))
    s = FluidSystem(dom, flow=_flow(case, method))
    route = method.split("-")[1]
    return s, PointConstraints(s, ConstrictedChannel(2 if case == "2d" else 3), route=route)


def _measures(s, u, case: str):
    """Flux through s = 25 µm and the centre-line maximum of the along-channel velocity in the throat."""
    from rbc_fem.fluid.points import PointEvaluator

    d, axis = s.d, (0 if case == "2d" else 2)
    m = 201 if case == "2d" else 41
    y = np.linspace(-5, 5, m)
    if d == 2:
        P = np.column_stack([np.full(m, 25.0), y]) * UM
        flux = np.trapezoid(np.nan_to_num(PointEvaluator(s, P).values(u)[:, 0]), y * UM)
    else:
        xx, yy = np.meshgrid(y, y, indexing="ij")
        P = np.column_stack([xx.ravel(), yy.ravel(), np.full(m * m, 25.0)]) * UM
        v = np.nan_to_num(PointEvaluator(s, P).values(u)[:, 2]).reshape(m, m)
        flux = np.trapezoid(np.trapezoid(v, y * UM, axis=1), y * UM)
    z = np.linspace(10, 40, 301)
    C = np.zeros((z.size, d))
    C[:, axis] = z * UM
    return float(flux), float(np.nanmax(PointEvaluator(s, C).values(u)[:, axis]))


def _peak_rss_mib(comm) -> float:
    from rbc_fem._dolfinx import MPI

    return comm.allreduce(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, op=MPI.MAX)


def worker(kind: str, case: str, method: str, h: float, steps: int, dt: float) -> dict:
    from rbc_fem._dolfinx import MPI
    from rbc_fem.fluid import LieSplitting
    from rbc_fem.fluid.stokes import StokesSolver

    comm = MPI.COMM_WORLD
    t0 = time.perf_counter()
    s, pc = _system(case, method, h)
    out = {"velocity_unknowns": s.Ru.n_reduced_global, "points": 0 if pc is None else pc.n_global}
    if kind == "steady":
        u, _ = StokesSolver(s, constraints=pc).solve(None)
        out["flux"], out["throat"] = _measures(s, u, case)
        return out
    ls = LieSplitting(s, dt, constraints=pc)
    comm.Barrier()
    out["setup_s"] = time.perf_counter() - t0
    ls.step()  # warm-up: first solves
    comm.Barrier()
    t1 = time.perf_counter()
    for _ in range(steps):
        ls.step()
    comm.Barrier()
    out["ms_per_step"] = 1e3 * (time.perf_counter() - t1) / steps
    out["diffusion_share"] = ls.timings["diffusion"] / max(sum(ls.timings.values()), 1e-300)
    out["dlm_iterations"] = getattr(ls.diffusion, "dlm_iterations", 0)
    out["peak_rss_mib"] = _peak_rss_mib(comm)
    if pc is not None:
        out["violation"] = pc.max_violation(ls.u) / max(ls.u.norm(), 1e-300)
    return out


def _spawn(args, ranks: int, *worker_args) -> dict:
    exe = [sys.executable, str(Path(__file__).resolve()), "--worker", *map(str, worker_args)]
    if ranks > 1:
        mpiexec = Path(sys.executable).with_name("mpiexec")
        exe = [str(mpiexec) if mpiexec.exists() else "mpiexec", "-n", str(ranks), *exe]
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1]))
    res = subprocess.run(exe, capture_output=True, text=True, env=env)
    lines = [ln for ln in res.stdout.splitlines() if ln.startswith("{")]
    if res.returncode != 0 or not lines:
        raise RuntimeError(f"{' '.join(exe)} failed:\n{res.stdout}\n{res.stderr}")
    return json.loads(lines[-1])


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--case", choices=("2d", "3d", "both"), default="both")
    ap.add_argument("--h", type=float, nargs="+", help="fine mesh sizes (µm); default 2D 0.25 0.125, 3D 1.25 0.625")
    ap.add_argument("--h-ref", type=float, help="mesh size of the body-fitted reference (default 2D 0.0625, 3D 0.5)")
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--ranks", type=int, default=1)
    ap.add_argument("--methods", nargs="+", default=["dlm-saddle", "dlm-uzawa", "bodyfitted"],
                    choices=["dlm-saddle", "dlm-uzawa", "bodyfitted"])
    ap.add_argument("--worker", nargs=6, metavar=("KIND", "CASE", "METHOD", "H", "STEPS", "DT"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.steps < 1:
        ap.error(f"--steps {args.steps}: accepted: a whole number of steps >= 1")
    if args.worker:
        kind, case, method, h, steps, dt = args.worker
        out = worker(kind, case, method, float(h), int(steps), float(dt))
        from rbc_fem._dolfinx import MPI

        if MPI.COMM_WORLD.rank == 0:
            print(json.dumps(out), flush=True)
        return
    cases = ("2d", "3d") if args.case == "both" else (args.case,)
    print(f"# DLM (lattice + point multipliers, §2.3.6) vs body-fitted gmsh, constricted channel §4.5; "
          f"ranks = {args.ranks}, {args.steps} Lie steps (advection on) after one warm-up step")
    print("| case | method | h µm | velocity unknowns | DLM points | set-up s | ms/step | diffusion % | "
          "peak RSS MiB | flux err | throat u_max err |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for case in cases:
        cfg = DEFAULTS[case]
        hs = args.h or cfg["h"]
        h_ref = args.h_ref or cfg["h_ref"]
        ref = _spawn(args, args.ranks, "steady", case, "bodyfitted", h_ref, 0, cfg["dt"])
        steady = {}  # the steady state does not depend on the DLM route
        for h in hs:
            for method in args.methods:
                run = _spawn(args, args.ranks, "step", case, method, h, args.steps, cfg["dt"])
                family = "bodyfitted" if method == "bodyfitted" else "dlm-saddle"
                if (family, h) not in steady:
                    steady[family, h] = _spawn(args, args.ranks, "steady", case, family, h, 0, cfg["dt"])
                acc = steady[family, h]
                ef = abs(acc["flux"] / ref["flux"] - 1)
                et = abs(acc["throat"] / ref["throat"] - 1)
                print(f"| {case} | {method} | {h:g} | {run['velocity_unknowns']} | {run['points']} | "
                      f"{run['setup_s']:.2f} | {run['ms_per_step']:.1f} | {100 * run['diffusion_share']:.0f} | "
                      f"{run['peak_rss_mib']:.0f} | {ef:.2e} | {et:.2e} |", flush=True)
        unit = "m²/s (per unit thickness)" if case == "2d" else "m³/s"
        print(f"| {case} | reference: body-fitted | {h_ref:g} | {ref['velocity_unknowns']} | | | | | | "
              f"flux {ref['flux']:.4e} {unit} | u_max {ref['throat']:.4e} m/s |", flush=True)


if __name__ == "__main__":
    main()
