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

``--case cylinder``: the steady Navier-Stokes flow past a cylinder in a channel at Re = 20
(Schäfer & Turek 2D-1, ``benchmarks/steady_cylinder.py``) on the lattice with the cylinder as a DLM
``Disc``, solved by :class:`rbc_fem.fluid.steady.SteadyNavierStokes` with the multipliers (no
splitting error: the constraints hold to round-off), for each choice of Λ_h in ``CYLINDER_VARIANTS``
(the rows of the points of ∂ω, the margin of the held nodes, the inset of the points of ∂ω) at
D/h = 20 and 40 (the lattice needs 0.41 / (2h) and 2.2 / (2h) whole: D/h = 20 k), against the
body-fitted steady solve at 199 k velocity unknowns (drag and lift by the residual form of
:class:`rbc_fem.fluid.forces.BoundaryForce`): the slip max |u(x_i)| / Ū, c_D, c_L and their errors,
and c_L with the cylinder moved to the mid-line (y = 0.205 µm: exactly 0 by symmetry; what is
left is the discretisation's spurious lift).

    python benchmarks/dlm_vs_bodyfitted.py --case cylinder                 # D/h = 20, 40, all variants
    python benchmarks/dlm_vs_bodyfitted.py --case cylinder --d-over-h 20 --variants p1 tensor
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


#: the choices of Λ_h compared in ``--case cylinder``: PointConstraints keywords (margin and inset in h)
CYLINDER_VARIANTS = {
    "p1": {"boundary_weights": "p1", "margin": 0.5, "inset": 0.0},  # PointConstraints' default
    "tensor": {"boundary_weights": "tensor", "margin": 0.5, "inset": 0.0},
    "tensor-margin-h": {"boundary_weights": "tensor", "margin": 1.0, "inset": 0.0},
    "hat-inset": {"boundary_weights": "tensor", "margin": 1.0, "inset": 0.5},  # PointConstraints(layout="hat-inset")
}
CYLINDER_BODYFITTED_SIZE = 0.0021  # µm, T_2h at the cylinder: the finest row of steady_cylinder.py


def cylinder_worker(variant: str, d_over_h: float, yc: float) -> dict:
    """One steady DLM solve of the cylinder channel (rank 0 returns the row)."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from steady_cylinder import H_CH, L_CH, MU, R, RHO, U_BAR, U_M, XC, D as D_M

    from rbc_fem._dolfinx import MPI
    from rbc_fem.domain import rectangle
    from rbc_fem.fluid import FlowConditions, FluidSystem, Inflow, Outflow, Wall, parabolic_profile
    from rbc_fem.fluid.dlm import PointConstraints
    from rbc_fem.fluid.obstacles import Disc
    from rbc_fem.fluid.steady import SteadyNavierStokes
    from rbc_fem.params import FluidParameters

    comm = MPI.COMM_WORLD
    v = CYLINDER_VARIANTS[variant]
    h = 2 * R / d_over_h
    c0 = time.process_time()
    flow = FlowConditions(walls=[Wall(("ymin", "ymax"))],
                          inflows=[Inflow(("xmin",), parabolic_profile(0, 1, 0.0, H_CH * UM, U_M, 2))],
                          outflows=[Outflow(("xmax",))])
    s = FluidSystem(rectangle(L_CH, H_CH, h, comm=comm), FluidParameters(rho=RHO, mu=MU), flow)
    pc = PointConstraints(s, Disc((XC, yc), R), boundary_weights=v["boundary_weights"],
                          margin=v["margin"] * h * UM, boundary_inset=v["inset"] * h * UM)
    u, p, info = SteadyNavierStokes(s, constraints=pc, rtol=1e-9).solve()
    F = pc.hydrodynamic(None)[0][0]
    scale = 2.0 / (RHO * U_BAR**2 * D_M)
    return {"variant": variant, "D_over_h": d_over_h, "yc": yc, "velocity_unknowns": s.Ru.n_reduced_global,
            "points": pc.n_global, "newton_its": info.iterations, "c_D": F[0] * scale, "c_L": F[1] * scale,
            "slip": pc.max_violation(u) / U_BAR, "cpu_s": comm.allreduce(time.process_time() - c0, op=MPI.MAX),
            "peak_rss_mib": _peak_rss_mib(comm)}


def cylinder_bodyfitted() -> dict:
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from steady_cylinder import row

    r = row(CYLINDER_BODYFITTED_SIZE)
    return {"c_D": r["c_D"], "c_L": r["c_L"], "velocity_unknowns": r["velocity_unknowns"]}


def cylinder_main(args) -> None:
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from steady_cylinder import REF

    bf = _spawn(args, args.ranks, "cylinder-bodyfitted", 0, 0, 0, 0, 0)
    print(f"# Steady cylinder channel, Re = 20: DLM on the lattice (steady Newton with the multipliers) against "
          f"the body-fitted steady solve at {bf['velocity_unknowns']} velocity unknowns (residual-form forces: "
          f"c_D {bf['c_D']:.5f}, c_L {bf['c_L']:.6f}; featflow reference c_D {REF['c_D']:.5f}, c_L {REF['c_L']:.6f}); "
          f"ranks = {args.ranks}")
    print("| Λ_h variant | D/h | velocity unknowns | points | max slip / Ū | c_D | err vs body-fitted | c_L | "
          "err vs body-fitted | c_L on the mid-line (exact 0) | CPU s | peak RSS MiB |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for variant in args.variants:
        for dh in args.d_over_h:
            r = _spawn(args, args.ranks, "cylinder", variant, dh, 0.2, 0, 0)
            m = _spawn(args, args.ranks, "cylinder", variant, dh, 0.205, 0, 0)
            print(f"| {variant} | {dh:g} | {r['velocity_unknowns']} | {r['points']} | {r['slip']:.1e} | "
                  f"{r['c_D']:.5f} | {r['c_D'] / bf['c_D'] - 1:+.2e} | {r['c_L']:.6f} | {r['c_L'] / bf['c_L'] - 1:+.2e} | "
                  f"{m['c_L']:+.6f} | {r['cpu_s']:.1f} | {r['peak_rss_mib']:.0f} |", flush=True)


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
    ap.add_argument("--case", choices=("2d", "3d", "both", "cylinder"), default="both")
    ap.add_argument("--d-over-h", type=float, nargs="+", default=[20.0, 40.0],
                    help="--case cylinder: D/h of the lattices (multiples of 20)")
    ap.add_argument("--variants", nargs="+", default=list(CYLINDER_VARIANTS), choices=list(CYLINDER_VARIANTS),
                    help="--case cylinder: the choices of Λ_h")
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
    for dh in args.d_over_h:
        if dh <= 0 or abs(dh / 20 - round(dh / 20)) > 1e-9:
            ap.error(f"--d-over-h {dh:g}: accepted are multiples of 20 (0.41 / (2h) must be whole)")
    if args.worker:
        kind, case, method, h, steps, dt = args.worker
        if kind == "cylinder":
            out = cylinder_worker(case, float(method), float(h))
        elif kind == "cylinder-bodyfitted":
            out = cylinder_bodyfitted()
        else:
            out = worker(kind, case, method, float(h), int(steps), float(dt))
        from rbc_fem._dolfinx import MPI

        if MPI.COMM_WORLD.rank == 0:
            print(json.dumps(out), flush=True)
        return
    if args.case == "cylinder":
        cylinder_main(args)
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
