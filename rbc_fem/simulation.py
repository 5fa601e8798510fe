"""Run a scene: build the domain and the fluid solver from it, advance, write outputs, summarise."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from ._dolfinx import MPI
from .domain import box, rectangle
from .fluid import BodyForce, FlowConditions, FluidSystem, GoAndStop, LieSplitting, Wall
from .fluid.exact import couette, poiseuille_startup
from .io.xdmf import FluidWriter
from .params import FluidParameters
from .scene import Scene

__all__ = ["build_fluid", "run_scene", "fresh_folder"]


def build_fluid(scene: Scene, comm=MPI.COMM_WORLD):
    """Domain, fluid parameters, flow conditions and a reference profile from a scene."""
    d, f = scene["domain"], scene["flow"]
    dom = (rectangle(*d["size_um"], d["h_um"], comm=comm) if d["kind"] == "rectangle"
           else box(d["size_um"], d["h_um"], comm=comm))
    fluid = FluidParameters(scene["fluid"]["rho"], scene["fluid"]["mu"])
    dim = dom.gdim
    y0, y1 = dom.lower[1], dom.upper[1]
    W = y1 - y0
    periodic = (0,) if dim == 2 else (0, 2)
    walls, forces, reference = [], [], None
    if f["kind"] == "shear":
        u_wall = f["shear_rate"] * W / 2
        schedule = GoAndStop(f["t_stop"]) if f["t_stop"] else None
        kw = {"schedule": schedule} if schedule else {}
        walls = [Wall(("ymax",), [u_wall] + [0.0] * (dim - 1), **kw),
                 Wall(("ymin",), [-u_wall] + [0.0] * (dim - 1), **kw)]
        reference = lambda y, t: couette(y, y0, y1, -u_wall, u_wall)  # noqa: E731 (steady state)
    else:
        walls = [Wall(("ymin", "ymax"))]
        if f["kind"] == "poiseuille":
            G = 8 * fluid.mu * f["u_max"] / W**2
            forces = [BodyForce([G] + [0.0] * (dim - 1))]
            if dim == 2:
                reference = lambda y, t: poiseuille_startup(y, t, y0, y1, G, fluid.mu, fluid.rho)  # noqa: E731
    return dom, fluid, FlowConditions(periodic=periodic, walls=walls, body_forces=forces), reference


def build_cell(scene: Scene, fluid: LieSplitting):
    """The immersed cell of a scene (None without a [cell] section): rest shape, model, coupling."""
    c = scene["cell"]
    if c is None:
        return None
    from .ib.explicit import ExplicitIB
    from .ib.implicit import SemiImplicitIB
    from .membrane import Ring2DParameters, get_rest_shape

    rest = get_rest_shape(Ring2DParameters(alpha=float(c["alpha"]), N=int(c["n_particles"])),
                          swelling_ratio=float(c["swelling_ratio"]))
    a = np.radians(c["angle_deg"])
    rot = np.array([[np.cos(a), np.sin(a)], [-np.sin(a), np.cos(a)]])
    X0 = rest.X @ rot + np.asarray(c["center_um"], dtype=float) * 1e-6
    if c["coupling"] == "explicit":
        return ExplicitIB(fluid, rest.model(), X0, midpoint=c["midpoint"])
    return SemiImplicitIB(fluid, rest.model(), X0)


def _cell_record(cell, t):
    from .analysis import inclination_angle

    m, X = cell.membrane, cell.X
    if not hasattr(cell, "_area0"):
        cell._area0, cell._perim0 = m.area(X), m.perimeter(X)
    return [t, float(np.degrees(inclination_angle(X))), m.area(X) / cell._area0 - 1, m.perimeter(X) / cell._perim0 - 1]


def _cell_summary(cell, history):
    h = np.array(history)
    from .analysis import rotation_periods

    periods = rotation_periods(h[:, 0], np.radians(h[:, 1]))
    return {"coupling": type(cell).__name__, "final_inclination_deg": float(h[-1, 1]),
            "max_area_error": float(np.abs(h[:, 2]).max()), "max_perimeter_error": float(np.abs(h[:, 3]).max()),
            "tumbling_periods_s": periods.tolist()}


def fresh_folder(folder: Path, comm=MPI.COMM_WORLD) -> Path:
    """``folder`` if it is new or empty, else ``folder-2``, ``folder-3``, ...: outputs of earlier
    runs are never overwritten."""
    cand = folder
    k = 1
    while cand.exists() and any(cand.iterdir()):
        k += 1
        cand = folder.with_name(f"{folder.name}-{k}")
    return Path(comm.bcast(str(cand), root=0))


def run_scene(scene: Scene, out: Path, comm=MPI.COMM_WORLD, steps: int | None = None,
              progress: bool = True) -> dict:
    """Run a fluid scene; returns (and writes ``summary.json``) the run summary."""
    t_start = time.perf_counter()
    dom, fluid, flow, reference = build_fluid(scene, comm)
    num = scene["numerics"]
    system = FluidSystem(dom, fluid, flow, consistent_mass=num["mass"] == "consistent")
    dt, t_end = scene["time"]["dt"], scene["time"]["t_end"]
    n_steps = steps if steps is not None else int(round(t_end / dt))
    solver = LieSplitting(system, dt, projection=num["projection"], advection=num["advection"])
    cell = build_cell(scene, solver)
    out = fresh_folder(Path(out), comm)
    every = scene["output"]["every"]
    writer = FluidWriter(system, out) if scene["output"]["xdmf"] else None
    mwriter = None
    if cell is not None:
        from .io.membrane_xdmf import MembraneWriter

        mwriter = MembraneWriter(out / "membrane.xdmf", MembraneWriter.ring_cells(cell.X.shape[0]), comm)
        history = [_cell_record(cell, 0.0)]
    t_setup = time.perf_counter() - t_start
    bar = None
    if progress and comm.rank == 0:
        from tqdm import tqdm

        import sys

        bar = tqdm(total=n_steps, unit="step", desc=scene.name, dynamic_ncols=True, mininterval=0.5,
                   disable=not sys.stderr.isatty())
    try:
        if writer:
            writer.write(0.0, solver.u, solver.p)
        if mwriter:
            mwriter.write(0.0, cell.X, force=cell.F, velocity=cell.U)
        t_loop = time.perf_counter()
        for n in range(1, n_steps + 1):
            (cell or solver).step()
            if n % every == 0 or n == n_steps:
                if writer:
                    writer.write(solver.t, solver.u, solver.p)
                if mwriter:
                    mwriter.write(solver.t, cell.X, force=cell.F, velocity=cell.U)
                    history.append(_cell_record(cell, solver.t))
            if bar is not None:
                bar.update(1)
                if n % 20 == 0:
                    bar.set_postfix_str(f"t = {solver.t * 1e3:.4g} ms")
        loop = time.perf_counter() - t_loop
    finally:
        if bar is not None:
            bar.close()
        if writer:
            writer.close()
    summary = _summary(scene, system, solver, reference if cell is None else None, n_steps, loop, t_setup, out)
    if cell is not None:
        summary["cell"] = _cell_summary(cell, history)
        if comm.rank == 0:
            np.savetxt(out / "cell_history.csv", np.array(history), delimiter=",",
                       header="t_s,inclination_deg,area_error,perimeter_error", comments="")
    if comm.rank == 0:
        (out / "summary.json").write_text(json.dumps(summary, indent=2))
    return summary


def _summary(scene, system, solver, reference, n_steps, loop, t_setup, out) -> dict:
    d = system.d
    u = solver.u.getArray(readonly=True).reshape(-1, d)
    comm = system.comm
    umax = comm.allreduce(float(np.abs(u[:, 0]).max(initial=0.0)), op=MPI.MAX)
    s = {
        "scene": scene.name, "domain": system.domain.description, "ranks": comm.size,
        "velocity_unknowns": system.Ru.n_reduced_global, "pressure_unknowns": system.Rp.n_reduced_global,
        "steps": n_steps, "t_end_s": solver.t, "setup_s": t_setup, "ms_per_step": 1e3 * loop / max(n_steps, 1),
        "max_ux_m_per_s": umax, "divergence": system.divergence_norm(solver.u),
        "kinetic_energy": system.kinetic_energy(solver.u), "output": str(out),
        "substeps_s": dict(solver.timings),
    }
    if reference is not None:
        from .fluid.spaces import owned_dof_coordinates

        # compare on the owned reduced nodes: masters carry their own coordinates
        full = system.to_function(solver.u)
        x = owned_dof_coordinates(system.V)
        n_own = x.shape[0]
        ux = full.x.array[: n_own * d].reshape(-1, d)[:, 0]
        ref = reference(x[:, 1], solver.t)
        err = comm.allreduce(float(np.abs(ux - ref).max(initial=0.0)), op=MPI.MAX)
        scale = comm.allreduce(float(np.abs(ref).max(initial=0.0)), op=MPI.MAX)
        s["reference_max_error_relative"] = err / scale if scale else err
    return s
