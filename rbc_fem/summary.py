"""The run summary (``summary.json``): what ran, what it cost, and what came out.

The scene and its effects, Δt and why, timings and peak memory, the fluid's final measures, the
error against an exact solution where a fluid-only scene has one, and the cell's part from its
model (:meth:`rbc_fem.cells.base.CellModel.summary`) with the semi-implicit solve's route and costs.
"""

from __future__ import annotations

import math
import resource

import numpy as np

from ._dolfinx import MPI
from .fluid.base import NamesItsSolvers

__all__ = ["run_summary", "cell_summary", "jsonable"]


def jsonable(result):
    """A dataclass (nested ones too, e.g. the swing extrema of a motion), dict, array or tuple as
    JSON values: arrays and tuples as lists, non-finite floats as null."""
    from dataclasses import asdict, is_dataclass

    if is_dataclass(result):
        result = asdict(result)
    if isinstance(result, dict):
        return {k: jsonable(v) for k, v in result.items()}
    if isinstance(result, np.ndarray):
        return jsonable(result.tolist())
    if isinstance(result, (tuple, list)):
        return [jsonable(v) for v in result]
    if isinstance(result, (float, np.floating)):
        return float(result) if math.isfinite(result) else None
    if isinstance(result, np.integer):
        return int(result)
    return result


def cell_summary(sim, rows: list[dict]) -> dict:
    """The cell's part: the coupling, the model's summary of the history, the semi-implicit costs."""
    cl = sim.cell
    s = {"coupling": type(cl).__name__, **sim.cell_model.summary(rows),
         "marked_particle": sim.marked, "reference_X": sim.X0.tolist()}
    costs = cl.costs()
    if costs:  # the semi-implicit coupling: its route and costs
        s["implicit"] = costs
    return s


def run_summary(sim, out, n_steps: int, loop: float, wall: float) -> dict:
    """The summary of a run of ``n_steps`` steps (``loop``: the time loop's wall time, ``wall``: the whole run's)."""
    system, flow, scene = sim.system, sim.flow, sim.scene
    s = {
        "scene": scene.name, "description": scene.description, "profile": scene.profile,
        "profile_changed": scene.changed, "domain": system.domain.description, "ranks": sim.comm.size,
        "velocity_unknowns": system.Ru.n_reduced_global, "pressure_unknowns": system.Rp.n_reduced_global,
        "flow": {"kind": flow.kind, "shear_rate_1_per_s": flow.shear_rate, "wall_speed_m_per_s": flow.wall_speed,
                 "u_max_m_per_s": flow.u_max, "pressure_gradient_Pa_per_m": flow.pressure_gradient,
                 "capillary_number": flow.capillary_number, "reynolds": flow.reynolds},
        "effects": {k: {"on": e.on, "reason": e.reason} for k, e in sim.effects.items()},
        "dt_s": sim.dt, "dt_reason": sim.dt_reason, "steps": n_steps, "step": sim.n, "t_end_s": sim.t,
        "setup_s": sim.setup_s,
        "ms_per_step": 1e3 * loop / max(n_steps, 1), "wall_s": wall,
        # the largest resident set of any rank so far (ru_maxrss: KiB on Linux)
        "peak_rss_mib": sim.comm.allreduce(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, op=MPI.MAX),
        "max_speed_m_per_s": sim.max_speed(), "divergence": system.divergence_norm(sim.fluid.u),
        "kinetic_energy": system.kinetic_energy(sim.fluid.u), "output": str(out),
        "substeps_s": dict(sim.fluid.timings),
    }
    if isinstance(sim.fluid, NamesItsSolvers):
        s["fluid_solvers"] = sim.fluid.linear_solvers()
    ref = _reference(sim)
    if ref is not None:
        from .fluid.spaces import owned_dof_coordinates

        d, comm = system.d, sim.comm
        full = system.to_function(sim.fluid.u)
        x = owned_dof_coordinates(system.V)
        ux = full.x.array[: x.shape[0] * d].reshape(-1, d)[:, sim.geometry.flow_axis]
        exact = ref(x.T, sim.t)
        err = comm.allreduce(float(np.abs(ux - exact).max(initial=0.0)), op=MPI.MAX)
        scale = comm.allreduce(float(np.abs(exact).max(initial=0.0)), op=MPI.MAX)
        s["reference_max_error_relative"] = err / scale if scale else err
    return s


def _reference(sim):
    """The exact (or series) solution of a fluid-only scene from its flow geometry
    (:meth:`rbc_fem.fluid.flows.FlowGeometry.exact`), or None."""
    if sim.cell is not None or sim.constraints is not None:
        return None
    f, fp = sim.flow, sim.fluid_params
    drive = {"shear": {"wall_speed": f.wall_speed},
             "poiseuille": {"u_max": f.u_max, "pressure_gradient": f.pressure_gradient}}.get(f.kind, {})
    return sim.geometry.exact(f.kind, sim.scene["flow"]["initial"] == "rest", mu=fp.mu, rho=fp.rho,
                              schedule=sim.schedule, **drive)
