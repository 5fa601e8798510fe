"""Benchmark: steady flow past a cylinder in a channel at Re = 20 (Schäfer & Turek 1996, test 2D-1).

Geometry (lengths in µm, the package's unit at the API, the benchmark's metres scaled by 1e-6):
channel (0, 2.2) × (0, 0.41), cylinder of diameter D = 0.1 centred at (0.2, 0.2); inflow
u = 4 U_m y (H - y)/H² with U_m = 0.3 m/s at x = 0, no-slip walls and cylinder, "do nothing"
outflow at x = 2.2; ρ = 1 kg/m³, μ = 1e-9 Pa·s so that Re = Ū D / ν = 20 (Ū = 2 U_m / 3).
Body-fitted gmsh mesh T_2h (built here with the gmsh API: element size ``size`` at the cylinder
growing to 4·size away from it), T_h = refine(T_2h), P1-iso-P2 / P1, Newton by
:class:`rbc_fem.fluid.steady.SteadyNavierStokes` (MUMPS). Reported per mesh (each row in its own
process: its peak resident memory is its own): velocity unknowns, Newton iterations, the time of
the mesh + system set-up and of the solve (SNES set-up and solve), peak RSS, c_D and c_L by the
consistent residual form and by the surface integral of σ n, and Δp = p(0.15, 0.2) - p(0.25, 0.2),
with their errors against the reference values c_D = 5.57953523384, c_L = 0.010618948146,
Δp = 0.11752016697 (John & Matthies 2001; Nabh 1998; the benchmark's interval 5.57–5.59,
0.0104–0.0110, 0.1172–0.1176).

    python benchmarks/steady_cylinder.py                       # three meshes, ~200 k velocity unknowns last
    python benchmarks/steady_cylinder.py --sizes 0.02 0.01     # coarse cylinder sizes (µm) of the rows
    python benchmarks/steady_cylinder.py --sizes --dlm-h 0.005 0.0025   # the lattice with a DLM cylinder
    mpiexec -n 2 python benchmarks/steady_cylinder.py --sizes 0.02   # (the rows then run on 2 ranks)
    python benchmarks/steady_cylinder.py --sizes 0.0084 --march dissertation:wave incremental:semi-implicit

``--march PRESSURE:CONVECTION ...``: after the steady solve of each mesh, the Lie splitting
(:class:`rbc_fem.fluid.LieSplitting` with ``pressure=`` and ``convection=``) is marched from the
steady Stokes flow at ``--steps-per-flow-time`` steps per D/Ū until the velocity changes by less
than ``--march-tol`` (relative, per step) or ``--march-max`` steps; its c_D, c_L (residual form, on
the end-of-step velocity and the scheme's pressure) and Δp are compared with the steady solve's.
With ``--dlm-h`` the lattice with the DLM cylinder is marched too (routes may end in ``:held``,
the obstacle held in the projection as well), against the steady DLM solve, with the slip.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

L_CH, H_CH, XC, YC, R = 2.2, 0.41, 0.2, 0.2, 0.05  # µm
U_M = 0.3  # m/s
RHO, MU = 1.0, 1e-9
D = 2 * R * 1e-6  # m
U_BAR = 2.0 * U_M / 3.0
REF = {"c_D": 5.57953523384, "c_L": 0.010618948146, "dp": 0.11752016697}
DEFAULT_SIZES = [0.0084, 0.0042, 0.0021]  # coarse (T_2h) element size at the cylinder, µm


def write_mesh(path: str, size: float) -> int:
    """The channel minus the cylinder as T_2h (µm), size ``size`` at the cylinder growing linearly
    to 4·size at distance 0.3 from it; physical groups inflow, outflow, walls, cylinder, fluid.
    Returns the number of gmsh nodes."""
    import gmsh

    gmsh.initialize(interruptible=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.model.add("schaefer_turek_2d1")
        occ = gmsh.model.occ
        rect = occ.addRectangle(0.0, 0.0, 0.0, L_CH, H_CH)
        disc = occ.addDisk(XC, YC, 0.0, R, R)
        occ.cut([(2, rect)], [(2, disc)])
        occ.synchronize()
        groups = {"inflow": [], "outflow": [], "walls": [], "cylinder": []}
        for _, tag in gmsh.model.getEntities(1):
            x0, y0, _, x1, y1, _ = gmsh.model.getBoundingBox(1, tag)
            if x1 < 1e-4:
                groups["inflow"].append(tag)
            elif x0 > L_CH - 1e-4:
                groups["outflow"].append(tag)
            elif y1 < 1e-4 or y0 > H_CH - 1e-4:
                groups["walls"].append(tag)
            else:
                groups["cylinder"].append(tag)
        gmsh.model.addPhysicalGroup(2, [t for _, t in gmsh.model.getEntities(2)], 100, name="fluid")
        for k, (name, tags) in enumerate(groups.items(), start=1):
            gmsh.model.addPhysicalGroup(1, tags, k, name=name)
        f = gmsh.model.mesh.field
        dist = f.add("Distance")
        f.setNumbers(dist, "CurvesList", groups["cylinder"])
        f.setNumber(dist, "Sampling", 400)
        thr = f.add("Threshold")
        f.setNumber(thr, "InField", dist)
        f.setNumber(thr, "SizeMin", size)
        f.setNumber(thr, "SizeMax", 4 * size)
        f.setNumber(thr, "DistMin", 0.0)
        f.setNumber(thr, "DistMax", 0.3)
        f.setAsBackgroundMesh(thr)
        for opt in ("Mesh.MeshSizeFromPoints", "Mesh.MeshSizeFromCurvature", "Mesh.MeshSizeExtendFromBoundary"):
            gmsh.option.setNumber(opt, 0)
        gmsh.model.mesh.generate(2)
        n = len(gmsh.model.mesh.getNodes()[0])
        gmsh.write(path)
        return n
    finally:
        gmsh.finalize()


def row(size: float) -> dict:
    """One mesh: build, solve, measure (all ranks; rank 0 returns the row)."""
    from mpi4py import MPI

    from rbc_fem.domain import from_msh
    from rbc_fem.fluid import FlowConditions, FluidSystem, Inflow, Outflow, Wall, parabolic_profile
    from rbc_fem.fluid.forces import BoundaryForce, PointValues
    from rbc_fem.fluid.steady import SteadyNavierStokes
    from rbc_fem.params import FluidParameters

    comm = MPI.COMM_WORLD
    t0, cpu0 = time.perf_counter(), time.process_time()
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "cylinder.msh")
        path = comm.bcast(path if comm.rank == 0 else None)
        if comm.rank == 0:
            write_mesh(path, size)
        comm.barrier()
        dom = from_msh(path, unit="um", comm=comm)
        comm.barrier()
    t_mesh = time.perf_counter() - t0
    flow = FlowConditions(walls=[Wall(("walls", "cylinder"))],
                          inflows=[Inflow(("inflow",), parabolic_profile(0, 1, 0.0, H_CH * 1e-6, U_M, 2))],
                          outflows=[Outflow(("outflow",))])
    s = FluidSystem(dom, FluidParameters(rho=RHO, mu=MU), flow)
    t_system = time.perf_counter() - t0 - t_mesh
    cpu_setup = time.process_time() - cpu0
    c1, cpu1 = time.perf_counter(), time.process_time()
    solver = SteadyNavierStokes(s)
    u, p, info = solver.solve()
    t_solve, cpu_solve = time.perf_counter() - c1, time.process_time() - cpu1
    cyl = BoundaryForce(s, "cylinder", torque_about_um=(XC, YC))
    scale = 2.0 / (RHO * U_BAR**2 * D)
    fr, fs = cyl.residual(u, p), cyl.surface(u, p)
    pv = PointValues(s, np.array([[XC - R - 1e-12, YC], [XC + R + 1e-12, YC]]) * 1e-6)
    pa, pb = pv.pressure(p)
    peak = comm.allreduce(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, op=MPI.MAX)
    return {
        "size_um": size, "ranks": comm.size, "velocity_unknowns": s.Ru.n_reduced_global,
        "pressure_unknowns": s.Rp.n_reduced_global, "h_cyl_um": size / 2,
        "newton_its": info.iterations, "residuals": info.residuals,
        "t_mesh_s": t_mesh, "t_system_s": t_system, "t_solve_s": t_solve, "peak_mib": peak,
        "cpu_setup_s": comm.allreduce(cpu_setup, op=MPI.MAX), "cpu_solve_s": comm.allreduce(cpu_solve, op=MPI.MAX),
        "c_D": fr.force[0] * scale, "c_L": fr.force[1] * scale,
        "c_D_surface": fs.force[0] * scale, "c_L_surface": fs.force[1] * scale,
        "dp": float(pa - pb), "divergence": info.divergence,
    }


def march_row(size: float, routes: list[str], steps_per_flow_time: float, tol: float, max_steps: int) -> dict:
    """One mesh: the steady solve, then the Lie splitting marched to steady state by each route."""
    from mpi4py import MPI

    from rbc_fem._dolfinx import PETSc
    from rbc_fem.domain import from_msh
    from rbc_fem.fluid import FlowConditions, FluidSystem, Inflow, LieSplitting, Outflow, Wall, parabolic_profile
    from rbc_fem.fluid.forces import BoundaryForce, PointValues
    from rbc_fem.fluid.steady import SteadyNavierStokes
    from rbc_fem.params import FluidParameters

    comm = MPI.COMM_WORLD
    with tempfile.TemporaryDirectory() as tmp:
        path = comm.bcast(os.path.join(tmp, "cylinder.msh") if comm.rank == 0 else None)
        if comm.rank == 0:
            write_mesh(path, size)
        comm.barrier()
        dom = from_msh(path, unit="um", comm=comm)
        comm.barrier()
    flow = FlowConditions(walls=[Wall(("walls", "cylinder"))],
                          inflows=[Inflow(("inflow",), parabolic_profile(0, 1, 0.0, H_CH * 1e-6, U_M, 2))],
                          outflows=[Outflow(("outflow",))])
    s = FluidSystem(dom, FluidParameters(rho=RHO, mu=MU), flow)
    cyl = BoundaryForce(s, "cylinder", torque_about_um=(XC, YC))
    pv = PointValues(s, np.array([[XC - R - 1e-12, YC], [XC + R + 1e-12, YC]]) * 1e-6)
    scale = 2.0 / (RHO * U_BAR**2 * D)

    def measure(u, p) -> dict:
        f = cyl.residual(u, p).force * scale
        pa, pb = pv.pressure(p)
        return {"c_D": float(f[0]), "c_L": float(f[1]), "dp": float(pa - pb)}

    u_s, p_s, _ = SteadyNavierStokes(s).solve()
    steady = measure(u_s, p_s)
    u_stokes = SteadyNavierStokes(s, method="stokes").solve()[0].getArray(readonly=True).copy()
    dt = D / (steps_per_flow_time * U_BAR)
    out = {"size_um": size, "velocity_unknowns": s.Ru.n_reduced_global, "dt_s": dt,
           "steps_per_flow_time": steps_per_flow_time, "steady": steady, "march": []}
    for route in routes:
        pressure, convection = route.split(":")
        c0, cpu0 = time.perf_counter(), time.process_time()
        ls = LieSplitting(s, dt, pressure=pressure, convection=convection)
        ls.u.array[:] = u_stokes
        prev = ls.u.copy()
        change = np.inf
        while ls.n < max_steps:
            ls.u.copy(prev)
            ls.step()
            prev.axpy(-1.0, ls.u)
            change = prev.norm(PETSc.NormType.INFINITY) / ls.u.norm(PETSc.NormType.INFINITY)
            if change < tol:
                break
        m = measure(ls.u, ls.p)
        m.update({"route": route, "steps": ls.n, "last_change": float(change),
                  "wall_s": time.perf_counter() - c0, "cpu_s": comm.allreduce(time.process_time() - cpu0, op=MPI.MAX)})
        for k in ("c_D", "c_L", "dp"):
            m["err_" + k] = (m[k] - steady[k]) / steady[k]
        out["march"].append(m)
        if comm.rank == 0:
            print(f"  {route}: {ls.n} steps, change {change:.1e}, c_D {m['c_D']:.6f} ({m['err_c_D']:+.2e}), "
                  f"c_L {m['c_L']:.6f} ({m['err_c_L']:+.2e}), dp {m['err_dp']:+.2e}", file=sys.stderr, flush=True)
    return out


def march_table(rows: list[dict]) -> str:
    head = ("| size at cylinder (µm, T_2h) | velocity unknowns | steps / (D/Ū) | route (pressure:convection) | steps "
            "| last change | wall s (CPU s) | c_D | vs steady | c_L | vs steady | Δp | vs steady |")
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for r in rows:
        st = r["steady"]
        lines.append(f"| {r['size_um']:g} | {r['velocity_unknowns']} | {r['steps_per_flow_time']:g} | steady solve | "
                     f"| | | {st['c_D']:.6f} | | {st['c_L']:.6f} | | {st['dp']:.6f} | |")
        for m in r["march"]:
            lines.append(f"| | | | {m['route']} | {m['steps']} | {m['last_change']:.1e} | {m['wall_s']:.0f} ({m['cpu_s']:.0f}) "
                         f"| {m['c_D']:.6f} | {m['err_c_D']:+.2e} | {m['c_L']:.6f} | {m['err_c_L']:+.2e} "
                         f"| {m['dp']:.6f} | {m['err_dp']:+.2e} |")
    return "\n".join(lines)


def dlm_row(h_um: float, yc: float = YC) -> dict:
    """The same flow on the uniform lattice with the cylinder as a DLM obstacle (§2.3.6): the
    multipliers join the steady Newton solve as a third block; the force of the fluid on the cylinder
    is -Σλ (:meth:`PointConstraints.hydrodynamic`). h must make 0.41 / (2h) and 2.2 / (2h) whole."""
    from mpi4py import MPI

    from rbc_fem.domain import rectangle
    from rbc_fem.fluid import FlowConditions, FluidSystem, Inflow, Outflow, Wall, parabolic_profile
    from rbc_fem.fluid.dlm import PointConstraints
    from rbc_fem.fluid.forces import PointValues
    from rbc_fem.fluid.obstacles import Disc
    from rbc_fem.fluid.steady import SteadyNavierStokes
    from rbc_fem.params import FluidParameters

    comm = MPI.COMM_WORLD
    t0, cpu0 = time.perf_counter(), time.process_time()
    dom = rectangle(L_CH, H_CH, h_um, comm=comm)
    flow = FlowConditions(walls=[Wall(("ymin", "ymax"))],
                          inflows=[Inflow(("xmin",), parabolic_profile(0, 1, 0.0, H_CH * 1e-6, U_M, 2))],
                          outflows=[Outflow(("xmax",))])
    s = FluidSystem(dom, FluidParameters(rho=RHO, mu=MU), flow)
    pc = PointConstraints(s, Disc((XC, yc), R))
    t_setup, cpu_setup = time.perf_counter() - t0, time.process_time() - cpu0
    c1, cpu1 = time.perf_counter(), time.process_time()
    u, p, info = SteadyNavierStokes(s, constraints=pc).solve()
    t_solve, cpu_solve = time.perf_counter() - c1, time.process_time() - cpu1
    F = pc.hydrodynamic(None)[0][0]
    scale = 2.0 / (RHO * U_BAR**2 * D)
    pa, pb = PointValues(s, np.array([[XC - R, yc], [XC + R, yc]]) * 1e-6).pressure(p)
    peak = comm.allreduce(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, op=MPI.MAX)
    return {"h_um": h_um, "yc_um": yc, "D_over_h": 2 * R / h_um, "velocity_unknowns": s.Ru.n_reduced_global,
            "points": pc.n_global, "newton_its": info.iterations, "t_setup_s": t_setup, "t_solve_s": t_solve,
            "cpu_setup_s": comm.allreduce(cpu_setup, op=MPI.MAX), "cpu_solve_s": comm.allreduce(cpu_solve, op=MPI.MAX),
            "peak_mib": peak, "c_D": F[0] * scale, "c_L": F[1] * scale, "dp": float(pa - pb),
            "slip": pc.max_violation(u) / U_BAR}


def dlm_march_row(h_um: float, routes: list[str], steps_per_flow_time: float, tol: float, max_steps: int) -> dict:
    """The lattice with the DLM cylinder: the steady Newton solve with the multipliers, then the Lie
    splitting marched from the steady Stokes flow by each route PRESSURE:CONVECTION[:held] (held:
    ``constrained_projection=True``). c_D, c_L from -Σ(λ + μ) (μ: the projection's multipliers);
    slip = max |u(x_i)| / Ū of the end-of-step velocity and of its projection u^{n+1/3}."""
    from mpi4py import MPI

    from rbc_fem._dolfinx import PETSc
    from rbc_fem.domain import rectangle
    from rbc_fem.fluid import FlowConditions, FluidSystem, Inflow, LieSplitting, Outflow, Wall, parabolic_profile
    from rbc_fem.fluid.dlm import PointConstraints
    from rbc_fem.fluid.obstacles import Disc
    from rbc_fem.fluid.steady import SteadyNavierStokes
    from rbc_fem.params import FluidParameters

    comm = MPI.COMM_WORLD
    dom = rectangle(L_CH, H_CH, h_um, comm=comm)
    flow = FlowConditions(walls=[Wall(("ymin", "ymax"))],
                          inflows=[Inflow(("xmin",), parabolic_profile(0, 1, 0.0, H_CH * 1e-6, U_M, 2))],
                          outflows=[Outflow(("xmax",))])
    s = FluidSystem(dom, FluidParameters(rho=RHO, mu=MU), flow)
    disc = Disc((XC, YC), R)
    scale = 2.0 / (RHO * U_BAR**2 * D)
    pc = PointConstraints(s, disc)
    SteadyNavierStokes(s, constraints=pc).solve()
    F = pc.hydrodynamic(None)[0][0] * scale
    steady = {"c_D": float(F[0]), "c_L": float(F[1])}
    u_stokes = SteadyNavierStokes(s, method="stokes", constraints=PointConstraints(s, disc)).solve()[0]
    u_stokes = u_stokes.getArray(readonly=True).copy()
    dt = D / (steps_per_flow_time * U_BAR)
    out = {"h_um": h_um, "D_over_h": 2 * R / h_um, "velocity_unknowns": s.Ru.n_reduced_global, "dt_s": dt,
           "steps_per_flow_time": steps_per_flow_time, "steady": steady, "march": []}
    for route in routes:
        pressure, convection, *held = route.split(":")
        c0, cpu0 = time.perf_counter(), time.process_time()
        c = PointConstraints(s, disc)
        ls = LieSplitting(s, dt, pressure=pressure, convection=convection, constraints=c,
                          constrained_projection=bool(held))
        ls.u.array[:] = u_stokes
        prev, third = ls.u.copy(), ls.u.copy()
        change = np.inf
        while ls.n < max_steps:
            ls.u.copy(prev)
            ls.step()
            prev.axpy(-1.0, ls.u)
            change = prev.norm(PETSc.NormType.INFINITY) / ls.u.norm(PETSc.NormType.INFINITY)
            if change < tol:
                break
        ls.u.copy(third)
        ls.projection(third, ls.t, accumulate=False)
        lam = c.hydrodynamic(None)[0][0]
        mu = comm.allreduce(ls.projection.mu.sum(axis=0)) if held else 0.0
        f = (lam - mu) * scale
        m = {"route": route, "steps": ls.n, "last_change": float(change), "c_D": float(f[0]), "c_L": float(f[1]),
             "slip_end": c.max_violation(ls.u) / U_BAR, "slip_projected": c.max_violation(third) / U_BAR,
             "wall_s": time.perf_counter() - c0, "cpu_s": comm.allreduce(time.process_time() - cpu0, op=MPI.MAX)}
        for k in ("c_D", "c_L"):
            m["err_" + k] = (m[k] - steady[k]) / steady[k]
        out["march"].append(m)
        if comm.rank == 0:
            print(f"  {route}: {ls.n} steps, c_D {m['c_D']:.6f} ({m['err_c_D']:+.2e}), c_L {m['c_L']:.6f} "
                  f"({m['err_c_L']:+.2e}), slip {m['slip_end']:.1e} / {m['slip_projected']:.1e}", file=sys.stderr,
                  flush=True)
    return out


def dlm_march_table(rows: list[dict]) -> str:
    head = ("| h (µm) | D/h | velocity unknowns | route | steps | last change | wall s (CPU s) | c_D (−Σ(λ+μ)) "
            "| vs steady DLM | c_L | vs steady DLM | slip end / Ū | slip u^{n+1/3} / Ū |")
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for r in rows:
        st = r["steady"]
        lines.append(f"| {r['h_um']:g} | {r['D_over_h']:.0f} | {r['velocity_unknowns']} | steady DLM solve | | | "
                     f"| {st['c_D']:.6f} | | {st['c_L']:.6f} | | | |")
        for m in r["march"]:
            lines.append(f"| | | | {m['route']} | {m['steps']} | {m['last_change']:.1e} | {m['wall_s']:.0f} "
                         f"({m['cpu_s']:.0f}) | {m['c_D']:.6f} | {m['err_c_D']:+.2e} | {m['c_L']:.6f} "
                         f"| {m['err_c_L']:+.2e} | {m['slip_end']:.1e} | {m['slip_projected']:.1e} |")
    return "\n".join(lines)


def dlm_table(rows: list[dict]) -> str:
    head = ("| h (µm) | D/h | velocity unknowns | points | Newton its | set-up s (CPU s) | solve s (CPU s) | peak MiB "
            "| c_D (−Σλ) | err | c_L | err | Δp (on ∂ω) | err | max slip / Ū |")
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for r in rows:
        lines.append(
            f"| {r['h_um']:g} | {r['D_over_h']:.0f} | {r['velocity_unknowns']} | {r['points']} | {r['newton_its']} "
            f"| {r['t_setup_s']:.1f} ({r['cpu_setup_s']:.1f}) | {r['t_solve_s']:.1f} ({r['cpu_solve_s']:.1f}) "
            f"| {r['peak_mib']:.0f} | {r['c_D']:.5f} | {(r['c_D'] - REF['c_D']) / REF['c_D']:+.2e} "
            f"| {r['c_L']:.6f} | {(r['c_L'] - REF['c_L']) / REF['c_L']:+.2e} | {r['dp']:.5f} "
            f"| {(r['dp'] - REF['dp']) / REF['dp']:+.2e} | {r['slip']:.1e} |")
    return "\n".join(lines)


def table(rows: list[dict]) -> str:
    """The rows as a Markdown table, then the observed orders of the errors between rows."""
    def err(v, k):
        return (v - REF[k]) / REF[k]

    head = ("| size at cylinder (µm, T_2h) | velocity unknowns | Newton its | set-up s (CPU s) | solve s (CPU s) "
            "| peak MiB | c_D residual | err | c_D surface | err | c_L residual | err | c_L surface | err | Δp | err |")
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for r in rows:
        setup = r["t_mesh_s"] + r["t_system_s"]
        lines.append(
            f"| {r['size_um']:g} | {r['velocity_unknowns']} | {r['newton_its']} | {setup:.1f} ({r['cpu_setup_s']:.1f}) "
            f"| {r['t_solve_s']:.1f} ({r['cpu_solve_s']:.1f}) | {r['peak_mib']:.0f} "
            f"| {r['c_D']:.5f} | {err(r['c_D'], 'c_D'):+.2e} | {r['c_D_surface']:.5f} | {err(r['c_D_surface'], 'c_D'):+.2e} "
            f"| {r['c_L']:.6f} | {err(r['c_L'], 'c_L'):+.2e} | {r['c_L_surface']:.6f} | {err(r['c_L_surface'], 'c_L'):+.2e} "
            f"| {r['dp']:.5f} | {err(r['dp'], 'dp'):+.2e} |")
    lines.append(f"| reference | | | | | | {REF['c_D']} | | | | {REF['c_L']} | | | | {REF['dp']} | |")
    if len(rows) > 1:
        lines.append("")
        lines.append("Observed orders in h between consecutive rows, log(e_i / e_i+1) / log(size_i / size_i+1):")
        for key, ref in (("c_D", "c_D"), ("c_D_surface", "c_D"), ("c_L", "c_L"), ("c_L_surface", "c_L"), ("dp", "dp")):
            e = [abs(err(r[key], ref)) for r in rows]
            o = [np.log(e[i] / e[i + 1]) / np.log(rows[i]["size_um"] / rows[i + 1]["size_um"]) for i in range(len(e) - 1)]
            lines.append(f"- {key}: " + ", ".join(f"{v:.2f}" for v in o))
    return "\n".join(lines)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", type=float, nargs="*", default=DEFAULT_SIZES,
                    help="coarse element sizes at the cylinder (µm), one row each (default %(default)s)")
    ap.add_argument("--dlm-h", type=float, nargs="*", default=[],
                    help="also the lattice with the cylinder as a DLM obstacle at these h (µm; 0.005 = D/20, "
                         "0.0025 = D/40; 0.41/(2h) must be whole)")
    ap.add_argument("--dlm-yc", type=float, default=YC,
                    help="the DLM cylinder's centre height (µm; 0.205 = the mid-line, zero lift by symmetry)")
    ap.add_argument("--march", type=str, nargs="*", default=[],
                    help="march the Lie splitting to steady state on each mesh by these routes, each "
                         "PRESSURE:CONVECTION (pressure dissertation|incremental|rotational, convection "
                         "wave|semi-implicit), instead of the steady-solve rows")
    ap.add_argument("--steps-per-flow-time", type=float, default=40.0, help="Δt = D / (this · Ū) (default 40)")
    ap.add_argument("--march-tol", type=float, default=1e-9,
                    help="stop when max|Δu| / max|u| per step is below this (default 1e-9)")
    ap.add_argument("--march-max", type=int, default=6000, help="at most this many steps per route (default 6000)")
    ap.add_argument("--json", type=str, default=None, help="write the rows to this JSON file")
    ap.add_argument("--row", type=float, default=None, help=argparse.SUPPRESS)  # internal: one row
    ap.add_argument("--dlm-row", type=float, default=None, help=argparse.SUPPRESS)
    ap.add_argument("--march-row", type=float, default=None, help=argparse.SUPPRESS)
    ap.add_argument("--dlm-march-row", type=float, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    from rbc_fem.fluid.projection import PRESSURE_SCHEMES
    from rbc_fem.fluid.splitting import CONVECTION_SCHEMES

    for route in args.march:
        pr, cv, *held = route.split(":") + [""]
        if pr not in PRESSURE_SCHEMES or cv not in CONVECTION_SCHEMES or held[:-1] not in ([], ["held"]):
            ap.error(f"--march {route!r}: expected PRESSURE:CONVECTION (or PRESSURE:CONVECTION:held, DLM rows "
                     f"only) with PRESSURE in {PRESSURE_SCHEMES} and CONVECTION in {CONVECTION_SCHEMES}")
    if args.march_row is not None or args.dlm_march_row is not None:
        march = march_row if args.march_row is not None else dlm_march_row
        value = args.march_row if args.march_row is not None else args.dlm_march_row
        r = march(value, args.march, args.steps_per_flow_time, args.march_tol, args.march_max)
        from mpi4py import MPI

        if MPI.COMM_WORLD.rank == 0:
            print("ROW " + json.dumps(r), flush=True)
        return
    if any(not (0 < v < 0.1) for v in args.sizes):
        ap.error(f"--sizes {args.sizes}: each must be in (0, 0.1) µm")
    if args.row is not None or args.dlm_row is not None:
        r = row(args.row) if args.row is not None else dlm_row(args.dlm_row, args.dlm_yc)
        from mpi4py import MPI

        if MPI.COMM_WORLD.rank == 0:
            print("ROW " + json.dumps(r), flush=True)
        return
    from mpi4py import MPI

    comm = MPI.COMM_WORLD
    def run(flag: str, value: float, fn) -> dict:
        if comm.size > 1:  # under mpiexec: the rows run here (peak memory then cumulative)
            return fn(value)
        out = subprocess.run([sys.executable, __file__, flag, str(value), "--dlm-yc", str(args.dlm_yc)],
                             capture_output=True, text=True,
                             env=dict(os.environ, PYTHONPATH=str(ROOT)))
        line = [ln for ln in out.stdout.splitlines() if ln.startswith("ROW ")]
        if out.returncode != 0 or not line:
            sys.exit(f"row {flag} {value} failed ({out.returncode}):\n{out.stdout}\n{out.stderr}")
        r = json.loads(line[-1][4:])
        print(f"{flag} {value:g}: {r['velocity_unknowns']} velocity unknowns, solve {r['t_solve_s']:.1f} s, "
              f"c_D {r['c_D']:.5f}", flush=True)
        return r

    if args.march:
        extra = ["--march", *args.march, "--steps-per-flow-time", str(args.steps_per_flow_time),
                 "--march-tol", str(args.march_tol), "--march-max", str(args.march_max)]
        def one(flag: str, value: float, fn) -> dict:
            if comm.size > 1:
                return fn(value, args.march, args.steps_per_flow_time, args.march_tol, args.march_max)
            out = subprocess.run([sys.executable, __file__, flag, str(value), *extra], stdout=subprocess.PIPE,
                                 text=True, env=dict(os.environ, PYTHONPATH=str(ROOT)))
            line = [ln for ln in out.stdout.splitlines() if ln.startswith("ROW ")]
            if out.returncode != 0 or not line:
                sys.exit(f"march row {flag} {value} failed ({out.returncode}):\n{out.stdout}")
            return json.loads(line[-1][4:])

        rows = [one("--march-row", size, march_row) for size in args.sizes]
        dlm_rows = [one("--dlm-march-row", h, dlm_march_row) for h in args.dlm_h]
        if comm.rank == 0:
            if rows:
                print(march_table(rows))
            if dlm_rows:
                print("\nDLM on the lattice, marched:\n" + dlm_march_table(dlm_rows))
            if args.json:
                Path(args.json).write_text(json.dumps({"march": rows, "dlm_march": dlm_rows}, indent=1))
        return
    rows = [run("--row", size, row) for size in args.sizes]
    dlm_rows = [run("--dlm-row", h, lambda v: dlm_row(v, args.dlm_yc)) for h in args.dlm_h]
    if comm.rank == 0:
        if rows:
            print(table(rows))
        if dlm_rows:
            print("\nDLM on the lattice (steady Newton with the multipliers):\n" + dlm_table(dlm_rows))
        if args.json:
            Path(args.json).write_text(json.dumps({"bodyfitted": rows, "dlm": dlm_rows}, indent=1))


if __name__ == "__main__":
    main()
