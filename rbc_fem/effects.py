"""Which effects a scene calls for: the simulation composes only these operators.

:func:`imposed_flow` turns the ``[flow]`` section into the physical parameters of the imposed
flow (shear rate, wall speed, centre-line speed, pressure gradient, capillary number), and
:func:`plan_effects` decides, from the scene alone, which operators are built. An effect that is
off is never constructed — no form compiled, no matrix assembled, nothing executed in the time
loop — and every run prints and records the plan with the reason for each decision.

Advection ``"auto"``: the convective term is built when the Reynolds number of the imposed flow,
Re = ρ U W / μ (U the largest imposed speed — the wall speed ±U of a shear flow or the centre-line
speed of a Poiseuille flow — and W the channel width), reaches ``numerics.reynolds_threshold``
(default 1). Below it the nonlinear term is at most Re times the viscous one on the channel scale;
for the simple shear flows it vanishes identically on the imposed flow (u·∇u = 0 for Couette
flow) and only acts on the disturbance of the cell, whose Reynolds number ρ γ̇ R0² / μ is smaller
still. A fluid at rest has Re = 0 (advection off).

Fluid step ``"auto"`` (effect ``monolithic``): under the semi-implicit coupling without advection,
one unsteady-Stokes saddle-point solve per step (no splitting error at the large Δt that coupling
allows); otherwise the dissertation's Lie splitting. See :func:`_fluid_step` for the measurement.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from .cells import cell_model
from .scene import Scene, domain_bounds, uses_named_boundaries
from .units import UM

__all__ = ["ImposedFlow", "Effect", "imposed_flow", "scene_geometry", "plan_effects", "format_effects"]


@dataclass(frozen=True)
class ImposedFlow:
    """The imposed flow in SI units (None where it does not apply)."""

    kind: str
    width: float                     # W, m: the channel width (distance between the walls y = 0, W)
    shear_rate: float = 0.0          # γ̇, 1/s: the shear rate (shear), the wall shear rate 4 u_max / W (Poiseuille)
    wall_speed: float = 0.0          # U, m/s: the walls move at ±U (shear)
    u_max: float = 0.0               # m/s: the centre-line speed (Poiseuille)
    pressure_gradient: float = 0.0   # G = -dp/dx, Pa/m (Poiseuille), driven as a body force
    capillary_number: float | None = None  # Ca = μ γ̇ R0³ / B (with a cell)
    reynolds: float = 0.0            # ρ max(U, u_max) W / μ

    @property
    def speed(self) -> float:
        return max(self.wall_speed, self.u_max)


def scene_geometry(scene: Scene):
    """The flow geometry of ``[domain]`` (:mod:`rbc_fem.fluid.flows`) on its box:
    the plane channel (walls normal to y) or, ``domain.geometry = "duct"``, the duct along z."""
    from .fluid.flows import PlaneChannel, RectangularDuct

    d = scene["domain"]
    if uses_named_boundaries(d):  # a gmsh file's groups or the lattice's faces: walls, inflow, outflow, periodic
        from .scene import mesh_flow_geometry

        return mesh_flow_geometry(scene.values)
    lo, hi = (np.asarray(b, dtype=float) * UM for b in domain_bounds(d))
    if d["geometry"] == "duct":
        return RectangularDuct(lo, hi)
    return PlaneChannel(len(lo), lo, hi)


def imposed_flow(scene: Scene) -> ImposedFlow:
    """The physical parameters of the scene's imposed flow (see :mod:`rbc_fem.scene` for the
    capillary-number mapping); W is the channel's width (the duct's smaller side)."""
    f, fl, c = scene["flow"], scene["fluid"], scene["cell"]
    geo = scene_geometry(scene)
    W = min(geo.widths)
    mu, rho = fl["mu"], fl["rho"]
    tc = cell_model(c["model"]).capillary_time(c, mu) if c is not None else None
    if f["kind"] == "shear":
        if f["shear_rate"] is not None:
            g = float(f["shear_rate"])
        elif f["wall_speed"] is not None:
            g = geo.shear_rate_of(f["wall_speed"])
        else:
            g = f["capillary_number"] / tc
        out = dict(shear_rate=g, wall_speed=geo.wall_speed_of(g))
    elif f["kind"] == "poiseuille":
        if f["u_max"] is not None:
            um = float(f["u_max"])
        elif f["pressure_gradient"] is not None:
            um = geo.u_max_of(f["pressure_gradient"], mu)
        else:  # the wall shear rate 4 u_max / W of the plane channel (§3.5)
            um = f["capillary_number"] / tc * W / 4.0
        out = dict(u_max=um, shear_rate=4.0 * um / W, pressure_gradient=geo.pressure_gradient_of(um, mu))
    elif f["kind"] == "inflow":  # a user mesh's inflow profile: its peak speed, W the inflow's width
        out = dict(u_max=float(f["u_max"]) if f["u_max"] is not None else geo.u_max_of_mean(f["u_mean"]))
    else:
        out = {}
    flow = ImposedFlow(f["kind"], W, **out)
    ca = flow.shear_rate * tc if tc is not None else None
    return ImposedFlow(**{**asdict(flow), "capillary_number": ca, "reynolds": rho * flow.speed * W / mu})


@dataclass(frozen=True)
class Effect:
    name: str
    on: bool
    reason: str


def plan_effects(scene: Scene) -> dict[str, Effect]:
    """The effects of a scene, each on or off with its reason (see the module docstring)."""
    flow = imposed_flow(scene)
    f, c, num = scene["flow"], scene["cell"], scene["numerics"]
    obstacles = scene["obstacles"]
    plan: list[Effect] = []

    moving = f["kind"] == "shear" and flow.wall_speed > 0
    plan.append(Effect("moving_walls", moving,
                       f"shear flow: walls at ±{flow.wall_speed:.4g} m/s (γ̇ = {flow.shear_rate:.4g} 1/s)" if moving
                       else f"flow.kind = {f['kind']!r}: walls at rest"))
    if moving:
        plan.append(Effect("go_and_stop", f["schedule"] == "go-and-stop",
                           f"walls stop at t = {f['t_stop']} s" if f["schedule"] == "go-and-stop"
                           else "flow.schedule = 'steady'"))
    body = f["kind"] == "poiseuille" and flow.pressure_gradient > 0
    plan.append(Effect("body_force", body,
                       f"Poiseuille flow: G = {flow.pressure_gradient:.4g} Pa/m (u_max = {flow.u_max:.4g} m/s)" if body
                       else "not pressure driven"))
    adv = num["advection"]
    thr = num["reynolds_threshold"]
    if adv == "auto":
        on = flow.reynolds >= thr
        why = f"auto: Re = ρUW/μ = {flow.reynolds:.3g} {'>=' if on else '<'} {thr:g}"
    else:
        on, why = bool(adv), f"numerics.advection = {str(adv).lower()} (Re = {flow.reynolds:.3g})"
    plan.append(Effect("advection", on, why))
    plan.append(_fluid_step(num, c, on))
    plan.append(Effect("dlm", bool(obstacles),
                       f"{len(obstacles)} obstacle(s): Lagrange-multiplier point constraints" if obstacles
                       else "no [[obstacles]]"))
    if c is None:
        plan.append(Effect("membrane", False, "no [cell]: fluid only"))
    else:
        membrane, *terms = cell_model(c["model"]).effects(c)  # the membrane, then its optional terms
        plan.append(membrane)
        plan.append(Effect("coupling", True, f"{c['coupling']} immersed boundary"
                           + (" (the dissertation's scheme (2.66)-(2.73))" if c["coupling"] == "explicit"
                              else " (linearised membrane forces solved with the fluid)")))
        plan.extend(terms)
    g = scene["guard"]
    plan.append(Effect("guard", g["enabled"], "run-time checks every "
                       f"{g['every']} step(s)" if g["enabled"] else "guard.enabled = false"))
    return {e.name: e for e in plan}


def _fluid_step(num: dict, cell: dict | None, advection: bool) -> Effect:
    """Effect ``monolithic``: the fluid advanced by one unsteady-Stokes saddle-point solve per step
    (:mod:`rbc_fem.fluid.monolithic`) instead of the Lie splitting (2.37)-(2.40).

    ``numerics.fluid_step = "auto"`` chooses it for a cell under the semi-implicit coupling when
    advection is off: at the semi-implicit Δt (νΔt/h² ~ 10²-10³) the splitting error of the Lie
    scheme is of order one and does not converge in Δt (measured: ``docs/measurements.md``). The
    explicit coupling keeps the dissertation's Lie scheme: its Δt ~ 1e-8 s is of the order of ρh²/μ."""
    choice = num["fluid_step"]
    semi = cell is not None and cell["coupling"] == "semi-implicit"
    if choice == "auto":
        on = semi and not advection
        why = ("auto: semi-implicit coupling in Stokes flow: one saddle-point solve per step, no splitting error"
               if on else "auto: the Lie splitting (2.37)-(2.40) (" + (
                   "advection is on" if advection else "explicit coupling" if cell is not None else "no cell") + ")")
    else:
        on = choice == "monolithic"
        why = f"numerics.fluid_step = {choice!r}"
    return Effect("monolithic", on, why)


def format_effects(plan: dict[str, Effect]) -> str:
    """The plan as aligned text lines ('on'/'off', name, reason)."""
    return "\n".join(f"  {'on ' if e.on else 'off'}  {e.name:13s} {e.reason}" for e in plan.values())


def describe_flow(flow: ImposedFlow) -> str:
    parts = [flow.kind]
    if flow.kind != "rest":
        parts.append(f"γ̇ = {flow.shear_rate:.4g} 1/s")
    if flow.capillary_number is not None and flow.kind != "rest":
        parts.append(f"Ca = {flow.capillary_number:.4g}")
    parts.append(f"Re = {flow.reynolds:.3g}")
    return ", ".join(parts)


