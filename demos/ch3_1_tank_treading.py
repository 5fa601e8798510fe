# # §3.1.1 Validation: tank-treading of a cell with a uniform natural state in confined shear flow
#
# The first test of Chapter 3 (§3.1.1, Figure 3.1): a cell whose membrane has a *uniform*
# natural state — α = 0 in the bending energy (2.7), no shape memory — is put at the centre of a
# channel with walls moving at ±U (2.3), periodic in x (2.4), the fluid at rest at t = 0, and
# sheared at γ̇ = 2U/W = 500 1/s (Ca = 0.455). Such a cell tank-treads: it settles at a fixed
# inclination angle θ while its membrane turns round its contour. The dissertation varies
#
# * the swelling ratio s* = s_e/(π R0²) ∈ {0.6, 0.7, 0.8, 0.9} (the area enclosed by a membrane
#   of fixed perimeter 2π R0, R0 = 2.8 µm), and
# * the confinement χ = 2R0/W: W = 7 µm (χ = 0.8) and W = 14 µm (χ = 0.4), 100 µm long,
#
# and reports (§3.1.1, L718-722), in agreement with Kaoui, Harting & Misbah:
#
# 1. steady tank-treading at a fixed θ,
# 2. θ increases with s* at both confinements,
# 3. at equal s* the stronger confinement (χ = 0.8) gives the *smaller* θ,
# 4. the tank-treading velocity rises with s*, almost linearly at χ = 0.8, levelling off near
#    s* = 0.9 at χ = 0.4 (Figure 3.1 right; the figure is not in the text, so no numbers),
# 5. area within ±0.1 % and perimeter within ±0.5 %.
#
# The scene is `rbc_fem/scenes/ch3_1_tank_treading.toml`; this script runs one case per
# (χ, s*) through `overrides`.
#
# `python demos/ch3_1_tank_treading.py [--profile quick|dissertation] [--smoke] [--out DIR] [--record]`

# +
import math
import time
from pathlib import Path

import numpy as np

from rbc_fem._dolfinx import MPI
from rbc_fem.analysis.motion import rotation_events
from rbc_fem.io.membrane_xdmf import read_membrane
from rbc_fem.membrane import signed_area
from rbc_fem.runs import demo_arguments, markdown_table, run_case, run_cases, write_results
from rbc_fem.scene import load_scene

args = demo_arguments("§3.1.1 tank-treading validation", "output/ch3_1_tank_treading")
comm = MPI.COMM_WORLD
SCENE = "ch3_1_tank_treading"
out = Path(args.out)
base = load_scene(SCENE, profile=args.profile)
L_um = base["domain"]["size_um"][0]
R0 = base["cell"]["radius_um"] * 1e-6
gamma = base["flow"]["shear_rate"]
t_end = base["time"]["t_end"]
# -

# ## The cases
#
# The dissertation profile runs the four swelling ratios of the text in the 100 µm channels at
# h = 1/8 µm for 60 ms. The quick profile keeps γ̇, α = 0, N = 76, the membrane constants and
# both channel widths (the confinement), and changes: the periodic length 100 → 20 µm,
# h = 1/8 → 1/4 µm, the time span 60 → 20 ms (10 strain units; θ settles with an e-folding time
# of 1-3 ms), and runs only s* = 0.6 and 0.9, the ends of the range.
#
# Time step. Both profiles use the semi-implicit coupling, at γ̇Δt = 0.00125 (Δt = 2.5 µs) in the
# 7 µm channel and 0.0025 (5 µs) in the 14 µm one. Accuracy sets them, not stability. Measured
# with the direct solve (quick profile, 20 ms): in the 7 µm channel (s* = 0.9) the flow stays
# clean (max |u| ≤ 1.03 U) and θ = 27.72 / 27.71 / 27.69° at Δt = 2.5 µs / 20 µs / 40 µs; in the
# 14 µm channel (s* = 0.6) θ = 18.87 / 18.82 / 18.74° at γ̇Δt = 0.00125 / 0.0025 / 0.0054 —
# first order, 0.05° per halving, well inside the trends asserted below. (An earlier version of
# this demo found a "membrane noise" above Δt ≈ 1e-5 s — fluid speeds of 2.4-10 × U at the
# membrane in the 7 µm channel — and took these small steps to avoid it. It was GMRES's: its
# left-preconditioned stopping test misjudged the error once the lagged preconditioner was
# stale; see `rbc_fem.ib.implicit`. The largest fluid speed relative to the wall speed is still
# reported, and asserted below 1.05 U.)

# +
S_STARS = {"quick": (0.6, 0.9), "dissertation": (0.6, 0.7, 0.8, 0.9)}.get(args.profile, (0.6, 0.9))
WIDTHS_UM = (7.0, 14.0)                        # χ = 2 R0 / W = 0.8 and 0.4
STRAIN_PER_STEP = {7.0: 0.00125, 14.0: 0.0025}  # γ̇Δt
T_STEADY = 0.6 * t_end                         # θ and v_TT are averaged over [0.6, 1] t_end
steps = 4 if args.smoke else None


def confinement(W_um):
    return 2 * R0 / (W_um * 1e-6)
# -

# ## The tank-treading velocity
#
# Defined as the mean tangential speed of the membrane relative to its mass centre,
#
# $$v_{TT} = \frac{1}{P}\oint (\mathbf u - \mathbf u_c)\cdot\hat{\mathbf t}\,ds ,$$
#
# counted positive for the clockwise turning that the shear u = γ̇ y imposes, and normalised by
# γ̇R0. Since ∮ t̂ ds = 0 on a closed contour (exactly, for the discrete tangents below), the
# centre velocity u_c drops out of v_TT. It is computed from the membrane frames the run writes
# (`membrane.xdmf`, read back by :func:`rbc_fem.io.membrane_xdmf.read_membrane`: positions and
# node velocities at the output steps), with the tangent at particle i along X_{i+1} − X_{i−1} and
# ds_i = |X_{i+1} − X_{i−1}|/2, averaged over the steady window. In steady tank-treading the
# shape is stationary, so the normal part of u − u_c should vanish: its rms, relative to v_TT,
# is reported as a check.

# +
def membrane_speeds(X, U):
    """(v_TT, rms normal speed) of one frame, m/s; v_TT > 0 for clockwise turning."""
    t = np.roll(X, -1, axis=0) - np.roll(X, 1, axis=0)
    ds = 0.5 * np.hypot(t[:, 0], t[:, 1])
    t /= (2 * ds)[:, None]
    n = np.stack([t[:, 1], -t[:, 0]], axis=1)
    Uc = (U * ds[:, None]).sum(axis=0) / ds.sum()
    sense = -1.0 if signed_area(X) > 0 else 1.0      # counter-clockwise ring: clockwise turning is -t̂
    vt = sense * np.sum(((U - Uc) * t).sum(axis=1) * ds) / ds.sum()
    vn = math.sqrt(np.sum(((U - Uc) * n).sum(axis=1) ** 2 * ds) / ds.sum())
    return vt, vn


def tank_treading_velocity(result, t_from):
    """Time average of v_TT and of the normal rms over the frames at t >= t_from (rank 0)."""
    m = read_membrane(result.out / "membrane.xdmf", names=("velocity",))
    vt, vn = [], []
    for k in np.flatnonzero(m.t >= t_from - 1e-12):
        a, b = membrane_speeds(m.X[k], m.data["velocity"][k])
        vt.append(a)
        vn.append(b)
    return (float(np.mean(vt)), float(np.mean(vn))) if vt else (float("nan"), float("nan"))
# -

# ## Steady inclination and tank-treading
#
# After the transient (t ≥ 0.6 t_end) θ is averaged; its amplitude is half its peak-to-peak
# range over that window. Tank-treading is seen in the phase angle φ of the marked particle
# (0 in the dimple, ±90° at the rim, §3.2): it jumps from +90° to −90° each time the particle
# passes a rim, i.e. each half circuit of the membrane (`rotation_events`).

# +
def analyse(result):
    rows = result.rows
    t = np.array([r["t_s"] for r in rows])
    th = np.array([r["theta_deg"] for r in rows])
    ph = np.radians([r["phi_deg"] for r in rows])
    w = t >= T_STEADY - 1e-12
    if not w.any():
        w = t >= t[-1]
    wraps = rotation_events(t, ph) if len(t) >= 2 else np.zeros(0)
    vt, vn = tank_treading_velocity(result, T_STEADY if w.sum() > 1 else t[-1])
    return {"theta": float(th[w].mean()), "theta_amp": 0.5 * float(np.ptp(th[w])),
            "phi_wraps": int(len(wraps)), "phi_rising": bool(np.unwrap(ph, period=np.pi)[-1] > ph[0]),
            "v_tt": vt / (gamma * R0), "v_normal": vn / (gamma * R0),
            "area": max(abs(r["area_error"]) for r in rows),
            "max_u": max(r["max_u"] for r in rows) / result.summary["flow"]["wall_speed_m_per_s"],
            "perimeter": max(abs(r["perimeter_error"]) for r in rows),
            "ms_per_step": result.summary["ms_per_step"], "wall_s": result.summary["wall_s"],
            "dt": result.summary["dt_s"], "kind": result.summary["cell"].get("motion", {}).get("kind")}
# -

# ## Run every case
#
# The cases are independent and one 2D case gains nothing from two ranks, so under
# `mpiexec -n P` each rank runs every P-th case by itself (:func:`rbc_fem.runs.run_cases`; on
# one rank the semi-implicit coupling takes its direct solve) and the results are gathered.

# +
def run_one(case, sub):
    W, s = case
    tag = f"chi{confinement(W):.1f}_s{s:.1f}"
    cpu0 = time.process_time()
    r = run_case(SCENE, out / tag, profile=args.profile, steps=steps, comm=sub,
                 overrides={"domain": {"size_um": [L_um, W]}, "cell": {"swelling_ratio": s},
                            "numerics": {"shear_strain_per_step": STRAIN_PER_STEP[W]}})
    a = analyse(r)
    a["cpu_s"] = time.process_time() - cpu0
    print(f"{tag}: θ = {a['theta']:.2f}° ± {a['theta_amp']:.2f}°, {a['phi_wraps']} φ wraps, "
          f"v_TT/(γ̇R0) = {a['v_tt']:.4f}, area {a['area']:.1e}, perimeter {a['perimeter']:.1e}, "
          f"{a['wall_s']:.0f} s wall, {a['cpu_s']:.0f} s CPU (rank {comm.rank})", flush=True)
    return a


CASES = [(W, s) for W in WIDTHS_UM for s in S_STARS]
t_farm = time.perf_counter()
results = dict(zip(CASES, run_cases(run_one, CASES, comm)))
farm_wall = time.perf_counter() - t_farm
# -

# ## Results beside the dissertation's
#
# The dissertation gives no numbers for this test (Figure 3.1 is not in the text), only the
# trends; they are stated under the table, with whether this run reproduces each.

# +
table_rows = []
for (W, s), a in results.items():
    table_rows.append([f"{confinement(W):.1f}", f"{W:g}", s, round(a["theta"], 2), round(a["theta_amp"], 3),
                       a["phi_wraps"], round(a["v_tt"], 4), f"{a['v_normal'] / a['v_tt']:.2g}" if a["v_tt"] else "",
                       f"{a['area']:.1e}", f"{a['perimeter']:.1e}", round(a["max_u"], 3), f"{a['dt']:.2g}",
                       f"{a['wall_s']:.0f} / {a['cpu_s']:.0f}"])
header = ["χ = 2R0/W", "W (µm)", "s*", "θ (deg)", "θ amplitude (deg)", "φ wraps", "v_TT/(γ̇R0)",
          "normal/v_TT", "max area err", "max perimeter err", "max speed/U", "Δt (s)", "wall / CPU s"]
cfg = (f"Profile `{args.profile}`{' (smoke: %d steps per case, no physics asserted)' % steps if steps else ''}: "
       f"{L_um:g} µm periodic length, h = {base['domain']['h_um']} µm, γ̇ = {gamma:g} 1/s (Ca = 0.455), α = 0, "
       f"N = {base['cell']['n_particles']}, semi-implicit coupling, "
       f"t_end = {t_end * 1e3:g} ms, averages over t ≥ {T_STEADY * 1e3:g} ms.")


def rising(values):
    return all(b > a for a, b in zip(values, values[1:]))


checks = [
    ("steady tank-treading at a fixed θ (θ amplitude < 1°, φ wraps)",
     all(a["theta_amp"] < 1.0 and a["phi_wraps"] >= 1 for a in results.values())),
    ("θ increases with s* at both confinements",
     all(rising([results[(W, s)]["theta"] for s in S_STARS]) for W in WIDTHS_UM)),
    ("θ(χ = 0.8) < θ(χ = 0.4) at every s*",
     all(results[(7.0, s)]["theta"] < results[(14.0, s)]["theta"] for s in S_STARS)),
    ("the tank-treading velocity increases with s* at both confinements",
     all(rising([results[(W, s)]["v_tt"] for s in S_STARS]) for W in WIDTHS_UM)),
    ("area within ±0.1 %, perimeter within ±0.5 %",
     all(a["area"] < 1e-3 and a["perimeter"] < 5e-3 for a in results.values())),
]
verdicts = [f"- {claim}: {'reproduced' if ok else 'NOT reproduced'}" if not steps else f"- {claim}: (smoke run)"
            for claim, ok in checks]
changes = ("Quick profile versus the dissertation: periodic length 100 → 20 µm, h = 1/8 → 1/4 µm, time span "
           "60 → 20 ms, s* ∈ {0.6, 0.9} only (of 0.6, 0.7, 0.8, 0.9); kept: γ̇, α = 0, N = 76, k_l, k_b, k_s, "
           "the channel widths 7 and 14 µm. Both profiles: semi-implicit coupling at γ̇Δt = 0.00125 (W = 7 µm) "
           f"and 0.0025 (W = 14 µm), see the demo. Wall and CPU times: of each case on the rank that ran it; the "
           f"demo's wall time {farm_wall:.0f} s on {comm.size} rank(s) (`mpiexec -n {comm.size}`)."
           if args.profile == "quick" else
           "Dissertation profile: 100 µm channels, h = 1/8 µm, 60 ms, s* = 0.6, 0.7, 0.8, 0.9; semi-implicit "
           "coupling at γ̇Δt = 0.00125 (W = 7 µm) and 0.0025 (W = 14 µm) instead of the explicit Δt = 1e-8 s.")
text = "\n".join([
    "# §3.1.1 Tank-treading validation (demos/ch3_1_tank_treading.py)", "", cfg, "", changes, "",
    markdown_table(header, table_rows), "",
    "θ: time average of the inclination angle over the window; amplitude: half its peak-to-peak range. "
    "φ wraps: passages of the marked particle's phase angle through ±90° (half circuits of the membrane). "
    "v_TT: mean tangential membrane speed relative to the mass centre (clockwise positive), over γ̇R0 "
    "(R0 = 2.8 µm); normal/v_TT: rms normal membrane speed relative to v_TT (0 for a stationary shape). "
    "Area and perimeter errors: the largest relative drift over the run (the dissertation: < 0.1 %, < 0.5 %). "
    "max speed/U: the largest fluid speed over the wall speed (1 for a clean run; the membrane noise of too "
    "large a Δt shows here first).",
    "",
    "Dissertation numbers: none in the text (Figure 3.1 is missing). What it reports (§3.1.1), and this run:", "",
    *verdicts,
    "- the tank-treading velocity nearly linear in s* at χ = 0.8, levelling off near s* = 0.9 at χ = 0.4: "
    + ("needs the four s* of the dissertation profile" if len(S_STARS) < 4 else "see the v_TT column"),
])
KEY_NUMBERS = ("theta", "theta_amp", "phi_wraps", "v_tt", "v_normal", "area", "perimeter", "max_u")
numbers = {f"chi{confinement(W):.1f}_s{s:.1f}": {k: a[k] for k in KEY_NUMBERS} for (W, s), a in results.items()}
write_results("ch3_1_tank_treading", text, out, args.record, numbers=numbers)
# -

# ## The dissertation's outcome, asserted
#
# Conservation within §3.1.1's bounds, a clean flow (max |u| < 1.05 U), steady tank-treading
# (θ amplitude below 1°, the classifier's tank-treading threshold, and at least one φ wrap with
# φ advancing), θ and the tank-treading velocity rising with s* at both confinements, θ smaller
# in the narrow channel.

# +
if not args.smoke:
    for (W, s), a in results.items():
        where = f"χ = {confinement(W):.1f}, s* = {s}"
        assert a["area"] < 1e-3 and a["perimeter"] < 5e-3, (where, a["area"], a["perimeter"])
        assert a["theta_amp"] < 1.0, (where, "θ not steady", a["theta_amp"])
        assert a["phi_wraps"] >= 1 and a["phi_rising"], (where, "no tank-treading", a["phi_wraps"])
        assert a["v_tt"] > 0, (where, "membrane not turning clockwise", a["v_tt"])
        assert a["max_u"] < 1.05, (where, "spurious fluid speeds at the membrane (Δt too large)", a["max_u"])
    for W in WIDTHS_UM:
        th = [results[(W, s)]["theta"] for s in S_STARS]
        assert rising(th), (f"θ does not rise with s* at W = {W} µm", th)
        v = [results[(W, s)]["v_tt"] for s in S_STARS]
        assert rising(v), (f"the tank-treading velocity does not rise with s* at W = {W} µm", v)
    for s in S_STARS:
        narrow, wide = results[(7.0, s)]["theta"], results[(14.0, s)]["theta"]
        assert narrow < wide, (f"s* = {s}: θ(χ=0.8) = {narrow:.2f}° is not below θ(χ=0.4) = {wide:.2f}°")
    if comm.rank == 0:
        print("§3.1.1 outcome reproduced: steady tank-treading; θ and v_TT rise with s*; θ(χ=0.8) < θ(χ=0.4)")
# -
