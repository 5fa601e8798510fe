"""Scene files (TOML): what to simulate, validated before anything is built or written.

A scene describes a whole simulation in sections ``[domain]``, ``[fluid]``, ``[flow]``, ``[cell]``,
``[[obstacles]]``, ``[time]``, ``[numerics]``, ``[guard]`` and ``[output]``, and optional
*profiles*: ``[profiles.quick]``, ``[profiles.dissertation]``, ... hold partial sections (TOML
dotted keys, ``domain.h_um = 0.25``) that are merged over the base scene when that profile is
chosen (``profile = "quick"`` at the top level names the default one; the CLI's ``--profile``
overrides it). The keys a profile changed are recorded in the run summary.

Every key is checked: an unknown key, a wrong type or a value out of range raises
:class:`SceneError` naming the key, the value and what is accepted, with a suggestion for a
misspelt key. Nothing is built or written before a scene validates.

Units: lengths in µm (keys ending in ``_um``), everything else SI (m/s, s, kg/m³, Pa·s, Pa/m, N).

``[domain]`` is a lattice (``kind`` "rectangle" or "box" of ``size_um``) or a user's gmsh file
(``kind = "mesh"``, ``domain.mesh``: read and checked here by :func:`rbc_fem.domain.user_mesh.inspect_mesh_file`,
which fills in ``size_um``, ``origin_um`` and, for a .msh, ``h_um``); ``domain.walls``, ``inflow``,
``outflow`` and ``periodic`` name the conditions of a mesh's boundary groups or of a lattice's faces.

Capillary numbers (§3.2, §3.5) are mapped to shear rates by :func:`capillary_time`:
Ca = μ γ̇ R0³ / B with the bending modulus B = k_b l0 / 4 of the spring ring (l0 = 2 R0 sin(π/N)
its spring length). With the dissertation's parameters (μ = 1.2e-3 Pa·s, R0 = 2.8 µm, k_b = 5e-10 N,
N = 76) Ca/γ̇ = 9.1e-4 s: Ca = 0.455 at γ̇ = 500 1/s. For Poiseuille flow the shear rate is the
wall shear rate 4 u_max / W of the channel of width W: Ca = 9.093 at u_max = 2.5 cm/s for W = 10 µm.
"""

from __future__ import annotations

import copy
import difflib
import math
import tomllib
import warnings
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from .units import UM

__all__ = ["SceneError", "SceneWarning", "Scene", "load_scene", "validate", "bundled_scenes", "DEFAULT_SCENE",
           "capillary_time", "mesh_flow_geometry", "uses_named_boundaries"]

DEFAULT_SCENE = "cell_tumbling_2d_short"

_num = (int, float)


class SceneError(ValueError):
    """A scene file is invalid; the message names the key, the value and what is accepted."""


class SceneWarning(UserWarning):
    """A scene runs, but a value is questionable (a judgement, not an error): the message says why."""


#: the fastest imposed flow accepted (m/s): Mach 0.1 in water, where incompressibility ends
MAX_SPEED = 150.0
_MACH = "faster is not incompressible flow: Mach 0.1 in water"
#: the smallest time step accepted (s): below it t + Δt loses the step's digits over a run
MIN_DT = 1e-14
#: the most time steps a scene may ask for (t_end / dt), and the count above which it is warned
MAX_STEPS, WARN_STEPS = 1e10, 1e8

#: (section, key) -> (low, high, why): a value outside runs, with a SceneWarning (a judgement)
_PLAUSIBLE: dict[tuple[str, str], tuple[float, float, str]] = {
    ("fluid", "rho"): (500.0, 5000.0, "liquids lie within; plasma 1000-1025 kg/m³"),
    ("fluid", "mu"): (1e-4, 10.0, "liquids from water (1e-3) to glycerol (1.4 Pa·s); plasma 1.2e-3"),
    ("flow", "shear_rate"): (0.0, 1e5, "shear rates in blood stay below ~1e4 1/s"),
    ("flow", "wall_speed"): (0.0, 1.0, "blood moves at up to ~1 m/s (the aorta)"),
    ("flow", "u_max"): (0.0, 1.0, "blood moves at up to ~1 m/s (the aorta)"),
    ("flow", "u_mean"): (0.0, 1.0, "blood moves at up to ~1 m/s (the aorta)"),
    ("flow", "capillary_number"): (0.0, 100.0, "the dissertation's cells go up to Ca = 36"),
    ("time", "t_end"): (0.0, 10.0, "the dissertation's runs last at most 0.2 s; a tumbling half cycle at "
                                   "K = 15 1/s takes 0.7 s (§4.3's quick profile runs 1.13 s)"),
    ("domain", "h_um"): (0.01, 1e3, "below 10 nm the continuum model does not hold"),
    ("numerics", "diffusion_rtol"): (1e-14, 1e-2, "below 1e-14 double precision cannot reach it (the KSP runs "
                                     "to its iteration cap); above 1e-2 the diffusion step is inaccurate"),
    ("numerics", "uzawa_eps"): (1e-30, 1e-4, "the squared-residual criterion (2.59): default 1e-16"),
    ("guard", "area_tolerance"): (0.0, 1.0, "a drift of 100 % or more checks nothing"),
    ("guard", "perimeter_tolerance"): (0.0, 1.0, "a drift of 100 % or more checks nothing"),
    ("guard", "energy_growth"): (1.0, 1e6, "a growth of 1e6 is a blow-up already"),
}


def _warn(message: str) -> None:
    """A questionable value: a :class:`SceneWarning` (the CLI prints it before the run)."""
    warnings.warn(message, SceneWarning, stacklevel=4)


def _nonfinite(v) -> bool:
    """Whether ``v`` (a number, or a list of them, nested) holds NaN or ±inf."""
    if isinstance(v, float):
        return not math.isfinite(v)
    return isinstance(v, list) and any(_nonfinite(a) for a in v)


def _has_bool(v) -> bool:
    return isinstance(v, list) and any(isinstance(a, bool) or _has_bool(a) for a in v)


def _vec(n):
    return lambda v: len(v) == n and all(isinstance(a, _num) and not isinstance(a, bool) for a in v)


def _names(v):
    return isinstance(v, str) and v != "" or isinstance(v, list) and v and all(isinstance(a, str) and a for a in v)


def _pairs(v):
    return all(isinstance(p, list) and len(p) == 2 and all(isinstance(a, str) and a for a in p) for p in v)


def _pos_or_auto(v):
    return v == "auto" if isinstance(v, str) else v > 0


_SCHEMA: dict[str, dict[str, tuple]] = {
    # section: key -> (types, default, check(value) -> bool, accepted text)
    "": {"description": ((str,), "", None, "a string"),
         "profile": ((str,), None, None, "the name of a [profiles.NAME] table")},
    "domain": {
        "kind": ((str,), "rectangle", lambda v: v in ("rectangle", "box", "mesh"),
                 "'rectangle' or 'box' (lattices of domain.size_um) or 'mesh' (the gmsh file domain.mesh)"),
        "size_um": ((list,), None, lambda v: len(v) in (2, 3) and all(isinstance(a, _num) and a > 0 for a in v),
                    "a list of 2 (rectangle) or 3 (box) positive lengths in µm"),
        "h_um": ((_num,), None, lambda v: v >= 1e-4,
                 "a positive mesh size in µm, at least 1e-4 µm (0.1 nm: the size of atoms)"),
        "origin_um": ((list,), None, lambda v: len(v) in (2, 3) and all(isinstance(a, _num) and not isinstance(a, bool)
                                                                       for a in v),
                      "a list of 2 or 3 coordinates in µm: the domain's lower corner (default: 0)"),
        "geometry": ((str,), "channel", lambda v: v in ("channel", "duct"),
                     "'channel' (walls at y = 0 and the width, periodic along the other axes) or 'duct' "
                     "(a box periodic along z with walls on the four other sides, §4.4)"),
        # a user's gmsh file (kind = "mesh"): its named boundary groups, each given one condition
        "mesh": ((str,), None, lambda v: v.endswith((".geo", ".msh")),
                 "the path of a gmsh .geo or .msh file, relative to the scene file (domain.kind = 'mesh')"),
        "unit": ((str,), "um", lambda v: v in ("um", "m"), "'um' or 'm': the length unit of the mesh file"),
        "walls": ((str, list), None, _names, "a name or a list of names of the mesh file's boundary groups: "
                                             "no-slip walls"),
        "inflow": ((str, list), None, _names, "a name or a list of names of the mesh file's boundary groups on one "
                                              "flat face: the inflow (flow.kind = 'inflow')"),
        "outflow": ((str, list), None, _names, "a name or a list of names of the mesh file's boundary groups: "
                                               "traction-free outflow"),
        "periodic": ((list,), None, _pairs, "a list of pairs of the mesh file's boundary groups on opposite faces "
                                            "of its bounding box, e.g. [[\"left\", \"right\"]]"),
    },
    "fluid": {
        "rho": ((_num,), 1000.0, lambda v: 1e-2 <= v <= 1e5,
                "a density in [0.01, 1e5] kg/m³ (from a rarefied gas to beyond the densest metal; plasma 1000)"),
        "mu": ((_num,), 1.2e-3, lambda v: 1e-7 <= v <= 1e6,
               "a viscosity in [1e-7, 1e6] Pa·s (from below any gas to pitch; plasma 1.2e-3)"),
    },
    "flow": {
        "kind": ((str,), "rest", lambda v: v in ("rest", "shear", "poiseuille", "inflow"),
                 "'rest', 'shear', 'poiseuille' or 'inflow' (the inflow groups of a domain.kind = 'mesh')"),
        "shear_rate": ((_num,), None, lambda v: 0 <= v <= 1e9, "a shear rate in [0, 1e9] 1/s"),
        "wall_speed": ((_num,), None, lambda v: 0 <= v <= MAX_SPEED,
                       f"a wall speed in [0, {MAX_SPEED:g}] m/s (walls move at ±wall_speed; {_MACH})"),
        "capillary_number": ((_num,), None, lambda v: v >= 0, "a capillary number >= 0 (§3.2, §3.5)"),
        "u_max": ((_num,), None, lambda v: 0 <= v <= MAX_SPEED,
                  f"a steady centre-line speed in [0, {MAX_SPEED:g}] m/s ({_MACH})"),
        "pressure_gradient": ((_num,), None, lambda v: v >= 0, "a driving pressure gradient -dp/dx >= 0 in Pa/m"),
        "u_mean": ((_num,), None, lambda v: 0 <= v <= MAX_SPEED,
                   f"a mean inflow speed in [0, {MAX_SPEED:g}] m/s (flow.kind = 'inflow'; {_MACH})"),
        "inflow_profile": ((str,), "parabolic", lambda v: v in ("parabolic", "uniform"),
                           "'parabolic' (zero at the inflow's edges; peak flow.u_max or mean flow.u_mean) or "
                           "'uniform' (flow.kind = 'inflow')"),
        "schedule": ((str,), "steady", lambda v: v in ("steady", "go-and-stop"), "'steady' or 'go-and-stop'"),
        "t_stop": ((_num,), None, lambda v: v > 0, "a positive time in s (the walls stop then)"),
        "initial": ((str,), "steady", lambda v: v in ("steady", "rest", "stokes", "navier-stokes"),
                    "'steady' (the imposed steady flow: its closed form where the geometry has one, "
                    "else the steady solve), 'stokes' or 'navier-stokes' (the discrete steady solve of that "
                    "kind, obstacles included: rbc_fem.fluid.steady) or 'rest' (fluid at rest, a start-up flow)"),
    },
    "time": {
        "dt": ((_num, str), None, _pos_or_auto, "a positive time step in s or 'auto'"),
        "t_end": ((_num,), None, lambda v: v > 0, "a positive end time in s"),
    },
    "numerics": {
        "fluid_step": ((str,), "auto", lambda v: v in ("auto", "lie", "monolithic"),
                       "'lie' (the dissertation's splitting (2.37)-(2.40)), 'monolithic' (backward-Euler "
                       "unsteady Stokes in one saddle-point solve, no splitting error; Stokes flow only) or "
                       "'auto' (monolithic under the semi-implicit coupling without advection, else lie)"),
        "projection": ((str,), "schur", lambda v: v in ("schur", "uzawa"), "'schur' or 'uzawa'"),
        "pressure_scheme": ((str,), "dissertation", lambda v: v in ("dissertation", "incremental", "rotational"),
                            "'dissertation' ((2.38) as written), 'incremental' or 'rotational' (pressure "
                            "correction: the steady state is the steady solution's; Lie step only)"),
        "convection": ((str,), "wave", lambda v: v in ("wave", "semi-implicit"),
                       "'wave' (the wave-like sub-step (2.39)) or 'semi-implicit' (in the diffusion step, about "
                       "u^{n+1/3}; needs advection on)"),
        "constrained_projection": ((bool,), False, None,
                                   "true or false (obstacles held in the projection too: the divergence-free "
                                   "velocity holds them; Lie step with obstacles only)"),
        "advection": ((bool, str), "auto", lambda v: v == "auto" if isinstance(v, str) else True,
                      "true, false or 'auto' (on when the Reynolds number >= numerics.reynolds_threshold)"),
        "advection_kernel": ((str,), "auto", lambda v: v in ("auto", "dolfinx", "lattice"),
                             "'auto' (the advection's forms by the lattice's compiled stencil where it applies: "
                             "a lattice on one rank without outflow, checked against the forms; else DOLFINx "
                             "assembly), 'dolfinx' (always assembled) or 'lattice' (the stencil required)"),
        "reynolds_threshold": ((_num,), 1.0, lambda v: v > 0, "a positive Reynolds number"),
        "mass": ((str,), "lumped", lambda v: v in ("lumped", "consistent"), "'lumped' or 'consistent'"),
        "uzawa_eps": ((_num,), 1e-16, lambda v: 0 < v < 1, "a tolerance in (0, 1) ((2.59))"),
        "diffusion_rtol": ((_num,), 1e-8, lambda v: 0 < v < 1, "a KSP tolerance in (0, 1)"),
        "dlm_route": ((str,), "saddle", lambda v: v in ("saddle", "uzawa"), "'saddle' or 'uzawa'"),
        "dlm_layout": ((str,), "dissertation", lambda v: v in ("dissertation", "hat-inset"),
                       "'dissertation' (lattice nodes deeper than h/2 and the points of ∂ω with P1 rows) or "
                       "'hat-inset' (bilinear/trilinear rows, nodes deeper than h, ∂ω moved h/2 inside: the "
                       "cylinder's drag within 1 % at D/h = 40, over-corrects thin passages; docs/dlm.md)"),
        "dt_safety": ((_num,), 0.5, lambda v: 0 < v <= 1, "a factor in (0, 1] applied to the estimated "
                                                         "stable dt when time.dt = 'auto'"),
        "shear_strain_per_step": ((_num,), 0.01, lambda v: 0 < v <= 1,
                                  "γ̇·dt in (0, 1] for the semi-implicit coupling when time.dt = 'auto'"),
        "fft_workers": ((int,), 1, lambda v: 1 <= v <= 256,
                        "a number of threads in 1..256 for the lattice Fourier solvers' transforms "
                        "(scipy.fft workers; 1: one thread per process, the right choice under MPI; "
                        "the number of cores for a serial 3D run)"),
    },
    "guard": {
        "enabled": ((bool,), True, None, "true or false"),
        "area_tolerance": ((_num,), 0.01, lambda v: v > 0,
                           "a positive relative area drift (the 2D ring; a 3D cell's is guard.surface_area_tolerance)"),
        "perimeter_tolerance": ((_num,), 0.05, lambda v: v > 0, "a positive relative perimeter drift"),
        "volume_tolerance": ((_num,), 0.004, lambda v: v > 0,
                             "a positive relative volume drift (3D cells; default ±0.4 %, §4.2.2)"),
        "surface_area_tolerance": ((_num,), 0.007, lambda v: v > 0,
                                   "a positive relative global-area drift (3D cells; default ±0.7 %, §4.2.2)"),
        "local_area_tolerance": ((_num, str), "auto", lambda v: v == "auto" if isinstance(v, str) else v > 0,
                                 "'auto' (§4.2.2's largest element-area change of the mesh level: 1 % at "
                                 "levels 1-2, 2 % at 3, 5 % at 4) or a positive relative change (3D cells)"),
        "energy_growth": ((_num,), 100.0, lambda v: v > 1, "a factor > 1 on the membrane energy"),
        "every": ((int,), 1, lambda v: v > 0, "a positive number of steps between checks"),
    },
    "output": {
        "every": ((int,), 100, lambda v: v > 0, "a positive number of steps"),
        "xdmf": ((bool, str), True, lambda v: isinstance(v, bool) or v in ("fluid", "membrane"),
                 "true (fluid and membrane), false, 'fluid' or 'membrane' (that one only)"),
        "plots": ((bool,), True, None, "true or false (PNG plots at the end of the run)"),
        "snapshots_every": ((int,), 10, lambda v: v >= 0,
                            "a number of records >= 0: a pyvista picture of a 3D cell's membrane every that many "
                            "records, in snapshots/ (0: none; only with output.plots)"),
        "checkpoint_every": ((int, str), "auto", lambda v: v == "auto" if isinstance(v, str) else v >= 0,
                             "'auto' (at the first record after every 10 minutes of wall time), or a number "
                             "of steps >= 0 (0: only at the end of the run)"),
    },
}

_OBSTACLE: dict[str, tuple] = {  # the parameters of rbc_fem.fluid.obstacles.obstacle_from_spec, by kind
    "kind": ((str,), "disc", lambda v: v in ("disc", "ball", "cylinder", "constriction"),
             "'disc' (2D), 'ball' (3D), 'cylinder' (3D, through the domain along its axis) or 'constriction' "
             "(the blockage (4.4) of §4.5, 2D along x or 3D along z)"),
    "center_um": ((list,), None, lambda v: len(v) in (2, 3) and all(isinstance(a, _num) for a in v),
                  "a list of 2 or 3 coordinates in µm (disc, ball, cylinder)"),
    "radius_um": ((_num,), None, lambda v: v > 0, "a positive radius in µm (disc, ball, cylinder)"),
    "axis": ((int,), None, lambda v: v in (0, 1, 2), "0 (x), 1 (y) or 2 (z): the cylinder's axis (default z)"),
    "length_um": ((_num,), None, lambda v: v > 0, "the constriction's length L in µm (default 50)"),
    "half_width_um": ((_num,), None, lambda v: v > 0, "the constriction's half width W in µm (default 5)"),
    "depth_um": ((_num,), None, lambda v: v > 0, "the 3D constriction's depth D in µm (default 10)"),
    "breaks_um": ((list,), None, lambda v: all(isinstance(a, _num) for a in v),
                  "the constriction's kinks along its length in µm (default [10, 40])"),
    "name": ((str,), None, None, "a string"),
}

#: the domain box a constriction of half width W, depth D and length L fills: (lower, upper) in µm
_CONSTRICTION_BOX = {2: lambda L, W, D: ([0.0, -W], [L, W]), 3: lambda L, W, D: ([-D / 2, -W, 0.0], [D / 2, W, L])}


def domain_bounds(d: dict) -> tuple[list[float], list[float]]:
    """The box of ``[domain]``: (lower, upper) corners in µm (``origin_um``, default 0)."""
    lo = list(d["origin_um"]) if d["origin_um"] is not None else [0.0] * len(d["size_um"])
    return lo, [a + L for a, L in zip(lo, d["size_um"])]


_REQUIRED = {("domain", "size_um"), ("domain", "h_um"), ("time", "dt"), ("time", "t_end")}


def default_value(dotted: str) -> tuple[bool, Any]:
    """(True, the schema's default) for a key ``section.key`` (top-level keys: ``key``), else (False, None)."""
    section, _, key = dotted.rpartition(".")
    if section == "cell":  # (checkpoints before the per-model keys: the ring's; a key added since: its model's)
        from .cells import CELL_MODELS, cell_schema

        spec = cell_schema("ring2d").get(key)
        if spec is None:
            spec = next((cell_schema(m)[key] for m in CELL_MODELS if key in cell_schema(m)), None)
    else:
        spec = _SCHEMA.get(section, {}).get(key)
    return (True, spec[1]) if spec is not None else (False, None)


def capillary_time(mu: float, R0: float, k_b: float, N: int) -> float:
    """Ca / γ̇ = μ R0³ / B with B = k_b l0 / 4, l0 = 2 R0 sin(π/N) (s); see the module docstring."""
    l0 = 2.0 * R0 * math.sin(math.pi / N)
    return mu * R0**3 / (k_b * l0 / 4.0)


@dataclass
class Scene:
    """A validated scene: ``values[section][key]``, defaults filled in.

    ``values["cell"]`` is None without a cell; ``values["obstacles"]`` is a list (possibly empty).
    ``profile`` is the applied profile (or None) and ``changed`` the keys it set.
    """

    name: str
    values: dict[str, Any] = field(default_factory=dict)
    profile: str | None = None
    changed: dict[str, Any] = field(default_factory=dict)
    profiles: tuple[str, ...] = ()

    def __getitem__(self, section: str):
        return self.values[section]

    @property
    def description(self) -> str:
        return self.values[""]["description"]


def _suggest(word: str, choices) -> str:
    close = difflib.get_close_matches(word, list(choices), n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


def _check_table(name, section, given, spec, where_prefix):
    for key in given:
        if key not in spec:
            where = f"{where_prefix}{key}"
            raise SceneError(f"{name}: unknown key {where!r}{_suggest(key, spec)}; "
                             f"accepted in [{section or 'top level'}]: {', '.join(spec)}")
    out = {}
    for key, (types, default, check, accepted) in spec.items():
        where = f"{where_prefix}{key}"
        if key not in given:
            if (section, key) in _REQUIRED and not (section == "domain" and given.get("kind") == "mesh"):
                raise SceneError(f"{name}: {where} is required ({accepted})")
            out[key] = default
            continue
        v = given[key]
        if isinstance(v, dict) and dict not in types:  # [section.key] or key = {...}
            raise SceneError(f"{name}: {where} is a table ({v!r}), not a value; accepted: {accepted}")
        if isinstance(v, bool) and bool not in types or not isinstance(v, types) or _has_bool(v):
            raise SceneError(f"{name}: {where} = {v!r} has the wrong type; accepted: {accepted}")
        if _nonfinite(v):  # every key: TOML's nan and inf are numbers, none a scene can run on
            raise SceneError(f"{name}: {where} = {v!r} is not a finite number; accepted: {accepted}")
        if check is not None and not check(v):
            raise SceneError(f"{name}: {where} = {v!r} is not accepted; accepted: {accepted}")
        lo, hi, why = _PLAUSIBLE.get((section, key), (-math.inf, math.inf, ""))
        if isinstance(v, _num) and not isinstance(v, bool) and not lo <= v <= hi:
            _warn(f"{name}: {where} = {v!r} lies outside [{lo:g}, {hi:g}] ({why}); it runs, but check the "
                  "value and its unit")
        out[key] = v
    return out


def merge_tables(base: dict, over: dict, prefix: str = "", changed: dict | None = None) -> dict:
    """``base`` with the keys of ``over`` laid over it, table by table (deep copies); the dotted
    keys set go to ``changed``."""
    changed = {} if changed is None else changed
    out = copy.deepcopy(base)
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = merge_tables(out[k], v, f"{prefix}{k}.", changed)
        else:
            out[k] = copy.deepcopy(v)
            changed[f"{prefix}{k}"] = v
    return out


def validate(raw: dict, name: str = "scene", profile: str | None = None,
             overrides: dict | None = None, base: Path | str | None = None) -> Scene:
    """Check a parsed TOML document against the schema; apply a profile, then ``overrides``
    (a nested dict); fill defaults. ``base``: the folder a relative ``domain.mesh`` is found in
    (the scene file's; default the working directory)."""
    raw = dict(raw)
    profiles = raw.pop("profiles", {})
    if not isinstance(profiles, dict) or not all(isinstance(p, dict) for p in profiles.values()):
        raise SceneError(f"{name}: [profiles] must hold tables [profiles.NAME]; got {profiles!r}")
    chosen = profile if profile is not None else raw.get("profile")
    changed: dict[str, Any] = {}
    if chosen is not None and not isinstance(chosen, str):
        raise SceneError(f"{name}: profile = {chosen!r} has the wrong type; accepted: the name of a [profiles.NAME] "
                         f"table ({', '.join(profiles) or 'the scene has none'})")
    if chosen is not None:
        if chosen not in profiles:
            raise SceneError(f"{name}: profile = {chosen!r} is not defined{_suggest(chosen, profiles)}; "
                             f"accepted: {', '.join(profiles) or 'none (the scene has no [profiles] tables)'}")
        if "profile" in profiles[chosen] or "profiles" in profiles[chosen]:
            raise SceneError(f"{name}: profiles.{chosen} may not set 'profile' or 'profiles'")
        raw = merge_tables(raw, profiles[chosen], "", changed)
    if overrides:
        raw = merge_tables(raw, overrides, "", changed)
    obstacles = raw.pop("obstacles", [])
    if not isinstance(obstacles, list) or not all(isinstance(o, dict) for o in obstacles):
        raise SceneError(f"{name}: obstacles must be an array of tables [[obstacles]] (one per obstacle); "
                         f"got {obstacles!r}")
    sections = [s for s in _SCHEMA if s] + ["cell"]
    for key, v in raw.items():
        tables = isinstance(v, list) and v and all(isinstance(o, dict) for o in v)
        if key in sections and not isinstance(v, dict):  # domain = 3 instead of [domain]
            raise SceneError(f"{name}: {key} = {v!r} is a value, but {key} is a section; accepted: a table "
                             f"[{key}] with its keys on the lines below it")
        if isinstance(v, dict) and key in _SCHEMA[""]:  # [description] instead of description = "..."
            raise SceneError(f"{name}: {key} is a table ({v!r}), not a value; accepted: {_SCHEMA[''][key][3]}")
        if isinstance(v, dict) and key not in sections or tables:
            kind = f"[[{key}]]" if tables else f"[{key}]"
            raise SceneError(f"{name}: unknown section {kind}{_suggest(key, sections + ['obstacles'])}; "
                             f"accepted: {', '.join(sections)}, [[obstacles]], profiles")
    values: dict[str, Any] = {}
    for section, spec in _SCHEMA.items():
        given = {k: v for k, v in raw.items() if not isinstance(v, dict)} if section == "" else raw.get(section, {})
        if not isinstance(given, dict):
            raise SceneError(f"{name}: [{section}] must be a table; got {given!r}")
        values[section] = _check_table(name, section, given, spec, "" if section == "" else f"{section}.")
    values["obstacles"] = [_check_table(name, "obstacles", o, _OBSTACLE, f"obstacles[{i}].")
                           for i, o in enumerate(obstacles)]
    values["cell"] = _cell_values(name, raw["cell"]) if "cell" in raw else None
    _check_consistency(name, values, base)
    return Scene(name, values, chosen, changed, tuple(profiles))


def _cell_values(name: str, given) -> dict:
    """``[cell]`` checked against the keys of its model (:mod:`rbc_fem.cells`)."""
    from .cells import cell_schema

    if not isinstance(given, dict):
        raise SceneError(f"{name}: [cell] must be a table; got {given!r}")
    spec = cell_schema("ring2d")
    model = given.get("model", spec["model"][1])
    if not isinstance(model, str) or not spec["model"][2](model):
        raise SceneError(f"{name}: cell.model = {model!r} is not accepted{_suggest(str(model), _cell_models())}; "
                         f"accepted: {spec['model'][3]}")
    return _check_table(name, "cell", given, cell_schema(model), "cell.")


def _cell_models() -> list[str]:
    from .cells import CELL_MODELS

    return list(CELL_MODELS)


def _check_consistency(name: str, values: dict, base=None) -> None:
    from .domain.lattice import cells_per_axis  # the mesh's own rule, checked before anything is built

    d, f, c = values["domain"], values["flow"], values["cell"]
    if d["kind"] == "mesh":
        _check_mesh_domain(name, values, base)
    else:
        _check_lattice(name, d, f, cells_per_axis)
    n = len(d["size_um"])
    speed_keys = {"shear": ("shear_rate", "wall_speed", "capillary_number"),
                  "poiseuille": ("u_max", "pressure_gradient", "capillary_number"), "inflow": ("u_max", "u_mean")}
    for kind, keys in speed_keys.items():
        given = [k for k in keys if f[k] is not None]
        if f["kind"] == kind and len(given) != 1:
            raise SceneError(f"{name}: flow.kind = {kind!r} needs exactly one of "
                             f"{', '.join('flow.' + k for k in keys)}; got {given or 'none'}")
    others = {"rest": speed_keys["shear"] + speed_keys["poiseuille"] + ("u_mean",),
              "shear": ("u_max", "pressure_gradient", "u_mean"), "poiseuille": ("shear_rate", "wall_speed", "u_mean"),
              "inflow": ("shear_rate", "wall_speed", "pressure_gradient", "capillary_number")}[f["kind"]]
    for k in others:
        if f[k] is not None:
            raise SceneError(f"{name}: flow.{k} = {f[k]!r} does not apply to flow.kind = {f['kind']!r}")
    if f["inflow_profile"] != "parabolic" and f["kind"] != "inflow":
        raise SceneError(f"{name}: flow.inflow_profile = {f['inflow_profile']!r} applies to flow.kind = 'inflow'; "
                         f"got flow.kind = {f['kind']!r}")
    if f["capillary_number"] is not None and c is None:
        raise SceneError(f"{name}: flow.capillary_number = {f['capillary_number']!r} needs a [cell] "
                         "(Ca is defined by the cell's bending modulus and radius)")
    if (f["schedule"] == "go-and-stop") != (f["t_stop"] is not None):
        raise SceneError(f"{name}: flow.schedule = {f['schedule']!r} and flow.t_stop = {f['t_stop']!r}: "
                         "'go-and-stop' needs flow.t_stop, and flow.t_stop needs schedule = 'go-and-stop'")
    if f["schedule"] == "go-and-stop" and f["kind"] != "shear":
        raise SceneError(f"{name}: flow.schedule = 'go-and-stop' applies to flow.kind = 'shear' "
                         f"(the walls stop); got flow.kind = {f['kind']!r}")
    _check_speeds(name, values)
    if c is not None:  # the model's own checks: placement, fit, resolution (rbc_fem.cells)
        from .cells import cell_model

        for message in cell_model(c["model"]).check(name, c, values):
            warnings.warn(f"{name}: {message}", SceneWarning, stacklevel=3)
    num = values["numerics"]
    if num["fluid_step"] == "monolithic" and num["advection"] is True:
        raise SceneError(f"{name}: numerics.fluid_step = 'monolithic' has no advection step, but numerics.advection "
                         "= true; accepted: advection false or 'auto' (off at Stokes Reynolds numbers), or "
                         "fluid_step 'lie'")
    if d["origin_um"] is not None and len(d["origin_um"]) != n:
        raise SceneError(f"{name}: domain.origin_um = {d['origin_um']!r} has {len(d['origin_um'])} coordinates; "
                         f"accepted: {n} (as domain.size_um)")
    for i, o in enumerate(values["obstacles"]):
        _check_obstacle_spec(name, i, o, n, d)
    _check_obstacles(name, values)
    t = values["time"]
    if isinstance(t["dt"], (int, float)) and t["t_end"] < t["dt"]:
        raise SceneError(f"{name}: time.t_end = {t['t_end']!r} is shorter than time.dt = {t['dt']!r}")
    _check_time(name, values)


def _check_lattice(name: str, d: dict, f: dict, cells_per_axis) -> None:
    """The lattice of ``[domain]`` (kind rectangle or box): its sizes and resolution; its faces'
    conditions where named (domain.walls, inflow, outflow, periodic: xmin, xmax, ymin, ...)."""
    if d["mesh"] is not None:
        raise SceneError(f"{name}: domain.mesh = {d['mesh']!r} applies to domain.kind = 'mesh' (a gmsh file); "
                         f"this domain is a {d['kind']!r}")
    n = len(d["size_um"])
    if (d["kind"] == "rectangle") != (n == 2):
        raise SceneError(f"{name}: domain.size_um = {d['size_um']!r} does not fit domain.kind = {d['kind']!r} "
                         "(a rectangle has 2 lengths, a box 3)")
    if d["geometry"] == "duct" and (d["kind"] != "box" or f["kind"] == "shear" or f["capillary_number"] is not None):
        raise SceneError(f"{name}: domain.geometry = 'duct' with domain.kind = {d['kind']!r}, flow.kind = {f['kind']!r}"
                         f"{', flow.capillary_number' if f['capillary_number'] is not None else ''}; accepted: a "
                         "'box' with flow.kind 'rest' or 'poiseuille' by u_max or pressure_gradient (the duct has no "
                         "moving walls, and its capillary-number mapping is not defined)")
    for a, L in enumerate(d["size_um"]):
        if L / (2 * d["h_um"]) > 1e12:  # (cells_per_axis would overflow)
            raise SceneError(f"{name}: domain.size_um = {d['size_um']!r} with domain.h_um = {d['h_um']!r}: "
                             f"{L / (2 * d['h_um']):.3g} coarse cells along {'xyz'[a]}; accepted: at most 1e12 "
                             "(and a run that fits the machine's memory)")
    try:
        coarse = cells_per_axis(d["size_um"], d["h_um"])
    except ValueError as e:
        raise SceneError(f"{name}: domain.size_um = {d['size_um']!r} with domain.h_um = {d['h_um']!r}: {e}; "
                         "accepted: lengths that are whole multiples of 2·h_um") from None
    _check_resolution(name, d, coarse)
    if f["kind"] == "inflow" and not uses_named_boundaries(d):
        raise SceneError(f"{name}: flow.kind = 'inflow' needs domain.inflow (a gmsh file's groups, or faces of the "
                         f"lattice: {_lattice_faces(n)}), domain.outflow and the other faces' conditions")
    if uses_named_boundaries(d):
        if f["kind"] not in ("rest", "inflow"):
            raise SceneError(f"{name}: flow.kind = {f['kind']!r} with named boundary conditions (domain.walls, inflow, "
                             "outflow, periodic); accepted: 'rest' or 'inflow' ('shear' and 'poiseuille' are the "
                             "periodic channel's, whose walls are implied)")
        if d["geometry"] != "channel":
            raise SceneError(f"{name}: domain.geometry = {d['geometry']!r} with named boundary conditions: the "
                             "conditions are the faces' (domain.walls, inflow, outflow, periodic)")
        _check_groups(name, {"domain": d, "flow": f}, _lattice_faces(n), where=f"the {d['kind']}")
        try:
            mesh_flow_geometry({"domain": d, "flow": f})
        except ValueError as e:
            raise SceneError(f"{name}: the {d['kind']}'s faces: {e}") from None


#: the [domain] keys naming boundary conditions (a gmsh file's groups, a lattice's faces)
_GROUP_KEYS = ("walls", "inflow", "outflow", "periodic")
_CONDITIONS = ("walls", "inflow", "outflow")


def uses_named_boundaries(d: dict) -> bool:
    """Whether ``[domain]`` gives its boundaries' conditions by name (a gmsh file always does), so
    that its flow is a :class:`~rbc_fem.fluid.flows.MeshFlow` rather than the plane channel or duct."""
    return d["kind"] == "mesh" or any(d[k] is not None for k in _GROUP_KEYS)


def _lattice_faces(n: int) -> list[str]:
    return [f"{_AXES[a]}{e}" for a in range(n) for e in ("min", "max")]


def _group_list(v) -> list[str]:
    return [] if v is None else [v] if isinstance(v, str) else list(v)


def _mesh_file(name: str, d: dict, base) -> tuple[str, Any]:
    """The absolute path of ``domain.mesh`` and its :class:`~rbc_fem.domain.user_mesh.MeshFileInfo`."""
    from .domain.user_mesh import UNITS, inspect_mesh_file

    if d["mesh"] is None:
        raise SceneError(f"{name}: domain.kind = 'mesh' needs domain.mesh (a gmsh .geo or .msh file, relative to the "
                         "scene file)")
    path = Path(d["mesh"]).expanduser()
    path = path if path.is_absolute() else Path(base if base is not None else Path.cwd()) / path
    path = str(path.resolve())
    if path.endswith(".geo") and d["h_um"] is None:
        raise SceneError(f"{name}: domain.mesh = {d['mesh']!r} is a .geo file: domain.h_um (the fine mesh size; gmsh "
                         "meshes at 2·h_um) is required")
    if path.endswith(".msh") and d["h_um"] is not None:
        raise SceneError(f"{name}: domain.h_um = {d['h_um']!r} does not apply to the .msh file domain.mesh = "
                         f"{d['mesh']!r} (its mesh is fixed; h is half its longest edge); accepted: no domain.h_um, "
                         "or a .geo file")
    h = None if d["h_um"] is None else d["h_um"] * UM / UNITS[d["unit"]]
    try:
        return path, inspect_mesh_file(path, h)
    except ValueError as e:
        raise SceneError(f"{name}: domain.mesh = {d['mesh']!r}: {e}") from None


def _check_groups(name: str, values: dict, groups: list[str], other: tuple = (), dim: int = 0,
                  where: str = "the domain") -> None:
    """Every boundary group has exactly one condition (domain.walls, inflow, outflow, periodic) and
    every group named exists; an inflow has an outflow."""
    d, f = values["domain"], values["flow"]
    given = {k: _group_list(d[k]) for k in _CONDITIONS}
    given["periodic"] = [g for pair in (d["periodic"] or []) for g in pair]
    seen: dict[str, str] = {}
    for key, names in given.items():
        for g in names:
            if g not in groups:
                what = (f"a group of dimension {dim} (cells), not of boundary facets" if g in other
                        else f"not a boundary group of the file{_suggest(g, groups)}" if d["kind"] == "mesh"
                        else f"not a face of the {d['kind']}{_suggest(g, groups)}")
                raise SceneError(f"{name}: domain.{key} names {g!r}: {what}; {where} has the boundary groups "
                                 f"{groups}")
            if g in seen:
                raise SceneError(f"{name}: group {g!r} is given twice (domain.{seen[g]} and domain.{key}); accepted: "
                                 "one condition per group")
            seen[g] = key
    bare = [g for g in groups if g not in seen]
    if bare:
        raise SceneError(f"{name}: the boundary group{'s' if len(bare) > 1 else ''} {bare} of {where} "
                         f"{'have' if len(bare) > 1 else 'has'} no condition; accepted: each of {groups} named in "
                         "domain.walls, domain.inflow, domain.outflow or domain.periodic")
    if f["kind"] == "inflow" and not given["inflow"]:
        raise SceneError(f"{name}: flow.kind = 'inflow' needs domain.inflow (one or more of {groups})")
    if f["kind"] == "inflow" and not given["outflow"]:
        raise SceneError(f"{name}: flow.kind = 'inflow' without domain.outflow: the inflow's volume has nowhere to go "
                         f"(the flow is incompressible); accepted: an outflow among {groups}")


def _check_mesh_domain(name: str, values: dict, base) -> None:
    """``[domain]`` of kind "mesh": the file reads (and a .geo meshes), every named boundary group of
    the file has exactly one condition (domain.walls, inflow, outflow, periodic) and every group named
    exists; the inflow and periodic faces fit (:meth:`~rbc_fem.fluid.flows.MeshFlow.from_groups`);
    no cell or obstacles (they need the lattice). Fills ``domain.mesh`` (absolute), ``size_um`` and
    ``origin_um`` (the file's bounding box) and, for a .msh, ``h_um``."""
    from .domain.user_mesh import UNITS

    d, f = values["domain"], values["flow"]
    for key, v in (("size_um", d["size_um"]), ("origin_um", d["origin_um"])):
        if v is not None:
            raise SceneError(f"{name}: domain.{key} = {v!r} does not apply to domain.kind = 'mesh' (the mesh file "
                             "fixes the domain); accepted: no domain.size_um or domain.origin_um")
    if d["geometry"] != "channel":
        raise SceneError(f"{name}: domain.geometry = {d['geometry']!r} does not apply to domain.kind = 'mesh' (its "
                         "flow geometry is its groups: domain.walls, inflow, outflow, periodic)")
    if values["cell"] is not None or values["obstacles"]:
        raise SceneError(f"{name}: a {'[cell]' if values['cell'] is not None else '[[obstacles]]'} in a domain of kind "
                         "'mesh': the immersed boundary and the DLM obstacles need the lattice (domain.kind "
                         "'rectangle' or 'box'); accepted: a mesh domain with fluid only (body-fitted obstacles are "
                         "holes of the mesh, their boundaries walls)")
    if f["kind"] not in ("rest", "inflow"):
        raise SceneError(f"{name}: flow.kind = {f['kind']!r} in a domain of kind 'mesh'; accepted: 'rest' or 'inflow' "
                         "(a profile on domain.inflow)")
    path, info = _mesh_file(name, d, base)
    where = f"domain.mesh = {d['mesh']!r}"
    _check_groups(name, values, info.group_names, info.other_groups, info.dim, where)
    s = UNITS[d["unit"]] / UM  # the file's unit in µm
    d["mesh"] = path
    d["origin_um"] = [float(v) * s for v in info.lower]
    d["size_um"] = [float(b - a) * s for a, b in zip(info.lower, info.upper)]
    if d["h_um"] is None:
        d["h_um"] = 0.5 * info.longest_edge * s
    try:
        mesh_flow_geometry(values)
    except ValueError as e:
        raise SceneError(f"{name}: {where}: {e}") from None


def mesh_flow_geometry(values: dict):
    """The :class:`~rbc_fem.fluid.flows.MeshFlow` of a scene's values whose boundaries are named
    (:func:`uses_named_boundaries`: a gmsh file's groups, or a lattice's faces; lengths in m)."""
    from .domain.user_mesh import UNITS, inspect_mesh_file
    from .fluid.flows import MeshFlow

    d, f = values["domain"], values["flow"]
    walled = ()
    if d["kind"] == "mesh":
        u = UNITS[d["unit"]]
        info = inspect_mesh_file(d["mesh"], None if d["mesh"].endswith(".msh") else d["h_um"] * UM / u)
        boxes = {k: (np.asarray(g.lower) * u, np.asarray(g.upper) * u) for k, g in info.boundary_groups.items()}
        dim, lo, hi = info.dim, np.asarray(info.lower) * u, np.asarray(info.upper) * u
    else:  # the lattice's faces xmin, xmax, ...
        lo, hi = (np.asarray(b, dtype=float) * UM for b in domain_bounds(d))
        dim, boxes = len(lo), {}
        for a in range(dim):
            for e, v in (("min", lo[a]), ("max", hi[a])):
                f_lo, f_hi = lo.copy(), hi.copy()
                f_lo[a] = f_hi[a] = v
                boxes[f"{_AXES[a]}{e}"] = (f_lo, f_hi)
        walls = set(_group_list(d["walls"]))
        walled = tuple(a for a in range(dim) if {f"{_AXES[a]}min", f"{_AXES[a]}max"} <= walls)
    return MeshFlow.from_groups(dim, lo, hi, boxes, walled=walled,
                                walls=_group_list(d["walls"]), inflow=_group_list(d["inflow"]),
                                outflow=_group_list(d["outflow"]), periodic=[tuple(p) for p in d["periodic"] or []],
                                profile=f["inflow_profile"])


_AXES = "xyz"


def _check_resolution(name: str, d: dict, coarse: list[int]) -> None:
    """At least two coarse cells (2h) along every axis: with one, P1 on T_2h has no interior node."""
    for a, m in enumerate(coarse):
        if m < 2:
            raise SceneError(f"{name}: domain.h_um = {d['h_um']!r} is too coarse for domain.size_um = "
                             f"{d['size_um']!r}: {m} coarse cell (2·h_um) along {_AXES[a]}; accepted: h_um <= "
                             f"{d['size_um'][a] / 4:g} (at least 2 coarse cells along each axis)")


def _check_speeds(name: str, values: dict) -> None:
    """The imposed flow's largest speed (wall speed γ̇W/2, centre-line speed GW²/(8μ)) within
    incompressible flow (:data:`MAX_SPEED`), and warned above 1 m/s. (A capillary number's speed
    depends on the cell's modulus: :func:`rbc_fem.effects.imposed_flow`.)"""
    f, mu, d = values["flow"], values["fluid"]["mu"], values["domain"]
    # the channel's width; a duct's smaller side (its centre speed is below the channel's of that width)
    W = (min(d["size_um"][:2]) if d.get("geometry") == "duct" else d["size_um"][1]) * UM
    derived = []
    if f["kind"] == "shear" and f["shear_rate"] is not None:
        derived.append(("flow.shear_rate", f["shear_rate"], "the walls then move at ±γ̇W/2", f["shear_rate"] * W / 2))
    if f["kind"] == "poiseuille" and f["pressure_gradient"] is not None:
        derived.append(("flow.pressure_gradient", f["pressure_gradient"], "the centre-line speed GW²/(8μ)",
                        f["pressure_gradient"] * W**2 / (8.0 * mu)))
    for key, v, what, U in derived:
        if U > MAX_SPEED:
            raise SceneError(f"{name}: {key} = {v!r} in the {W / UM:g} µm channel gives {U:.3g} m/s ({what}); "
                             f"accepted: at most {MAX_SPEED:g} m/s ({_MACH})")
        if U > 1.0:
            _warn(f"{name}: {key} = {v!r} gives {U:.3g} m/s ({what}): faster than blood moves anywhere "
                  "(~1 m/s in the aorta); it runs, but check the value and its unit")


def _obstacle_clearance(values: dict, h: float) -> float:
    """The largest distance (µm) from a point of the domain to the nearest obstacle surface, outside
    every obstacle (minimum image along the periodic axes: x, and z in 3D; z in a duct); <= 0: covered. Sampled on
    the lattice of spacing h, or at most 256 (2D) / 64 (3D) points per axis, plus what a coarser
    sampling may have missed (so that a domain is never called covered that is not)."""
    L = np.asarray(values["domain"]["size_um"], dtype=float)
    lo = np.asarray(domain_bounds(values["domain"])[0], dtype=float)
    n = len(L)
    most = 256 if n == 2 else 64
    axes = [np.linspace(lo[a], lo[a] + L[a], int(min(L[a] / h, most)) + 1) for a in range(n)]
    slack = math.sqrt(sum(max(0.0, (ax[1] - ax[0]) - h) ** 2 for ax in axes)) / 2
    x = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, n)
    clear = np.full(x.shape[0], np.inf)
    periodic = [2] if values["domain"].get("geometry") == "duct" else [0] if n == 2 else [0, 2]
    for o in _round(values["obstacles"]):
        r = x - np.asarray(o["center_um"], dtype=float)
        for a in periodic:
            r[:, a] -= L[a] * np.round(r[:, a] / L[a])
        if o["kind"] == "cylinder":  # the distance from its axis
            r[:, 2 if o["axis"] is None else o["axis"]] = 0.0
        clear = np.minimum(clear, np.linalg.norm(r, axis=1) - o["radius_um"])
    return float(clear.max()) + slack


def _round(obstacles: list[dict]) -> list[dict]:
    """The obstacles given by a centre and a radius (disc, ball, cylinder; not the constriction)."""
    return [o for o in obstacles if o["kind"] != "constriction"]


def _check_obstacle_spec(name: str, i: int, o: dict, n: int, d: dict) -> None:
    """The obstacle builds (:func:`rbc_fem.fluid.obstacles.obstacle_from_spec` checks its parameters
    for its kind in n dimensions), and a constriction fills the domain's box."""
    from .fluid.obstacles import obstacle_from_spec

    params = {k: v for k, v in o.items() if k != "kind" and v is not None}
    if o["kind"] != "constriction" and o["center_um"] is not None and len(o["center_um"]) != n:
        raise SceneError(f"{name}: obstacles[{i}].center_um = {o['center_um']!r} has {len(o['center_um'])} "
                         f"coordinates; accepted: {n} in this {n}D domain")
    try:
        ob = obstacle_from_spec(o["kind"], n, **params)
    except ValueError as e:
        raise SceneError(f"{name}: obstacles[{i}] (kind {o['kind']!r}): {e}") from None
    if o["kind"] == "constriction":
        lo, hi = _CONSTRICTION_BOX[n](ob.length, ob.half_width, ob.depth)  # (µm)
        dlo, dhi = domain_bounds(d)
        if not (np.allclose(lo, dlo) and np.allclose(hi, dhi)):
            raise SceneError(f"{name}: obstacles[{i}] (kind 'constriction') fills the box {lo} – {hi} µm; the domain "
                             f"is {dlo} – {dhi} µm; accepted: domain.origin_um = {lo} and domain.size_um = "
                             f"{[b - a for a, b in zip(lo, hi)]} (or the constriction's lengths of this domain)")


def _check_obstacles(name: str, values: dict) -> None:
    """Each obstacle's centre inside the domain and its radius at least h (the fictitious domain
    resolves nothing smaller); together they leave fluid wider than 2h somewhere (a domain covered
    leaves the constraint system singular: the DLM solve fails)."""
    d = values["domain"]
    h = d["h_um"]
    lo, hi = domain_bounds(d)
    box = " × ".join(f"[{a:g}, {b:g}]" for a, b in zip(lo, hi))
    for i, o in enumerate(values["obstacles"]):
        if o["kind"] == "constriction":
            continue
        c, r = o["center_um"], o["radius_um"]
        if not all(a <= x <= b for x, a, b in zip(c, lo, hi)):
            raise SceneError(f"{name}: obstacles[{i}].center_um = {c!r} lies outside the domain {box} µm; "
                             "accepted: a centre inside it")
        if r < h:
            raise SceneError(f"{name}: obstacles[{i}].radius_um = {r!r} is below the mesh size domain.h_um = {h!r}: "
                             f"the fictitious domain cannot resolve it; accepted: radius_um >= {h:g}")
    if _round(values["obstacles"]) and _obstacle_clearance(values, h) < 2 * h:
        radii = ", ".join(f"obstacles[{i}].radius_um = {o['radius_um']!r}" for i, o in enumerate(values["obstacles"])
                          if o["kind"] != "constriction")
        raise SceneError(f"{name}: {radii} cover{'s' if len(_round(values['obstacles'])) == 1 else ''} the "
                         f"domain {box} µm: no fluid is left wider than 2·h_um = {2 * h:g} µm (the DLM system would "
                         "be singular); accepted: obstacles that leave fluid around them")


def _check_time(name: str, values: dict) -> None:
    """Δt not below :data:`MIN_DT`, at most :data:`MAX_STEPS` steps (warned above :data:`WARN_STEPS`),
    and go-and-stop's t_stop within the run (warned)."""
    t, f = values["time"], values["flow"]
    dt, t_end = t["dt"], t["t_end"]
    if isinstance(dt, (int, float)):
        if dt < MIN_DT:
            raise SceneError(f"{name}: time.dt = {dt!r} is below {MIN_DT:g} s, where t + dt loses the step's digits; "
                             f"accepted: a time step >= {MIN_DT:g} s (or 'auto')")
        steps = t_end / dt
        if steps > MAX_STEPS:
            raise SceneError(f"{name}: time.t_end / time.dt = {t_end!r} / {dt!r} = {steps:.3g} steps; accepted: at most "
                             f"{MAX_STEPS:.0e} steps (at 1 ms per step {steps * 1e-3 / 86400 / 365:.3g} years)")
        if steps > WARN_STEPS:
            _warn(f"{name}: time.t_end / time.dt = {steps:.3g} steps: {steps * 1e-2 / 86400:.3g} days at 10 ms per "
                  "step; it runs (checkpoints let it continue), but check time.dt and time.t_end")
    if f["t_stop"] is not None and f["t_stop"] > t_end:  # (t_stop = t_end: a go leg that ends as the walls stop)
        _warn(f"{name}: flow.t_stop = {f['t_stop']!r} > time.t_end = {t_end!r}: the walls never stop within the run")


def bundled_scenes() -> dict[str, Path]:
    """Name -> path of the scenes shipped with the package."""
    folder = resources.files("rbc_fem") / "scenes"
    return {p.name[:-5]: Path(str(p)) for p in folder.iterdir() if p.name.endswith(".toml")}


def load_scene(name_or_path: str | Path | None = None, profile: str | None = None,
               overrides: dict | None = None) -> Scene:
    """Load a bundled scene by name, or a TOML file by path (default: :data:`DEFAULT_SCENE`).

    ``profile`` picks a ``[profiles.NAME]`` table (default: the scene's ``profile`` key);
    ``overrides`` is a nested dict merged last (as a demo or a study changes one knob).
    """
    name_or_path = DEFAULT_SCENE if name_or_path is None else name_or_path
    bundled = bundled_scenes()
    path = bundled.get(str(name_or_path), Path(name_or_path))
    return validate(_read_toml(path, str(name_or_path), bundled), name=path.stem, profile=profile,
                    overrides=overrides, base=path.resolve().parent)


_MAX_SCENE_BYTES = 16 * 2**20


def _read_toml(path: Path, asked: str, bundled: dict[str, Path]) -> dict:
    """The parsed TOML of a scene file; SceneError for what is not one (missing, a directory, not
    UTF-8 text, empty, unreadable, not TOML)."""
    if path.is_dir():
        raise SceneError(f"scene {asked!r}: a directory, not a scene file; accepted: a .toml file or a "
                         f"bundled scene ({', '.join(sorted(bundled))})")
    if not path.is_file():
        raise SceneError(f"scene {asked!r}: " + ("not a regular file" if path.exists() else "no such file")
                         + f", and not a bundled scene ({', '.join(sorted(bundled))}){_suggest(asked, bundled)}")
    try:
        size = path.stat().st_size
        if size > _MAX_SCENE_BYTES:
            raise SceneError(f"scene {str(path)!r}: {size / 2**20:.1f} MiB, too large for a scene file (a scene is a "
                             f"few kB of TOML); accepted: at most {_MAX_SCENE_BYTES // 2**20} MiB")
        data = path.read_bytes()
    except OSError as e:
        raise SceneError(f"scene {str(path)!r}: cannot be read ({e.strerror or e})") from None
    try:
        text = data.decode("utf-8-sig")  # (a byte-order mark, as some editors write, is dropped)
    except UnicodeDecodeError as e:
        raise SceneError(f"scene {str(path)!r}: not UTF-8 text (byte {data[e.start]:#04x} at offset {e.start}); "
                         "accepted: a TOML text file in UTF-8") from None
    if not text.strip():
        raise SceneError(f"scene {str(path)!r}: the file is empty; accepted: a TOML scene with at least [domain] "
                         "and [time] (see rbc-fem scenes and rbc_fem/scenes/*.toml)")
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise SceneError(f"scene {str(path)!r}: not valid TOML: {e}") from None
    if not raw:
        raise SceneError(f"scene {str(path)!r}: the file holds no settings (comments only); accepted: a TOML scene "
                         "with at least [domain] and [time] (see rbc-fem scenes and rbc_fem/scenes/*.toml)")
    return raw
