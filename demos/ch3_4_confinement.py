# # §3.4, Figure 3.17: the confinement and the TB / intermittent / TT map against Ca_B
#
# The last study of §3.4 fixes α = 1 (s* = 0.481, N = 76), the channel length L = 80 µm, and
# varies the channel height W between 10 and 60 µm; Figure 3.17 marks each run (Ca_B, W) as pure
# tumbling (blue squares), pure tank-treading (black circles) or intermittent (red triangles).
# The figure is not in the text; what it shows (§3.4, L822):
#
# 1. in a wider channel the range of the bending capillary number Ca_B in which the cell tumbles
#    is higher (the transition out of TB moves to larger Ca_B as W grows);
# 2. the range of the intermittent state is wider in a wider channel;
# 3. the intermittent range converges to a fixed range of Ca_B as W grows (the walls' effect
#    vanishes).
#
# The two ends the text does give (§3.4, Figures 3.14a-b) are W = 20 µm: intermittent for
# 4.274 < Ca < 4.456, and W = 10 µm: 3.237 < Ca < 3.242. Ca_B = μR0³γ̇ / (α k_b l0) = Ca / (4α)
# (§3.4.1; Ca_B^α at α = 1), so these are Ca_B = 1.069-1.114 and 0.809-0.811.
#
# This demo runs the §3.4 scene (`rbc_fem/scenes/ch3_4_intermittency.toml`) with the channel
# width and the shear rate as overrides, classifies each run (:mod:`rbc_fem.analysis.motion`),
# draws the map as Figure 3.17 does, and asserts 1 (the TB → not-TB bracket does not move down as W
# grows, and moves up from W = 10 to W = 20 µm), reports 2 and 3 with the numbers (a window
# resolved by two or three runs per width cannot test "wider" or "converges" beyond that), and
# asserts that every width's sweep has pure TB at its lowest Ca and pure SW/TT at its highest.
#
# **Quick profile**: the §3.4 quick profile (h = 0.25 µm, periodic length 24 µm, semi-implicit
# coupling at γ̇Δt = 0.02; see `demos/ch3_4_intermittency.py`), 104 strain units per case (the
# first 15 left out), and W = 10, 20, 30, 40 µm (not 60: the 60 µm channel costs 3× the 20 µm
# one, and with a 24 µm period its images are nearer than its walls; W = 40 and 60 µm at the
# 24 µm and the dissertation's 80 µm period are the controlled experiment
# `benchmarks/confinement_period.py`, `docs/results/ch3_4_confinement_period.md`). **Dissertation profile**:
# L = 80 µm, h = 1/8 µm, explicit coupling at Δt = 1e-8 s, W = 10, 20, 30, 40, 60 µm (not run:
# about 5·10⁶ steps per case, see "Cost" in the results file).
#
# `[mpiexec -n 2] python demos/ch3_4_confinement.py [--profile quick|dissertation] [--smoke] [--out DIR] [--record]`

# +
import time
from pathlib import Path

import numpy as np

from rbc_fem._dolfinx import MPI
from rbc_fem.analysis.motion import classify_records
from rbc_fem.runs import (RESULTS_DIR, demo_arguments, explicit_cost_text, markdown_table, run_case, run_cases,
                          write_results)
from rbc_fem.scene import load_scene

args = demo_arguments("§3.4: confinement W = 10-60 um and the TB / intermittent / TT map against Ca_B "
                      "(Figure 3.17)", "output/ch3_4_confinement")
comm = MPI.COMM_WORLD
SCENE = "ch3_4_intermittency"
NAME = "ch3_4_confinement"
out = Path(args.out)
quick = args.profile == "quick"
BASE = load_scene(SCENE, profile=args.profile)
GAMMA_BASE = 4850.0                     # 1/s: the scene's shear rate, at which its t_end is given
STRAIN = BASE["time"]["t_end"] * GAMMA_BASE * (0.8 if quick else 1.0)   # quick: 104 strain units
TRANSIENT = 15.0 if quick else 50.0     # strain units left out of the classification
CA_PER_SHEAR = 9.0934e-4                # s: the dissertation's Ca / γ̇
WINDOWS = {20.0: (4.274, 4.456), 10.0: (3.237, 3.242)}   # the dissertation's intermittent Ca (α = 1)
# -

# ## The sweep
#
# Ca per width (α = 1, so Ca_B = Ca/4). W = 10 and 20 µm: one run on either side of the quick
# profile's transitions found by `demos/ch3_4_intermittency.py` and one between (W = 20:
# intermittent at 4.41); W = 30 and 40 µm: placed above the W = 20 window, as the dissertation
# expects the TB range to rise with W (a first run of this demo found W = 30 µm TB at 4.4 and
# W = 40 µm TB at 4.4 and 4.8, intermittent at 5.2).

# +
QUICK_SWEEP = {10.0: (2.9, 3.3, 3.7), 20.0: (4.2, 4.41, 4.7), 30.0: (4.4, 4.8, 5.2), 40.0: (4.8, 5.2, 5.8)}
DISS_SWEEP = {10.0: (3.230, 3.237, 3.240, 3.242, 3.250), 20.0: (4.20, 4.274, 4.410, 4.456, 4.50),
              30.0: (4.3, 4.5, 4.7, 4.9, 5.1), 40.0: (4.3, 4.5, 4.7, 4.9, 5.1), 60.0: (4.3, 4.5, 4.7, 4.9, 5.1)}
SWEEP = QUICK_SWEEP if quick else DISS_SWEEP
CASES = [(w, ca) for w, cas in SWEEP.items() for ca in cas]
STEP, MAX_EXTENSIONS = 1.12, 3
DISS_CASES = [(w, ca) for w, cas in DISS_SWEEP.items() for ca in cas]
RANK = {"tumbling": 0, "intermittent": 1, "swinging": 2, "tank-treading": 2}
SYMBOL = {"tumbling": "TB", "intermittent": "INT", "swinging": "TT", "tank-treading": "TT"}
# -

# ## The runs
#
# Each case: the scene with its width (the cell at the channel's centre), shear rate
# γ̇ = Ca / 9.0934e-4 s and span STRAIN/γ̇. The cases are independent: `mpiexec -n P` farms them
# over the ranks (:func:`rbc_fem.runs.run_cases`); the wider channels cost more (the lattice
# grows with W), so the costliest come first in the list order the ranks alternate over.
#
# A width whose sweep does not end in pure TT at its highest Ca (or pure TB at its lowest) is
# extended by a factor STEP = 1.12 beyond it, round after round (at most MAX_EXTENSIONS = 3):
# the quick profile's first run found W = 40 µm intermittent (2 TB : 1 TT) at Ca = 5.2, the
# highest Ca placed for it.
#
# Advection. The quick profile switches the advection term off in every case (the W = 10 and
# 20 µm runs of `demos/ch3_4_intermittency.py` have it off already: its "auto" turns it on at
# the channel Reynolds number ρUW/μ ≥ 1, i.e. above W ≈ 25 µm here). The undisturbed linear
# shear has u·∇u = 0 and the particle Reynolds number ργ̇R0²/μ is ≤ 0.05; with the term on, the
# step falls back to the Lie splitting, which the guard stopped at γ̇Δt = 0.02 (W = 40 µm,
# Ca = 4.4: fluid speed 10× the reference at step 29). The dissertation profile keeps it on.

# +
def overrides(w, ca):
    gamma = ca / CA_PER_SHEAR
    L = BASE["domain"]["size_um"][0]
    o = {"flow": {"shear_rate": gamma}, "cell": {"alpha": 1.0, "center_um": [L / 2, w / 2]},
         "domain": {"size_um": [L, w]}, "time": {"t_end": STRAIN / gamma}}
    if quick:
        o["numerics"] = {"advection": False}
    return o


def run_one(case, sub):
    w, ca = case
    t0, c0 = time.perf_counter(), time.process_time()
    r = run_case(SCENE, out / f"W{w:g}_ca{ca:g}", profile=args.profile, overrides=overrides(w, ca),
                 steps=4 if args.smoke else None, comm=sub)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    gamma = r.summary["flow"]["shear_rate_1_per_s"]
    m = classify_records(r.rows, transient=TRANSIENT / gamma) if r.rows[-1]["t_s"] * gamma > TRANSIENT else None
    kind = m.kind if m else "-"
    print(f"W = {w:g} µm, Ca = {ca:g}: {kind} {m.events if m else ''} ({wall:.0f} s wall, {cpu:.0f} s CPU, "
          f"rank {comm.rank})", flush=True)
    c = r.summary["cell"]
    return dict(w=w, ca=ca, kind=kind, events=m.events if m else "", status=r.summary["status"],
                tb_period=float(np.mean(m.tumbling_periods)) * gamma if m and len(m.tumbling_periods) else None,
                tt_period=float(np.mean(m.tank_treading_periods)) * gamma if m and len(m.tank_treading_periods)
                else None, area=c["max_area_error"], perimeter=c["max_perimeter_error"],
                final_theta_deg=c["final_inclination_deg"], steps=r.summary["steps"], wall=wall, cpu=cpu)


def extensions(results):
    """The next Ca per width where its sweep is not yet closed: STEP above its highest Ca while
    that is not TT, STEP below its lowest while that is not TB."""
    more = []
    for w in SWEEP:
        cas = sorted(ca for (ww, ca) in results if ww == w)
        if RANK.get(results[(w, cas[-1])]["kind"]) != 2:
            more.append((w, round(cas[-1] * STEP, 3)))
        if results[(w, cas[0])]["kind"] != "tumbling":
            more.append((w, round(cas[0] / STEP, 3)))
    return more


results = {}
todo = sorted(CASES, key=lambda c: -c[0])         # widest (costliest) first
t_farm = time.perf_counter()
for extension in range(MAX_EXTENSIONS + 1):
    for r in run_cases(run_one, todo, comm):
        results[(r["w"], r["ca"])] = r
    todo = [] if args.smoke else extensions(results)
    if not todo:
        break
farm_wall = time.perf_counter() - t_farm
CASES = sorted(results)
SWEEP = {w: tuple(ca for (ww, ca) in CASES if ww == w) for w in SWEEP}
# -

# ## Results beside the dissertation's
#
# Per width: the TB → not-TB bracket (highest TB Ca, lowest Ca that is not TB), the Ca found
# intermittent, and the onset of pure TT (highest Ca not TT, lowest TT Ca), in Ca and Ca_B.

# +
def bracket(w, below):
    rs = sorted((r for (ww, _), r in results.items() if ww == w), key=lambda r: r["ca"])
    yes = [r["ca"] for r in rs if below(r["kind"])]
    no = [r["ca"] for r in rs if not below(r["kind"])]
    return (max(yes), min(no)) if yes and no else None


rows, numbers = [], {}
for (w, ca) in CASES:
    r = results[(w, ca)]
    lo_hi = WINDOWS.get(w)
    paper = ("—" if lo_hi is None else "TB" if ca < lo_hi[0] else "TT" if ca > lo_hi[1] else "intermittent")
    rows.append([f"{BASE['domain']['size_um'][0]:g} × {w:g}", f"{2 * 2.8 / w:.3f}", ca, round(ca / 4, 4), paper,
                 r["kind"], r["events"] or "—", r["tb_period"], r["tt_period"], f"{r['area']:.1e}",
                 f"{r['perimeter']:.1e}", r["steps"], f"{r['wall']:.0f} / {r['cpu']:.0f}"])
    numbers[f"W{w:g}_ca{ca:g}"] = {k: r[k] for k in ("kind", "events", "area", "perimeter", "final_theta_deg",
                                                    "steps")}
summary = []
for w in SWEEP:
    tb, tt = bracket(w, lambda k: k == "tumbling"), bracket(w, lambda k: RANK.get(k, 1) < 2)
    inter = [ca for (ww, ca), r in results.items() if ww == w and r["kind"] == "intermittent"]
    paper = WINDOWS.get(w)
    summary.append([f"{w:g}", f"{2 * 2.8 / w:.3f}",
                    f"{tb[0]:g} / {tb[1]:g} ({tb[0] / 4:.3f} / {tb[1] / 4:.3f})" if tb else "not bracketed",
                    ", ".join(f"{c:g}" for c in sorted(inter)) or "none",
                    f"{tt[0]:g} / {tt[1]:g} ({tt[0] / 4:.3f} / {tt[1] / 4:.3f})" if tt else "not bracketed",
                    f"{paper[0]}-{paper[1]} ({paper[0] / 4:.4f}-{paper[1] / 4:.4f})" if paper else "—"])
tb_brackets = {w: bracket(w, lambda k: k == "tumbling") for w in SWEEP}
ws = sorted(w for w in SWEEP if tb_brackets[w])
rising = (all(tb_brackets[b][1] >= tb_brackets[a][0] for a, b in zip(ws, ws[1:]))
          and 10.0 in ws and 20.0 in ws and tb_brackets[20.0][0] >= tb_brackets[10.0][1])
d = BASE["domain"]
cost = explicit_cost_text(DISS_CASES, CA_PER_SHEAR)
text = "\n".join([
    f"# §3.4, Figure 3.17: confinement and the TB / intermittent / TT map ({args.profile} profile"
    f"{', SMOKE: 4 steps per case, no physics' if args.smoke else ''})", "",
    f"Written by `demos/ch3_4_confinement.py` (scene `rbc_fem/scenes/{SCENE}.toml`, profile `{args.profile}`): "
    f"periodic length {d['size_um'][0]:g} µm (the dissertation: 80), h = {d['h_um']:g} µm, "
    f"{BASE['cell']['coupling']} coupling, α = 1, s* = 0.481, N = 76, {STRAIN:.0f} strain units per case (the "
    f"first {TRANSIENT:g} left out). Ca_B = Ca/(4α) = Ca/4.", "",
    "Dissertation (§3.4, Figure 3.17, W = 10-60 µm, no numbers for the map in the text): the TB range of Ca_B "
    "is higher and the intermittent range wider in a wider channel; the intermittent range converges as W "
    "grows. Windows given in the text: W = 20 µm 4.274 < Ca < 4.456, W = 10 µm 3.237 < Ca < 3.242 "
    "(Figures 3.14a-b).", "",
    markdown_table(["channel (µm)", "2R0/W", "Ca", "Ca_B", "dissertation", "this run", "events",
                    "TB period γ̇T", "TT period γ̇T", "max area err", "max perim err", "steps", "wall / CPU s"],
                   rows), "",
    "Per width: TB up to / not TB from; the Ca found intermittent; not TT up to / TT from (Ca, and Ca_B in "
    "brackets); the dissertation's intermittent window:", "",
    markdown_table(["W (µm)", "2R0/W", "TB → not TB", "intermittent at", "→ TT", "dissertation's window"],
                   summary), "",
    "- the TB range of Ca_B rises with W: " + ("(smoke run)" if args.smoke else
                                             "reproduced" if rising else "NOT reproduced"),
    "- the intermittent range is wider in a wider channel, and converges as W grows: the brackets above "
    "(reported; two or three runs per width resolve a window only to their spacing).", "",
    "Events: B = θ jump (TB), T = φ jump (TT). TT in the map is swinging with tank-treading or tank-treading "
    "(§3.2: pure TT is swinging of negligible amplitude). Periods in strain units γ̇T. Wall / CPU: per case on "
    f"the rank that ran it; CPU {sum(r['cpu'] for r in results.values()):.0f} s in all, the demo's wall time "
    f"{farm_wall:.0f} s on {comm.size} rank(s) (`mpiexec -n {comm.size}`).", "",
    cost, "",
    f"![the map]({NAME}.png)",
])
write_results(NAME, text, out, args.record, numbers=numbers)
# -

# ## The map (cf. Figure 3.17)
#
# W against Ca_B: blue squares pure TB, black circles pure TT (swinging), red triangles
# intermittent, grey crosses undetermined; the dissertation's two windows as red bars.

# +
if comm.rank == 0:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    style = {"tumbling": ("s", "tab:blue", "TB"), "swinging": ("o", "k", "TT (swinging)"),
             "tank-treading": ("o", "k", "TT (swinging)"), "intermittent": ("^", "tab:red", "intermittent")}
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    seen = set()
    for (w, ca), r in results.items():
        mk, col, lab = style.get(r["kind"], ("x", "0.5", "undetermined"))
        ax.plot(ca / 4, w, mk, color=col, mfc=col if mk != "o" else "none", ms=8,
                label=None if lab in seen else lab)
        seen.add(lab)
    for w, (a, b) in WINDOWS.items():
        ax.plot([a / 4, b / 4], [w + 1.2, w + 1.2], "-", color="tab:red", lw=3, alpha=0.5,
                label=None if "diss" in seen else "dissertation's window")
        seen.add("diss")
    ax.set_xlabel("Ca_B = Ca / (4α)")
    ax.set_ylabel("W (µm)")
    ax.set_title("Fig. 3.17: motion against Ca_B and the channel width (α = 1)", fontsize=9)
    ax.legend(fontsize=8, loc="upper left")
    fig.tight_layout()
    out.mkdir(parents=True, exist_ok=True)
    fig.savefig(out / f"{NAME}.png", dpi=100)
    if args.record:
        fig.savefig(RESULTS_DIR / f"{NAME}.png", dpi=100)
    plt.close(fig)
# -

# ## The dissertation's outcome, asserted

# +
if not args.smoke:
    for (w, ca), r in results.items():
        assert r["status"] == "completed", (w, ca, r["status"])
        assert r["area"] < 1e-3 and r["perimeter"] < 5e-3, (w, ca, r["area"], r["perimeter"])
    for w, cas in SWEEP.items():
        lo, hi = results[(w, min(cas))], results[(w, max(cas))]
        assert lo["kind"] == "tumbling", (w, min(cas), lo["kind"], lo["events"])
        assert RANK.get(hi["kind"]) == 2, (w, max(cas), hi["kind"], hi["events"])
        kinds = [results[(w, ca)]["kind"] for ca in sorted(cas)]
        assert all(k in RANK for k in kinds) and all(RANK[a] <= RANK[b] for a, b in zip(kinds, kinds[1:])), (w, kinds)
    assert rising, ("the TB range does not rise with W", tb_brackets)
    if comm.rank == 0:
        print("Figure 3.17 outcome reproduced: TB below, TT above at every width; the TB range rises with W")
# -
