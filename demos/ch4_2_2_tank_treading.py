# # §4.2.2 Validation: tank-treading of the 3D cell in shear flow (Figure 4.7)
#
# The first flow test of Chapter 4 (§4.2.2): the cell of §4.1 with the uniform natural state
# (α = 0) is suspended midway between two walls moving at ±U, periodic in the other two
# directions, the fluid at rest at t = 0. The flow is set by the capillary number
# Ca = μKa/G_s (a = (3V/4π)^⅓ = 2.8 µm, G_s = (√3/4) k_l), from about 0.1 to 2.8, in the box
# 6.4a × 5a × 5a at Δx = 1/4 µm, for the membrane levels 2, 3, 4. The dissertation reports
#
# 1. tank-treading: Figure 4.7 (left) plots its dimensionless frequency f/K against Ca; with
#    membrane refinement f/K comes closer to Sui et al. [58] and Wu & Feng [65]; the same
#    tendency as Wu & Feng's, but overall higher (no numbers in the text);
# 2. Figure 4.7 (right): the average length and width against Ca, "in good agreement" with [58]
#    and [65] (no numbers in the text);
# 3. at Ca = 2.8 the changes of volume / global area / local area stay within
#    0.4 % / 0.7 % / 1 % (level 2), 0.3 % / 0.5 % / 2 % (level 3), 0.2 % / 0.3 % / 5 % (level 4).
#
# The scene is `rbc_fem/scenes/ch4_2_2_tank_treading.toml`; this script runs one case per
# (level, Ca) through `overrides`, farmed over the ranks (`rbc_fem.runs.run_cases`).
#
# `python demos/ch4_2_2_tank_treading.py [--profile quick|dissertation] [--case TAG ...] [--smoke] [--out DIR] [--record]`
# (`--case TAG`, repeatable: only the profile's cases of these tags, e.g. `L2_Ca1.1`; an unknown tag
# stops the demo with the list of the profile's tags, before anything is built)

# +
import argparse
import math
import sys
import time
from pathlib import Path

import h5py
import numpy as np

from rbc_fem._dolfinx import MPI
from rbc_fem.analysis.motion3d import classify_records_3d
from rbc_fem.io.membrane_xdmf import read_membrane
from rbc_fem.runs import demo_arguments, markdown_table, run_case, run_cases, select_cases, write_results
from rbc_fem.scene import load_scene

_case_parser = argparse.ArgumentParser(add_help=False)
_case_parser.add_argument("--case", action="append", default=[], metavar="TAG",
                          help="run only this case (repeatable; an unknown tag lists the accepted ones)")
_case_args, sys.argv[1:] = _case_parser.parse_known_args(sys.argv[1:])
args = demo_arguments("§4.2.2 tank-treading of the 3D cell in shear", "output/ch4_2_2_tank_treading", parents=[_case_parser])
comm = MPI.COMM_WORLD
SCENE = "ch4_2_2_tank_treading"
out = Path(args.out)
base = load_scene(SCENE, profile=args.profile)
A_UM = base["cell"]["capillary_radius_um"]   # a = 2.8 µm
# -

# ## The cases
#
# Axes: x the flow, y the velocity gradient (walls at y = 0 and 14 µm), z the vorticity (the
# dissertation's walls move along z; only the labels differ). The box is 18 × 14 × 14 µm
# (6.43a × 5a × 5a: the lattice needs whole multiples of 2h, and 6.4a = 17.92 µm is not).
#
# * dissertation profile: h = 1/4 µm, levels 2, 3, 4, Ca = 0.1, 0.3, 0.6, 1.1, 2.0, 2.8,
#   25 strain units (Kt) each at KΔt = 0.01;
# * quick profile: h = 1/2 µm (a/5.6; the level-2 node spacing 0.9 µm is then 1.8 h), level 2,
#   Ca = 0.6 and 1.1 (one per rank), 24 strain units (about one trip of the marked particle at
#   f/K ≈ 0.04: dimple, rim, dimple, rim, so a whole half trip after the start) at KΔt = 0.02 but
#   Δt ≤ 2e-5 s,
#   and the volume penalty k_V = 5000 instead of 50 N/m² (2.21).
#   - k_V: with 50 the cell loses volume at about 5e-3 per strain unit and the guard stops it at
#     ±0.4 % within one strain unit. docs/ib_volume3d.md finds why: at h = 1/2 µm the fluid's own
#     flux through the membrane (the P1-iso-P2 velocity is divergence free only against the
#     pressures of T_2h, 1 µm apart, about the cell's thickness) carries the loss, which the nodes
#     follow; at h = 1/4 µm the sparse nodes (3.6 h apart) leak 5x more than the fluid, which the
#     opt-in quadrature transfer (`cell.ib_transfer = "quadrature"`) removes. Neither holds ±0.4 %
#     at k_V = 50 over these spans, so k_V = 5000 stays (2e-4 at Kt = 0.7, the same shape to
#     1e-3 µm). It needs Δt ≤ 2e-5 s (measured: at Ca = 0.3 and KΔt = 0.02, Δt = 6.9e-5 s, the
#     volume overshoots to -0.7 % in 9 steps), hence the cap and Ca = 0.6 for the low end.
#   - The high end: level 2 does not hold §4.2.2's level-2 local-area bound (1 %) above Ca ≈ 1.1
#     here (measured, 14 strain units: 0.45 / 0.77 / 1.77 % at Ca = 0.6 / 1.1 / 2.0), and at
#     Ca = 2.8 its stretched tip inverts a triangle at Kt = 5.6 at KΔt = 0.02 and 0.005 alike (a
#     fold of the coarse mesh, not a step size). So the quick profile asserts §4.2.2's outcome at
#     Ca = 0.6 and 1.1; the high Ca are the dissertation profile's (docs/results: the difference).
#   - f: the §4.3 classifier rarely finds whole half cycles in one trip; f_½ comes from the last
#     half trip of the marked particle (below), f_ψ from the slope of its body-frame phase.
#   - The guard's local-area tolerance is 2 % (the table gives the largest change beside §4.2.2's
#     1 % at level 2). The dissertation profile takes k_V = 5000 and the cap too.
# * `--smoke`: the quick cases, 3 steps each (the code path; no physics asserted).
#
# The span is set in strain units since the Ca differ by up to 28× in K. f_ψ, L, W are read over
# the last 70 % of the span (the cell stretches within a few strain units; a trip of the marked
# particle takes about 1/(f/K) ≈ 25 strain units, measured).

# +
if args.profile == "dissertation":
    CAS, LEVELS, STRAIN, STRAIN_PER_STEP = (0.1, 0.3, 0.6, 1.1, 2.0, 2.8), (2, 3, 4), 25.0, 0.01
else:
    CAS, LEVELS, STRAIN, STRAIN_PER_STEP = (0.6, 1.1), (2,), 24.0, 0.02
DT_MAX = 2e-5             # s: the stiff volume penalty's bound (both profiles)
HIGH_CA = 2.0             # above it, a quarter of the strain per step (the stretched cell's folds)
STEADY_FROM = 0.3          # fraction of the span after which f/K, L, W are averaged
steps = 3 if args.smoke else None
#: §4.2.2's conservation bounds at Ca = 2.8: level -> (volume, global area, local area)
BOUNDS = {2: (4e-3, 7e-3, 1e-2), 3: (3e-3, 5e-3, 2e-2), 4: (2e-3, 3e-3, 5e-2)}
CASES = [(L, ca) for L in LEVELS for ca in CAS]


def tag_of(case):
    return f"L{case[0]}_Ca{case[1]:g}"


if _case_args.case:  # --case TAG: only these of the profile's cases
    CASES = select_cases(CASES, _case_args.case, tag_of, f"the {args.profile} profile")
    LEVELS = tuple(L for L in LEVELS if any(c[0] == L for c in CASES))
    CAS = tuple(ca for ca in CAS if any(c[1] == ca for c in CASES))
# -

# ## One case
#
# The shear rate of each Ca comes from the scene's mapping K = Ca G_s/(μa) (summary.json's
# `flow.shear_rate_1_per_s`); t_end = STRAIN / K. The motion and f come from the §4.3
# classifier (`rbc_fem.analysis.motion3d`: half cycles of θ and of the marked particle's φ;
# f = 1/(2 × the mean tank-treading half-cycle time), else the slope of the unwrapped φ) over
# the steady window. L ≥ W ≥ B are the extents along the principal axes (`analysis.cell3d`).

# The classifier needs a whole half cycle of φ (rim to rim: about 1/(2 f/K) ≈ 12 strain units at
# f/K ≈ 0.04) after the start, more than the quick span. So f is also read off the marked
# particle's phase in the cell's own frame, ψ = atan2(z_b/(B/2), x_b/(L/2)) (x_b, z_b its
# body-frame coordinates along the long and the short axis, `marked_body_*`): ψ turns by 2π per
# trip round the membrane, and f_ψ = |dψ/dt|/2π from a least-squares line over the window.

# +
def strain_per_step(ca):
    """KΔt of a case: STRAIN_PER_STEP, a quarter of it above Ca = 2 (measured, quick profile: at
    Ca = 2.8 and KΔt = 0.02 the guard stopped the run at Kt = 5.5 on two inverted triangles of the
    stretched level-2 cell, L = 13.5 µm; it suggested Δt / 4). It did not help: at KΔt = 0.005 the same
    triangle inverted at the same Kt = 5.6 (a fold of the coarse membrane at the stretched tip, not a
    step size); kept so that the recorded table is this code's."""
    return STRAIN_PER_STEP * (0.25 if ca > HIGH_CA else 1.0)


def body_phase(rows):
    """The marked particle's unwrapped phase ψ (rad) in the cell's frame, one per row."""
    xb = np.array([q["marked_body_x_um"] / (0.5 * q["L_um"]) for q in rows])
    zb = np.array([q["marked_body_z_um"] / (0.5 * q["B_um"]) for q in rows])
    return np.unwrap(np.arctan2(zb, xb))


def half_trip_frequency(t, psi):
    """f from the marked particle's half trips: the times at which |ψ - ψ₀| first reaches k·90°
    (k = 1, 2, ...: rim, dimple, rim, ... for a start at the dimple, linear between records); a half
    trip is from one to the k + 2nd. f = 1/(2 T), T the last half trip (the one least touched by
    the start from rest); NaN before the first. ψ's rate is far from uniform along a trip (the
    biconcave shape: 0.004-0.08 K over 2-strain windows at Ca = 1.1), so a slope over part of a
    trip is biased; a half trip is not (the cell's 180° symmetry)."""
    s = np.abs(psi - psi[0])
    times = []
    for level in np.arange(1, int(s.max() / (0.5 * math.pi)) + 1) * 0.5 * math.pi:
        i = int(np.argmax(s >= level))
        times.append(t[i - 1] + (level - s[i - 1]) / (s[i] - s[i - 1]) * (t[i] - t[i - 1]))
    return 1.0 / (2.0 * (times[-1] - times[-3])) if len(times) >= 3 else (
        1.0 / (2.0 * times[1]) if len(times) == 2 else float("nan"))


def run_one(case, sub):
    level, ca = case
    tag = tag_of(case)
    probe = load_scene(SCENE, profile=args.profile, overrides={"flow": {"capillary_number": ca}})
    from rbc_fem.effects import imposed_flow
    K = imposed_flow(probe).shear_rate
    t_end = STRAIN / K
    cpu0, wall0 = time.process_time(), time.perf_counter()
    r = run_case(SCENE, out / tag, profile=args.profile, steps=steps, comm=sub,
                 overrides={"flow": {"capillary_number": ca}, "cell": {"level": level},
                            "time": {"t_end": t_end, "dt": min(strain_per_step(ca) / K, DT_MAX)},
                            "output": {"every": 2 if steps else 5, "xdmf": "membrane", "plots": False}})
    rows = r.rows
    t = np.array([q["t_s"] for q in rows])
    t0 = STEADY_FROM * t[-1]
    w = t >= t0 - 1e-15
    motion = classify_records_3d(rows, transient=t0) if len(rows) >= 3 else None
    f = motion.frequency if motion is not None else float("nan")
    psi = body_phase(rows)
    f_psi = abs(np.polyfit(t[w], psi[w], 1)[0]) / (2 * math.pi) if w.sum() >= 2 else float("nan")
    f_half = half_trip_frequency(t, psi)
    a = {"level": level, "ca": ca, "K": K, "re": r.summary["flow"]["reynolds"],
         "kind": motion.kind if motion is not None else "undetermined",
         "half_cycles": len(motion.half_cycles) if motion is not None else 0,
         "f_over_K": f / K if math.isfinite(f) else float("nan"), "f_psi_over_K": f_psi / K, "f_half_over_K": f_half / K,
         "psi_turn_deg": float(np.degrees(abs(psi[-1] - psi[min(1, len(psi) - 1)]))),
         "L": float(np.mean([q["L_um"] for q, k in zip(rows, w) if k])),
         "W": float(np.mean([q["W_um"] for q, k in zip(rows, w) if k])),
         "B": float(np.mean([q["B_um"] for q, k in zip(rows, w) if k])),
         "theta": float(np.mean([q["theta_deg"] for q, k in zip(rows, w) if k])),
         "volume": max(abs(q["volume_error"]) for q in rows),
         "area": max(abs(q["area_error"]) for q in rows),
         "local_area": max(abs(q["max_local_area_error"]) for q in rows),
         "status": r.summary["status"], "steps": r.summary.get("steps", len(rows)), "t_end": float(t[-1]), "dt": r.summary["dt_s"],
         "wall_s": time.perf_counter() - wall0, "cpu_s": time.process_time() - cpu0,
         "out": str(r.out), "marked": r.summary["cell"]["marked_particle"]}
    print(f"{tag}: K = {K:.0f} 1/s, {a['kind']} ({a['half_cycles']} half cycles), f/K = {a['f_over_K']:.4f} (ψ: {a['f_psi_over_K']:.4f}, half trip: {a['f_half_over_K']:.4f}), "
          f"L = {a['L']:.2f} W = {a['W']:.2f} B = {a['B']:.2f} µm, volume {a['volume']:.1e} area {a['area']:.1e} "
          f"local {a['local_area']:.1e}, {a['wall_s']:.0f} s wall, {a['cpu_s']:.0f} s CPU (rank {comm.rank})",
          flush=True)
    return a


t_farm = time.perf_counter()
results = dict(zip(CASES, run_cases(run_one, CASES, comm)))
farm_wall = time.perf_counter() - t_farm
# -

# ## Pictures
#
# The final shape of each case, viewed along the vorticity (the shear plane, "xy": flow to the
# right, gradient up) and isometrically, the marked particle (initially at the dimple) as a red
# sphere; the membranes' XDMF time series (membrane.xdmf in each case's folder) open in ParaView.

# +
def final_shape(a):
    m = read_membrane(Path(a["out"]) / "membrane.xdmf")
    with h5py.File(Path(a["out"]) / "membrane.h5", "r") as h5:
        tri = np.asarray(h5["cells"][()], dtype=np.int64)
    return m.X[-1], tri


pictures = []
if comm.rank == 0:
    try:
        from rbc_fem.io.render3d import render_membranes

        for L in LEVELS:
            shapes, marks, views, titles = [], [], [], []
            for ca in (ca for ca in CAS if (L, ca) in results):
                a = results[(L, ca)]
                X, tri = final_shape(a)
                for v in ("xy", "iso"):
                    shapes.append((X, tri))
                    marks.append(a["marked"])
                    views.append(v)
                    titles.append(f"Ca = {ca:g}, Kt = {a['K'] * a['t_end']:.1f} ({v})")
            p = render_membranes(shapes, out / f"shapes_level{L}.png", marked=marks, views=views, titles=titles,
                                 grid=(len(shapes) // 2, 2), panel_size=(360, 300))
            pictures.append(p.name)
    except ImportError as exc:  # pyvista missing: the tables still come
        print(f"no pictures: {exc}")
# -

# ## Results beside the dissertation's

# +
header = ["level", "Ca", "K (1/s)", "Re", "motion (half cycles)", "f/K", "f_ψ/K", "f_½/K", "ψ turn (deg)", "L/a", "W/a", "B/a", "θ (deg)",
          "max volume err", "max area err", "max local area err", "Kt", "KΔt", "wall / CPU s"]
rows = [[a["level"], a["ca"], round(a["K"]), f"{a['re']:.3g}", f"{a['kind']} ({a['half_cycles']})",
         round(a["f_over_K"], 4) if math.isfinite(a["f_over_K"]) else "", round(a["f_psi_over_K"], 4),
         round(a["f_half_over_K"], 4) if math.isfinite(a["f_half_over_K"]) else "",
         round(a["psi_turn_deg"]), round(a["L"] / A_UM, 3),
         round(a["W"] / A_UM, 3), round(a["B"] / A_UM, 3), round(a["theta"], 1), f"{a['volume']:.1e}",
         f"{a['area']:.1e}", f"{a['local_area']:.1e}", round(a["K"] * a["t_end"], 2),
         round(a["K"] * a["dt"], 4), f"{a['wall_s']:.0f} / {a['cpu_s']:.0f}"] for a in results.values()]
cfg = (f"Profile `{args.profile}`{' (smoke: %d steps per case, no physics asserted)' % steps if steps else ''}: "
       f"box {' × '.join(f'{s:g}' for s in base['domain']['size_um'])} µm, h = {base['domain']['h_um']:.4g} µm, "
       f"α = 0, semi-implicit coupling (monolithic step, Krylov route), a = {A_UM} µm, "
       f"{STRAIN:g} strain units per case at KΔt = {STRAIN_PER_STEP} (KΔt / 4 above Ca = {HIGH_CA:g}; Δt ≤ {DT_MAX:g} s), averages over Kt ≥ {STEADY_FROM * STRAIN:g}. "
       f"Wall and CPU times: of each case on the rank that ran it (the machine shared, under load); the demo's "
       f"wall time {farm_wall:.0f} s on {comm.size} rank(s).")


def rising(v):
    return all(y > x for x, y in zip(v, v[1:]))


def falling(v):
    return all(y < x for x, y in zip(v, v[1:]))


checks = []
for L in LEVELS:
    rs = [results[(L, ca)] for ca in CAS if (L, ca) in results]
    checks += [
        (f"level {L}: every case ran to its end (no guard stop)",
         all(a["status"] == "completed" for a in rs)),
        (f"level {L}: tank-treading at every Ca (the marked particle turns round the membrane: ψ by > 90°)",
         all(a["psi_turn_deg"] > 90 for a in rs)),
    ]
    if len(rs) >= 2:  # (a trend needs two Ca: not asserted for a single --case)
        checks.append(
            (f"level {L}: the length L rises and the width W falls with Ca (Fig. 4.7 right's trend in [58], [65])",
             rising([a["L"] for a in rs]) and falling([a["W"] for a in rs])))
    checks += [
        (f"level {L}: volume / global area / local area within §4.2.2's Ca = 2.8 bounds "
         f"{' / '.join(f'{100 * b:g} %' for b in BOUNDS[L])} at every Ca",
         all(a["volume"] < BOUNDS[L][0] and a["area"] < BOUNDS[L][1] and a["local_area"] < BOUNDS[L][2]
             for a in rs)),
    ]
verdicts = [f"- {c}: {'reproduced' if ok else 'NOT reproduced'}" if not steps else f"- {c}: (smoke run)"
            for c, ok in checks]
changes = ("Quick profile versus the dissertation: h = 1/4 → 1/2 µm, level 2 only (of 2, 3, 4), Ca = 0.6, "
           "1.1 (of about 0.1 ... 2.8: above Ca ≈ 1.1 the level-2 cell leaves §4.2.2's 1 % local-area bound, "
           "1.77 % at Ca = 2.0, and at 2.8 it inverts a triangle at Kt = 5.6; see the demo), "
           "24 strain units (about one trip of the marked particle) at KΔt = 0.02 with Δt ≤ 2e-5 s, the "
           "guard's local-area tolerance 2 %, the volume penalty k_V = 50 → 5000 N/m² "
           "(with 50 the cell loses ~5e-3 of its volume per strain unit, which trips the ±0.4 % guard within one "
           "strain unit; docs/ib_volume3d.md). Both profiles: the box 18 µm long (6.43a "
           "instead of 6.4a), the semi-implicit coupling instead of the explicit one."
           if args.profile == "quick" else
           "Dissertation profile: h = 1/4 µm, levels 2, 3, 4, Ca = 0.1 ... 2.8, 25 strain units at KΔt = 0.01; the "
           "box 18 µm long (6.43a instead of 6.4a), the semi-implicit coupling instead of the explicit one.")
text = "\n".join([
    "# §4.2.2 Tank-treading of the 3D cell in shear (demos/ch4_2_2_tank_treading.py)", "", cfg, "", changes, "",
    markdown_table(header, rows), "",
    "motion, f: the §4.3 classifier and its tank-treading frequency (trips of the marked particle round the "
    "membrane per second, `rbc_fem.analysis.motion3d`; without a whole half cycle 'undetermined' and f from the "
    "slope of φ, which is not uniform in time); f_ψ: from the slope of the body-frame phase ψ over the window; "
    "f_½: from the marked particle's last half trip (|ψ - ψ₀| from k·90° to (k + 2)·90°: rim to rim or dimple to dimple; from the start if there is only one), the estimate least biased by ψ's non-uniform rate; ψ turn: how far ψ turned over the run; K the shear rate. Re = ρUW/μ of the summary (U the wall speed, W "
    "= 14 µm); the dissertation's ρKa²/μ is 12.5× smaller. L ≥ W ≥ B: the cell's extents "
    "along its principal axes, averaged over the window, over a = 2.8 µm (at rest L = W = 2.86a, B = 0.88a). "
    "Errors: the largest relative change over the run (local area: of any element).",
    "",
    "Dissertation (§4.2.2, Fig. 4.7): f/K and the average length and width against Ca are in the figure only "
    "(not in the text); f/K approaches Sui et al.'s and Wu & Feng's values with membrane refinement and lies "
    "above Wu & Feng's; conservation at Ca = 2.8 within 0.4 / 0.7 / 1 % (level 2), 0.3 / 0.5 / 2 % "
    "(level 3), 0.2 / 0.3 / 5 % (level 4). This run:", "",
    *verdicts,
    "- the trend of f/K with membrane refinement: " + ("needs the levels 2, 3, 4 of the dissertation profile"
                                                      if len(LEVELS) < 2 else "see the f/K column"),
    "", "Pictures: " + (", ".join(pictures) if pictures else "none (pyvista missing)")
    + " (final shapes, shear plane and isometric, marked particle red); per-case membrane.xdmf for ParaView.",
])
KEY = ("f_over_K", "f_psi_over_K", "f_half_over_K", "L", "W", "B", "theta", "volume", "area", "local_area")
numbers = {f"L{a['level']}_Ca{a['ca']:g}": {k: a[k] for k in KEY} for a in results.values()}
write_results("ch4_2_2_tank_treading", text, out, args.record, numbers=numbers)
if comm.rank == 0:
    print(text)
# -

# ## The dissertation's outcome, asserted
#
# Tank-treading at every Ca, L rising and W falling with Ca, and §4.2.2's conservation bounds.

# +
if not steps:
    failed = [c for c, ok in checks if not ok]
    assert not failed, failed
    if comm.rank == 0:
        print("§4.2.2 outcome reproduced: tank-treading; L rises and W falls with Ca; conservation in bounds")
# -
