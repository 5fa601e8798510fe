# # §4.2.1 Validation: the stretching test of the 3D cell
#
# The first validation of Chapter 4 (§4.2.1, Figs. 4.4-4.6): the rest shape of §4.1 with the
# uniform natural state (α = 0) is pulled at both ends of its axial diameter: the stretching
# force F is spread evenly over 5 % of the nodes at each end, in opposite directions, "so that at
# each end there is a force F/2"; F = 0 ... 192 pN; levels 2, 3 and 4 (194, 770, 3074 nodes).
# D_A and D_T are the axial and transverse diameters at equilibrium. The dissertation reports:
#
# 1. the cell elongates: D_A grows and D_T shrinks with F (Fig. 4.5),
# 2. the three levels agree with each other very well (and with the optical-tweezers data of
#    Mills et al., Fig. 4.6; the figure's values are not in the text),
# 3. the changes of volume / local area / total area stay within 0.1 % / 0.5 % / 0.006 %
#    (level 2), 0.09 % / 0.8 % / 0.005 % (level 3), 0.07 % / 1 % / 0.004 % (level 4).
#
# Force convention. The dissertation puts F/2 on each end; optical-tweezers experiments state
# the force on each end. Both are computed (`convention = "dissertation"` and `"per_end"`): the
# per-end F is the dissertation's 2F.
#
# `python demos/ch4_2_1_stretching.py [--profile quick|dissertation] [--smoke] [--out DIR] [--record]`

# +
import time
from pathlib import Path

import numpy as np

from rbc_fem._dolfinx import MPI
from rbc_fem.io.membrane_xdmf import MembraneWriter, read_membrane
from rbc_fem.membrane.rest_shape3d import get_rest_shape_3d
from rbc_fem.membrane.stretching import FORCES_PN, end_nodes, stretch_dynamic, stretching_curve
from rbc_fem.runs import demo_arguments, markdown_table, write_results

args = demo_arguments("§4.2.1 stretching test of the 3D cell", "output/ch4_2_1_stretching")
comm = MPI.COMM_WORLD
out = Path(args.out)
# -

# ## The cases
#
# Each equilibrium is a minimum of W(X) - Σ f_i·X_i (the same Newton/trust-region machinery as
# the rest shape), each force starting from the previous equilibrium. The dissertation profile
# runs levels 2, 3, 4 with both conventions; the quick profile levels 2 and 3 in the
# dissertation's convention and level 2 per end; `--smoke` level 2 at three forces. One force is
# also relaxed by a damped dynamics γẊ = F + f without fluid (`stretch_dynamic`), which must
# come to the same D_A, D_T.

# +
if args.smoke:
    FORCES = (0.0, 96.0, 192.0)
    CASES = [(2, "dissertation"), (2, "per_end")]
    DYNAMIC = (2, "dissertation", 96.0)
elif args.profile == "dissertation":
    FORCES = FORCES_PN
    CASES = [(L, c) for c in ("dissertation", "per_end") for L in (2, 3, 4)]
    DYNAMIC = (3, "dissertation", 96.0)
else:
    FORCES = FORCES_PN
    CASES = [(2, "dissertation"), (3, "dissertation"), (2, "per_end")]
    DYNAMIC = (2, "dissertation", 96.0)

rest = {L: get_rest_shape_3d(L) for L in sorted({L for L, _ in CASES})}
curves = {}
for L, conv in CASES:
    t0 = time.perf_counter()
    curves[(L, conv)] = stretching_curve(rest[L].model(0.0), rest[L].X, FORCES, conv)
    wall = time.perf_counter() - t0
    if comm.rank == 0:
        p = curves[(L, conv)][-1]
        print(f"level {L}, {conv}: F = {p.force * 1e12:g} pN: D_A = {p.D_A * 1e6:.3f} µm, "
              f"D_T = {p.D_T * 1e6:.3f} µm ({wall:.1f} s)", flush=True)
L_dyn, conv_dyn, F_dyn = DYNAMIC
dyn, dyn_hist = stretch_dynamic(rest[L_dyn].model(0.0), rest[L_dyn].X, F_dyn * 1e-12, conv_dyn)
static = next(p for p in curves[(L_dyn, conv_dyn)] if p.force == F_dyn * 1e-12)
# -

# ## Results beside the dissertation's
#
# "Agree very well" is given a number here: D_A and D_T of every level within 10 % of the finest
# level's at every force (the spread found is printed beside it: at the dissertation profile
# D_A 1.9 % and D_T 5.8 %, level 2 against level 4 at 160-192 pN).

# +
rows = []
for (L, conv), pts in curves.items():
    for p in pts:
        rows.append([L, conv, round(p.force * 1e12), round(p.D_A * 1e6, 3), round(p.D_T * 1e6, 3),
                     f"{p.volume_change * 100:+.3f}", f"{p.local_area_change * 100:.3f}",
                     f"{p.area_change * 100:+.4f}", p.iterations, round(p.wall_time_s, 2)])
header = ["level", "convention", "F (pN)", "D_A (µm)", "D_T (µm)", "ΔV (%)", "max |ΔA_j| (%)",
          "ΔA (%)", "Newton its", "time (s)"]


def conservation(L, conv):
    pts = curves[(L, conv)]
    return (max(abs(p.volume_change) for p in pts), max(p.local_area_change for p in pts),
            max(abs(p.area_change) for p in pts))


DISS = {2: (0.1, 0.5, 0.006), 3: (0.09, 0.8, 0.005), 4: (0.07, 1.0, 0.004)}
cons_rows = []
for L, conv in CASES:
    v, a, A = conservation(L, conv)
    d = DISS[L]
    cons_rows.append([L, conv, f"{v * 100:.3f}", d[0], f"{a * 100:.3f}", d[1], f"{A * 100:.4f}", d[2]])
cons_header = ["level", "convention", "max |ΔV| (%)", "dissertation", "max local |ΔA_j| (%)",
               "dissertation", "max |ΔA| (%)", "dissertation"]

levels_d = [L for L, c in CASES if c == "dissertation"]


def monotone(pts):
    DA, DT = [p.D_A for p in pts], [p.D_T for p in pts]
    return all(b > a for a, b in zip(DA, DA[1:])) and all(b < a for a, b in zip(DT, DT[1:]))


spread = max(abs(curves[(L, "dissertation")][k].D_A / curves[(levels_d[-1], "dissertation")][k].D_A - 1)
             for L in levels_d for k in range(len(FORCES)))
spread_T = max(abs(curves[(L, "dissertation")][k].D_T / curves[(levels_d[-1], "dissertation")][k].D_T - 1)
               for L in levels_d for k in range(len(FORCES)))
# the conventions: per end F is the dissertation's 2F (where both forces were computed)
conv_err = 0.0
for (L, conv), pts in curves.items():
    if conv == "per_end" and (L, "dissertation") in curves:
        ref = {round(p.force * 1e12): p for p in curves[(L, "dissertation")]}
        for p in pts:
            q = ref.get(round(2 * p.force * 1e12))
            if q is not None:
                conv_err = max(conv_err, abs(p.D_A / q.D_A - 1), abs(p.D_T / q.D_T - 1))
dyn_err = max(abs(dyn.D_A / static.D_A - 1), abs(dyn.D_T / static.D_T - 1))
checks = [
    ("D_A grows and D_T shrinks with F (every level, both conventions)", all(monotone(p) for p in curves.values())),
    (f"the levels agree: D_A and D_T within 10 % of the finest level computed (level {levels_d[-1]}) at every force",
     spread < 0.1 and spread_T < 0.1),
    ("the damped dynamics reaches the static D_A, D_T (within 1e-5)", dyn_err < 1e-5),
    ("F per end equals the dissertation's 2F (within 1e-5)", conv_err < 1e-5),
]
verdicts = [f"- {c}: {'reproduced' if ok else 'NOT reproduced'}" for c, ok in checks]
text = "\n".join([
    "# §4.2.1 The stretching test (demos/ch4_2_1_stretching.py)", "",
    f"Profile `{args.profile}`{' (smoke)' if args.smoke else ''}: rest shapes of §4.1 (α = 0), 5 % of the nodes at "
    "each end of the x diameter loaded, forces " + ", ".join(f"{f:g}" for f in FORCES) + " pN; "
    "convention `dissertation` = F/2 on each end, `per_end` = F on each end (optical tweezers).", "",
    markdown_table(header, rows), "",
    "Conservation over the curve (relative to the rest shape), beside the dissertation's bounds (§4.2.1):", "",
    markdown_table(cons_header, cons_rows), "",
    f"Largest relative difference between levels (dissertation convention): D_A {spread * 100:.2f} %, "
    f"D_T {spread_T * 100:.2f} %. Per end F against the dissertation's 2F: {conv_err:.1e}. "
    f"Damped dynamics (level {L_dyn}, {conv_dyn}, F = {F_dyn:g} pN; {dyn_hist['steps']} linearly implicit steps): "
    f"D_A = {dyn.D_A * 1e6:.5f} µm, D_T = {dyn.D_T * 1e6:.5f} µm against the static {static.D_A * 1e6:.5f}, "
    f"{static.D_T * 1e6:.5f} µm (relative difference {dyn_err:.1e}).", "",
    "The dissertation's Fig. 4.6 values are not in the text; its statements, and this run:", "", *verdicts,
    "- conservation: see the table above (the dissertation's bounds beside this run's)", "",
    "Pictures: `D_vs_F.png` (D_A, D_T against F, Fig. 4.6), `stretched.png` (the level-"
    f"{levels_d[-1]} shapes, Fig. 4.5); `stretched_L*.xdmf` the stretched shapes (one frame per force, t = F in pN)."])
numbers = {f"level {L} {conv}": {f"{q} at {p.force * 1e12:g} pN": getattr(p, q) for p in pts for q in ("D_A", "D_T")}
           for (L, conv), pts in curves.items()}
numbers["dynamic"] = {"D_A": dyn.D_A, "D_T": dyn.D_T, "steps": dyn_hist["steps"]}
write_results("ch4_2_1_stretching", text, out, args.record, numbers=numbers)
# -

# ## Plot (Fig. 4.6), pictures (Fig. 4.5) and the membrane XDMF

# +
if comm.rank == 0:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4.5))
    marks = {2: "s", 3: "*", 4: "^"}
    for (L, conv), pts in curves.items():
        F = [p.force * 1e12 for p in pts]
        ls = "-" if conv == "dissertation" else "--"
        ax.plot(F, [p.D_A * 1e6 for p in pts], ls, marker=marks[L], label=f"D_A level {L} ({conv})")
        ax.plot(F, [p.D_T * 1e6 for p in pts], ls, marker=marks[L], mfc="none", label=f"D_T level {L} ({conv})")
    ax.set_xlabel("stretching force F (pN)")
    ax.set_ylabel("diameter (µm)")
    ax.set_title("§4.2.1 stretching test (dissertation: F/2 per end; per_end: F per end)", fontsize=9)
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(out / "D_vs_F.png", dpi=120)
    plt.close(fig)

    for (L, conv), pts in curves.items():
        if conv != "dissertation":
            continue
        w = MembraneWriter(out / f"stretched_L{L}.xdmf", rest[L].triangles)
        neg, pos = end_nodes(rest[L].X)
        marked = np.zeros(len(rest[L].X))
        marked[neg], marked[pos] = -1.0, 1.0
        for p in pts:
            w.write(p.force * 1e12, p.X, loaded=marked)
        back = read_membrane(out / f"stretched_L{L}.xdmf")
        assert np.allclose(back.X[-1], pts[-1].X) and len(back.t) == len(pts)
    try:
        from rbc_fem.io.render3d import render_membranes
        Lf = levels_d[-1]
        show = curves[(Lf, "dissertation")][:: max(1, len(FORCES) // 4)]
        render_membranes([(p.X, rest[Lf].triangles) for p in show], out / "stretched.png", views="xy",
                         titles=[f"F = {p.force * 1e12:g} pN" for p in show], grid=(len(show), 1),
                         panel_size=(800, 260), marked=int(end_nodes(rest[Lf].X)[1][0]))
    except ImportError as exc:
        print(f"no pictures: {exc}")
# -

# ## The dissertation's outcome, asserted
#
# The trends and the agreement of the dynamic and static answers are asserted in every mode;
# the agreement between levels only where at least two levels ran (not `--smoke`).

# +
for claim, ok in checks:
    if "levels agree" in claim and len(levels_d) < 2:
        continue
    assert ok, claim
if comm.rank == 0:
    print("§4.2.1 reproduced: " + "; ".join(c for c, _ in checks))
# -
