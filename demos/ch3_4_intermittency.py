# # §3.4: intermittency between tumbling and swinging, and its α dependence (§3.4.1)
#
# A biconcave cell (s* = 0.481) with full shape memory (α = 1 in (2.7)) tumbles (TB) in a weak
# shear flow and swings with tank-treading (SW) in a strong one (§3.2). §3.4 finds that between
# the two the cell does both: in each cycle of its motion it tumbles n_TB times and tank-treads
# n_TT times, the two wrapped angles θ (inclination) and φ (phase of the marked dimple
# particle) both jumping (Figure 3.13, Ca = 4.410: one TB and one TT per cycle). The dissertation's
# thresholds, in the wider channel 80 × 20 µm:
#
# * TB for Ca < 4.274, intermittent for 4.274 < Ca < 4.456, SW for Ca > 4.456 (Figure 3.14a);
# * in the narrow channel 80 × 10 µm the window is only 3.237-3.242 (Figure 3.14b);
# * §3.4.1, Figure 3.19: the critical Ca of the transition TB → intermittent is proportional to
#   α, since the viscous stress competes with the memory part α k_b of the bending stiffness:
#   Ca_B^α = μ R0³ γ̇ / (α k_b l0) = Ca / (4α) ≈ k at the transition (e.g. α = 0.05 in the narrow
#   channel: intermittent at Ca = 0.163, Ca_B^α = 0.8137, Figure 3.21; 3.237 × 0.05 = 0.162).
#
# The demo runs a sweep of Ca at α = 1 in the wider channel, classifies each run's motion from
# θ(t) and φ(t) (:mod:`rbc_fem.analysis.motion`: TB = θ jumps only, SW = φ jumps only with θ
# bounded, intermittent = both kinds of jump recurring), locates the transition, and checks the α
# scaling with two runs at α = 0.5 placed at half the α = 1 bracket's Ca, and the effect of
# confinement with two runs in the narrow channel on either side of its window.
#
# **Quick profile** (what it changes, see the scene's `[profiles.quick]`): h = 0.25 µm instead of
# 0.125 µm, a periodic length of 24 µm instead of 80 µm (the width 20 µm, i.e. the confinement
# 2R0/W = 0.28, is kept), the semi-implicit coupling with γ̇Δt = 0.02 instead of the explicit one
# at Δt = 1e-8 s (its direct solve: the exact mobility from a held block of the saddle inverse,
# two fluid solves per step, :mod:`rbc_fem.ib.implicit`), no advection term (rbc_fem's default
# "auto" switches it on where the channel Reynolds number ρUW/μ ≥ 1, γ̇ ≥ 6000 1/s, beyond the
# sweep; the particle Reynolds number ργ̇R0²/μ is ≤ 0.04 throughout, the dissertation keeps the
# term everywhere), and a time span of 130 strain units γ̇t per case (two cycles of the slowest
# intermittency found, 3 TB : 1 TT at Ca = 4.41) instead of several hundred. The membrane
# (N = 76, k_l, k_b, k_s), Ca, α, s* and the viscosity ratio are the dissertation's.
# The coarser lattice widens the immersed-boundary kernel (support 4h = 1 µm against 0.5 µm, on a
# cell of radius 2.8 µm), which changes the hydrodynamic size of the cell, and the shorter period
# brings the periodic images closer: the Ca of the transitions moves, and a window as narrow as
# the dissertation's (4 % of Ca wide) is not expected to be resolved by a handful of runs. The
# assertions therefore state tolerances (below). **Dissertation profile**: the dissertation's grids,
# coupling and step, and its Ca values (wide: 4.274, 4.410, 4.456 and beyond; narrow: 3.237, 3.240,
# 3.242 and beyond; α = 0.05 narrow at Ca = 0.163); it is far beyond a laptop (Δt = 1e-8 s:
# about 2·10⁶ steps per 100 strain units) and asserts only what the dissertation reports.
#
# `[mpiexec -n 2] python demos/ch3_4_intermittency.py [--profile quick|dissertation] [--smoke] [--out DIR] [--record]`
# (quick: nine cases, 640 s of CPU in all; with `mpiexec -n 2` on this 2-core machine ≈ 6 min of
# wall time, each rank running four or five of the cases, see "The runs")

# +
import time
from pathlib import Path

import numpy as np

from rbc_fem._dolfinx import MPI
from rbc_fem.analysis.motion import classify_records
from rbc_fem.runs import demo_arguments, markdown_table, run_case, run_cases, write_results
from rbc_fem.scene import load_scene

args = demo_arguments("§3.4: intermittency between tumbling and swinging, and its alpha dependence "
                      "(Figures 3.13-3.19)", "output/ch3_4_intermittency")
comm = MPI.COMM_WORLD
SCENE = "ch3_4_intermittency"
out = Path(args.out)
quick = args.profile == "quick"
# -

# ## Capillary number and shear rate
#
# Ca = μ γ̇ R0³ / B with B = k_b l0 / 4 (§2.1). The dissertation's printed Ca are multiples of
# 9.0934e-4 s (Ca = 4.410 ↔ γ̇ = 4850 1/s, 90.934 ↔ 1e5 1/s); the demo sets the shear rate
# γ̇ = Ca / 9.0934e-4 s, so its runs are at the dissertation's shear rates (rbc_fem's own
# mapping, with the chord l0, gives Ca 0.14 % higher; both are in the table). Every case runs the
# same number of strain units γ̇t: the scene's t_end is the span at 4850 1/s.

# +
CA_PER_SHEAR = 9.0934e-4   # s: the dissertation's Ca / γ̇
GAMMA_BASE = 4850.0        # 1/s: the scene's shear rate, at which its t_end is given
WINDOW_WIDE = (4.274, 4.456)     # α = 1, 80 × 20 µm: TB below, SW above (§3.4, Figure 3.14a)
WINDOW_NARROW = (3.237, 3.242)   # α = 1, 80 × 10 µm (Figure 3.14b)


def case(ca, alpha=1.0, width=20.0, group="wide"):
    return dict(ca=ca, alpha=alpha, width=width, group=group)


if quick:
    # α = 1, wide channel: clearly TB (3.5), just below the dissertation's window (4.2), its
    # intermittent case (4.410), inside it (4.55) and just above it (4.7). Trial runs of the quick
    # profile (130 strain units) found TB at 3.5, 4.0 and 4.2, intermittent at 4.41 (3 TB : 1 TT)
    # and 4.55 (1 : 1), swinging at 4.7 after one tumble from the start.
    CASES = [case(ca) for ca in (3.5, 4.2, 4.41, 4.55, 4.7)]
    # α = 0.5: two runs at half the Ca of the two α = 1 runs that bracket the transition out of TB
    # (4.2: TB, 4.41: not TB): Ca_c(0.5) = Ca_c(1)/2 predicts that they fall on the same sides of
    # it (trial runs: 2.0 and 2.1 TB, 2.205 intermittent 1 : 1).
    CASES += [case(ca, 0.5, group="alpha 0.5") for ca in (2.1, 2.205)]
    # α = 1, narrow channel (W = 10 µm): one run on either side of the dissertation's window
    # 3.237-3.242 widened by the quick tolerance TOL_CA below (2.9: TB, 3.7: SW, as trial runs found)
    CASES += [case(ca, width=10.0, group="narrow") for ca in (2.9, 3.7)]
    # strain units left out of the classification: the first rotation event (at 10-13 strain units
    # in the wide channel, 22 in the narrow one) is the turn from the start at θ = 0 — at Ca = 4.7
    # a tumble before the swinging sets in
    TRANSIENT = 15.0
else:
    CASES = [case(ca) for ca in (4.20, 4.274, 4.410, 4.456, 4.50)]
    CASES += [case(ca, width=10.0, group="narrow") for ca in (3.230, 3.237, 3.240, 3.242, 3.250)]
    CASES += [case(0.1627, 0.05, width=10.0, group="narrow alpha 0.05")]
    TRANSIENT = 50.0
# strain units per case: the scene's t_end at 4850 1/s (quick: 130, two cycles of 3 TB : 1 TT at
# one event per 14-17 strain units; dissertation: 485, several intermittent cycles)
BASE = load_scene(SCENE, profile=args.profile)
STRAIN = BASE["time"]["t_end"] * GAMMA_BASE
# -

# ## The runs
#
# Each case is the scene with its shear rate, α and channel width (the domain and the cell's
# centre follow the width), for STRAIN strain units. `--smoke` runs every case for a few steps.
#
# The cases are independent, and one 2D case gains nothing from two ranks (see
# :func:`rbc_fem.runs.run_cases`). So under `mpiexec -n P` each rank runs every P-th case by
# itself (`MPI.COMM_SELF`), and the results are gathered: on this 2-core machine
# `mpiexec -n 2 python demos/ch3_4_intermittency.py` takes half the wall time of a serial run,
# with the same numbers (a case's result does not depend on where it ran).

# +
def overrides(c):
    gamma = c["ca"] / CA_PER_SHEAR
    L = BASE["domain"]["size_um"][0]
    return {"flow": {"shear_rate": gamma},
            "cell": {"alpha": c["alpha"], "center_um": [L / 2, c["width"] / 2]},
            "domain": {"size_um": [L, c["width"]]},
            "time": {"t_end": STRAIN / gamma}}


def run_one(case, sub):
    i, c = case
    t0, c0 = time.perf_counter(), time.process_time()
    r = run_case(SCENE, out / f"case{i}_{c['group'].replace(' ', '_')}_ca{c['ca']:g}", profile=args.profile,
                 overrides=overrides(c), steps=4 if args.smoke else None, comm=sub)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    t_end = r.rows[-1]["t_s"]
    gamma = r.summary["flow"]["shear_rate_1_per_s"]
    m = classify_records(r.rows, transient=TRANSIENT / gamma) if t_end * gamma > TRANSIENT else None
    print(f"{c['group']:>18s} Ca = {c['ca']:<6g} α = {c['alpha']:<4g}: "
          f"{m.kind if m else '-':13s} events {m.events if m else ''}  ({wall:.0f} s wall, {cpu:.0f} s CPU, "
          f"rank {comm.rank})", flush=True)
    return dict(c, summary=r.summary, m=m, wall=wall, cpu=cpu)


t_farm = time.perf_counter()
results = run_cases(run_one, list(enumerate(CASES)), comm)
farm_wall = time.perf_counter() - t_farm
# -

# ## Results beside the dissertation's
#
# For each case: the motion, the numbers of TB and TT events after the transient, the mean
# n_TB and n_TT per intermittent cycle, the mean periods, and the conservation of area and
# perimeter (§3.1.1's bounds: 0.1 % and 0.5 %).

# +
def expected(c):
    """The dissertation's outcome for the case (§3.4, §3.4.1)."""
    lo, hi = {"wide": WINDOW_WIDE, "narrow": WINDOW_NARROW}.get(c["group"], (None, None))
    if c["group"] == "narrow alpha 0.05":
        return "intermittent, 1 TB : 1 TT (Fig 3.18/3.21)"
    if c["group"] == "alpha 0.5":
        return (f"Ca_c ∝ α (Fig 3.19): window ≈ {0.5 * WINDOW_WIDE[0]:.3f}-{0.5 * WINDOW_WIDE[1]:.3f}, "
                "half of α = 1's")
    if c["ca"] < lo:
        return "tumbling"
    if c["ca"] > hi:
        return "swinging"
    if abs(c["ca"] - 4.410) < 1e-9:
        return "intermittent, 1 TB : 1 TT (Fig 3.13)"
    if c["ca"] == 4.274:
        return "threshold: slow TB, halting near θ ≈ 5° (Fig 3.15)"
    if c["ca"] == 3.237:
        return "intermittent from here (Fig 3.14b)"
    return "threshold" if c["ca"] in (lo, hi) else "intermittent"


def mean_or_none(a, scale):
    return float(np.mean(a)) * scale if len(a) else None


rows, numbers = [], {}
for i, res in enumerate(results):
    m, s = res["m"], res["summary"]
    cell = s.get("cell", {})
    g = s["flow"]["shear_rate_1_per_s"]
    numbers[f"case{i}_{res['group'].replace(' ', '_')}_ca{res['ca']:g}"] = {
        "capillary_number": s["flow"]["capillary_number"], "kind": m.kind if m else None,
        "events": m.events if m else None,
        "tumbling_period_s": mean_or_none(m.tumbling_periods, 1.0) if m else None,
        "tank_treading_period_s": mean_or_none(m.tank_treading_periods, 1.0) if m else None,
        "final_theta_deg": cell.get("final_inclination_deg"), "max_area_error": cell.get("max_area_error"),
        "max_perimeter_error": cell.get("max_perimeter_error"), "steps": s["steps"]}
    rows.append([res["group"], res["ca"], round(s["flow"]["capillary_number"], 4), res["alpha"],
                 f"{s['flow']['shear_rate_1_per_s']:.5g}", f"{s['flow']['reynolds']:.2g}",
                 "on" if s["effects"]["advection"]["on"] else "off", expected(res),
                 m.kind if m else "-", m.events if m else None,
                 m.events.count("B") if m else None, m.events.count("T") if m else None,
                 None if m is None or np.isnan(m.tb_per_cycle) else m.tb_per_cycle,
                 None if m is None or np.isnan(m.tt_per_cycle) else m.tt_per_cycle,
                 mean_or_none(m.tumbling_periods, 1e3) if m else None,
                 mean_or_none(m.tumbling_periods, g) if m else None,
                 mean_or_none(m.tank_treading_periods, 1e3) if m else None,
                 mean_or_none(m.tank_treading_periods, g) if m else None,
                 f"{cell.get('max_area_error', float('nan')):.1e}",
                 f"{cell.get('max_perimeter_error', float('nan')):.1e}",
                 round(res["wall"]), round(res["cpu"])])
header = ["channel / α", "Ca (dissertation's)", "Ca (rbc_fem)", "α", "γ̇ [1/s]", "Re", "advection", "dissertation",
          "this run",
          "events", "TB events", "TT events", "TB / cycle", "TT / cycle", "TB period [ms]", "TB period γ̇T",
          "TT period [ms]", "TT period γ̇T",
          "max area err", "max perim err", "wall [s]", "CPU [s]"]
d, cl = BASE["domain"], BASE["cell"]
text = (f"# §3.4 intermittency (profile {args.profile}{', smoke' if args.smoke else ''})\n\n"
        f"Demo `demos/ch3_4_intermittency.py`, scene `rbc_fem/scenes/{SCENE}.toml`: periodic length "
        f"{d['size_um'][0]:g} µm, h = {d['h_um']:g} µm, N = {cl['n_particles']}, s* = {cl['swelling_ratio']:g}, "
        f"{cl['coupling']} coupling, "
        + (f"γ̇Δt = {BASE['numerics']['shear_strain_per_step']:g}" if BASE["time"]["dt"] == "auto"
           else f"Δt = {BASE['time']['dt']:g} s")
        + f", advection {BASE['numerics']['advection']} (auto: on at Re = ρUW/μ ≥ 1). Each case runs "
        f"{STRAIN:.0f} strain units γ̇t (the first {TRANSIENT:g} left out of the classification); "
        "TB/TT events are θ and φ jumps (§3.2, §3.4). Dissertation: TB for Ca < 4.274, intermittent for "
        "4.274 < Ca < 4.456 (Ca = 4.410: 1 TB + 1 TT per cycle), SW for Ca > 4.456 in 80 × 20 µm; "
        "window 3.237-3.242 in 80 × 10 µm; critical Ca ∝ α (Figure 3.19).\n\n"
        + markdown_table(header, rows)
        + "\n\nevents: the sequence after the transient, B = TB (θ jumps by 180°), T = TT (φ jumps by "
        "180°, the marked particle passes the rim). TB / cycle, TT / cycle: mean run lengths of B and T "
        "in an intermittent history (the first and last runs, cut by the window, are left out when there "
        "are three or more). Periods: between two successive events of the same kind, in ms and in strain "
        "units γ̇T (a TB period is a 180° turn of the body, a TT period a 180° advance of φ). "
        "Area / perimeter errors: the largest relative drift from the rest shape (§3.1.1: < 0.1 %, "
        "< 0.5 %). Re = ρUW/μ with the wall speed U = γ̇W/2. Wall and CPU times: of each case on the rank "
        f"that ran it; CPU {sum(r['cpu'] for r in results):.0f} s in all, the demo's wall time "
        f"{farm_wall:.0f} s on {comm.size} rank(s) (`mpiexec -n {comm.size}`, this 2-core machine).")
# -

# ## Verification
#
# Without `--smoke`:
#
# 1. conservation: area within 0.1 %, perimeter within 0.5 % of the rest shape's (§3.1.1);
# 2. the lowest Ca at α = 1 is pure TB (θ jumps, φ does not), the highest is SW (φ jumps, θ
#    bounded: no θ jump, and a swing amplitude below 90°);
# 3. the motions are ordered in Ca: TB < intermittent < SW, and the fraction of TT among all
#    events does not fall as Ca rises; the tumbling period in strain units γ̇T grows as Ca
#    approaches the window from below (§3.4, Figure 3.14c: the rotation slows down relative to
#    the flow; the figure, and so the unit of its periods, is not in the text);
# 4. the transition out of pure TB lies between the highest TB Ca and the lowest Ca that is not
#    TB; that bracket must lie inside the dissertation's window widened by TOL_CA on both sides,
#    [4.274 (1 - TOL_CA), 4.456 (1 + TOL_CA)], and the bracket of the onset of pure SW (highest
#    Ca that is not SW, lowest SW Ca) must overlap it. TOL_CA = 15 % (quick), because of the grid
#    coarsening: Peskin's kernel has a support of 4h, and an immersed boundary acts on the fluid
#    as if it were about h/2 thicker, so h = 0.25 µm instead of 0.125 µm makes the cell ≈ 0.06 µm
#    (2 % of R0 = 2.8 µm) larger, and Ca, ∝ R0³, ≈ 7 % larger at the same shear rate; the
#    shorter period (24 µm, the neighbouring images 17 µm apart instead of 73 µm) and γ̇Δt = 0.02
#    add shifts of the same order. (The dissertation profile uses 1 %: the same grid, Δt and
#    period, only the scheme and the time spans could differ.)
# 5. confinement (quick): in the narrow channel the transition out of TB is bracketed by the two
#    narrow runs (the lower TB, the upper not), the bracket lies inside the dissertation's narrow
#    window widened by TOL_CA, [3.237 (1 - TOL_CA), 3.242 (1 + TOL_CA)], and below the wide
#    channel's highest TB Ca: confinement lowers the transition (Figure 3.14a against 3.14b).
# 6. α scaling (quick): at α = 0.5 the run at half of the highest α = 1 TB Ca is TB and the run
#    at half of the lowest α = 1 Ca that is not TB is not TB. Then Ca_c(0.5) / Ca_c(1) lies in
#    (Ca_TB(0.5) / Ca_notTB(1), Ca_notTB(0.5) / Ca_TB(1)): that interval must contain 1/2 and lie
#    within TOL_ALPHA = 10 % of it. 10 %: it is as narrow as the α = 1 bracket allows; the
#    dissertation says "proportional" (Figure 3.19, no numbers), and at α < 1 the uniform part
#    (1 - α) of (2.7) also resists deformation, so exact proportionality is not expected.
#    (Dissertation profile: the narrow channel's window and its α = 0.05 case, Ca = 0.1627,
#    intermittent as in Figure 3.21: 0.1627 / 3.237 = 0.0503 ≈ α.)

# +
RANK = {"tumbling": 0, "intermittent": 1, "swinging": 2, "tank-treading": 2}
TOL_CA = 0.15 if quick else 0.01
TOL_ALPHA = 0.10


def bracket(sweep, below):
    """(highest Ca where ``below`` holds, lowest Ca where it does not) in an ordered sweep, or None."""
    yes = [r["ca"] for r in sweep if below(r["m"].kind)]
    no = [r["ca"] for r in sweep if not below(r["m"].kind)]
    return (max(yes), min(no)) if yes and no else None


sweep = sorted((r for r in results if r["group"] == "wide"), key=lambda r: r["ca"])
if not args.smoke:
    tb_exit = bracket(sweep, lambda k: k == "tumbling")
    sw_onset = bracket(sweep, lambda k: RANK.get(k, 1) < 2)
    text += (f"\n\nFound (α = 1, W = 20 µm): TB up to Ca = {tb_exit[0] if tb_exit else '-'}, not TB from "
             f"{tb_exit[1] if tb_exit else '-'}; pure SW from between {sw_onset[0] if sw_onset else '-'} and "
             f"{sw_onset[1] if sw_onset else '-'}. Dissertation: {WINDOW_WIDE[0]} and {WINDOW_WIDE[1]}.")
    narrow = sorted((r for r in results if r["group"] == "narrow"), key=lambda r: r["ca"])
    narrow_exit = bracket(narrow, lambda k: k == "tumbling")
    if narrow:
        text += (f" Narrow channel (α = 1, W = 10 µm): "
                 + ", ".join(f"{r['m'].kind} at {r['ca']:g}" for r in narrow)
                 + f"; dissertation: window {WINDOW_NARROW[0]}-{WINDOW_NARROW[1]}.")
    half = sorted((r for r in results if r["group"] == "alpha 0.5"), key=lambda r: r["ca"])
    if half and tb_exit:
        text += (f" α = 0.5: {half[0]['m'].kind} at {half[0]['ca']:g}, {half[1]['m'].kind} at {half[1]['ca']:g}, "
                 f"so Ca_c(0.5)/Ca_c(1) ∈ ({half[0]['ca'] / tb_exit[1]:.3f}, {half[1]['ca'] / tb_exit[0]:.3f}) "
                 "(proportional: 0.5).")
if comm.rank == 0:
    write_results(SCENE, text, out, args.record, numbers=numbers)

if not args.smoke:
    for res in results:
        cell = res["summary"]["cell"]
        assert res["summary"]["status"] == "completed", (res["ca"], res["summary"]["status"])
        assert cell["max_area_error"] < 1e-3, (res["ca"], cell["max_area_error"])
        assert cell["max_perimeter_error"] < 5e-3, (res["ca"], cell["max_perimeter_error"])
    kinds = [r["m"].kind for r in sweep]
    lo, hi = sweep[0]["m"], sweep[-1]["m"]
    assert lo.kind == "tumbling" and "T" not in lo.events and lo.events.count("B") >= 3, (sweep[0]["ca"], lo)
    assert hi.kind == "swinging" and "B" not in hi.events and hi.theta_amplitude < np.pi / 2, (sweep[-1]["ca"], hi)
    assert all(k in RANK for k in kinds), list(zip([r["ca"] for r in sweep], kinds))
    assert all(RANK[a] <= RANK[b] for a, b in zip(kinds, kinds[1:])), list(zip([r["ca"] for r in sweep], kinds))
    frac = [r["m"].events.count("T") / max(len(r["m"].events), 1) for r in sweep]
    assert all(a <= b for a, b in zip(frac, frac[1:])), frac
    tb_period = [float(np.mean(r["m"].tumbling_periods)) * r["summary"]["flow"]["shear_rate_1_per_s"]
                 for r in sweep if r["m"].kind == "tumbling"]
    assert all(a < b for a, b in zip(tb_period, tb_period[1:])), tb_period
    assert tb_exit is not None and sw_onset is not None, (tb_exit, sw_onset)
    w_lo, w_hi = WINDOW_WIDE[0] * (1 - TOL_CA), WINDOW_WIDE[1] * (1 + TOL_CA)
    assert w_lo <= tb_exit[0] and tb_exit[1] <= w_hi, (tb_exit, (w_lo, w_hi))
    assert sw_onset[0] <= w_hi and sw_onset[1] >= w_lo, (sw_onset, (w_lo, w_hi))
    if narrow:
        n_lo, n_hi = WINDOW_NARROW[0] * (1 - TOL_CA), WINDOW_NARROW[1] * (1 + TOL_CA)
        assert narrow_exit is not None, [(r["ca"], r["m"].kind) for r in narrow]
        assert n_lo <= narrow_exit[0] and narrow_exit[1] <= n_hi, (narrow_exit, (n_lo, n_hi))
        assert narrow_exit[1] < tb_exit[0], (narrow_exit, tb_exit)  # confinement lowers the transition
    if quick:
        assert half[0]["m"].kind == "tumbling", (half[0]["ca"], half[0]["m"])
        assert half[1]["m"].kind in RANK and half[1]["m"].kind != "tumbling", (half[1]["ca"], half[1]["m"])
        ratio = (half[0]["ca"] / tb_exit[1], half[1]["ca"] / tb_exit[0])
        assert ratio[0] < 0.5 < ratio[1], ratio
        assert ratio[0] > 0.5 * (1 - TOL_ALPHA) and ratio[1] < 0.5 * (1 + TOL_ALPHA), ratio
    else:
        i4410 = next(r for r in sweep if abs(r["ca"] - 4.410) < 1e-9)["m"]
        assert i4410.kind == "intermittent", i4410
        narrow = sorted((r for r in results if r["group"] == "narrow"), key=lambda r: r["ca"])
        assert narrow[0]["m"].kind == "tumbling" and narrow[-1]["m"].kind == "swinging", narrow
        a005 = next(r for r in results if r["group"] == "narrow alpha 0.05")["m"]
        assert a005.kind == "intermittent", a005
    if comm.rank == 0:
        print(f"TB -> not TB between Ca = {tb_exit[0]:g} and {tb_exit[1]:g}, pure SW from between "
              f"{sw_onset[0]:g} and {sw_onset[1]:g} (dissertation: {WINDOW_WIDE[0]}, {WINDOW_WIDE[1]}); "
              "all checks passed")
# -
