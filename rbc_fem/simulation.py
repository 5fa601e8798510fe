"""A scene, built: the domain, the fluid, the obstacles and the cell it calls for, and the run.

:class:`Simulation` composes only the operators of :func:`rbc_fem.effects.plan_effects`;
:func:`run_scene` advances it with outputs (fluid and membrane XDMF, a diagnostics CSV, a run
summary, plots, checkpoints) and the run-time :mod:`guard <rbc_fem.guard>`. Checkpoints hold the
complete state (fluid velocity and pressure, membrane positions, velocities and forces, the
semi-implicit coupling's lagged preconditioner, obstacle multipliers), so a run restarted from one
continues bit for bit on the same number of ranks (to round-off where several ranks share a MUMPS
factorisation, which is not reproducible from run to run).
"""

from __future__ import annotations

import csv
import json
import math
import resource
import sys
import time
from pathlib import Path

import numpy as np

from ._dolfinx import MPI
from .domain import box, rectangle
from .effects import ImposedFlow, describe_flow, format_effects, imposed_flow, plan_effects
from .fluid import BodyForce, FlowConditions, FluidSystem, GoAndStop, LieSplitting, Wall
from .analysis.diagnostics import dimple_particle
from .fluid.exact import couette, couette_startup, poiseuille_startup
from .params import FluidParameters
from .scene import Scene, SceneError, default_value

__all__ = ["Simulation", "run_scene", "fresh_folder", "build_domain", "flow_conditions"]

UM = 1e-6


# scene keys a restart may change: how long it runs, what it writes, what it checks
RESTART_MAY_CHANGE = ("description", "profile", "time.t_end", "output.", "guard.")


def _scene_json(scene: Scene) -> str:
    return json.dumps(scene.values, sort_keys=True, default=str)


def _flat(values, prefix="") -> dict:
    if isinstance(values, dict):
        out = {}
        for k, v in values.items():
            out.update(_flat(v, f"{prefix}{k}." if k else prefix))
        return out or {prefix.rstrip("."): None}
    return {prefix.rstrip("."): values}


def _check_same_scene(path: Path, written: dict, scene: Scene) -> None:
    """A strict restart continues the run that wrote the checkpoint: the scene may change only
    :data:`RESTART_MAY_CHANGE` (a checkpoint of another scene on the same grid would load)."""
    a, b = _flat(written), _flat(json.loads(_scene_json(scene)))
    for x, y in ((a, b), (b, a)):  # an optional section ([cell]) given on one side only
        for k in [k for k, v in x.items() if v is None and any(j.startswith(k + ".") for j in y)]:
            for j in [j for j in y if j.startswith(k + ".")]:
                del y[j]
            y[k] = "[table]"

    def same(k):
        if k not in b:  # a key this version no longer has
            return True
        if k not in a:  # a key added since the checkpoint was written: its default is what that run had
            known, default = default_value(k)
            return known and json.loads(json.dumps(default, default=str)) == b[k]
        return a[k] == b[k]

    differ = [k for k in sorted(set(a) | set(b)) if not same(k)
              and not any(k == m or k.startswith(m) for m in RESTART_MAY_CHANGE)]
    if differ:
        shown = "; ".join(f"{k} = {a.get(k, '(absent)')!r} there, {b.get(k, '(absent)')!r} here" for k in differ[:5])
        raise SceneError(f"--restart {str(path)!r} was written by another scene: {shown}"
                         + (f" (and {len(differ) - 5} more)" if len(differ) > 5 else "")
                         + "; a restart may change only " + ", ".join(RESTART_MAY_CHANGE))


def build_domain(scene: Scene, comm=MPI.COMM_WORLD):
    """The lattice domain of ``[domain]``: walls at y = 0 and y = W, periodic in x (and z)."""
    d = scene["domain"]
    if d["kind"] == "rectangle":
        return rectangle(*d["size_um"], d["h_um"], comm=comm)
    return box(d["size_um"], d["h_um"], comm=comm)


def flow_conditions(dim: int, flow: ImposedFlow, effects, t_stop: float | None = None) -> FlowConditions:
    """Walls, periodicity and body forces of the imposed flow: moving-wall data only for shear,
    a body force only when pressure driven."""
    periodic = (0,) if dim == 2 else (0, 2)
    zero = [0.0] * (dim - 1)
    if effects["moving_walls"].on:
        kw = {"schedule": GoAndStop(t_stop)} if effects["go_and_stop"].on else {}
        walls = [Wall(("ymax",), [flow.wall_speed] + zero, **kw), Wall(("ymin",), [-flow.wall_speed] + zero, **kw)]
    else:
        walls = [Wall(("ymin", "ymax"))]
    forces = [BodyForce([flow.pressure_gradient] + zero)] if effects["body_force"].on else []
    return FlowConditions(periodic=periodic, walls=walls, body_forces=forces)


def steady_velocity(flow: ImposedFlow, dim: int):
    """The imposed steady flow as a callable x -> (d, n) (walls at y = 0, W)."""
    W = flow.width

    def f(x):
        v = np.zeros((dim, x.shape[1]))
        if flow.kind == "shear":
            v[0] = flow.shear_rate * (x[1] - W / 2)
        elif flow.kind == "poiseuille":
            v[0] = 4.0 * flow.u_max * x[1] * (W - x[1]) / W**2
        return v

    return f


class Simulation:
    """The operators a scene calls for, built once; ``step()`` advances one Δt."""

    def __init__(self, scene: Scene, comm=MPI.COMM_WORLD):
        t0 = time.perf_counter()
        self.scene, self.comm = scene, comm
        self.effects = plan_effects(scene)
        self.flow = imposed_flow(scene)
        fl, num, c = scene["fluid"], scene["numerics"], scene["cell"]
        self.fluid_params = FluidParameters(fl["rho"], fl["mu"])
        self.domain = build_domain(scene, comm)
        dim = self.domain.gdim
        self.conditions = flow_conditions(dim, self.flow, self.effects, scene["flow"]["t_stop"])
        self.system = FluidSystem(self.domain, self.fluid_params, self.conditions,
                                  consistent_mass=num["mass"] == "consistent")
        self.constraints = self._obstacles() if self.effects["dlm"].on else None
        self.membrane, self.X0, self.marked = self._membrane() if c is not None else (None, None, None)
        self.dt, self.dt_reason = self._time_step()
        self.fluid = self._fluid_step()
        if scene["flow"]["initial"] == "steady" and self.flow.kind != "rest":
            self.fluid.set_velocity(steady_velocity(self.flow, dim))
        self.cell = self._coupling() if c is not None else None
        self.setup_s = time.perf_counter() - t0

    # -- construction --------------------------------------------------------------------------
    def _obstacles(self):
        from .fluid.dlm import Ball, Disc, PointConstraints

        obs = [(Disc if o["kind"] == "disc" else Ball)(o["center_um"], o["radius_um"], name=o["name"] or f"obstacle{i}")
               for i, o in enumerate(self.scene["obstacles"])]
        return PointConstraints(self.system, obs, route=self.scene["numerics"]["dlm_route"])

    def _membrane(self):
        from .membrane import Ring2DParameters, SpringRing2D, circle, get_rest_shape

        c = self.scene["cell"]
        params = Ring2DParameters(k_l=float(c["k_l"]), k_b=float(c["k_b"]), k_s=float(c["k_s"]),
                                  R0=c["radius_um"] * UM, N=int(c["n_particles"]), alpha=float(c["alpha"]))
        rest = get_rest_shape(params.replace(k_s=max(params.k_s, 1e-12)), swelling_ratio=float(c["swelling_ratio"]))
        area = rest.area_target if self.effects["area_penalty"].on else None
        # shape memory only at α > 0: otherwise the uniform natural state, θ⁰ = 0 ((2.7))
        theta0 = rest.theta0 if self.effects["shape_memory"].on else None
        model = SpringRing2D(params, l0=rest.l0, theta0=theta0, area_target=area)
        X = rest.X if c["initial_shape"] == "rest" else circle(params.R0, params.N)
        # "dimple": the centre of a dimple of the rest shape (also when the run starts from a circle)
        marked = dimple_particle(rest.X) if c["marked"] == "dimple" else int(c["marked"])
        a = math.radians(c["angle_deg"])
        rot = np.array([[math.cos(a), math.sin(a)], [-math.sin(a), math.cos(a)]])
        return model, X @ rot + np.asarray(c["center_um"], dtype=float) * UM, marked

    def _fluid_step(self):
        """The Lie splitting (2.37)-(2.40), or the monolithic unsteady-Stokes step (:mod:`.fluid.monolithic`)."""
        num = self.scene["numerics"]
        adv = self.effects["advection"]
        if self.effects["monolithic"].on:
            from .fluid.monolithic import MonolithicStokes

            if adv.on:
                raise SceneError(f"{self.scene.name}: numerics.fluid_step = 'monolithic' has no advection step, but "
                                 f"advection is on ({adv.reason}); accepted: numerics.advection = false, or "
                                 "fluid_step = 'lie'")
            return MonolithicStokes(self.system, self.dt, constraints=self.constraints)
        return LieSplitting(self.system, self.dt, projection=num["projection"], advection=adv.on,
                            uzawa_eps=num["uzawa_eps"], diffusion_rtol=num["diffusion_rtol"],
                            constraints=self.constraints)

    def _time_step(self) -> tuple[float, str]:
        """Δt of the scene, or its a-priori estimate for ``dt = "auto"`` (:mod:`rbc_fem.ib.stability`)."""
        dt = self.scene["time"]["dt"]
        if dt != "auto":
            return float(dt), "time.dt"
        from .ib.stability import auto_time_step

        dt, reason = auto_time_step(self)
        return dt, f"auto: {reason}"

    def _coupling(self):
        from .ib.explicit import ExplicitIB
        from .ib.implicit import SemiImplicitIB

        c = self.scene["cell"]
        if c["coupling"] == "explicit":
            return ExplicitIB(self.fluid, self.membrane, self.X0, midpoint=c["midpoint"])
        return SemiImplicitIB(self.fluid, self.membrane, self.X0, rtol=c["rtol"], solve=c["implicit_solve"],
                              margin=c["block_margin"])

    # -- time stepping ---------------------------------------------------------------------------
    @property
    def t(self) -> float:
        return self.fluid.t

    @property
    def n(self) -> int:
        return self.fluid.n

    def step(self) -> None:
        (self.cell or self.fluid).step()

    # -- state -----------------------------------------------------------------------------------
    def state(self) -> dict[str, np.ndarray]:
        """Everything the next step depends on, as arrays (this rank's part of the fluid): a
        snapshot. The semi-implicit coupling's dense blocks (the held saddle-inverse block, up to
        2048² on the dissertation grid, and the lagged preconditioner) are shared, not copied: the
        coupling replaces them and never writes into them (copying took 3.9 of 77 ms per step
        under the guard's every-step snapshot)."""
        s = {"t": np.array(self.fluid.t), "n": np.array(self.fluid.n), "dt": np.array(self.dt),
             "u": self.fluid.u.getArray(readonly=True).copy(), "p": self.fluid.p.getArray(readonly=True).copy()}
        if self.constraints is not None:
            s["lam"] = np.array(self.constraints.lam, copy=True)
            if getattr(getattr(self.fluid, "diffusion", None), "_lam", None) is not None:
                s["lam_warm"] = np.array(self.fluid.diffusion._lam, copy=True)
        if self.cell is not None:
            cl = self.cell
            s.update(X=cl.X.copy(), U=cl.U.copy(), F=cl.F.copy())
            if hasattr(cl, "_pc"):
                s["pc_inverse"] = np.zeros((0, 0)) if cl._pc.inverse is None else cl._pc.inverse
                s["pc_counters"] = np.array([-1 if cl._since_rebuild is None else cl._since_rebuild, cl._excess,
                                             -1 if cl._fresh_iterations is None else cl._fresh_iterations])
                s["pc_cost"] = np.array(-1.0 if cl._rebuild_cost is None else cl._rebuild_cost)
                if getattr(cl, "_held_dofs", None) is not None:  # the direct solve's block
                    s["held_dofs"], s["held_block"] = cl._held_dofs, cl._held_block
                    s["held_shift"], s["held_centroid"] = cl._held_shift.copy(), cl._held_centroid.copy()
        return s

    def set_state(self, s: dict[str, np.ndarray], strict: bool = True) -> None:
        """Restore :meth:`state`. ``strict=False`` continues under a changed scene (another Δt,
        stopped walls): the fluid velocity, time, step count and membrane are taken over, the
        solver history (lagged preconditioner, multipliers) is rebuilt."""
        if strict and abs(float(s["dt"]) - self.dt) > 1e-15 * self.dt:
            raise SceneError(f"checkpoint: dt = {float(s['dt'])!r} s differs from the scene's dt = {self.dt!r} s")
        u = self.fluid.u
        if s["u"].shape != (u.getLocalSize(),):
            raise SceneError(f"checkpoint: {s['u'].shape[0]} local velocity values on rank {self.comm.rank}, "
                             f"this run has {u.getLocalSize()} (restart with the same scene and number of ranks)")
        u.array[:] = s["u"]
        self.fluid.p.array[:] = s["p"]
        self.fluid.t, self.fluid.n = float(s["t"]), int(s["n"])
        if not strict:
            if self.cell is not None:
                self.cell.X, self.cell.U, self.cell.F = s["X"].copy(), s["U"].copy(), s["F"].copy()
            return
        if self.constraints is not None and "lam" in s:
            self.constraints.lam[...] = s["lam"]
            if "lam_warm" in s:
                self.fluid.diffusion._lam[...] = s["lam_warm"]
        if self.cell is not None:
            cl = self.cell
            cl.X, cl.U, cl.F = s["X"].copy(), s["U"].copy(), s["F"].copy()
            if "pc_inverse" in s:
                inv = s["pc_inverse"]
                cl._pc.inverse = inv.copy() if inv.size else None
                a, b, c = (int(v) for v in s["pc_counters"])
                cl._since_rebuild = None if a < 0 else a
                cl._excess = b
                cl._fresh_iterations = None if c < 0 else c
                cost = float(s["pc_cost"]) if "pc_cost" in s else -1.0
                cl._rebuild_cost = None if cost < 0 else cost
                if "held_dofs" in s:
                    cl._held_dofs, cl._held_block = s["held_dofs"].copy(), s["held_block"].copy()
                    cl._held_shift, cl._held_centroid = s["held_shift"].copy(), s["held_centroid"].copy()

    def checkpoint(self, path: Path) -> Path:
        """Write the state to ``path`` (one .npz with every rank's part; written by rank 0,
        atomically: a temporary file renamed)."""
        parts = self.comm.gather(self.state(), root=0)
        if self.comm.rank == 0:
            flat = {"ranks": np.array(self.comm.size), "scene": np.array(_scene_json(self.scene))}
            for r, part in enumerate(parts):
                flat.update({f"r{r}/{k}": v for k, v in part.items()})
            tmp = path.with_name(path.name + ".tmp.npz")
            np.savez(tmp, **flat)
            tmp.replace(path)
        self.comm.Barrier()
        return path

    def restore(self, path: Path, strict: bool = True) -> None:
        """Continue from a checkpoint written by :meth:`checkpoint` (same scene, same ranks; with
        ``strict=False`` a changed scene on the same domain, see :meth:`set_state`)."""
        path = Path(path)
        if not path.is_file():
            raise SceneError(f"--restart {str(path)!r}: no such checkpoint file")
        with np.load(path) as z:
            ranks = int(z["ranks"])
            if ranks != self.comm.size:
                raise SceneError(f"--restart {str(path)!r}: written by {ranks} rank(s); this run has "
                                 f"{self.comm.size} (restart with mpiexec -n {ranks})")
            if strict and "scene" in z.files:  # (checkpoints before 2026-12-19 hold no scene)
                _check_same_scene(path, json.loads(str(z["scene"])), self.scene)
            prefix = f"r{self.comm.rank}/"
            state = {k[len(prefix):]: z[k] for k in z.files if k.startswith(prefix)}
        if (self.cell is not None) != ("X" in state):
            raise SceneError(f"--restart {str(path)!r}: the checkpoint " + ("holds no cell, this scene has a [cell]"
                             if self.cell is not None else "holds a cell, this scene has no [cell]"))
        self.set_state(state, strict)

    # -- diagnostics -----------------------------------------------------------------------------
    def record(self) -> dict[str, float]:
        """One row of the diagnostics table at the current time (see :mod:`rbc_fem.analysis`)."""
        row = {"step": self.n, "t_s": self.t, "kinetic_energy": self.system.kinetic_energy(self.fluid.u),
               "max_u": self._max_speed()}
        if self.cell is not None:
            from .analysis.diagnostics import CellReference, record_cell

            if not hasattr(self, "_reference"):
                self._reference = CellReference.from_positions(self.membrane, self.X0, self.marked)
            row.update(record_cell(self.membrane, self.cell.X, self.t, self._reference))
            if hasattr(self.cell, "iterations"):
                row["gmres_iterations"] = self.cell.iterations
        hist = self.fluid.obstacle_forces
        if hist is not None:  # the hydrodynamic force on each obstacle (nan before the first step)
            for k, ob in enumerate(self.constraints.obstacles):
                F = hist.hydrodynamic_force[-1][k] if hist.t else np.full(self.system.d, np.nan)
                row.update({f"{ob.name}_F{'xyz'[c]}": float(F[c]) for c in range(self.system.d)})
        return row

    def _max_speed(self) -> float:
        return self.system.max_speed(self.fluid.u)

    def describe(self) -> str:
        return (f"{self.system.domain.description}; {describe_flow(self.flow)}; dt = {self.dt:.4g} s "
                f"({self.dt_reason})\n{format_effects(self.effects)}")


# ----------------------------------------------------------------------------------------------
# the run
# ----------------------------------------------------------------------------------------------

def fresh_folder(folder: Path, comm=MPI.COMM_WORLD) -> Path:
    """``folder`` if it is new or empty, else ``folder-2``, ``folder-3``, ...: outputs of earlier
    runs are never overwritten."""
    cand = folder
    k = 1
    while cand.exists() and any(cand.iterdir()):
        k += 1
        cand = folder.with_name(f"{folder.name}-{k}")
    return Path(comm.bcast(str(cand), root=0))


class _Table:
    """The diagnostics CSV, flushed after every row (readable if the run stops)."""

    def __init__(self, path: Path, rank: int):
        self.path, self.rank, self._w, self._f = path, rank, None, None
        self.rows: list[dict] = []

    def add(self, row: dict) -> None:
        self.rows.append(row)
        if self.rank != 0:
            return
        if self._w is None:
            self._f = open(self.path, "w", newline="")
            self._w = csv.DictWriter(self._f, fieldnames=list(row), extrasaction="ignore")
            self._w.writeheader()
        self._w.writerow({k: (f"{v:.10g}" if isinstance(v, float) else v) for k, v in row.items()})
        self._f.flush()

    def close(self) -> None:
        if self._f is not None:
            self._f.close()


def _progress(n_steps, name, sim, enabled):
    if not enabled or sim.comm.rank != 0:
        return None
    from tqdm import tqdm

    return tqdm(total=n_steps, unit="step", desc=name, dynamic_ncols=True, mininterval=0.5,
                disable=not sys.stderr.isatty(), bar_format="{l_bar}{bar}| {n_fmt}/{total_fmt} "
                "[{elapsed}<{remaining}, {rate_fmt}] {postfix}")


def run_scene(scene: Scene, out: Path, comm=MPI.COMM_WORLD, steps: int | None = None, progress: bool = True,
              restart: Path | None = None, log=print, continue_from: Path | None = None,
              reference_X: np.ndarray | None = None) -> dict:
    """Run a scene; returns (and writes ``summary.json``) the run summary.

    Outputs in a fresh folder (never overwriting): ``velocity.xdmf``/``pressure.xdmf``,
    ``membrane.xdmf`` (with a cell; ``output.xdmf`` = ``"fluid"`` or ``"membrane"`` writes only
    that one, ``false`` neither), ``diagnostics.csv``, ``summary.json``, ``checkpoint.npz``
    (the last state; also every ``output.checkpoint_every`` steps), PNG plots. With ``restart``
    the run continues from a checkpoint to ``t_end`` (or ``steps`` more steps), bit for bit;
    ``continue_from`` continues from a checkpoint of a *different* scene on the same domain (the
    next leg of a go-and-stop run with its own Δt), measuring conservation against ``reference_X``
    (default: this scene's initial cell). SIGTERM or SIGINT during the time loop stop the run after
    the current step: checkpoint, diagnostics and summary are written, then
    :class:`~rbc_fem.interrupt.RunInterrupted` is raised (:mod:`rbc_fem.interrupt`).
    """
    from .guard import Guard, GuardStop
    from .interrupt import Interrupt, RunInterrupted

    t_start = time.perf_counter()
    sim = Simulation(scene, comm)
    if restart is not None:
        sim.restore(restart)
    elif continue_from is not None:
        sim.restore(continue_from, strict=False)
    if reference_X is not None and sim.cell is not None:
        sim.X0 = np.array(reference_X, dtype=float)
    rank0 = comm.rank == 0
    out = fresh_folder(Path(out), comm)
    if rank0:
        out.mkdir(parents=True, exist_ok=True)
        log(sim.describe())
    o = scene["output"]
    n_steps = steps if steps is not None else max(int(round((scene["time"]["t_end"] - sim.t) / sim.dt)), 0)
    writer = mwriter = None
    if o["xdmf"] in (True, "fluid"):
        from .io.xdmf import FluidWriter

        writer = FluidWriter(sim.system, out)
    if o["xdmf"] in (True, "membrane") and sim.cell is not None:
        from .io.membrane_xdmf import MembraneWriter

        mwriter = MembraneWriter(out / "membrane.xdmf", MembraneWriter.ring_cells(sim.cell.X.shape[0]), comm)
    table = _Table(out / "diagnostics.csv", comm.rank)
    guard = Guard(sim, scene["guard"]) if sim.effects["guard"].on else None
    stop: GuardStop | None = None
    bar = _progress(n_steps, scene.name, sim, progress)

    shapes = []

    def write_outputs():
        table.add(sim.record())
        if sim.cell is not None:
            shapes.append((sim.t, sim.cell.X.copy()))
        if writer:
            writer.write(sim.t, sim.fluid.u, sim.fluid.p)
        if mwriter:
            mwriter.write(sim.t, sim.cell.X, force=sim.cell.F, velocity=sim.cell.U)

    loop, done = 0.0, n_steps
    # records every output.every steps of the whole run: a restarted leg records where the straight
    # run does (a leg continued under another scene counts from its own start)
    grid0 = 0 if restart is not None else sim.n
    interrupt = Interrupt(comm)
    try:
        write_outputs()
        t_loop = time.perf_counter()
        with interrupt:
            for k in range(1, n_steps + 1):
                try:
                    sim.step()
                except RuntimeError as e:  # a solver that diverged (e.g. the semi-implicit GMRES)
                    if guard is None:
                        raise
                    stop = guard.solver_failure(e)
                    break
                if guard is not None:
                    stop = guard.check()
                    if stop is not None:
                        break
                if (sim.n - grid0) % o["every"] == 0 or k == n_steps:
                    write_outputs()
                if o["checkpoint_every"] and sim.n % o["checkpoint_every"] == 0:
                    sim.checkpoint(out / "checkpoint.npz")
                if bar is not None:
                    bar.update(1)
                    if k % 10 == 0:
                        bar.set_postfix_str(f"t = {sim.t * 1e3:.5g} ms")
                if k < n_steps and interrupt.requested(k):  # SIGTERM / SIGINT: stop, with a checkpoint of step k
                    done = k
                    if (sim.n - grid0) % o["every"]:  # not recorded above: the stopped step's row
                        write_outputs()
                    break
        loop = time.perf_counter() - t_loop
    finally:
        if bar is not None:
            bar.close()
        if writer:
            writer.close()
        table.close()
    if stop is not None:
        guard.restore_last_good()
        sim.checkpoint(out / "checkpoint_last_good.npz")
        if rank0:
            log(f"rbc-fem: STOPPED at step {stop.step} (t = {stop.t:.6g} s): {stop.message}")
    else:
        sim.checkpoint(out / "checkpoint.npz")
    summary = _summary(sim, scene, out, stop.step if stop is not None else done, loop, time.perf_counter() - t_start)
    summary["status"] = ("stopped by guard" if stop is not None else
                         f"interrupted by {interrupt.name}" if done < n_steps else "completed")
    if stop is not None:
        summary["guard"] = stop.as_dict()
    if sim.cell is not None:
        from .analysis.motion import classify_motion

        h = table.rows
        summary["cell"] = _cell_summary(sim, h, classify_motion)
    if rank0:
        (out / "summary.json").write_text(json.dumps(summary, indent=2, default=float))
        if o["plots"] and len(table.rows) > 1:
            try:
                from .io.plots import plot_run

                plot_run(table.rows, out, scene.name, marked=sim.marked, shapes=shapes or None)
            except ImportError as e:  # matplotlib is an optional extra
                log(f"rbc-fem: no plots ({e})")
    if stop is None and done < n_steps:
        raise RunInterrupted(interrupt.name, summary)
    return summary


def _cell_summary(sim, rows, classify_motion) -> dict:
    t = np.array([r["t_s"] for r in rows])
    th = np.radians([r["theta_deg"] for r in rows])
    ph = np.radians([r["phi_deg"] for r in rows])
    s = {"coupling": type(sim.cell).__name__, "final_inclination_deg": float(np.degrees(th[-1])),
         "max_area_error": float(np.max(np.abs([r["area_error"] for r in rows]))),
         "max_perimeter_error": float(np.max(np.abs([r["perimeter_error"] for r in rows]))),
         "marked_particle": sim.marked, "reference_X": sim.X0.tolist()}
    cl = sim.cell
    if hasattr(cl, "solve"):  # the semi-implicit coupling: its route and costs
        s["implicit"] = {"solve": cl.solve, "route": cl.solve_note, "mobility_products": cl.mobility_products,
                         "inverse_blocks": cl.inverse_blocks, "blocks_held": cl.blocks_held,
                         "blocks_extended": cl.blocks_extended, "blocks_shifted": cl.blocks_shifted,
                         "timings_s": dict(cl.timings)}
    if len(t) >= 3:
        s["motion"] = _jsonable(classify_motion(t, th, ph, transient=0.2 * (t[-1] - t[0])))
    return s


def _jsonable(result):
    """A dataclass (nested ones too, e.g. the swing extrema of a motion), dict, array or tuple as
    JSON values: arrays and tuples as lists, non-finite floats as null."""
    from dataclasses import asdict, is_dataclass

    if is_dataclass(result):
        result = asdict(result)
    if isinstance(result, dict):
        return {k: _jsonable(v) for k, v in result.items()}
    if isinstance(result, np.ndarray):
        return _jsonable(result.tolist())
    if isinstance(result, (tuple, list)):
        return [_jsonable(v) for v in result]
    if isinstance(result, (float, np.floating)):
        return float(result) if math.isfinite(result) else None
    if isinstance(result, np.integer):
        return int(result)
    return result


def _summary(sim, scene, out, n_steps, loop, wall) -> dict:
    system = sim.system
    flow = sim.flow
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
        "max_speed_m_per_s": sim._max_speed(), "divergence": system.divergence_norm(sim.fluid.u),
        "kinetic_energy": system.kinetic_energy(sim.fluid.u), "output": str(out),
        "substeps_s": dict(sim.fluid.timings),
    }
    ref = _reference(scene, sim)
    if ref is not None:
        from .fluid.spaces import owned_dof_coordinates

        d, comm = system.d, sim.comm
        full = system.to_function(sim.fluid.u)
        x = owned_dof_coordinates(system.V)
        ux = full.x.array[: x.shape[0] * d].reshape(-1, d)[:, 0]
        exact = ref(x[:, 1], sim.t)
        err = comm.allreduce(float(np.abs(ux - exact).max(initial=0.0)), op=MPI.MAX)
        scale = comm.allreduce(float(np.abs(exact).max(initial=0.0)), op=MPI.MAX)
        s["reference_max_error_relative"] = err / scale if scale else err
    return s


def _reference(scene, sim):
    """An exact solution for fluid-only scenes: Couette and Poiseuille flow (2D), steady or from rest."""
    if sim.cell is not None or sim.constraints is not None:
        return None
    f, W = sim.flow, sim.flow.width
    from_rest = scene["flow"]["initial"] == "rest"
    mu, rho = sim.fluid_params.mu, sim.fluid_params.rho
    if f.kind == "shear" and not sim.effects["go_and_stop"].on:
        if from_rest:
            return lambda y, t: couette_startup(y, t, 0.0, W, -f.wall_speed, f.wall_speed, mu / rho)
        return lambda y, t: couette(y, 0.0, W, -f.wall_speed, f.wall_speed)
    if f.kind == "poiseuille" and sim.system.d == 2:
        if from_rest:
            return lambda y, t: poiseuille_startup(y, t, 0.0, W, f.pressure_gradient, mu, rho)
        return lambda y, t: 4 * f.u_max * y * (W - y) / W**2
    return None
