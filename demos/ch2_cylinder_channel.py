# # Chapter 2: steady flow past a cylinder in a channel (Schäfer–Turek 2D-1, Re = 20)
#
# The fluid core of §2.3 on a classic benchmark it was not written for: a cylinder of diameter D
# in a channel with a parabolic inflow, no-slip walls and a traction-free ("do nothing") outflow,
# at Re = Ū D / ν = 20, where the flow is steady. The benchmark (Schäfer & Turek 1996, test 2D-1;
# reference values of John & Matthies 2001 and Nabh 1998) gives the drag and lift coefficients
# c_D, c_L = 2 F / (ρ Ū² D) and the pressure difference Δp = p(front) - p(back) of the cylinder.
#
# The scene `rbc_fem/scenes/cylinder_channel_2d.toml` is the benchmark scaled by 1e-3 (the channel
# 2.2 × 0.41 mm, D = 100 µm at (200, 200) µm) with water and the benchmark's speeds (u_max = 0.3
# m/s, Ū = 0.2 m/s), so that c_D, c_L and Δp/ρ compare directly with the benchmark's values. Its
# domain is the gmsh file `meshes/cylinder_channel_2d.geo` with the physical groups inlet, outlet,
# walls and cylinder, mapped to their conditions in the scene's `[domain]`.
#
# Three routes, each with its convergence:
#
# 1. **body-fitted, steady**: the steady Navier–Stokes solve (Newton, `rbc_fem.fluid.steady`) on the
#    gmsh mesh, which is also the scene's initial state (`flow.initial = "steady"`); forces by the
#    consistent residual form and by the surface integral of σn (`rbc_fem.fluid.forces`), in h;
# 2. **body-fitted, time-marched**: the scene's own fluid step from that steady state until it stops
#    changing: the dissertation's Lie splitting (2.37)–(2.40), whose fixed point carries an O(Δt)
#    splitting error, in Δt (and h); and the incremental pressure correction with semi-implicit
#    convection (`numerics.pressure_scheme`, `numerics.convection`), whose fixed point is the
#    discrete steady solution;
# 3. **DLM on the lattice**: the same channel as a uniform lattice with the cylinder a `disc`
#    obstacle (§2.3.6), the faces named as walls, inflow and outflow: its steady solve (the
#    multipliers a third block of the Newton system) in h, and one time-marched run.
#
# `[mpiexec -n 2] python demos/ch2_cylinder_channel.py [--profile quick|dissertation] [--smoke] [--out DIR] [--record]`
#
# The quick profile (D/h = 5, 10, 20 body-fitted; Δt = D/Ū / 10 … / 80 at D/h = 10; DLM at D/h = 20
# and 40) takes a few minutes on one core; the dissertation profile refines each once more. The
# outcome asserted: the body-fitted steady drag on the finest mesh within 0.5 % of the reference,
# the incremental route's fixed point equal to the steady solve (1e-6), the Lie route's error
# shrinking with Δt, the DLM constraints held (slip below 1e-10 Ū) and its drag within 5 %.

# +
import time

import numpy as np

from rbc_fem._dolfinx import MPI
from rbc_fem.fluid.forces import BoundaryForce, PointValues
from rbc_fem.runs import demo_arguments, markdown_table, write_results
from rbc_fem.scene import load_scene, validate
from rbc_fem.simulation import Simulation

SCENE = "cylinder_channel_2d"
comm = MPI.COMM_WORLD
args = demo_arguments("Steady flow past a cylinder in a channel (Schäfer–Turek 2D-1, Re = 20): body-fitted and DLM",
                      "output/ch2_cylinder_channel")
REF = {"c_D": 5.57953523384, "c_L": 0.010618948146, "dp": 0.11752016697}  # the benchmark's units
RHO, U_BAR, D = 1000.0, 0.2, 100e-6  # the scene's ρ (kg/m³), Ū = 2/3 u_max (m/s), D (m)
T_FLOW = D / U_BAR  # the flow time D/Ū = 5e-4 s
FRONT_BACK = np.array([[150e-6, 200e-6], [250e-6, 200e-6]])  # the benchmark's pressure points (m)

#: per profile: body-fitted h (µm), the marched h and steps per flow time, the DLM lattice h (µm)
PLAN = {
    "smoke": dict(h=[20.0], march_h=[20.0], steps=[10], incremental=[10], dlm_h=[5.0], dlm_steps=10, flows=2),
    "quick": dict(h=[20.0, 10.0, 5.0], march_h=[10.0], steps=[10, 20, 40, 80], incremental=[20],
                  dlm_h=[5.0, 2.5], dlm_steps=20, flows=40),
    "dissertation": dict(h=[20.0, 10.0, 5.0, 2.5, 1.25], march_h=[10.0, 5.0], steps=[10, 20, 40, 80, 160],
                         incremental=[10, 20, 40], dlm_h=[5.0, 2.5, 5.0 / 3.0], dlm_steps=20, flows=40),
}[("smoke" if args.smoke else args.profile)]
numbers: dict[str, dict] = {}
t_start = time.perf_counter()


def coefficients(system, u, p):
    """c_D, c_L by the residual form and by the surface integral, and Δp/ρ (the benchmark's units)."""
    cyl = BoundaryForce(system, "cylinder", torque_about_um=(200.0, 200.0))
    scale = 2.0 / (RHO * U_BAR**2 * D)
    fr, fs = cyl.residual(u, p).force * scale, cyl.surface(u, p).force * scale
    pa, pb = PointValues(system, FRONT_BACK).pressure(p)
    return {"c_D": fr[0], "c_L": fr[1], "c_D_surface": fs[0], "c_L_surface": fs[1], "dp": (pa - pb) / RHO}


def err(v, key):
    return (v - REF[key]) / REF[key]


def orders(hs, values, key):
    """Observed orders log(e_i / e_i+1) / log(h_i / h_i+1) of the errors against the reference."""
    e = [abs(err(v, key)) for v in values]
    return [np.log(e[i] / e[i + 1]) / np.log(hs[i] / hs[i + 1]) for i in range(len(e) - 1)]
# -

# ## 1. Body-fitted, steady: convergence in h
#
# Each mesh is the scene with `domain.h_um` changed: gmsh meshes the `.geo` at 2h (growing to 8h
# away from the cylinder) as T_2h, refined once to T_h. Building the scene runs the steady solve.

# +
steady_rows, steady = [], {}
for h in PLAN["h"]:
    c0 = time.perf_counter()
    sim = Simulation(load_scene(SCENE, overrides={"domain": {"h_um": h}}), comm=comm)
    c = coefficients(sim.system, sim.fluid.u, sim.initial_pressure)
    steady[h] = c
    n_u = sim.system.Ru.n_reduced_global
    numbers[f"steady h={h:g}"] = {**c, "velocity_unknowns": n_u, "newton_its": sim.initial_solve.iterations}
    steady_rows.append([f"{h:g}", f"{D / (h * 1e-6):.0f}", n_u, sim.initial_solve.iterations,
                        f"{time.perf_counter() - c0:.1f}", f"{c['c_D']:.5f}", f"{err(c['c_D'], 'c_D'):+.2e}",
                        f"{c['c_D_surface']:.5f}", f"{err(c['c_D_surface'], 'c_D'):+.2e}", f"{c['c_L']:.6f}",
                        f"{err(c['c_L'], 'c_L'):+.2e}", f"{c['dp']:.5f}", f"{err(c['dp'], 'dp'):+.2e}"])
hs = PLAN["h"]
steady_text = markdown_table(["h (µm)", "D/h", "velocity unknowns", "Newton its", "set-up + solve s", "c_D", "err",
                              "c_D surface", "err", "c_L", "err", "Δp/ρ", "err"], steady_rows)
if len(hs) > 1:
    steady_text += "\n\nObserved orders in h: " + "; ".join(
        f"{k}: " + ", ".join(f"{o:.2f}" for o in orders(hs, [steady[h][k] for h in hs], k.split("_surface")[0]))
        for k in ("c_D", "c_D_surface", "c_L", "dp"))
# -

# ## 2. Body-fitted, time-marched: the splitting's fixed point in Δt
#
# From the steady state the scene's fluid step runs with Δt = (D/Ū)/n until c_D changes by less than
# 1e-7 (relative) over a flow time (at most `flows` flow times). The Lie splitting of the dissertation
# (projection, wave-like advection, diffusion) stops at a state O(Δt) away from the steady solution;
# the incremental pressure correction with semi-implicit convection stops at the steady solution
# itself. Forces of the marched state by the residual form of (uⁿ, pⁿ).

# +
def march(h: float, n: int, scheme: str, convection: str) -> tuple[dict, int, float]:
    over = {"domain": {"h_um": h}, "time": {"dt": T_FLOW / n, "t_end": 1.0},
            "numerics": {"pressure_scheme": scheme, "convection": convection}}
    sim = Simulation(load_scene(SCENE, overrides=over), comm=comm)
    c0 = time.perf_counter()
    prev = coefficients(sim.system, sim.fluid.u, sim.initial_pressure)["c_D"]
    for k in range(1, PLAN["flows"] + 1):
        for _ in range(n):
            sim.step()
        c = coefficients(sim.system, sim.fluid.u, sim.fluid.p)
        if abs(c["c_D"] - prev) < 1e-7 * abs(c["c_D"]):
            break
        prev = c["c_D"]
    return c, k, time.perf_counter() - c0


march_rows, marched = [], {}
routes = [("dissertation", "wave", PLAN["steps"]), ("incremental", "semi-implicit", PLAN["incremental"])]
for h in PLAN["march_h"]:
    for scheme, convection, steps in routes:
        for n in steps:
            c, flows, secs = march(h, n, scheme, convection)
            marched[(h, scheme, n)] = c
            s = steady[h]
            numbers[f"marched h={h:g} {scheme} n={n}"] = {**c, "flow_times": flows}
            march_rows.append([f"{h:g}", f"{scheme} + {convection}", n, flows, f"{secs:.1f}", f"{c['c_D']:.5f}",
                               f"{(c['c_D'] - s['c_D']) / s['c_D']:+.2e}", f"{c['c_L']:.6f}",
                               f"{(c['c_L'] - s['c_L']) / s['c_L']:+.2e}", f"{c['dp']:.5f}",
                               f"{(c['dp'] - s['dp']) / s['dp']:+.2e}", f"{err(c['c_D'], 'c_D'):+.2e}"])
march_text = markdown_table(["h (µm)", "route", "steps per D/Ū", "flow times", "s", "c_D", "vs steady", "c_L",
                             "vs steady", "Δp/ρ", "vs steady", "c_D vs reference"], march_rows)
# -

# ## 3. DLM on the lattice
#
# The lattice 2200 × 410 µm (h divides 5 µm so that T_2h fits it) with the faces xmin (inflow),
# xmax (outflow), ymin and ymax (walls) named, and the cylinder a `disc` obstacle: the same scene
# otherwise. Its steady solve holds the constraint points' velocity to round-off; the force on the
# cylinder is -Σλ. Then one time-marched run (the Lie step with the DLM diffusion step).

# +
base = load_scene(SCENE).values


def dlm_scene(h: float, **over):
    raw = {"domain": {"size_um": [2200.0, 410.0], "h_um": h, "walls": ["ymin", "ymax"], "inflow": "xmin",
                      "outflow": "xmax"},
           "fluid": dict(base["fluid"]), "flow": {k: base["flow"][k] for k in ("kind", "u_max", "initial")},
           "obstacles": [{"kind": "disc", "center_um": [200.0, 200.0], "radius_um": 50.0, "name": "cylinder"}],
           "time": {"dt": T_FLOW / PLAN["dlm_steps"], "t_end": 1.0}}
    for k, v in over.items():
        raw[k].update(v)
    return validate(raw, name=f"{SCENE}_dlm")


def dlm_coefficients(sim, t):
    F = sim.constraints.hydrodynamic(t)[0][0] * 2.0 / (RHO * U_BAR**2 * D)
    p = sim.initial_pressure if t is None else sim.fluid.p
    pa, pb = PointValues(sim.system, FRONT_BACK).pressure(p)
    return {"c_D": F[0], "c_L": F[1], "dp": (pa - pb) / RHO,
            "slip": sim.constraints.max_violation(sim.fluid.u) / U_BAR}


dlm_rows = []
for h in PLAN["dlm_h"]:
    c0 = time.perf_counter()
    sim = Simulation(dlm_scene(h), comm=comm)
    c = dlm_coefficients(sim, None)
    numbers[f"dlm steady h={h:g}"] = {**c, "velocity_unknowns": sim.system.Ru.n_reduced_global,
                                      "points": sim.constraints.n_global}
    dlm_rows.append([f"{h:.4g}", f"{D / (h * 1e-6):.0f}", "steady", sim.system.Ru.n_reduced_global,
                     sim.constraints.n_global, f"{time.perf_counter() - c0:.1f}", f"{c['c_D']:.5f}",
                     f"{err(c['c_D'], 'c_D'):+.2e}", f"{c['c_L']:.6f}", f"{err(c['c_L'], 'c_L'):+.2e}",
                     f"{c['dp']:.5f}", f"{err(c['dp'], 'dp'):+.2e}", f"{c['slip']:.1e}"])
dlm_steady = c
h = PLAN["dlm_h"][0]
c0 = time.perf_counter()
sim = Simulation(dlm_scene(h), comm=comm)
for k in range(1, PLAN["flows"] + 1):
    prev = dlm_coefficients(sim, sim.t)["c_D"] if sim.n else None
    for _ in range(PLAN["dlm_steps"]):
        sim.step()
    c = dlm_coefficients(sim, sim.t)
    if prev is not None and abs(c["c_D"] - prev) < 1e-6 * abs(c["c_D"]):
        break
dlm_marched = c
numbers[f"dlm marched h={h:g} n={PLAN['dlm_steps']}"] = {**c, "flow_times": k}
dlm_rows.append([f"{h:.4g}", f"{D / (h * 1e-6):.0f}", f"Lie, {PLAN['dlm_steps']} steps per D/Ū, {k} D/Ū",
                 sim.system.Ru.n_reduced_global, sim.constraints.n_global, f"{time.perf_counter() - c0:.1f}",
                 f"{c['c_D']:.5f}", f"{err(c['c_D'], 'c_D'):+.2e}", f"{c['c_L']:.6f}", f"{err(c['c_L'], 'c_L'):+.2e}",
                 f"{c['dp']:.5f}", f"{err(c['dp'], 'dp'):+.2e}", f"{c['slip']:.1e}"])
dlm_text = markdown_table(["h (µm)", "D/h", "route", "velocity unknowns", "points", "s", "c_D (−Σλ)", "err", "c_L", "err",
                           "Δp/ρ", "err", "max slip / Ū"], dlm_rows)
# -

# ## Results

# +
profile = "smoke" if args.smoke else args.profile
text = (f"## Steady flow past a cylinder in a channel, Re = 20 (Schäfer–Turek 2D-1), profile {profile}\n\n"
        f"Reference: c_D = {REF['c_D']}, c_L = {REF['c_L']}, Δp = {REF['dp']} (benchmark units; here Δp/ρ). "
        f"{comm.size} rank(s), {time.perf_counter() - t_start:.0f} s wall in all.\n\n"
        "### 1. Body-fitted, steady Navier–Stokes (Newton)\n\n" + steady_text +
        "\n\n### 2. Body-fitted, time-marched from the steady state (errors against the steady solve of the same mesh)\n\n"
        + march_text + "\n\n### 3. DLM on the lattice (the cylinder a disc obstacle)\n\n" + dlm_text)
write_results("ch2_cylinder_channel", text, args.out, args.record, comm, numbers)
# -

# ## Checks
#
# The body-fitted drag converges to the reference (within 0.5 % on the finest mesh of the quick and
# dissertation profiles; 5 % on the smoke's single coarse mesh); the incremental route's fixed
# point is the steady solve; the Lie route's fixed point approaches it as Δt shrinks; the DLM
# multipliers hold the constraint points (slip below 1e-10 Ū, steady and at the end of each Lie step)
# and its steady drag lies within 5 % of the reference.

# +
finest = steady[PLAN["h"][-1]]
assert abs(err(finest["c_D"], "c_D")) < (0.05 if args.smoke else 0.005), finest
for (h, scheme, n), c in marched.items():
    if scheme == "incremental":
        assert abs(c["c_D"] / steady[h]["c_D"] - 1) < 1e-6, (h, n, c, steady[h])
lie = [abs(marched[(PLAN["march_h"][0], "dissertation", n)]["c_D"] / steady[PLAN["march_h"][0]]["c_D"] - 1)
       for n in PLAN["steps"]]
assert all(a > b for a, b in zip(lie, lie[1:])), lie
assert dlm_steady["slip"] < 1e-10 and dlm_marched["slip"] < 1e-10, (dlm_steady, dlm_marched)
assert abs(err(dlm_steady["c_D"], "c_D")) < 0.05, dlm_steady
# -
