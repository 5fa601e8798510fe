# # §3.2: tumbling, swinging and tank-treading of a cell in shear flow, and the shape-memory sweep
#
# The 2D cell of §2.1 (76 particles, stretching (2.6), bending with shape memory (2.7), area
# penalty (2.8); swelling ratio s* = 0.481, the biconcave rest shape is also the reference shape)
# is put at the centre of a shear flow between two walls, the bottom one moving at -γ̇W/2 and the
# top one at +γ̇W/2 (2.3), periodic in x (2.4), long axis along the flow and the fluid in the linear
# shear profile at t = 0 (the text gives neither). Two experiments of §3.2:
#
# (a) the fully non-uniform natural state, α = 1, in the *wider* channel (W = 20 µm) at the
#     capillary numbers Ca = μγ̇R0³/B = 0.455, 9.093 and 90.934 (γ̇ = 500, 1e4, 1e5 1/s): the
#     dissertation finds tumbling (TB), swinging (SW, always with tank-treading) and
#     tank-treading (TT) (Figures 3.5, 3.6);
# (b) the shape-memory coefficient α ∈ {0, 0.05, 0.1, 0.5, 1} at Ca = 0.455 in the *narrow*
#     channel (W = 10 µm): TT for α ≤ 0.1, TB for α ≥ 0.5 (Figure 3.7).
#
# The motion is read off the inclination angle θ (long axis vs the flow) and the phase angle φ
# of the particle marked at the dimple, both in (-90°, 90°] (§3.2): TB when θ decreases to -90°
# and jumps to 90° while φ stays inside; the membrane tank-treads when φ increases to 90° and
# jumps to -90° while θ stays inside, a swinging if θ oscillates, tank-treading if its
# oscillation is negligible (below 1°, :mod:`rbc_fem.analysis.motion`).
#
# The scene is `rbc_fem/scenes/ch3_2_motions.toml`; this script varies γ̇, α and the channel
# width through overrides and scales the time span as 1/γ̇ (the scene's `time.t_end` is the span
# at γ̇ = 500 1/s). Profiles: `quick` (default; a coarser grid, a shorter periodic channel, the
# semi-implicit coupling: see the scene file) and `dissertation` (80 × 20 / 80 × 10 µm at
# h = 0.125 µm, explicit coupling, Δt = 1e-8 s).
#
# `[mpiexec -n 2] python demos/ch3_2_motions.py [--profile quick|dissertation] [--smoke] [--out DIR] [--record]`
# (quick: eight cases, ≈ 8.4 min CPU in all with the semi-implicit coupling's direct solve; with
# `mpiexec -n 2` on this 2-core machine each rank runs every other case, 4.5 min wall)

# +
import time
from pathlib import Path

import numpy as np

from rbc_fem._dolfinx import MPI
from rbc_fem.analysis.motion import classify_records
from rbc_fem.runs import RESULTS_DIR, demo_arguments, markdown_table, run_case, run_cases, write_results
from rbc_fem.scene import load_scene

comm = MPI.COMM_WORLD
SCENE = "ch3_2_motions"
args = demo_arguments("§3.2: TB / SW / TT in shear flow and the alpha sweep (Figures 3.5-3.7)",
                      "output/ch3_2_motions")
out = Path(args.out)
base = load_scene(SCENE, profile=args.profile)
LENGTH_UM = base["domain"]["size_um"][0]   # the profile's periodic length (the widths are the dissertation's)
T_END_500 = base["time"]["t_end"]           # the time span at γ̇ = 500 1/s
DT_MAX = base["time"]["dt"]                 # the profile's largest stable step (a number)
# -

# ## The cases
#
# Per case: the channel width, the shear rate, α, the time span (a factor on the profile's span
# at γ̇ = 500 1/s, scaled by 500/γ̇), the dissertation's outcome and the motion kinds that count
# as that outcome. The quick spans end a little after the second jump of θ (TB) or φ (TT) that
# follows the transient: two jumps after it are what the classifier needs for a motion and a
# period (the first comes 13-31 ms after the start at γ̇ = 500 1/s, the cell starting along the
# flow with its marked particle in the dimple). Figure 3.7 sorts the α sweep into TT and TB only; in the narrow channel §3.3
# (Figure 3.10) shows the cell *swinging* with tank-treading already at (α, Ca) = (0.1, 0.364)
# and (0.05, 0.182), so "TT" at α = 0.05 and 0.1 (Ca = 0.455) is the tank-treading membrane with
# or without a θ oscillation: both kinds are accepted there, and the θ amplitude is reported.
# α = 0 has no memory to swing against: it must tank-tread with a steady θ.
#
# The quick profile runs all eight cases (≈ 8.4 min of CPU; 4.5 min with `mpiexec -n 2`).
#
# The time step: Δt = min(profile Δt, 0.02/γ̇). The profile's Δt (quick: 1e-5 s, see the scene
# file) or the dissertation's 1e-8 s; 0.02/γ̇ keeps γ̇Δt ≤ 0.02 at the higher shear rates. The
# semi-implicit coupling runs on the monolithic unsteady-Stokes step (`numerics.fluid_step =
# "auto"`), which converges in Δt: on the dissertation grid (80 × 20 µm, α = 1, Ca = 0.455) the
# tumbling period is 26.030 / 25.968 / 25.951 ms at Δt = 4e-5 / 2e-5 / 1e-5 s
# (`benchmarks/semi_implicit_tumbling.py --fluid monolithic`). The spans were set on that step;
# the Lie step, on which the earlier records were made, tumbled the narrow-channel cell twice as
# fast (first flip at 14.3 instead of 28 ms, α = 1) through its splitting error. The motion types
# are what is asserted; the dissertation gives no periods for these cases.

# +
TB, SW, TT = ("tumbling",), ("swinging",), ("tank-treading",)
# name, width (µm), γ̇ (1/s), α, span factor, dissertation, accepted kinds
CASES = [
    ("a_Ca0.455", 20.0, 500.0, 1.0, 1.25, "TB", TB),
    ("a_Ca9.093", 20.0, 1e4, 1.0, 1.3, "SW (with TT)", SW),
    ("a_Ca90.93", 20.0, 1e5, 1.0, 1.4, "TT", TT),
    ("b_alpha0", 10.0, 500.0, 0.0, 2.0, "TT", TT),
    ("b_alpha0.05", 10.0, 500.0, 0.05, 2.2, "TT", TT + SW),
    ("b_alpha0.1", 10.0, 500.0, 0.1, 2.6, "TT", TT + SW),
    ("b_alpha0.5", 10.0, 500.0, 0.5, 2.4, "TB", TB),
    ("b_alpha1", 10.0, 500.0, 1.0, 2.1, "TB", TB),
]
TRANSIENT = 0.2        # the share of each run left out of the classification (as the run summary's)


def overrides(width, gamma, alpha, span):
    return {"domain": {"size_um": [LENGTH_UM, width]},
            "flow": {"shear_rate": gamma},
            "cell": {"alpha": alpha},
            "time": {"dt": min(DT_MAX, 0.02 / gamma), "t_end": span * T_END_500 * 500.0 / gamma}}
# -

# ## Run every case
#
# The cases are independent, and one 2D case gains nothing from two ranks (see
# :func:`rbc_fem.runs.run_cases`), so under `mpiexec -n P` each rank runs every P-th case by
# itself and the results are gathered: on this 2-core machine `mpiexec -n 2` halves the wall
# time, with the same numbers. With `--smoke`, four steps each (the same code path, no physics
# asserted).

# +
def run_one(case, sub):
    name, width, gamma, alpha, span = case[:5]
    cpu0, wall0 = time.process_time(), time.perf_counter()
    r = run_case(SCENE, out / name, profile=args.profile, overrides=overrides(width, gamma, alpha, span),
                 steps=4 if args.smoke else None, comm=sub)
    cpu, wall = time.process_time() - cpu0, time.perf_counter() - wall0
    t = np.array(r.column("t_s"))
    m = classify_records(r.rows, transient=0.0 if args.smoke else TRANSIENT * (t[-1] - t[0]))
    print(f"{name}: {m.kind} ({m.events}), {r.summary['steps']} steps of {r.summary['dt_s']:.3g} s, "
          f"wall {wall:.0f} s, CPU {cpu:.0f} s (rank {comm.rank})", flush=True)
    return r, m, cpu, wall


t_farm = time.perf_counter()
results = dict(zip([c[0] for c in CASES], run_cases(run_one, CASES, comm)))
farm_wall = time.perf_counter() - t_farm
# -

# ## The table: our numbers beside the dissertation's
#
# TB period: time between two θ jumps (the cell turns by 180°); TT period: time between two φ
# jumps (the marked particle moves half way round the membrane, dimple → rim → the other
# dimple), both in ms and in strain units γ̇T. θ mean and amplitude (half the peak-to-peak range)
# over whole TT periods; for a tumbling cell the range of φ (its extrema stay inside ±90°).
# Area and perimeter errors: the largest relative drifts over the run.

# +
def _mean(a):
    a = np.asarray(a)
    return float(a.mean()) if a.size else None


def _ms_and_strain(periods, gamma):
    p = _mean(periods)
    return "—" if p is None else f"{1e3 * p:.4g} ms ({gamma * p:.3g}; n = {len(periods)})"


motions, costs, numbers = [], [], {}
for name, width, gamma, alpha, span, paper, accepted in CASES:
    r, m, cpu, wall = results[name]
    t = np.array(r.column("t_s"))
    phi = np.array(r.column("phi_deg"))[t >= m.window[0]]
    theta_txt = ("—" if not np.isfinite(m.theta_mean) else
                 f"{np.degrees(m.theta_mean):.1f}° ± {np.degrees(m.theta_amplitude):.2f}°")
    phi_txt = "wraps" if "T" in m.events else f"[{phi.min():.0f}°, {phi.max():.0f}°]"
    c = r.summary["cell"]
    motions.append([name, f"{LENGTH_UM:g} × {width:g}", f"{r.summary['flow']['capillary_number']:.4g}",
                    f"{gamma:g}", f"{alpha:g}", paper, m.kind, m.events or "—",
                    _ms_and_strain(m.tumbling_periods, gamma), _ms_and_strain(m.tank_treading_periods, gamma),
                    theta_txt, phi_txt, f"{c['max_area_error']:.1e}", f"{c['max_perimeter_error']:.1e}"])
    numbers[name] = {"kind": m.kind, "events": m.events, "tumbling_period_s": _mean(m.tumbling_periods),
                     "tank_treading_period_s": _mean(m.tank_treading_periods),
                     "theta_mean_deg": float(np.degrees(m.theta_mean)),
                     "theta_amplitude_deg": float(np.degrees(m.theta_amplitude)),
                     "final_theta_deg": c["final_inclination_deg"], "max_area_error": c["max_area_error"],
                     "max_perimeter_error": c["max_perimeter_error"], "steps": r.summary["steps"]}
    costs.append([name, f"{r.summary['dt_s']:.3g}", f"{gamma * r.summary['dt_s']:.3g}", r.summary["steps"],
                  f"{1e3 * t[-1]:.4g} ms ({gamma * t[-1]:.3g})", f"{r.summary['ms_per_step']:.1f}",
                  f"{wall:.0f}", f"{cpu:.0f}"])
total_wall = sum(v[3] for v in results.values())
total_cpu = sum(v[2] for v in results.values())
changed = ", ".join(f"{k} = {v}" for k, v in base.changed.items())
text = "\n".join([
    f"# §3.2: motions of a cell in shear flow ({args.profile} profile{', SMOKE: 4 steps per case' if args.smoke else ''})",
    "",
    "Written by `demos/ch3_2_motions.py` (scene `rbc_fem/scenes/ch3_2_motions.toml`).",
    "",
    "Dissertation (§3.2): α = 1 in the wider channel (80 × 20 µm): Ca = 0.455 TB, 9.093 SW with TT, "
    "90.934 TT (Figures 3.5, 3.6); Ca = 0.455 in the narrow channel (80 × 10 µm): TT for "
    "α = 0, 0.05, 0.1 and TB for α = 0.5, 1 (Figure 3.7). s* = 0.481. The text gives no periods "
    "or angles for these cases; the outcome is the motion type.",
    "",
    markdown_table(["case", "channel (µm)", "Ca", "γ̇ (1/s)", "α", "dissertation", "motion (ours)", "events",
                    "TB period (γ̇T)", "TT period (γ̇T)", "θ mean ± amplitude", "φ range",
                    "max area error", "max perimeter error"], motions),
    "",
    "Events after the transient (the first " f"{100 * TRANSIENT:.0f} % of each run): B = a θ jump (TB, the "
    "cell turns by 180°), T = a φ jump (TT, the marked particle passes the rim; a TT period is a half "
    "trip round the membrane). Periods: the mean over the measured ones, in ms and in strain units γ̇T. "
    "θ mean ± amplitude (half the peak-to-peak range) over whole TT periods; φ range over the analysed "
    "window where φ does not wrap. Errors: the largest relative area and perimeter drifts "
    "(§3.1.1's bounds: 1e-3 and 5e-3). Ca from the spring ring's bending modulus B = k_b l0/4 "
    "(l0 the chord): 0.14 % above the dissertation's labels at the same γ̇.",
    "",
    markdown_table(["case", "Δt (s)", "γ̇Δt", "steps", "span (γ̇t)", "ms/step", "wall (s)", "CPU (s)"], costs),
    "",
    f"Total: CPU {total_cpu:.0f} s and wall {total_wall:.0f} s summed over the cases; the demo's wall time "
    f"{farm_wall:.0f} s on {comm.size} rank(s) (`mpiexec -n {comm.size}`, each rank running its share of the "
    "cases; per case: the wall and CPU time on the rank that ran it).",
    "",
    f"Profile `{args.profile}` changes: {changed or 'nothing'}.",
    "",
    f"θ and φ against γ̇t, one row per case (cf. Figures 3.6, 3.7): ![angle histories]({SCENE}_angles.png)",
])
write_results(SCENE, text, out, args.record, numbers=numbers)
# -

# ## The angle histories (cf. Figures 3.6 and 3.7)
#
# θ (left) and φ (right) against the strain γ̇t, one row per case: `ch3_2_motions_angles.png` in
# the output folder.

# +
if comm.rank == 0:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:  # matplotlib is a dependency; a stripped-down install still gets its table
        plt = None
    if plt is not None:
        fig, axes = plt.subplots(len(CASES), 2, figsize=(9, 1.5 * len(CASES) + 0.6), squeeze=False)
        for (ax_t, ax_p), (name, width, gamma, alpha, span, paper, _) in zip(axes, CASES):
            r, m = results[name][:2]
            g = gamma * np.array(r.column("t_s"))
            ax_t.plot(g, r.column("theta_deg"), lw=1)
            ax_p.plot(g, r.column("phi_deg"), lw=1, color="C1")
            ax_t.set_ylabel(f"{name}\nθ (°)", fontsize=8)
            ax_p.set_ylabel("φ (°)", fontsize=8)
            ax_p.set_title(f"{m.kind} (dissertation: {paper})", fontsize=8, loc="right")
            for ax in (ax_t, ax_p):
                ax.set_ylim(-95, 95)
                ax.set_yticks([-90, 0, 90])
                ax.tick_params(labelsize=7)
        for ax in axes[-1]:
            ax.set_xlabel("γ̇t")
        fig.tight_layout()
        out.mkdir(parents=True, exist_ok=True)
        fig.savefig(out / f"{SCENE}_angles.png", dpi=110)  # the name results.md links to
        if args.record:
            fig.savefig(RESULTS_DIR / f"{SCENE}_angles.png", dpi=110)
        plt.close(fig)
# -

# ## Verification
#
# The dissertation's qualitative outcome per case, and conservation within §3.1.1's bounds
# (area ±0.1 %, perimeter ±0.5 %).

# +
if not args.smoke:
    for name, width, gamma, alpha, span, paper, accepted in CASES:
        r, m, _, _ = results[name]
        assert r.summary["status"] == "completed", (name, r.summary.get("guard"))
        assert m.kind in accepted, f"{name}: {m.kind} ({m.events}); the dissertation: {paper}"
        assert r.summary["cell"]["max_area_error"] < 1e-3, (name, r.summary["cell"]["max_area_error"])
        assert r.summary["cell"]["max_perimeter_error"] < 5e-3, (name, r.summary["cell"]["max_perimeter_error"])
# -
