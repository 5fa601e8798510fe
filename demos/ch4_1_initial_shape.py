# # §4.1 The initial (rest) shape of the 3D cell
#
# Chapter 4 starts from a biconcave cell obtained as in §4.1: the sphere of area 135 µm²,
# triangulated at levels 1-4 (Fig. 4.2: 50/194/770/3074 nodes), with the *uniform* natural state
# (α = 0 in (2.17)-(2.18)), has its volume reduced to V_t = 94 µm³ by the penalty (2.21); the
# equilibrium of the five energies (2.17)-(2.21) is the rest shape (Fig. 4.3), which then becomes
# the memory (l^0, θ^0) of the shape-memory cell. The dissertation reports (§4.1):
#
# 1. every level gives a biconcave shape with the same parameters,
# 2. level 1 is much thicker than the other levels,
# 3. no visible differences in length and width among levels 2-4; level 2 only slightly thicker
#    than levels 3 and 4,
# 4. levels 3 and 4 have almost the identical shape.
#
# The equilibrium is found by minimisation (`rbc_fem.membrane.rest_shape3d`: Newton's method on
# the exact sparse Hessian in a Levenberg–Marquardt trust region) rather than by the damped
# dynamics (2.10); the equilibrium is the same.
#
# `python demos/ch4_1_initial_shape.py [--profile quick|dissertation] [--smoke] [--out DIR] [--record]`

# +
import time
from pathlib import Path

import numpy as np

from rbc_fem._dolfinx import MPI
from rbc_fem.membrane.network3d import TERMS_3D
from rbc_fem.membrane.rest_shape3d import RestShapeSolver3D, get_rest_shape_3d
from rbc_fem.runs import demo_arguments, markdown_table, write_results

args = demo_arguments("§4.1 initial shape of the 3D cell", "output/ch4_1_initial_shape")
comm = MPI.COMM_WORLD
out = Path(args.out)
# -

# ## The cases
#
# Both profiles compute levels 1-4 with the dissertation's parameters (k_l = 7.5e-6 N/m,
# k_b = 6e-18 N m, k_A = 5e-3 N/m, k_a = 1e-2 N/m, k_V = 50 N/m², V_t = 94 µm³, area 135 µm²).
# The dissertation profile starts every level from the (slightly flattened) sphere, as §4.1
# does; the quick profile starts level L from the level L-1 rest shape subdivided (the meshes
# are nested), which lands on the same shape in a fraction of the time. `--smoke`: levels 1-2.
#
# Volume: with V_t itself in (2.21) the penalty stops about 1 % above V_t (it balances the
# pressure the bending and stretching need); the reference volume of (2.21) is lowered until the
# equilibrium volume is V_t (the pure-penalty volume is reported too). Results are cached
# (`rest_shape_cache_dir()`).

# +
LEVELS = (1, 2) if args.smoke else (1, 2, 3, 4)
solver = RestShapeSolver3D(start="sphere" if args.profile == "dissertation" else "coarser")
shapes = {}
for L in LEVELS:
    t0 = time.perf_counter()
    shapes[L] = get_rest_shape_3d(L, solver=solver)
    if comm.rank == 0:
        d = shapes[L].diagnostics
        print(f"level {L}: V = {d['volume'] * 1e18:.4f} µm³, A = {d['area'] * 1e12:.4f} µm², "
              f"diameter {d['diameter'] * 1e6:.3f} µm, thickness {d['max_thickness'] * 1e6:.3f} µm, "
              f"dimple {d['dimple_thickness'] * 1e6:.3f} µm ({'cache' if shapes[L].from_cache else 'computed'}, "
              f"{time.perf_counter() - t0:.1f} s)", flush=True)
# -

# ## Results beside the dissertation's
#
# Thickness: the extent in z along vertical lines at distance r from the axis (averaged over six
# azimuths; the profile's maximum, and where it is relative to the radius R), the dimple
# thickness at r = 0, and the height (the extent in z of the nodes: the thickest point of a
# coarse mesh is a node). Energies in 1e-18 J. Residual: max |F_i| at the rest shape.

# +
def f(v, s=1e6, n=3):
    return round(v * s, n)


rows = []
for L, r in shapes.items():
    d = r.diagnostics
    e = d["energies"]
    rows.append([L, "/".join(map(str, d["counts"])), f(d["volume"], 1e18, 3), f"{d['volume_rel_error']:.1e}",
                 f(d["volume_penalty_only"], 1e18, 2), f(d["area"], 1e12, 3), f"{d['area_rel_error']:.1e}",
                 f(d["diameter"]), f(d["height_z"]), f(d["max_thickness"]),
                 round(d["max_thickness_radius_rel"], 2), f(d["dimple_thickness"]),
                 " / ".join(f"{e[k] * 1e18:.3g}" for k in TERMS_3D), f"{d['residual_force']:.1e}",
                 f"{d['local_area_max_rel_change']:.1e}", round(d["wall_time_s"], 1)])
header = ["level", "N_p/N_s/N_e", "V (µm³)", "V/V_t - 1", "V, penalty only (µm³)", "A (µm²)", "A/135 - 1",
          "diameter (µm)", "height (µm)", "max thickness (µm)", "at r/R", "dimple (µm)",
          "E_l / E_b / E_a / E_A / Γ_V (1e-18 J)", "residual (N)", "max local area change", "time (s)"]

H = {L: r.diagnostics["height_z"] for L, r in shapes.items()}
D = {L: r.diagnostics["diameter"] for L, r in shapes.items()}
T = {L: r.diagnostics["max_thickness"] for L, r in shapes.items()}
P = {L: r.diagnostics["dimple_thickness"] for L, r in shapes.items()}
checks = [("every level biconcave (dimple thinner than the rim)",
           all(P[L] < 0.6 * T[L] for L in shapes)),
          ("volume within 0.1 % of V_t and area within 0.1 % of 135 µm²",
           all(abs(r.diagnostics["volume_rel_error"]) < 1e-3 and abs(r.diagnostics["area_rel_error"]) < 1e-3
               for r in shapes.values()))]
if 2 in shapes:
    others = [L for L in shapes if L > 1]
    checks.append(("level 1 thicker than the other levels (height > 10 % above every other level's)",
                   all(H[1] > 1.1 * H[L] for L in others)))
if {2, 3, 4} <= set(shapes):
    checks += [("levels 2-4: diameters within 1 %", max(D[L] for L in (2, 3, 4)) < 1.01 * min(D[L] for L in (2, 3, 4))),
               ("level 2 slightly thicker than levels 3 and 4 (max thickness, ≤ 3 %)",
                all(T[3] <= T[2] <= 1.03 * T[3] and T[4] <= T[2] <= 1.03 * T[4] for _ in [0])),
               ("levels 3 and 4 nearly identical (diameter, height and max thickness within 1 %, dimple within 10 %)",
                abs(D[3] / D[4] - 1) < 0.01 and abs(H[3] / H[4] - 1) < 0.01 and abs(T[3] / T[4] - 1) < 0.01
                and abs(P[3] / P[4] - 1) < 0.1)]
verdicts = [f"- {c}: {'reproduced' if ok else 'NOT reproduced'}" for c, ok in checks]
text = "\n".join([
    "# §4.1 The initial shape of the 3D cell (demos/ch4_1_initial_shape.py)", "",
    f"Profile `{args.profile}`{' (smoke: levels 1-2)' if args.smoke else ''}: levels {', '.join(map(str, LEVELS))}, "
    f"start {'from the sphere at every level' if solver.start == 'sphere' else 'level L from the level L-1 rest shape'}; "
    "dissertation parameters; α = 0 (uniform natural state); V reaches V_t by the reference volume of (2.21).", "",
    markdown_table(header, rows), "",
    "The dissertation gives no numbers for Fig. 4.3, only these statements; this run:", "", *verdicts, "",
    "Pictures: `rest_shapes.png` (the four rest shapes as Fig. 4.3: oblique view above, side view (along y) below)."])
numbers = {f"level {L}": {k: r.diagnostics[k] for k in ("volume", "area", "diameter", "height_z", "max_thickness",
                                                        "dimple_thickness")} for L, r in shapes.items()}
write_results("ch4_1_initial_shape", text, out, args.record, numbers=numbers)
# -

# ## Pictures (Fig. 4.3)

# +
if comm.rank == 0:
    try:
        from rbc_fem.io.render3d import render_membranes
        pics = [(r.X, r.triangles) for r in shapes.values()]
        render_membranes(pics + pics, out / "rest_shapes.png", views=["iso"] * len(pics) + ["xz"] * len(pics),
                         titles=[f"level {L}" for L in shapes] + [""] * len(pics), grid=(2, len(pics)))
    except ImportError as exc:
        print(f"no pictures: {exc}")
# -

# ## The dissertation's outcome, asserted

# +
for claim, ok in checks:
    assert ok, claim
if comm.rank == 0:
    print("§4.1 reproduced: " + "; ".join(c for c, _ in checks))
# -
