# # §4.3 Tumbling to tank-treading of the 3D cell in slow shear flow (Figures 4.12–4.16)
#
# The cell of §4.1 with the uniform natural state (α = 0) is suspended in the middle of the
# 20 µm × 20 µm × 20 µm box between two walls moving at ±U (periodic in the other two directions,
# Δx = 5/16 µm), the fluid at rest at t = 0, at the low shear rates K = 15, 20, 25, 30 1/s
# (Ca = μKa/G_s = 0.0155 ... 0.0310), for the membrane levels 2, 3, 4. The dissertation reports
#
# 1. the motion of each case from one half cycle: tumbling makes a 180° orientation shift and a 0°
#    phase shift of the marked (dimple) particle, tank-treading a 0° orientation shift and a 180°
#    phase shift (Figs. 4.12–4.15);
# 2. the transition from tumbling to tank-treading: level 2 between K = 25 and 30, level 3 between
#    20 and 25, level 4 between 15 and 20 1/s (it falls with membrane refinement);
# 3. the half cycles: level 2, K = 25 tumbling from 32 to 52.5 ms (20.5 ms); level 2, K = 30
#    tank-treading from 23.7 to 47.1 ms (23.4 ms); level 3, K = 20 tumbling from 40.3 to 66.4 ms
#    (26.1 ms); level 3, K = 25 tank-treading from 8.3 to 37.3 ms (29 ms);
# 4. the energy histories of the tumbling cells (Fig. 4.16: level 2 at K = 15, 20, 25, level 3 at
#    K = 10, 15, 20): both the local maxima and minima are higher at higher shear rates.
#
# The scene is `rbc_fem/scenes/ch4_3_tumbling.toml`; this script runs one case per (level, K)
# through `overrides`, farmed over the ranks (`rbc_fem.runs.run_cases`).
#
# `python demos/ch4_3_tumbling.py [--profile quick|dissertation] [--smoke] [--out DIR] [--record]
# [--reuse DIR] [--case L2_K30 ...]` (`--reuse`: take each case's finished run from DIR/<case>/ instead
# of running it, e.g. to redo the tables and pictures of an earlier run; `--case`: only these cases, the
# asserts then cover the cases that ran)

# +
import argparse
import json
import math
import sys
import time
from pathlib import Path

import h5py
import numpy as np

from rbc_fem._dolfinx import MPI
from rbc_fem.analysis.motion import rotation_events
from rbc_fem.analysis.motion3d import classify_records_3d
from rbc_fem.io.membrane_xdmf import read_membrane
from rbc_fem.runs import demo_arguments, markdown_table, read_rows, run_case, run_cases, select_cases, write_results
from rbc_fem.scene import load_scene

_extra = argparse.ArgumentParser(add_help=False)
_extra.add_argument("--reuse", type=Path, default=None, metavar="DIR",
                    help="an earlier run's output folder: its finished cases are read, not run again")
_extra.add_argument("--case", action="append", default=[], metavar="TAG",
                    help="run only this case, e.g. L2_K30 (repeatable; an unknown tag lists the accepted ones)")
_known, sys.argv[1:] = _extra.parse_known_args(sys.argv[1:])
REUSE = _known.reuse
args = demo_arguments("§4.3 tumbling to tank-treading of the 3D cell in shear", "output/ch4_3_tumbling",
                      parents=[_extra])
comm = MPI.COMM_WORLD
SCENE = "ch4_3_tumbling"
out = Path(args.out)
base = load_scene(SCENE, profile=args.profile)
# -

# ## The cases
#
# Axes: x the flow, y the velocity gradient (walls at y = 0 and 20 µm), z the vorticity (the
# dissertation's walls move along z; only the labels differ). The cell's axis lies in the shear
# plane, turned so that θ = 80° at t = 0 (the scene's `cell.angle_deg`; §4.3 does not give its start).
#
# * dissertation profile: h = 5/16 µm, levels 2 (K = 15, 20, 25, 30), 3 (K = 10, 15, 20, 25, 30),
#   4 (K = 15, 20, 25, 30), STRAIN strain units (Kt) each;
# * quick profile: h = 1/2 µm (the level-2 node spacing 0.9 µm is then 1.8 h), level 2, K = 15,
#   20, 25, 30;
# * `--smoke`: the quick cases, 3 steps each (the code path; no physics asserted).
#
# Time step: the dissertation profile Δt = "auto" (KΔt = 0.01, `numerics.shear_strain_per_step`,
# capped at 400 explicit estimates: the cap wins below K ≈ 23 1/s at h = 1/2 µm); the quick profile
# Δt = 0.04 / K (5.4× the cap at K = 15). Until 2026-12-21 it was 0.02 / K; measured at 0.04 against
# 0.02 over the whole 34 strain units (level 2, k_V = 5000 in K, the compiled preconditioner rebuild):
# K = 15 tumbles a half cycle of 670.5 ms against 669.5, K = 25 412.2 against 413.5 ms, at 145 against
# 313 s CPU per case, the volume within 7.7e-4 against 1.5e-4; K = 30, next to the transition, tumbles
# a whole half cycle (681-1054 ms) where at 0.02 it started to tank-tread after one tumble, so the
# quick profile's K = 30 depends on Δt (the dissertation profile, h = 5/16 µm, tumbles there); the start
# from rest overshoots at 0.04 (the energy +1.1e-2 at Kt = 0.16, decaying; +5.9e-3 at its peak at
# Kt = 0.8 with 0.02). Earlier,
# with KΔt = 0.02 and measured at K = 15 against the run at the cap (4.42e-4 s):
# at t = 40 ms θ = 0.59° against 1.06°, φ = 36.6° against 38.5°, the volume -4.7e-5 against -4.2e-5,
# at 2.3 against 1.5 s wall per step (GMRES 3-26 against 2-3 iterations per step), half the wall time
# per strain unit (those measurements with k_V = 50). Both profiles take the §4.2.2 scene's volume
# penalty k_V = 5000 N/m², with the volume and global area in the coupling's K
# (`cell.implicit_terms = "all"`): explicit, 5000 would need Δt ≤ 2e-5 s (~2e4 steps per half
# cycle); until 2026-12-21 the scene took k_V = 50, and the cell lost 4.3-4.6e-3 of its volume (the
# scene file gives the measurements).
#
# The span is set in strain units since the K differ by 3×. A rigid oblate disc of aspect ratio
# r ≈ 3.1 tumbles a half cycle in π(r + 1/r)/K ≈ 11 strain units (Jeffery), a sphere turns by π in
# 2π/K = 6.3. From the start at θ = 80° the flow first turns the cell towards the flow (the scene
# file), its membrane moving round meanwhile; measured at level 2, K = 25 (h = 1/2 µm): θ passes −90°
# at Kt = 19.6 and −270° at Kt = 30.0, the first whole (tumbling) half cycle. So STRAIN = 34 (a first
# span of 16 had no whole half cycle in any case; docs/results/ch4_3_tumbling.md). (The dissertation's half cycles, 20–29 ms
# at K = 20–30, are 0.5–0.9 strain units: faster than the flow can turn any body, see the results.)

# +
if args.profile == "dissertation":
    CASES = [(2, K) for K in (15, 20, 25, 30)] + [(3, K) for K in (10, 15, 20, 25, 30)] + \
            [(4, K) for K in (15, 20, 25, 30)]
else:
    CASES = [(2, K) for K in (15, 20, 25, 30)]
CASES = select_cases(CASES, _known.case, lambda c: f"L{c[0]}_K{c[1]:g}", f"the {args.profile} profile")
LEVELS = sorted({L for L, _ in CASES})
STRAIN = 34.0
QUICK_STRAIN_PER_STEP = 0.04   # KΔt of the quick profile (see above)
RECORD_STRAIN = 0.1        # a record every 0.1 strain units (the classifier needs θ, φ to move < π/2)
steps = 3 if args.smoke else None
#: the dissertation's bracket of the transition per level: (last K tumbling, first K tank-treading)
DISSERTATION_BRACKET = {2: (25, 30), 3: (20, 25), 4: (15, 20)}
#: the dissertation's half cycles (level, K) -> (kind, t0, t1) in s (Figs. 4.12–4.15)
DISSERTATION_HALF = {(2, 25): ("tumbling", 32e-3, 52.5e-3), (2, 30): ("tank-treading", 23.7e-3, 47.1e-3),
                     (3, 20): ("tumbling", 40.3e-3, 66.4e-3), (3, 25): ("tank-treading", 8.3e-3, 37.3e-3)}
# -

# ## One case
#
# t_end = STRAIN / K; the membrane's XDMF (one frame per record) gives the pictures. The motion
# comes from the §4.3 classifier (`rbc_fem.analysis.motion3d`): half cycles between successive
# passes of θ (the inclination in the shear plane) or of φ (the marked particle's phase in the
# cell's frame) through (k + ½)π, with the orientation shift Δθ and the phase shift Δφ over each.

# +
def first_passage(t, theta, phi):
    """The angle that first passes a level (k + ½)·180° after t = 0 and the other's shift by then
    (deg): (kind, time, shift). φ first with |Δθ| < 90°: the marked particle has left the dimple
    past the rim while the cell's axis only swung (the start of a tank-treading half cycle); θ first
    with |Δφ| < 90°: the axis turned through the flow's normal while the particle stayed (tumbling).
    A reading from the start, not a whole half cycle: used where the classifier has none."""
    t, th, ph = np.asarray(t), np.radians(theta), np.radians(phi)
    if t.size < 3:
        return ("undetermined", float("nan"), float("nan"))
    ev_th, ev_ph = rotation_events(t, th, np.pi), rotation_events(t, ph, np.pi)
    t_th = ev_th[0] if ev_th.size else math.inf
    t_ph = ev_ph[0] if ev_ph.size else math.inf
    if not math.isfinite(min(t_th, t_ph)):
        return ("undetermined", float("nan"), float("nan"))
    first, other, s = ("tumbling", ph, t_th) if t_th < t_ph else ("tank-treading", th, t_ph)
    shift = math.degrees(float(np.interp(s, t, np.unwrap(other, period=np.pi)) - other[0]))
    return (first if abs(shift) < 90 else "undetermined", float(s), shift)


def finished_run(tag):
    """A case's earlier run from --reuse DIR: (summary, rows, folder)."""
    d = REUSE / tag
    return json.loads((d / "summary.json").read_text()), read_rows(d / "diagnostics.csv"), d


def run_one(case, sub):
    level, K = case
    tag = f"L{level}_K{K:g}"
    t_end = STRAIN / K
    if args.profile == "quick":
        dt = QUICK_STRAIN_PER_STEP / K
        every = max(1, round(RECORD_STRAIN / QUICK_STRAIN_PER_STEP))
    else:   # "auto": at most KΔt = shear_strain_per_step; records of at most RECORD_STRAIN
        dt = "auto"
        every = max(1, round(RECORD_STRAIN / base["numerics"]["shear_strain_per_step"]))
    cpu0, wall0 = time.process_time(), time.perf_counter()
    if REUSE is not None:
        summary, rows, folder = finished_run(tag)
    else:
        r = run_case(SCENE, out / tag, profile=args.profile, steps=steps, comm=sub,
                     overrides={"flow": {"shear_rate": K}, "cell": {"level": level}, "time": {"t_end": t_end, "dt": dt},
                                "output": {"every": 1 if steps else every, "xdmf": "membrane", "plots": False}})
        summary, rows, folder = r.summary, r.rows, r.out
    t = np.array([q["t_s"] for q in rows])
    motion = classify_records_3d(rows) if len(rows) >= 3 else None
    cycles = list(motion.half_cycles) if motion is not None else []
    E = np.array([q["E_total"] for q in rows])
    kind = motion.kind if motion is not None else "undetermined"
    fp = first_passage(t, [q["theta_deg"] for q in rows], [q["phi_deg"] for q in rows])
    a = {"level": level, "K": K, "ca": summary["flow"].get("capillary_number", float("nan")),
         "kind": kind, "first": fp,
         "used": kind,   # the brackets take whole half cycles only: the first passage can fall in the start-up
         "used_from": "half cycles",
         "cycles": [(h.t0, h.t1, math.degrees(h.orientation_shift), math.degrees(h.phase_shift), h.kind)
                    for h in cycles],
         "t": t.tolist(), "E": E.tolist(), "theta": [q["theta_deg"] for q in rows], "phi": [q["phi_deg"] for q in rows],
         "volume": max(abs(q["volume_error"]) for q in rows),
         "area": max(abs(q["area_error"]) for q in rows),
         "local_area": max(abs(q["max_local_area_error"]) for q in rows),
         "gmres": float(np.mean([q["gmres_iterations"] for q in rows[1:]])) if len(rows) > 1 else float("nan"),
         "status": summary["status"], "steps": summary.get("steps", len(rows)), "t_end": float(t[-1]),
         "dt": summary["dt_s"], "ms_per_step": summary.get("ms_per_step"), "rss_mib": summary.get("peak_rss_mib"),
         "wall_s": summary["wall_s"] if REUSE is not None else time.perf_counter() - wall0,
         "cpu_s": float("nan") if REUSE is not None else time.process_time() - cpu0,
         "out": str(folder), "marked": summary["cell"]["marked_particle"]}
    ht = ", ".join(f"{h[4]} {1e3 * (h[1] - h[0]):.1f} ms (Δθ {h[2]:.0f}°, Δφ {h[3]:.0f}°)" for h in a["cycles"]) or "no whole half cycle"
    print(f"{tag}: Ca = {a['ca']:.4f}, {a['kind']}: {ht}; first passage {fp[0]} at {1e3 * fp[1]:.0f} ms "
          f"(the other angle moved {fp[2]:.0f}°); Kt = {K * a['t_end']:.1f}, volume {a['volume']:.1e} "
          f"area {a['area']:.1e} local {a['local_area']:.1e}, Δt = {a['dt']:.2g} s, {a['wall_s']:.0f} s wall, "
          f"{a['cpu_s']:.0f} s CPU (rank {comm.rank})", flush=True)
    return a


t_farm = time.perf_counter()
results = dict(zip(CASES, run_cases(run_one, CASES, comm)))
farm_wall = time.perf_counter() - t_farm
# -

# ## The transition bracket
#
# Per level: the largest K that tumbles below the smallest K that tank-treads. A bracket exists
# when every tumbling K lies below every tank-treading K and both occur.

# +
def bracket(level):
    kinds = {K: results[(L, K)]["used"] for L, K in CASES if L == level}
    tb = [K for K, k in kinds.items() if k == "tumbling"]
    tt = [K for K, k in kinds.items() if k == "tank-treading"]
    if tb and tt and max(tb) < min(tt):
        return (max(tb), min(tt))
    if tb and not tt and len(tb) == len(kinds):
        return (max(tb), None)      # tumbling at every K: the transition lies above
    if tt and not tb and len(tt) == len(kinds):
        return (None, min(tt))      # tank-treading at every K: the transition lies below
    return None


def fmt_bracket(b):
    if b is None:
        return "none (undetermined or mixed cases)"
    lo, hi = b
    if hi is None:
        return f"above {lo:g} 1/s (tumbling at every K)"
    if lo is None:
        return f"below {hi:g} 1/s (tank-treading at every K)"
    return f"between {lo:g} and {hi:g} 1/s"


brackets = {L: bracket(L) for L in LEVELS}
# -

# ## Pictures
#
# Figs. 4.12–4.15 analogues: the cell over its first whole half cycle (six frames, viewed along
# the vorticity, "xy": flow to the right, gradient up, and isometrically), the marked particle (at
# the dimple at t = 0) as a red sphere; Fig. 4.13/4.16 analogue: the energy histories; a movie of
# one tumbling case (GIF); the membranes' XDMF time series (membrane.xdmf per case) for ParaView.

# +
def frames(a):
    m = read_membrane(Path(a["out"]) / "membrane.xdmf")
    with h5py.File(Path(a["out"]) / "membrane.h5", "r") as h5:
        tri = np.asarray(h5["cells"][()], dtype=np.int64)
    return np.asarray(m.t), np.asarray(m.X), tri


def half_cycle_window(a):
    """The first whole half cycle (t0, t1), else the whole run."""
    return (a["cycles"][0][0], a["cycles"][0][1]) if a["cycles"] else (a["t"][0], a["t"][-1])


pictures = []
if comm.rank == 0:
    out.mkdir(parents=True, exist_ok=True)   # (with --reuse nothing has been written there yet)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(LEVELS), figsize=(5.5 * len(LEVELS), 3.8), squeeze=False)
    for ax, L in zip(axes[0], LEVELS):
        for (lv, K) in CASES:
            if lv != L:
                continue
            a = results[(lv, K)]
            ax.plot(1e3 * np.asarray(a["t"]), 1e18 * np.asarray(a["E"]), label=f"K = {K:g} 1/s ({a['used']})")
            for h in a["cycles"]:
                ax.axvspan(1e3 * h[0], 1e3 * h[1], alpha=0.06, color="k")
        ax.set(xlabel="t (ms)", ylabel="E_total (1e-18 J)", title=f"level {L}: energy (cf. Fig. 4.16)")
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "energy.png", dpi=120)
    plt.close(fig)
    pictures.append("energy.png")
    fig, axes = plt.subplots(2, len(LEVELS), figsize=(5.5 * len(LEVELS), 6), squeeze=False)
    for j, L in enumerate(LEVELS):
        for (lv, K) in CASES:
            if lv == L:
                a = results[(lv, K)]
                Kt = K * np.asarray(a["t"])
                axes[0, j].plot(Kt, np.degrees(np.unwrap(np.radians(a["theta"]), period=np.pi)), label=f"K = {K:g}")
                axes[1, j].plot(Kt, np.degrees(np.unwrap(np.radians(a["phi"]), period=np.pi)), label=f"K = {K:g}")
        axes[0, j].set(ylabel="θ unwrapped (deg)", title=f"level {L}")
        axes[1, j].set(xlabel="Kt", ylabel="φ unwrapped (deg)")
        axes[0, j].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "angles.png", dpi=120)
    plt.close(fig)
    pictures.append("angles.png")
    try:
        from rbc_fem.io.render3d import render_membranes, write_membrane_movie

        shown = {}
        for (L, K), a in results.items():   # one tumbling and one tank-treading case per level
            shown.setdefault((L, a["used"]), (L, K))
        for (L, kind), case in sorted(shown.items()):
            a = results[case]
            tm, X, tri = frames(a)
            t0, t1 = half_cycle_window(a)
            picks = sorted({int(np.argmin(abs(tm - s))) for s in np.linspace(t0, t1, 6)})
            shapes, marks, views, titles = [], [], [], []
            for v in ("xy", "iso"):
                for k in picks:
                    shapes.append((X[k], tri))
                    marks.append(a["marked"])
                    views.append(v)
                    titles.append(f"t = {1e3 * tm[k]:.0f} ms ({v})")
            name = f"half_cycle_L{L}_K{case[1]:g}_{kind}.png"
            render_membranes(shapes, out / name, marked=marks, views=views, titles=titles,
                             grid=(2, len(picks)), panel_size=(300, 260))
            pictures.append(name)
        tumbling = [c for c in CASES if results[c]["used"] == "tumbling"] or CASES[-1:]
        a = results[tumbling[-1]]
        tm, X, tri = frames(a)
        name = f"movie_L{tumbling[-1][0]}_K{tumbling[-1][1]:g}.gif"
        write_membrane_movie(X[::max(1, len(tm) // 90)], tri, out / name, marked=a["marked"], view="xy", fps=12,
                             titles=[f"K = {a['K']:g} 1/s, t = {1e3 * s:.0f} ms" for s in tm[::max(1, len(tm) // 90)]])
        pictures.append(name)
    except ImportError as exc:  # pyvista or imageio missing: the tables still come
        print(f"no renders: {exc}")
# -

# ## Results beside the dissertation's

# +
def half_text(a):
    return "; ".join(f"{h[4]} {1e3 * h[0]:.0f}–{1e3 * h[1]:.0f} ms = {1e3 * (h[1] - h[0]):.1f} ms "
                     f"({a['K'] * (h[1] - h[0]):.2f} Kt), Δθ {h[2]:.0f}°, Δφ {h[3]:.0f}°" for h in a["cycles"]) or "–"


def diss_text(case):
    if case not in DISSERTATION_HALF:
        return ""
    k, t0, t1 = DISSERTATION_HALF[case]
    return f"{k} {1e3 * t0:g}–{1e3 * t1:g} ms = {1e3 * (t1 - t0):.1f} ms ({case[1] * (t1 - t0):.2f} Kt)"


def diss_kind(level, K):
    lo, hi = DISSERTATION_BRACKET[level]
    return "tumbling" if K <= lo else "tank-treading" if K >= hi else ""


def first_text(a):
    k, s, d = a["first"]
    return f"{k}: at {1e3 * s:.0f} ms (Kt = {a['K'] * s:.1f}), the other angle moved {d:.0f}°" if math.isfinite(s) else "–"


header = ["level", "K (1/s)", "Ca", "motion (half cycles)", "first passage", "motion used", "dissertation",
          "half cycles (ours)", "dissertation's half cycle",
          "E min / max (1e-18 J)", "max volume err", "max area err", "max local area err", "Kt", "Δt (s)",
          "GMRES its/step", "status", "wall / CPU s"]
rows = []
for (L, K), a in results.items():
    E = np.asarray(a["E"])
    rows.append([L, K, round(a["ca"], 4), a["kind"], first_text(a), f"{a['used']} ({a['used_from']})", diss_kind(L, K),
                 half_text(a), diss_text((L, K)),
                 f"{1e18 * E.min():.3g} / {1e18 * E.max():.3g}", f"{a['volume']:.1e}", f"{a['area']:.1e}",
                 f"{a['local_area']:.1e}", round(K * a["t_end"], 2), f"{a['dt']:.3g}", round(a["gmres"], 1),
                 a["status"], f"{a['wall_s']:.0f} / {a['cpu_s']:.0f}"])
cfg = (f"Profile `{args.profile}`{' (smoke: %d steps per case, no physics asserted)' % steps if steps else ''}: "
       f"box {' × '.join(f'{s:g}' for s in base['domain']['size_um'])} µm, h = {base['domain']['h_um']:.4g} µm, "
       f"α = 0, semi-implicit coupling (monolithic step, Krylov route, tabulated-mobility preconditioner), "
       f"{'KΔt = %g' % QUICK_STRAIN_PER_STEP if args.profile == 'quick' else 'Δt auto (KΔt ≤ %g)' % base['numerics']['shear_strain_per_step']}, k_V = {base['cell']['k_V']:g} N/m², "
       f"{STRAIN:g} strain units per case. Wall and CPU times: of each case on the rank that ran it "
       f"(the machine shared, under load); the demo's wall time {farm_wall:.0f} s on {comm.size} rank(s).")
checks = []
for L in LEVELS:   # the bracket where both of its K ran, else each case's motion against the bracket's
    lo, hi = DISSERTATION_BRACKET[L]
    if (L, lo) in CASES and (L, hi) in CASES:
        checks.append((f"level {L}: the transition between K = {lo} and {hi} 1/s (tumbling at {lo}, tank-treading "
                       f"at {hi})", brackets[L] == DISSERTATION_BRACKET[L]))
    else:
        checks += [(f"level {L}, K = {K:g}: {diss_kind(L, K)}", results[(L, K)]["used"] == diss_kind(L, K))
                   for lv, K in CASES if lv == L and diss_kind(L, K)]
for L in LEVELS:
    checks.append((f"level {L}: every case ran to its end (no guard stop)",
                   all(results[c]["status"] == "completed" for c in CASES if c[0] == L)))
    checks.append((f"level {L}: every case classified from at least one whole half cycle",
                   all(results[c]["kind"] != "undetermined" for c in CASES if c[0] == L)))
verdicts = [f"- {c}: {'reproduced' if ok else 'NOT reproduced'}" if not steps else f"- {c}: (smoke run)"
            for c, ok in checks]
bracket_lines = [f"- level {L}: ours {fmt_bracket(brackets[L])}; dissertation between "
                 f"{DISSERTATION_BRACKET[L][0]} and {DISSERTATION_BRACKET[L][1]} 1/s" for L in LEVELS]
changes = ("Quick profile versus the dissertation: h = 5/16 → 1/2 µm, level 2 only (of 2, 3, 4)."
           if args.profile == "quick" else "Dissertation profile: h = 5/16 µm, levels 2, 3, 4.")
changes += (" Both: the cell's start at θ = 80°, the semi-implicit coupling instead of the explicit one "
            f"(k_V = {base['cell']['k_V']:g} N/m², the volume and global area in its K: cell.implicit_terms = "
            f"'{base['cell']['implicit_terms']}').")
text = "\n".join([
    "# §4.3 Tumbling to tank-treading of the 3D cell (demos/ch4_3_tumbling.py)", "", cfg, "", changes, "",
    markdown_table(header, rows), "",
    "motion: the §4.3 classifier (`rbc_fem.analysis.motion3d`) over the whole run: a half cycle runs between two "
    "successive passes of θ (tumbling) or of φ (tank-treading) through (k + ½)·180°; Δθ its orientation shift, Δφ its "
    "phase shift; 'undetermined' without a whole half cycle. first passage: which of θ and φ first passes ±90° "
    "after the start, and how far the other moved by then (φ first with |Δθ| < 90°: the marked particle left the "
    "dimple past the rim while the axis only swung, the start of a tank-treading half cycle; θ first with "
    "|Δφ| < 90°: tumbling; information only: from θ = 80° the first passage falls in the start-up); motion used (for "
    "the brackets): the half cycles'. dissertation: the motion §4.3's brackets imply. "
    "E: the membrane energy (2.22), all terms. Errors: the largest relative change over the run (local area: of any "
    "element).", "",
    "Transition brackets:", "", *bracket_lines, "",
    "Dissertation (§4.3): tumbling at level 2, K = 25 (half cycle 32–52.5 ms) and tank-treading at K = 30 (23.7–47.1 ms); "
    "level 3 tumbling at K = 20 (40.3–66.4 ms), tank-treading at 25 (8.3–37.3 ms); level 4 between 15 and 20 1/s; "
    "the energy maxima and minima of tumbling cells higher at higher K (Fig. 4.16). This run:", "",
    *verdicts, "",
    "Pictures: " + (", ".join(pictures) if pictures else "none") + "; per-case membrane.xdmf for ParaView.",
])
KEY = ("kind", "used", "volume", "area", "local_area")
numbers = {f"L{a['level']}_K{a['K']:g}": {**{k: a[k] for k in KEY},
                                            "half_cycle_s": [h[1] - h[0] for h in a["cycles"]],
                                            "E_first": a["E"][0], "E_last": a["E"][-1], "t_last": a["t"][-1]}
           for a in results.values()}
write_results("ch4_3_tumbling", text, out, args.record, numbers=numbers)
if comm.rank == 0:
    print(text)
# -

# ## The dissertation's outcome, asserted
#
# The level-2 bracket (tumbling at 25, tank-treading at 30 1/s), every case run to its end and
# classified.

# +
if not steps:
    failed = [c for c, ok in checks if not ok]
    assert not failed, failed
    if comm.rank == 0:
        print("§4.3 outcome reproduced for the cases that ran")
# -
