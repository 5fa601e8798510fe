# # §3.1.2 Validation: go-and-stop — does the membrane remember its natural state?
#
# The second test of Chapter 3 (§3.1.2, Figures 3.2-3.4). A biconcave cell (s* = 0.481) whose
# bending energy (2.7) weighs its natural state — the rest shape, angles θ⁰_i — with α is
# sheared between walls moving at ±U until t_stop, when the walls are stopped. One membrane
# particle, in the dimple at rest, is marked; its phase angle φ (§3.2: 0 in the dimple, ±90° at
# the rim, taken modulo 180° since both dimples are alike) tells whether the membrane turns back
# to its natural state. The dissertation's three cases:
#
# | case | α | Ca | channel | t_stop | reported |
# |---|---|---|---|---|---|
# | A | 1 | 6.365 | 80 × 20 µm | 29.52 ms | the cell swings and tank-treads; after the stop it regains the biconcave shape "very quickly", then the marked particle tank-treads back to the dimple |
# | B | 0.05 | 0.182 | 80 × 10 µm | 714.16 ms | the same recovery, slower |
# | C | 0 | 0.091 | 80 × 20 µm | 483.88 ms | tank-treading stops with the walls; the particle does not return |
#
# and: the larger α, the faster the membrane tank-treads back (L742).
#
# The scene is `rbc_fem/scenes/ch3_1_go_and_stop.toml` (case A); this script varies α, Ca, the
# width and t_stop per case through `overrides`.
#
# `python demos/ch3_1_go_and_stop.py [--profile quick|dissertation] [--smoke] [--out DIR] [--record]`

# +
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rbc_fem._dolfinx import MPI
from rbc_fem.analysis import center_of_mass, inclination_angle
from rbc_fem.analysis.motion import rotation_events
from rbc_fem.io.membrane_xdmf import read_membrane
from rbc_fem.runs import demo_arguments, markdown_table, run_case, run_cases, write_results
from rbc_fem.scene import capillary_time, load_scene

args = demo_arguments("§3.1.2 go-and-stop", "output/ch3_1_go_and_stop")
comm = MPI.COMM_WORLD
SCENE = "ch3_1_go_and_stop"
out = Path(args.out)
base = load_scene(SCENE, profile=args.profile)
L_um = base["domain"]["size_um"][0]
c = base["cell"]
tau_B = capillary_time(base["fluid"]["mu"], c["radius_um"] * 1e-6, c["k_b"], c["n_particles"])  # μR0³/B, s
steps = 4 if args.smoke else None
# -

# ## Two legs per case
#
# The go leg is the shear flow up to t_stop. The second leg continues from its final state (fluid
# velocity, membrane) with the walls at rest (the scene with Ca = 0: `moving_walls` off) and
# its own Δt: nothing is sheared any more, and the slowest process is the memory-driven
# tank-treading back, on the time scale
#
# $$\tau_\alpha = \frac{\mu R_0^3}{\alpha B} \approx \frac{0.91\ \mathrm{ms}}{\alpha},$$
#
# the viscous time of the memory part α k_b of the bending stiffness (B = k_b l0/4). The first
# response to the stop, the return of the shape, runs on μR0³/B ≈ 0.9 ms whatever α. The
# second leg lasts several τ_α (case C, without memory, just long enough to see the particle
# stay; every leg is longer than a fifth of its end time, which the run summary's motion
# classifier needs, as it takes 20 % of the end time as the transient).
#
# Time steps (semi-implicit coupling). Case A's go leg uses the coupling's accuracy step
# γ̇Δt = 0.01 (Δt = 1.4 µs at γ̇ = 6990 1/s). At the low shear rates of B and C that rule gives
# 50 and 100 µs, too coarse for the membrane's own relaxation (μR0³/B ≈ 0.9 ms): measured with
# the direct solve over 20 ms of shear, case C's θ is 8.16° at 25 µs and 6.63° at 100 µs, case
# B's 6.82° at 10 µs and 6.57° at 50 µs (all clean, max |u| = U). So B and C use Δt = 10 µs and
# 25 µs in both legs, A 10 µs after the stop (it resolves the shape's return, an energy
# e-folding time of about 0.3 ms, with 30 steps). (These steps were first chosen against a
# "membrane noise" — fluid speeds of 2 × U in case C at 100 µs, 2.5 × U just after A's stop at
# 20 µs — that was GMRES's left-preconditioned stopping test, not the coupling (see
# `rbc_fem.ib.implicit`): with the direct solve A's relaxation at 20 µs stays below 1 % of U.)
#
# The quick profile keeps α, Ca, s*, N, the membrane constants and the channel widths; it cuts
# the periodic length 80 → 40 µm, coarsens h = 1/8 → 1/4 µm, shortens the go phase to what
# moves the marked particle well away from its dimple (case A: 2 ms, past the rim and on towards
# the other dimple — some tank-treading; B: 50 ms and C: 40 ms, 10-11 particles along the
# membrane, more than half way from the dimple to the rim) and the relaxation to 6.6 τ_α (A)
# and 4.4 τ_α (B).

# +
@dataclass
class Case:
    name: str
    alpha: float
    ca: float
    width_um: float
    t_stop: dict      # profile -> s (the dissertation's values under "dissertation")
    relax: dict       # profile -> length of the second leg, s
    dt_go: float | str
    dt_rest: float
    returns: bool     # the dissertation's outcome: the particle tank-treads back


CASES = [
    Case("A", 1.0, 6.365, 20.0, {"dissertation": 29.52e-3, "quick": 2.0e-3},
         {"dissertation": 30e-3, "quick": 6e-3}, "auto", 1e-5, True),
    Case("B", 0.05, 0.182, 10.0, {"dissertation": 714.16e-3, "quick": 50e-3},
         {"dissertation": 300e-3, "quick": 80e-3}, 1e-5, 1e-5, True),
    Case("C", 0.0, 0.091, 20.0, {"dissertation": 483.88e-3, "quick": 40e-3},
         {"dissertation": 150e-3, "quick": 15e-3}, 2.5e-5, 2.5e-5, False),
]
profile = args.profile if args.profile in CASES[0].t_stop else "quick"
# -

# ## Where the marked particle is, along the membrane
#
# φ is a polar angle about the mass centre, and the dimple lies close to the centre: there a
# small step along the contour turns φ a lot (two particles out of the 19 between a dimple and
# a rim already give |φ| ≈ 35°). So the material position is also counted: the *membrane shift*
# Δi is the number of particles between the marked one and the particle now at the centre of
# the dimple on its side (the one nearest the short axis), modulo N/2 = 38 (both dimples are
# alike), in [−19, 19]: 0 in the dimple, ±19 = ±N/4 at the rim.

# +
def membrane_shift(X, marked):
    d = X - center_of_mass(X)
    th = inclination_angle(X)
    short, long_ = np.array([-np.sin(th), np.cos(th)]), np.array([np.cos(th), np.sin(th)])
    same_side = np.flatnonzero(np.sign(d @ short) == np.sign(d[marked] @ short))
    at_dimple = same_side[np.argmin(np.abs(d[same_side] @ long_))]
    half = X.shape[0] // 2
    di = (marked - at_dimple) % half
    return int(di - half if di > half // 2 else di)


def last_frame_shift(result):
    """Δi of the last membrane frame of a run (read by the rank that ran it)."""
    return membrane_shift(read_membrane(result.out / "membrane.xdmf").X[-1], result.summary["cell"]["marked_particle"])
# -

# ## Running the cases
#
# The cases are independent and one 2D case gains nothing from two ranks, so under
# `mpiexec -n P` each rank runs every P-th case by itself (:func:`rbc_fem.runs.run_cases`; on
# one rank the semi-implicit coupling takes its direct solve) and the results are gathered.

# +
def run_one(case, sub):
    t_stop, relax = case.t_stop[profile], case.relax[profile]
    cpu0 = time.process_time()
    common = {"domain": {"size_um": [L_um, case.width_um]}, "cell": {"alpha": case.alpha}}
    go = run_case(SCENE, out / f"{case.name}_go", profile=args.profile, steps=steps, comm=sub,
                  overrides={**common, "flow": {"capillary_number": case.ca, "t_stop": t_stop},
                             "time": {"dt": case.dt_go, "t_end": t_stop}})
    rest = run_case(SCENE, out / f"{case.name}_rest", profile=args.profile, steps=steps, continue_from=go,
                    comm=sub, overrides={**common, "flow": {"capillary_number": 0.0, "t_stop": t_stop},
                                         "time": {"dt": case.dt_rest, "t_end": t_stop + relax}})
    n_quarter = go.initial_X.shape[0] // 4
    rows = go.rows + rest.rows[1:]
    t = np.array([r["t_s"] for r in rows])
    phi = np.array([r["phi_deg"] for r in rows])
    E = np.array([r["E_total"] for r in rows])
    t_go_end = go.rows[-1]["t_s"]
    after = t > t_go_end
    E_rest = rows[0]["E_total"]          # the rest shape at t = 0
    E_peak = E.max()
    back = np.flatnonzero(after & (np.abs(phi) < 5.0))
    tail = t >= t[-1] - 0.5 * (t[-1] - t_go_end)
    a = {
        "case": case, "t_stop": t_go_end, "t_end": t[-1],
        "phi_stop": float(phi[~after][-1]), "phi_end": float(phi[-1]),
        "rim_passages": int(len(rotation_events(t[~after], np.radians(phi[~after])))) if (~after).sum() > 1 else 0,
        "shift_stop": last_frame_shift(go), "shift_end": last_frame_shift(rest), "n_quarter": n_quarter,
        "phi_drift_tail": float(np.ptp(np.unwrap(np.radians(phi[tail]), period=np.pi))) * 180 / np.pi,
        "E_rest": E_rest, "E_peak": E_peak, "E_end": float(E[-1]),
        "E_excess_end": float((E[-1] - E_rest) / (E_peak - E_rest)) if E_peak > E_rest else float("nan"),
        "t_back": float(t[back[0]] - t_go_end) if back.size else float("nan"),
        "area": max(abs(r["area_error"]) for r in rows), "perimeter": max(abs(r["perimeter_error"]) for r in rows),
        "wall_s": go.summary["wall_s"] + rest.summary["wall_s"], "cpu_s": time.process_time() - cpu0,
        "dt_go": go.summary["dt_s"], "dt_rest": rest.summary["dt_s"],
        "steps": go.summary["steps"] + rest.summary["steps"],
        "gamma": go.summary["flow"]["shear_rate_1_per_s"],
    }
    print(f"case {case.name} (α = {case.alpha}, Ca = {case.ca}): φ(t_stop) = {a['phi_stop']:.1f}°, "
          f"Δi(t_stop) = {a['shift_stop']}, {a['rim_passages']} rim passage(s), φ(end) = {a['phi_end']:.2f}°, "
          f"Δi(end) = {a['shift_end']}, back in {a['t_back'] * 1e3:.3g} ms, "
          f"(E_end − E_rest)/(E_peak − E_rest) = {a['E_excess_end']:.2e}, "
          f"{a['wall_s']:.0f} s wall, {a['cpu_s']:.0f} s CPU (rank {comm.rank})", flush=True)
    return a


t_farm = time.perf_counter()
results = {case.name: a for case, a in zip(CASES, run_cases(run_one, CASES, comm))}
farm_wall = time.perf_counter() - t_farm
# -

# ## Results beside the dissertation's

# +
reported = {"A": "swinging + TT; back to the biconcave shape, particle tank-treads back to the dimple",
            "B": "the same recovery (slower)", "C": "TT stops with the walls; the particle does not return"}
table_rows = []
for name, a in results.items():
    cs = a["case"]
    tau = tau_B / cs.alpha if cs.alpha > 0 else float("inf")
    table_rows.append([
        name, cs.alpha, cs.ca, f"{L_um:g} × {cs.width_um:g}",
        f"{a['t_stop'] * 1e3:.4g} ({cs.t_stop['dissertation'] * 1e3:.5g})",
        f"{(a['t_end'] - a['t_stop']) * 1e3:.4g}", f"{tau * 1e3:.3g}" if np.isfinite(tau) else "∞",
        round(a["phi_stop"], 1), a["shift_stop"], a["rim_passages"], round(a["phi_end"], 2), a["shift_end"],
        f"{a['t_back'] * 1e3:.3g}" if np.isfinite(a["t_back"]) else "never",
        f"{a['E_excess_end']:.1e}", f"{a['area']:.1e}", f"{a['perimeter']:.1e}", f"{a['steps']}",
        f"{a['wall_s']:.0f} / {a['cpu_s']:.0f}", reported[name]])
header = ["case", "α", "Ca", "channel (µm)", "t_stop ms (dissertation)", "relaxation leg ms",
          "τ_α = μR0³/(αB) ms", "φ(t_stop) deg", "Δi(t_stop)", "rim passages before the stop",
          "φ(end) deg", "Δi(end)", "back within 5° of a dimple after (ms)",
          "(E_end−E_rest)/(E_peak−E_rest)", "max area err", "max perimeter err", "steps", "wall / CPU s",
          "dissertation (§3.1.2)"]
cfg = (f"Profile `{args.profile}`{' (smoke: %d steps per leg, no physics asserted)' % steps if steps else ''}: "
       f"h = {base['domain']['h_um']} µm, s* = {c['swelling_ratio']}, N = {c['n_particles']}, semi-implicit "
       "coupling; Δt of the go leg / of the relaxation leg (walls at rest): "
       + ", ".join(f"{n}: {a['dt_go']:.3g} / {a['dt_rest']:.3g} s" for n, a in results.items()) + ".")


def verdict(ok):
    return "(smoke run)" if steps else ("reproduced" if ok else "NOT reproduced")


ra = {n: a for n, a in results.items()}
checks = [
    "- A, B (α = 1, 0.05): the marked particle tank-treads back to a dimple (|φ(end)| < 5°, Δi(end) = 0) and "
    "the energy returns to its rest value (excess < 5 % of the largest): "
    + verdict(all(abs(ra[n]["phi_end"]) < 5 and ra[n]["shift_end"] == 0 and ra[n]["E_excess_end"] < 0.05
                  for n in "AB")),
    "- C (α = 0): tank-treading stops with the walls, the particle stays away from the dimple (|φ(end)| > 30°, "
    "Δi(end) = Δi(t_stop) ± 1, φ drift < 1° over the second half of the relaxation): "
    + verdict(abs(ra["C"]["phi_end"]) > 30 and abs(ra["C"]["shift_end"] - ra["C"]["shift_stop"]) <= 1
              and ra["C"]["phi_drift_tail"] < 1.0),
    "- larger α tank-treads back faster (A before B): " + verdict(ra["A"]["t_back"] < ra["B"]["t_back"]),
]
changes = ("Quick profile versus the dissertation: periodic length 80 → 40 µm, h = 1/8 → 1/4 µm, go phase "
           "t_stop = 29.52 / 714.16 / 483.88 ms → 2 / 50 / 40 ms (enough to move the marked particle well away from "
           "its dimple: in A past the rim, in B and C over half way to it), relaxation legs of 6 / 80 / 15 ms; "
           "kept: α, Ca, s*, N, k_l, k_b, k_s and the channel widths. Wall and CPU times: of each case on the rank "
           f"that ran it; the demo's wall time {farm_wall:.0f} s on {comm.size} rank(s) (`mpiexec -n {comm.size}`)."
           if profile == "quick" else
           "Dissertation profile: 80 µm channels, h = 1/8 µm, the dissertation's t_stop; relaxation legs of "
           "30 / 300 / 150 ms (the text gives none); semi-implicit coupling.")
text = "\n".join([
    "# §3.1.2 Go-and-stop (demos/ch3_1_go_and_stop.py)", "", cfg, "", changes, "",
    markdown_table(header, table_rows), "",
    "φ: phase angle of the marked (dimple) particle, 0 in a dimple, ±90° at the rim (modulo 180°: both "
    "dimples are alike). Δi: membrane shift, the number of particles between the marked particle and the one "
    "at the centre of its dimple (modulo N/2; 0 in the dimple, ±19 at the rim). E: E_l + E_b + Γ_s; E_rest at "
    "t = 0 (the rest shape), E_peak the largest value of the run. The dissertation gives t_stop and the "
    "outcome, no relaxation times or energies in the text.", "",
    "The dissertation's outcome (§3.1.2), and this run:", "", *checks,
])
KEY_NUMBERS = ("phi_stop", "phi_end", "shift_stop", "shift_end", "rim_passages", "E_rest", "E_peak", "E_end",
               "t_back", "area", "perimeter", "steps")
numbers = {name: {k: a[k] for k in KEY_NUMBERS} for name, a in results.items()}
write_results("ch3_1_go_and_stop", text, out, args.record, numbers=numbers)
# -

# ## The dissertation's outcome, asserted
#
# * every case: the go phase moved the particle well away from the dimple — past a rim, or at
#   least N/8 particles (half way to the rim) along the membrane, and |φ(t_stop)| ≥ 45° —, area
#   and perimeter within §3.1.1's bounds;
# * A and B: the particle is back in a dimple (|φ| < 5° and Δi = 0 at the end) and the energy is
#   back near its rest value (the excess below 5 % of the largest excess of the run);
# * C: the particle stays away from the dimple (|φ| > 30°, Δi unchanged since the stop to ±1)
#   and tank-treading stopped (φ moves by less than 1° over the second half of the relaxation);
# * stronger memory tank-treads back faster: A is back before B.

# +
if not args.smoke:
    for name, a in results.items():
        away = a["rim_passages"] >= 1 or 2 * abs(a["shift_stop"]) >= a["n_quarter"]
        assert away and abs(a["phi_stop"]) >= 45.0, (name, "the go phase did not move the particle well away",
                                                     a["phi_stop"], a["shift_stop"], a["rim_passages"])
        assert a["area"] < 1e-3 and a["perimeter"] < 5e-3, (name, a["area"], a["perimeter"])
        if a["case"].returns:
            assert abs(a["phi_end"]) < 5.0 and a["shift_end"] == 0, (name, "the particle is not back in the dimple",
                                                                     a["phi_end"], a["shift_end"])
            assert a["E_excess_end"] < 0.05, (name, "the energy is not back near its rest value", a["E_excess_end"])
        else:
            assert abs(a["phi_end"]) > 30.0 and abs(a["shift_end"] - a["shift_stop"]) <= 1, \
                (name, "the particle went back without memory", a["phi_end"], a["shift_stop"], a["shift_end"])
            assert a["phi_drift_tail"] < 1.0, (name, "tank-treading did not stop", a["phi_drift_tail"])
    assert results["A"]["t_back"] < results["B"]["t_back"], ("α = 1 should be back before α = 0.05",
                                                              results["A"]["t_back"], results["B"]["t_back"])
    if comm.rank == 0:
        print("§3.1.2 outcome reproduced: with memory (α = 1, 0.05) the particle tank-treads back to the dimple, "
              "faster at larger α; without memory (α = 0) it stays where the stop left it")
# -
