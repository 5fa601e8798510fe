"""A scene, built: the domain, the fluid step, the obstacles and the cell it calls for.

:class:`Simulation` composes only the operators of :func:`rbc_fem.effects.plan_effects`, the cell
through its model's entry (:mod:`rbc_fem.cells`). Its state is what its components' ``state()``
give, gathered; :mod:`rbc_fem.run` advances it with outputs and the guard.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import scipy.fft as sfft

from ._dolfinx import MPI
from .cells import COUPLING_KEYS, cell_model
from .domain import box, rectangle
from .effects import ImposedFlow, describe_flow, format_effects, imposed_flow, plan_effects
from .fluid import FlowConditions, FluidSystem, GoAndStop, LieSplitting
from .fluid.flows import flow_geometry
from .params import FluidParameters
from .scene import Scene, SceneError, domain_bounds, mesh_flow_geometry, uses_named_boundaries
from .units import UM

__all__ = ["Simulation", "build_domain", "flow_conditions", "steady_velocity", "check_cell_fits"]


def build_domain(scene: Scene, comm=MPI.COMM_WORLD):
    """The domain of ``[domain]``: the lattice (its walls and periodic axes: the flow geometry), or a
    user's gmsh file (kind "mesh": :func:`rbc_fem.domain.user_mesh.mesh_file_domain`)."""
    d = scene["domain"]
    if d["kind"] == "mesh":
        from .domain.user_mesh import mesh_file_domain

        try:
            return mesh_file_domain(d["mesh"], h_um=d["h_um"] if d["mesh"].endswith(".geo") else None,
                                    unit=d["unit"], comm=comm)
        except ValueError as e:
            raise SceneError(f"{scene.name}: domain.mesh = {d['mesh']!r}: {e}") from None
    origin = domain_bounds(d)[0]
    if d["kind"] == "rectangle":
        return rectangle(*d["size_um"], d["h_um"], origin_um=origin, comm=comm)
    return box(d["size_um"], d["h_um"], origin_um=origin, comm=comm)


def _drive(flow: ImposedFlow, *keys: str) -> dict:
    """The imposed flow's values the geometry's methods take, by kind."""
    given = {"shear": {"shear_rate": flow.shear_rate, "wall_speed": flow.wall_speed},
             "poiseuille": {"u_max": flow.u_max, "pressure_gradient": flow.pressure_gradient},
             "inflow": {"u_max": flow.u_max}}.get(flow.kind, {})
    return {k: v for k, v in given.items() if k in keys}


def flow_conditions(geometry, flow: ImposedFlow, schedule=None) -> FlowConditions:
    """Walls, periodicity and body forces of the imposed flow (:meth:`FlowGeometry.conditions`):
    moving-wall data only for shear, a body force only when pressure driven."""
    keys = ("u_max",) if flow.kind == "inflow" else ("wall_speed", "pressure_gradient")  # (the inflow's peak speed)
    return geometry.conditions(flow.kind, schedule=schedule, **_drive(flow, *keys))


def steady_velocity(geometry, flow: ImposedFlow):
    """The imposed steady flow as a callable x -> (d, n), or None where it has no closed form."""
    return geometry.steady_velocity(flow.kind, **_drive(flow, "shear_rate", "u_max"))


def check_cell_fits(name: str, X0: np.ndarray, lower: np.ndarray, upper: np.ndarray, walled_axes,
                    obstacles=()) -> None:
    """SceneError for a cell whose initial nodes cross a wall or lie inside an obstacle (positions in m)."""
    for a in walled_axes:
        lo, hi = float(X0[:, a].min()), float(X0[:, a].max())
        if lo <= lower[a] or hi >= upper[a]:
            ax = "xyz"[a]
            raise SceneError(f"{name}: the cell (cell.center_um, cell.angle_deg, its size) spans {ax} ∈ "
                             f"[{lo / UM:.4g}, {hi / UM:.4g}] µm, beyond the walls at {ax} = {lower[a] / UM:.4g} "
                             f"and {upper[a] / UM:.4g} µm; accepted: a cell between the walls")
    for ob in obstacles:
        inside = ob.signed_distance(X0) < 0
        if inside.any():
            raise SceneError(f"{name}: {int(inside.sum())} of the cell's {X0.shape[0]} nodes lie inside obstacle "
                             f"{ob.name!r}; accepted: a cell placed in the fluid (move cell.center_um or the obstacle)")


class Simulation:
    """The operators a scene calls for, built once; ``step()`` advances one Δt."""

    def __init__(self, scene: Scene, comm=MPI.COMM_WORLD):
        t0 = time.perf_counter()
        self.scene, self.comm = scene, comm
        self.effects = plan_effects(scene)
        self.flow = imposed_flow(scene)
        fl, num, c = scene["fluid"], scene["numerics"], scene["cell"]
        self.fluid_params = FluidParameters(fl["rho"], fl["mu"])
        # the cell first: a cell that does not fit is refused before the fluid is built
        self.cell_model = cell_model(c["model"]) if c is not None else None
        built = self.cell_model.build(c, self.effects) if c is not None else None
        self.membrane, self.X0, self.marked = (built.membrane, built.X0, built.marked) if built else (None, None, None)
        self.domain = build_domain(scene, comm)
        self.geometry = (mesh_flow_geometry(scene.values) if uses_named_boundaries(scene["domain"])
                         else flow_geometry(self.domain, scene["domain"]["geometry"]))
        on = self.effects
        self.schedule = GoAndStop(scene["flow"]["t_stop"]) if on["moving_walls"].on and on["go_and_stop"].on else None
        self.conditions = flow_conditions(self.geometry, self.flow, self.schedule)
        obstacles = self._obstacles() if self.effects["dlm"].on else []
        if built is not None:
            check_cell_fits(scene.name, self.X0, self.domain.lower, self.domain.upper, self.geometry.wall_axes,
                            obstacles)
        self.system = FluidSystem(self.domain, self.fluid_params, self.conditions,
                                  consistent_mass=num["mass"] == "consistent")
        self.constraints = None
        if obstacles:
            from .fluid.dlm import PointConstraints

            self.constraints = PointConstraints(self.system, obstacles, route=num["dlm_route"], layout=num["dlm_layout"])
        self.dt, self.dt_reason = self._time_step()
        self.fluid = self._fluid_step()
        self.initial_pressure = None  # the steady solve's pressure (reduced), where flow.initial made one
        self.initial_solve = self._initial_state(scene["flow"]["initial"])
        self.cell = self._coupling() if c is not None else None
        self.reference = self.cell_model.reference(built) if built is not None else None
        self.setup_s = time.perf_counter() - t0

    # -- construction --------------------------------------------------------------------------
    def _obstacles(self) -> list:
        """The scene's ``[[obstacles]]`` (:func:`rbc_fem.fluid.obstacles.obstacle_from_spec`), prepared on the box."""
        from .fluid.obstacles import obstacle_from_spec

        obs = []
        for i, o in enumerate(self.scene["obstacles"]):
            params = {k: v for k, v in o.items() if k != "kind" and v is not None}
            params.setdefault("name", f"obstacle{i}")
            ob = obstacle_from_spec(o["kind"], self.domain.gdim, **params)
            ob.prepare(self.domain.lower, self.domain.upper, self.domain.h)
            obs.append(ob)
        return obs

    def _initial_state(self, initial: str):
        """u⁰ of ``flow.initial``: "steady" is the closed-form steady flow where the geometry has one
        (the channel's and the duct's profiles, with obstacles too), else the steady solve (Navier–Stokes
        when advection is on, else Stokes); "stokes" / "navier-stokes" that solve for any flow:
        :class:`~rbc_fem.fluid.steady.SteadyNavierStokes` on the discrete system itself, the obstacles'
        multipliers included (u⁰ and p⁰). Returns the solve's :class:`~rbc_fem.fluid.steady.SteadyInfo`,
        or None."""
        if initial == "rest" or (self.flow.kind == "rest" and initial == "steady"):
            return None
        closed = steady_velocity(self.geometry, self.flow) if initial == "steady" else None
        if closed is not None:  # (with obstacles too: they stop it within the first step)
            self.fluid.set_velocity(closed)
            return None
        from .fluid.steady import SteadyNavierStokes

        nonlinear = initial == "navier-stokes" or (initial == "steady" and self.effects["advection"].on)
        solver = SteadyNavierStokes(self.system, method="newton" if nonlinear else "stokes",
                                    constraints=self.constraints)
        u, self.initial_pressure, info = solver.solve()
        u.copy(self.fluid.u)
        self.initial_pressure.copy(self.fluid.p)  # (an incremental projection starts from it)
        return info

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
            lie_only = {k: num[k] for k, v in (("pressure_scheme", "dissertation"), ("convection", "wave"),
                                                ("constrained_projection", False)) if num[k] != v}
            if lie_only:
                raise SceneError(f"{self.scene.name}: the monolithic fluid step ({self.effects['monolithic'].reason}) "
                                 f"has no projection or convection sub-step, but "
                                 f"{', '.join(f'numerics.{k} = {v!r}' for k, v in lie_only.items())} is set; "
                                 "accepted: numerics.fluid_step = 'lie', or those keys at their defaults")
            step = MonolithicStokes(self.system, self.dt, constraints=self.constraints)
            c = self.scene["cell"]
            if c is not None and c["implicit_max_block"] != COUPLING_KEYS["implicit_max_block"][1]:
                # cell.implicit_max_block set: the saddle's dense blocks up to max_block² entries
                step.stokes.block_entries = max(step.stokes.block_entries, float(c["implicit_max_block"]) ** 2)
            return step
        return LieSplitting(self.system, self.dt, projection=num["projection"], advection=adv.on,
                            uzawa_eps=num["uzawa_eps"], diffusion_rtol=num["diffusion_rtol"],
                            constraints=self.constraints, pressure=num["pressure_scheme"],
                            convection=num["convection"],
                            constrained_projection=num["constrained_projection"],
                            advection_kernel=num["advection_kernel"])

    def _time_step(self) -> tuple[float, str]:
        """Δt of the scene, or its a-priori estimate for ``dt = "auto"`` (:mod:`rbc_fem.ib.stability`)."""
        sc = self.scene
        dt = sc["time"]["dt"]
        if dt != "auto":
            return float(dt), "time.dt"
        from .ib.stability import auto_time_step

        c = sc["cell"]
        dt, reason = auto_time_step(self.membrane, self.X0, self.flow, self.domain.h, self.domain.gdim,
                                    self.fluid_params, sc["numerics"], None if c is None else c["coupling"],
                                    self.effects["advection"].on, sc["time"]["t_end"])
        return dt, f"auto: {reason}"

    def _coupling(self):
        from .ib.explicit import ExplicitIB
        from .ib.implicit import SemiImplicitIB
        from .ib.quadrature import ib_coupling

        c = self.scene["cell"]
        transfer = c.get("ib_transfer", "nodes")  # (cell.model = "network3d" only)
        cpl = ib_coupling(self.fluid.sys, transfer, self.membrane.cells if transfer == "quadrature" else None,
                          spacing_h=c.get("ib_quadrature_spacing_h", 0.5))
        if c["coupling"] == "explicit":
            return ExplicitIB(self.fluid, self.membrane, self.X0, midpoint=c["midpoint"], coupling=cpl)
        return SemiImplicitIB(self.fluid, self.membrane, self.X0, coupling=cpl, rtol=c["rtol"], solve=c["implicit_solve"],
                              margin=c["block_margin"], max_block=c["implicit_max_block"],
                              hessian_terms=(self.membrane.stiff_terms if c["implicit_terms"] == "stiff"
                                             else self.membrane.terms),
                              preconditioner=c["implicit_preconditioner"],
                              initial_guess="lagged" if c["implicit_start"] == "auto" else c["implicit_start"])

    # -- time stepping ---------------------------------------------------------------------------
    @property
    def t(self) -> float:
        return self.fluid.t

    @property
    def n(self) -> int:
        return self.fluid.n

    def step(self) -> None:
        """One Δt of the cell and the fluid (the lattice transforms on ``numerics.fft_workers`` threads)."""
        with sfft.set_workers(self.scene["numerics"]["fft_workers"]):
            (self.cell or self.fluid).step()

    # -- state -----------------------------------------------------------------------------------
    def components(self) -> list:
        """The parts that own state: the fluid step, the obstacles, the coupling."""
        return [p for p in (self.fluid, self.constraints, self.cell) if p is not None]

    def state(self) -> dict[str, np.ndarray]:
        """Everything the next step depends on, as arrays (this rank's part of the fluid): the
        union of the components' states and Δt (a snapshot: see the components for what is shared)."""
        s = {"dt": np.array(self.dt)}
        for part in self.components():
            s.update(part.state())
        return s

    def set_state(self, s: dict[str, np.ndarray], strict: bool = True) -> None:
        """Restore :meth:`state`. ``strict=False`` continues under a changed scene (another Δt or
        coupling, stopped walls): the fluid velocity, time, step count and membrane are taken over,
        the solver history (lagged preconditioner, multipliers) is rebuilt."""
        if strict and abs(float(s["dt"]) - self.dt) > 1e-15 * self.dt:
            raise SceneError(f"checkpoint: dt = {float(s['dt'])!r} s differs from the scene's dt = {self.dt!r} s")
        n_local = self.fluid.u.getLocalSize()
        if s["u"].shape != (n_local,):
            raise SceneError(f"checkpoint: {s['u'].shape[0]} local velocity values on rank {self.comm.rank}, "
                             f"this run has {n_local} (restart with the same scene and number of ranks)")
        self.fluid.set_state(s, strict)
        if strict and self.constraints is not None and "lam" in s:
            self.constraints.set_state(s)
        if self.cell is not None:
            self.cell.set_state(s, strict)

    def checkpoint(self, path: Path, extra: dict[str, np.ndarray] | None = None) -> Path:
        """Write the state (and ``extra`` arrays, e.g. the guard's references) to ``path``: one .npz
        with every rank's part (:func:`rbc_fem.checkpoint.write_checkpoint`: atomic, signals deferred)."""
        from .checkpoint import write_checkpoint

        part = self.state()
        if extra:
            part.update(extra)
        write_checkpoint(Path(path), self.comm.gather(part, root=0), json.dumps(self.scene.values, sort_keys=True,
                                                                               default=str), self.comm)
        return Path(path)

    def restore(self, path: Path, strict: bool = True) -> dict[str, np.ndarray]:
        """Continue from a checkpoint written by :meth:`checkpoint` (same scene, same ranks; with
        ``strict=False`` a changed scene on the same domain, see :meth:`set_state`). From a guard's
        last good state the scene may also change Δt and the coupling
        (:data:`rbc_fem.restart.LAST_GOOD_MAY_CHANGE`; the solver history is then rebuilt).
        Returns this rank's arrays (the caller takes what else it stored, e.g. the guard's references)."""
        from .checkpoint import read_checkpoint
        from .restart import LAST_GOOD_MAY_CHANGE, RESTART_MAY_CHANGE, check_same_scene

        path = Path(path)
        meta, state = read_checkpoint(path, self.comm)
        if strict and meta.get("scene") is not None:  # (checkpoints before 2026-12-19 hold no scene)
            last_good = "last_good" in state
            changed = check_same_scene(path, meta["scene"], self.scene,
                                       RESTART_MAY_CHANGE + (LAST_GOOD_MAY_CHANGE if last_good else ()))
            strict = not any(k in LAST_GOOD_MAY_CHANGE for k in changed)
        if (self.cell is not None) != ("X" in state):
            raise SceneError(f"--restart {str(path)!r}: the checkpoint " + ("holds no cell, this scene has a [cell]"
                             if self.cell is not None else "holds a cell, this scene has no [cell]"))
        self.set_state(state, strict)
        return state

    def measure_against(self, X_ref: np.ndarray) -> None:
        """Measure the cell's history (conservation, marked particle) against positions ``X_ref``."""
        from .cells import BuiltCell

        self.X0 = X_ref
        self.reference = self.cell_model.reference(BuiltCell(self.membrane, X_ref, self.marked))

    # -- diagnostics -----------------------------------------------------------------------------
    def record(self) -> dict[str, float]:
        """One row of the diagnostics table at the current time (the cell's columns from its model)."""
        row = {"step": self.n, "t_s": self.t, "kinetic_energy": self.system.kinetic_energy(self.fluid.u),
               "max_u": self.max_speed()}
        if self.cell is not None:
            row.update(self.cell_model.record(self.membrane, self.cell.X, self.t, self.reference))
            if self.cell.iterations is not None:
                row["gmres_iterations"] = self.cell.iterations
        hist = self.fluid.obstacle_forces
        if hist is not None:  # the hydrodynamic force on each obstacle (nan before the first step)
            for k, ob in enumerate(self.constraints.obstacles):
                F = hist.hydrodynamic_force[-1][k] if hist.t else np.full(self.system.d, np.nan)
                row.update({f"{ob.name}_F{'xyz'[c]}": float(F[c]) for c in range(self.system.d)})
        return row

    def max_speed(self) -> float:
        return self.system.max_speed(self.fluid.u)

    def describe(self) -> str:
        return (f"{self.system.domain.description}; {describe_flow(self.flow)}; dt = {self.dt:.4g} s "
                f"({self.dt_reason})\n{format_effects(self.effects)}")
