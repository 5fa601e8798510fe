# # §3.5: a red blood cell in Poiseuille flow in the narrow channel
#
# The 2D cell of §2.1 (76 particles, stretching (2.6), bending with shape memory α (2.7), area
# penalty (2.8); s* = 0.481, the biconcave rest shape) is put into plane Poiseuille flow in the
# narrow channel of §3.5, 80 × 10 µm: walls at rest, periodic in x, the flow driven by the body
# force G = 8 μ u_max / W² ((2.1) with f_p = G x̂, §2.1). The capillary number is built on the wall
# shear rate γ̇_w = 4 u_max / W, so Ca = 9.093 is u_max = 2.5 cm/s (§3.5).
#
# What the dissertation reports (§3.5, Figs 3.24-3.26, Table 3.1):
#
# * α = 0.05, Ca = 9.093: the equilibrium is a *breathing slipper with tank-treading*: the marked
#   dimple particle circulates round the membrane (Fig. 3.24);
# * α = 0.5 (and α = 1, "like α = 0.5"), Ca = 9.093: after a few swings, an *equilibrium shape
#   without tank-treading* (Fig. 3.26);
# * Table 3.1: the tank-treading period at α = 0 is 170.81 / 80.49 / 50.84 / 41.30 ms at
#   Ca = 3.637 / 5.456 / 7.275 / 9.093 (and it rises as α rises);
# * α = 1, Ca = 9.093 in the *wider* channel, 80 × 20 µm (Fig. 3.23): "tumbling motion after a
#   series of swingings ... and does not stay in the middle of the channel".
#
# `[mpiexec -n 2] python demos/ch3_5_poiseuille.py [--profile quick|dissertation] [--part PART ...] [--smoke] [--out DIR] [--record]`
#
# `--reuse DIR` takes the completed cases of an earlier run in DIR instead of running them again
# (`--reanalyse`: measured again from their run folders).
# `--part` picks the case groups: `outcomes` (the default: Figs 3.23, 3.24, 3.26 and Table 3.1's
# α = 0 column, results in `docs/results/ch3_5_poiseuille.md`), `table31` (Table 3.1's α = 0.05
# and 0.01 columns), `fig3_25` (α = 0.1) and `fig3_27` (the equilibrium shapes at Ca = 9.093 …
# 36.373, α = 0 and 0.05); these three write `docs/results/ch3_5_table31_shapes.md` (see
# "Table 3.1's other columns, Figs 3.25 and 3.27" below); `knobs` (quick profile only) the
# controlled experiment at α = 0.05, `docs/results/ch3_5_alpha005_knobs.md`. `--part all` runs
# every group.
#
# The scene is `rbc_fem/scenes/ch3_5_poiseuille.toml`; this script only sets α, Ca and the time
# span of each case through overrides.

# +
import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
from matplotlib.path import Path as PolygonPath

from rbc_fem._dolfinx import MPI
from rbc_fem.analysis.angles import unwrap_axis_angle
from rbc_fem.analysis.diagnostics import center_of_mass, dimple_particle, shape_distance
from rbc_fem.analysis.motion import rotation_events
from rbc_fem.io.membrane_xdmf import read_membrane
from rbc_fem.runs import RESULTS_DIR, RunResult, demo_arguments, markdown_table, read_rows, run_case, run_cases, write_results
from rbc_fem.scene import load_scene

SCENE = "ch3_5_poiseuille"
comm = MPI.COMM_WORLD
PART_NAMES = ("outcomes", "table31", "fig3_25", "fig3_27", "knobs")
_parts = argparse.ArgumentParser(add_help=False)
_parts.add_argument("--part", nargs="+", default=["outcomes"], choices=PART_NAMES + ("all",),
                    help="the parts to run (default: outcomes; all: every part, knobs at the quick profile only)")
_parts.add_argument("--reuse", type=Path, default=None,
                    help="an earlier run's output folder: its completed cases (poiseuille_measures.json) are not run again")
_parts.add_argument("--reanalyse", action="store_true",
                    help="with --reuse: measure the reused cases again from their run folders (diagnostics.csv, "
                         "membrane.xdmf), keeping their CPU time; a folder REUSE/CASE with a finished run but no "
                         "measures (e.g. a run of the same overrides by another driver) is measured too")
_parts.add_argument("--reused-only", action="store_true",
                    help="with --reuse: run nothing; the cases without results there are left out of the tables "
                         "(and named on stdout)")
_known, sys.argv[1:] = _parts.parse_known_args()
REUSE = _known.reuse
REANALYSE = _known.reanalyse
if _known.reused_only and REUSE is None:
    raise SystemExit("--reused-only: needs --reuse DIR (the folder whose completed cases are tabulated)")
PARTS = set(PART_NAMES) | {"all"} if "all" in _known.part else set(_known.part)
args = demo_arguments("§3.5: a cell in Poiseuille flow in the narrow channel (slipper, tank-treading, "
                      "Table 3.1)", "output/ch3_5_poiseuille", parents=[_parts])
out = Path(args.out)
# -

# ## The cases
#
# Each case is (α, Ca), the outcome the dissertation reports, a time span per profile and the
# start. The quick profile runs the outcomes of Fig. 3.24 (α = 0.05) and Fig. 3.26 (α = 0.5) and
# the α = 0 entry of Table 3.1 at Ca = 9.093; the dissertation profile adds the other three α = 0
# entries of Table 3.1 and α = 1 ("behaves like α = 0.5", §3.5). Every case starts from the biconcave rest shape,
# long axis along the flow, 0.5 µm above the centre line, except α = 0.05 (2 µm above it; the
# dissertation does not state its start). From 0.5 µm the α = 0.05 cell does not reach the
# dissertation's tank-treading slipper: it snakes across the centre line (see "Known mismatch"
# below; the dissertation profile runs that start too, as `snaking_alpha0.05`).
#
# The quick spans (the cases are farmed out over the ranks, see "Runs"; ≈ 10 ms of CPU per step
# with the semi-implicit coupling's direct solve, whose block of the saddle inverse is translated
# with the cell along the periodic channel): α = 0 for 130 ms (it settles into a slipper after
# ≈ 35 ms and then needs ≈ 93 ms per circuit of the marked particle, so the window, the second
# half, holds more than half a circuit), α = 0.05 for 130 ms (after one tumble it is a slipper by
# ≈ 15 ms and tank-treads at ≈ 3°/ms), α = 0.5 for 140 ms: Fig. 3.26's steady shape without TT is
# reached late — measured on the quick lattice (Δt = 1e-5 s, from 0.5 µm above the centre line):
# no TT (Δψ = -128° in 100 ms), θ range and rms particle displacement (relative to the mass centre,
# against the window's last frame; the measure used before the polygon distance) 11.1° and 9.6 % R0 over 40-70 ms, 6.5° and 6.1 % over 50-100 ms, 1.7°
# and 1.6 % over 70-100 ms, 0.7° and 0.6 % over 80-100 ms (θ → -43°): steady by the criteria below
# from ≈ 70 ms, so the window 70-140 ms. (Before the direct solve, ≈ 33 ms per step, the three
# cases took ≈ 15 minutes and α = 0.5 ran in the dissertation profile only.) α = 1 ("like
# α = 0.5") is in the dissertation profile only: at 140 ms on the quick lattice it does not
# tank-tread (Δψ -168° over the run, -1° in the window) but its shape still changes by 2.7 % R0
# over the window (θ range 3°; steady means < 2 %). A serial run takes twice as long as
# `mpiexec -n 2`. The dissertation profile runs every case for 0.5 s.

# +
TABLE_3_1_ALPHA0 = {3.637: 170.81e-3, 5.456: 80.49e-3, 7.275: 50.84e-3, 9.093: 41.30e-3}  # s
WIDTH_UM = {"wide_alpha1": 20.0}                              # else the narrow channel's 10 µm
DT_S = {"wide_alpha1": {"quick": 4e-6, "dissertation": 2e-6}}  # else the profile's Δt
# The quick span of the wide case: measured on the quick lattice (24 × 20 µm, Δt = 4e-6 s, 0.5 µm
# above the centre line), the cell tumbles from the start, θ passing 90° at ≈ 9, 23, 33 and 41 ms,
# while y_c rises in steps, 10.5 → 11.0 µm by 12 ms, 11.4 by 32 ms, 11.6 by 42 ms: 40 ms hold two
# half-turns of θ and a mean offset ≈ 1 µm in the window (the last half); 10 000 steps (that
# trial's 10 743 took 18 min of wall time at a load of 8-11 on the 2 cores).
WIDE_SPAN_QUICK = 0.04
WIDE_OFFSET_UM = 0.25   # "does not stay in the middle": the window's mean |y_c − W/2| above this

CASES = [  # name, α, Ca, expected outcome, {profile: t_end (s)}, start above the centre line (µm)
    ("table_alpha0_Ca9.093", 0.0, 9.093, "tank-treading", {"quick": 0.13, "dissertation": 0.5}, 0.5),
    ("slipper_alpha0.05", 0.05, 9.093, "tank-treading", {"quick": 0.13, "dissertation": 0.5}, 2.0),
    ("steady_alpha0.5", 0.5, 9.093, "steady", {"quick": 0.14, "dissertation": 0.5}, 0.5),
]
# Fig. 3.23: α = 1 in the wider channel (80 × 20 µm, Ca = 9.093 by the same wall shear rate, so
# u_max = 5 cm/s): "tumbling after a series of swingings ... does not stay in the middle of the
# channel". The cell is carried twice as fast, so Δt is set by the membrane CFL bound u_max Δt < h
# (0.8 h / u_max: 4e-6 s on h = 1/4 µm, 2e-6 s on h = 1/8 µm).
CASES += [("wide_alpha1", 1.0, 9.093, "tumbling", {"quick": WIDE_SPAN_QUICK, "dissertation": 0.2}, 0.5)]
if args.profile == "dissertation":
    CASES += [("steady_alpha1", 1.0, 9.093, "steady", {"dissertation": 0.5}, 0.5)]
    CASES += [("snaking_alpha0.05", 0.05, 9.093, "snaking", {"dissertation": 0.5}, 0.5)]
    CASES += [(f"table_alpha0_Ca{ca}", 0.0, ca, "tank-treading", {"dissertation": 0.5}, 0.5) for ca in (3.637, 5.456, 7.275)]
if "outcomes" not in PARTS:
    CASES = []
# -

# ## Table 3.1's other columns, Figs 3.25 and 3.27: the cases
#
# Table 3.1 (ms): α = 0.05: swinging without TT / 283.78 / 62.16 / 49.66 and α = 0.01: 187.82 /
# 81.98 / 51.20 / 41.50 at Ca = 3.637 / 5.456 / 7.275 / 9.093. The text says the other way round
# for the first row: "in the special case α = 0.01 and Ca = 3.637, cell keeps swinging without
# full tank-treading"; the quick profile runs that case (the text's), the dissertation profile
# both. Fig. 3.25, α = 0.1 at Ca = 9.093: "neither pure tumbling nor pure tank-treading": the
# marked particle goes towards the rim and back, the body half-tumbles and turns back. Fig. 3.27:
# the equilibrium shapes at Ca = 9.093, 18.187, 27.280, 36.373, α = 0 and 0.05, slipper at the
# lowest Ca, more and more a parachute as Ca rises, the breathing and TT gone with the parachute.
#
# Spans and steps. Δt is the profile's Δt scaled by 9.093 / Ca, so that the cell moves as far per
# step as at Ca = 9.093 (u_max Δt ≈ h, the membrane CFL bound), at most 2e-5 s (quick; 1e-5 s
# dissertation): Ca = 3.637 (u_max ≈ 1 cm/s) runs at 2e-5 s, Ca = 36.373 (u_max ≈ 10 cm/s) at
# 2.5e-6 s in the quick profile. The spans
# scale as 1/Ca from the Ca = 9.093 span (130 ms quick; the slower circuits below it are given
# longer: 400 ms at Ca = 3.637, where the α = 0 circuit of Table 3.1 is 171 ms and ours, on the
# evidence of Ca = 9.093, about twice that). The quick profile runs the α = 0.05 column (four
# cases), α = 0.01 at Ca = 9.093, 7.275, 5.456 and 3.637, α = 0.1 at 9.093 and the eight shapes of
# Fig. 3.27 (α = 0.05 at Ca = 9.093 from 2 µm, the same case as Table 3.1's: from 0.5 µm it snakes;
# seventeen cases, ≈ 230 000 steps; `--part table31` and `--part fig3_27` alone each take ≈ 10-14
# minutes on 2 ranks); the
# dissertation profile every entry, 0.5 s each (1 s at Ca = 3.637 and 5.456; 0.5 s × 9.093 / Ca above
# 9.093): ≈ 1.7·10⁶ steps on 80 × 10 µm at h = 1/8 µm, ≈ 17 h of CPU at the ≈ 35 ms per step measured on
# that grid (docs/results/ch3_dissertation_grid.md); not run.

# +
TABLE_3_1 = {0.05: {3.637: None, 5.456: 283.78e-3, 7.275: 62.16e-3, 9.093: 49.66e-3},   # s; None: "swinging without TT"
             0.01: {3.637: 187.82e-3, 5.456: 81.98e-3, 7.275: 51.20e-3, 9.093: 41.50e-3}}
NO_TT_TEXT = (0.01, 3.637)          # the text's "swinging without full TT" case
FIG_3_27_CA = (9.093, 18.187, 27.280, 36.373)
PART_KINDS = ("tt-period", "swinging-no-tt", "neither", "shape", "knob")
U_MAX_PER_CA = 2.496e-2 / 9.093     # m/s per unit Ca in the 10 µm channel (u_max at Ca = 9.093)
DT_CAP = {"quick": 2e-5, "dissertation": 1e-5}


def part_span(ca: float, profile: str) -> float:
    if profile == "dissertation":
        return 1.0 if ca < 6 else 0.5 * 9.093 / ca if ca > 9.1 else 0.5
    return 0.4 if ca < 4 else 0.2 if ca < 6 else 0.13 * 9.093 / ca if ca > 9.1 else 0.13


def part_dt(ca: float, profile: str) -> float:
    """The profile's Δt scaled by 9.093 / Ca (the cell moves as far per step as at Ca = 9.093,
    u_max Δt ≈ h), capped by DT_CAP."""
    return min(load_scene(SCENE, profile=profile)["time"]["dt"] * 9.093 / ca, DT_CAP[profile])


# The controlled experiment at α = 0.05 (`--part knobs`): Table 3.1's Ca = 5.456 (TT with a
# 283.78 ms period there, no TT in the quick profile) and Ca = 7.275 (62.16 ms there; no full
# circuit in the quick span), each knob changed alone from the quick case (2 µm above the centre
# line, Δt = 1e-5 s × 9.093 / Ca): the dissertation's grid (80 × 10 µm, h = 1/8 µm, Δt halved by
# the membrane CFL bound), Δt halved, the start 1 and 3 µm above the centre line, the periodic
# length doubled (48 µm), N doubled (152, k_b and k_l scaled by l0(76)/l0(152) to keep the moduli
# B = k_b l0 / 4 and k_l l0, as benchmarks/swing_asymmetry.py), and Ca = 7.275 run twice as long.
KNOB_N = 152
KNOBS = {  # name: (Ca, knob, offset (µm), span (s), extra overrides, Δt factor)
    "knob_Ca5.456_grid": (5.456, "the dissertation grid, 80 × 10 µm, h = 1/8 µm, Δt / 2", 2.0, 0.15,
                          {"domain": {"size_um": [80.0, 10.0], "h_um": 0.125}, "output": {"every": 40}}, 0.5),
    "knob_Ca5.456_dt": (5.456, "Δt / 2", 2.0, 0.15, {}, 0.5),
    "knob_Ca5.456_y1": (5.456, "start 1 µm above the centre line", 1.0, 0.15, {}, 1.0),
    "knob_Ca5.456_y3": (5.456, "start 3 µm above the centre line", 3.0, 0.15, {}, 1.0),
    "knob_Ca5.456_L48": (5.456, "periodic length 48 µm", 2.0, 0.15, {"domain": {"size_um": [48.0, 10.0]}}, 1.0),
    "knob_Ca7.275_long": (7.275, "span 260 ms (twice the quick span)", 2.0, 0.26, {}, 1.0),
    "knob_Ca5.456_N152": (5.456, f"N = {KNOB_N} (moduli kept)", 2.0, 0.15, {"cell": {"n_particles": KNOB_N}}, 1.0),
}


def knob_cases(profile: str) -> list:
    """(name, α = 0.05, Ca, "knob", {profile: span}, offset) of the experiment (quick profile only)."""
    if profile != "quick":
        raise SystemExit("--part knobs: the controlled experiment varies the quick profile's case; "
                         f"accepted profile: quick, not {profile!r}")
    return [(name, 0.05, ca, "knob", {profile: span}, offset) for name, (ca, _k, offset, span, _o, _f) in KNOBS.items()]


def knob_overrides(name: str) -> dict:
    """The overrides a knob case adds to its Table 3.1 case (Δt included); {} for other cases."""
    if name not in KNOBS:
        return {}
    ca, _knob, _offset, _span, extra, dt_factor = KNOBS[name]
    ov = {k: dict(v) for k, v in extra.items()}
    ov.setdefault("time", {})["dt"] = dt_factor * part_dt(ca, "quick")
    if "n_particles" in ov.get("cell", {}):
        c = load_scene(SCENE, profile="quick")["cell"]
        f = np.sin(np.pi / c["n_particles"]) / np.sin(np.pi / ov["cell"]["n_particles"])
        ov["cell"].update(k_b=c["k_b"] * f, k_l=c["k_l"] * f)
    return ov


def part_cases(parts, profile: str) -> list:
    """(name, α, Ca, expected, {profile: t_end}, offset) of the new groups; expected is one of PART_KINDS."""
    cases = []
    if "table31" in parts:
        for alpha, col in TABLE_3_1.items():
            for ca, ref in col.items():
                kind = "swinging-no-tt" if ref is None or (alpha, ca) == NO_TT_TEXT else "tt-period"
                offset = 2.0 if alpha == 0.05 else 0.5   # as slipper_alpha0.05 (the 0.5 µm start snakes)
                cases.append((f"table_alpha{alpha}_Ca{ca}", alpha, ca, kind, {profile: part_span(ca, profile)}, offset))
    if "fig3_25" in parts:
        cases.append(("fig3_25_alpha0.1", 0.1, 9.093, "neither", {profile: part_span(9.093, profile)}, 0.5))
    if "fig3_27" in parts:
        for alpha in (0.0, 0.05):
            for ca in FIG_3_27_CA:   # α = 0.05 at Ca = 9.093 from 2 µm: from 0.5 µm it snakes (see "Known mismatch")
                offset = 2.0 if (alpha, ca) == (0.05, 9.093) else 0.5
                cases.append((f"shape_alpha{alpha}_Ca{ca}", alpha, ca, "shape", {profile: part_span(ca, profile)}, offset))
    if "knobs" in parts and (profile == "quick" or "all" not in parts):   # `--part all`: knobs in the quick profile only
        cases += knob_cases(profile)
    return cases


for _c in part_cases(PARTS, args.profile):
    DT_S[_c[0]] = {args.profile: knob_overrides(_c[0]).get("time", {}).get("dt", part_dt(_c[2], args.profile))}
CASES += part_cases(PARTS, args.profile)
# -

# ## The time step
#
# The semi-implicit coupling is stable far beyond the explicit limit, so Δt is set by accuracy.
# The cell is carried along at ≈ 2.4 cm/s, but what deforms it is the flow *relative* to it: the
# Poiseuille profile's deviation from the cell's speed, whose shear rate at a distance y from the
# centre line is γ̇_w · 2y/W, on average ≈ γ̇_w/4 = 2.5e3 1/s over a cell of radius 2.8 µm in the
# 10 µm channel. With the shear-flow accuracy bound γ̇Δt ≤ 0.01 (issue 5's measurements) that is
# Δt ≈ 4e-6 s, four times the wall-rate value 1e-6 s (γ̇_w Δt = 0.01, `time.dt = "auto"`).
#
# Measured on the quick lattice with the semi-implicit coupling on the monolithic fluid step
# (α = 0.05, the first 10 ms, node positions against Δt = 2.5e-6 s): 9.8e-3 R0 at Δt = 1e-5 s and
# 3.7e-3 R0 at 5e-6 s (first order); over 2 ms from the start the Δt = 2.5e-6 s run lies 0.001 µm
# (y_c) and 0.29 % of R0 (shape) from the explicit scheme at Δt = 2e-8 s. Every case ran stably
# at 1e-5 s for 150-300 ms, and the outcomes did not change when Δt was halved (α = 0.5: the same
# steady slipper at 5e-6 s). The quick profile uses Δt = 1e-5 s (γ̇_w Δt = 0.1, ≈ 0.025 at the
# cell's mean shear rate; the cell moves u_c Δt ≈ 0.24 µm ≈ h per step): its spans are what the
# slow motions need (the α = 0 slipper settles after ≈ 35 ms and then takes ≈ 93 ms per circuit).
# The dissertation profile halves it with h (Δt = 5e-6 s on h = 1/8 µm).

# ## The measures
#
# **Tank-treading (TT).** η (`eta_deg`) is the angle of the line from the mass centre to the
# marked particle, counter-clockwise from the flow direction (§3.5). We unwrap it (period 360°)
# and subtract the rotation of the cell body, the unwrapped inclination θ of its long axis (period
# 180°): ψ = η − θ is the marked particle's position *on the membrane*, in the frame of the cell.
# A slipper does not turn on average (θ stays bounded), so η and ψ drift at the same mean rate
# (both are reported); ψ also stays meaningful while the body swings or tumbles.
#
# * TT: the marked particle circulates round the membrane: over the analysis window (the last
#   half of the run, after the transient) ψ advances by at least half a circuit, |Δψ| ≥ 180°,
#   from one dimple past the rim to the other (a swing without TT moves it by less: ± 70° in the
#   snaking below). The sense, that of ψ in the window, must be that of the local vorticity:
#   clockwise (ψ falling) below the centre line, counter-clockwise above it.
# * No TT: the particle does not go round: |Δψ| < 180° over the run (until 2026-12-21; now by
#   ψ_tip, below).
# * TT period: one full circuit of the particle, Δψ = 360° (the convention that matches Table
#   3.1; the half circuit, Δψ = 180°, the shear-flow convention of §3.2, is reported beside it):
#   T = 360° / |dψ/dt|, the mean rate by a least-squares line over the analysis window, and the
#   times between successive circuits where the window holds two or more.
# * **The tip measure ψ_tip** (added 2026-12-21; the TT and no-TT verdicts use it): in a slipper
#   the dimple particle passes within 0.01 µm of the mass centre, where η is not defined and jumps
#   by ≈ 180° in one record, so the unwrapped η − θ can gain or lose half a circuit there. ψ_tip
#   counts the marked particle's place on the membrane in particles from the tip, the particle
#   farthest along the long axis (θ unwrapped), 360° per N: it changes only when the membrane
#   moves past the shape. Both are reported (`dpsi_*` / `T_full_ms`: η − θ; `dpsi_tip_*` /
#   `T_full_tip_ms`: the tip). With it, TT: |Δψ_tip| ≥ 180° in the window; no TT: the window's
#   least-squares drift of ψ_tip is below a quarter circuit, 90° (a swing about one place; the
#   start's transient, where the particle may move from one dimple to the other while the rest
#   shape becomes a slipper, is left out); between the two: partial TT.
#
# **Slipper or parachute.** A parachute is symmetric about the channel's centre line and centred
# on it; a slipper sits off the centre line and is asymmetric. We measure the *mirror asymmetry*
# of the shape about the horizontal line through its mass centre,
#
#     A = |S Δ S'| / (2 |S|),  S' = S reflected in y = y_c,
#
# (0 for a shape symmetric about that line, 1 for disjoint S and S'; on a raster of 201 × 201
# points symmetric about y_c: the rest shape gives 0.000) averaged over the analysis window, and
# the mean lateral offset d = y_c − W/2 of the mass centre there. Slipper if A > 0.1 or
# |d| > 0.25 µm, parachute otherwise.
#
# **Steady shape.** Over the analysis window the shape in the frame of its mass centre does not
# change: the rms distance between each frame's polygon and the last frame's, both with their
# mass centres at 0 (:func:`rbc_fem.analysis.shape_distance` with ``rms``: every particle's
# distance to the other polygon, so it measures the shape, not where the particles are on it,
# and a tank-treading membrane can be steady), stays below 2 % of R0 = 2.8 µm, and θ varies by
# less than 5°.

# +
R0_UM = 2.8
ASYMMETRY_SLIPPER = 0.1
OFFSET_SLIPPER_UM = 0.25
STEADY_SHAPE = 0.02         # × R0
STEADY_THETA_DEG = 5.0


def membrane_frames(folder: Path) -> np.ndarray:
    """The membrane positions at the output steps (T, N, 2), m (membrane.xdmf)."""
    return read_membrane(folder / "membrane.xdmf").X


def mirror_asymmetry(X: np.ndarray, n: int = 201) -> float:
    """A = |S Δ S'| / (2|S|) for the polygon S of X and its mirror image S' in the horizontal line
    through its mass centre (raster estimate, the raster symmetric about that line)."""
    xc = center_of_mass(X)
    M = X.copy()
    M[:, 1] = 2.0 * xc[1] - X[:, 1]
    r = np.abs(X - xc).max(axis=0) * 1.05
    gx = xc[0] + np.linspace(-r[0], r[0], n)
    gy = xc[1] + np.linspace(-r[1], r[1], n)
    P = np.stack(np.meshgrid(gx, gy), axis=-1).reshape(-1, 2)
    a = PolygonPath(X).contains_points(P)
    b = PolygonPath(M).contains_points(P)
    return float((a ^ b).sum() / (a.sum() + b.sum()))


def _slope(t, a):
    return float(np.polyfit(t, a, 1)[0]) if t.size > 2 else float("nan")


def tip_angle(frames: np.ndarray, theta: np.ndarray, marked: int) -> np.ndarray:
    """ψ_tip (rad, unwrapped): the marked particle's place on the membrane, counted in particles
    from the tip, the particle farthest along the long axis e(θ) (θ unwrapped, so the tip does not
    change ends), 2π per N particles; counter-clockwise positive, like ψ = η − θ."""
    e = np.stack([np.cos(theta), np.sin(theta)], axis=1)
    tip = np.einsum("tnk,tk->tn", frames - frames.mean(axis=1, keepdims=True), e).argmax(axis=1)
    return np.unwrap(2.0 * np.pi * ((marked - tip) % frames.shape[1]) / frames.shape[1])


def analyse(res, W_um: float) -> dict:
    """The measures above for one run; the analysis window is the last half of the run."""
    rows = res.rows
    t = np.array([r["t_s"] for r in rows])
    eta = np.unwrap(np.radians([r["eta_deg"] for r in rows]))
    th = unwrap_axis_angle(np.radians([r["theta_deg"] for r in rows]))
    psi = eta - th
    w = t >= 0.5 * t[-1]
    tw, pw = t[w], psi[w]
    rate_psi, rate_eta = _slope(tw, pw), _slope(tw, eta[w])
    circuits = rotation_events(tw, pw, 2 * np.pi) if tw.size > 2 else np.zeros(0)
    frames = membrane_frames(res.out)
    if frames.shape[0] != t.size:
        raise RuntimeError(f"{res.out}: {frames.shape[0]} membrane frames for {t.size} rows")
    change = max(shape_distance(X, frames[w][-1], rms=True) for X in frames[w])
    marked = dimple_particle(frames[0])
    tip = tip_angle(frames, th, marked)
    rate_tip = _slope(tw, tip[w])
    r_marked = [np.linalg.norm(X[marked] - center_of_mass(X)) for X in frames]
    A = np.array([mirror_asymmetry(X) for X in frames[w]])
    d = float(np.mean([r["yc_um"] for r in np.array(rows)[w]]) - W_um / 2)
    T_full = 2e3 * np.pi / abs(rate_psi) if rate_psi else float("inf")
    m = {
        "t_end_ms": 1e3 * float(t[-1]), "window_ms": [1e3 * float(tw[0]), 1e3 * float(tw[-1])],
        "dpsi_run_deg": float(np.degrees(psi[-1] - psi[0])),
        "dpsi_window_deg": float(np.degrees(pw[-1] - pw[0])),
        "theta_range_window_deg": float(np.degrees(np.ptp(th[w]))),
        "rate_psi_deg_per_ms": float(np.degrees(rate_psi) * 1e-3),
        "T_full_ms": T_full, "T_half_ms": 0.5 * T_full,
        "T_full_eta_ms": 2e3 * np.pi / abs(rate_eta) if rate_eta else float("inf"),
        "circuit_periods_ms": (1e3 * np.diff(circuits)).tolist(),
        "dpsi_tip_run_deg": float(np.degrees(tip[-1] - tip[0])),
        "dpsi_tip_window_deg": float(np.degrees(tip[w][-1] - tip[w][0])),
        "T_full_tip_ms": 2e3 * np.pi / abs(rate_tip) if rate_tip else float("inf"),
        "r_marked_min_um": 1e6 * float(min(r_marked)),
        "shape_change_over_R0": change / (R0_UM * 1e-6),
        "asymmetry": float(A.mean()), "offset_um": d,
        "yc_range_um": [float(np.min([r["yc_um"] for r in rows])), float(np.max([r["yc_um"] for r in rows]))],
        "max_area_error": res.summary["cell"]["max_area_error"],
        "max_perimeter_error": res.summary["cell"]["max_perimeter_error"],
        "dt_s": res.summary["dt_s"], "steps": res.summary["steps"], "wall_s": res.summary["wall_s"],
        "u_max_m_per_s": res.summary["flow"]["u_max_m_per_s"],
        "capillary_number": res.summary["flow"]["capillary_number"],
    }
    # the lateral motion in the window: half the range of y_c and the mean time between its
    # upward crossings of the window mean (the period of a snaking oscillation)
    yw = np.array([r["yc_um"] for r in np.array(rows)[w]])
    up = np.flatnonzero((yw[:-1] < yw.mean()) & (yw[1:] >= yw.mean()))
    m["lateral_amplitude_um"] = 0.5 * float(np.ptp(yw))
    m["lateral_period_ms"] = float(1e3 * np.diff(tw[up]).mean()) if up.size >= 2 else float("nan")
    m["sense"] = "clockwise" if m["dpsi_window_deg"] < 0 else "counter-clockwise"
    m["shape"] = "slipper" if m["asymmetry"] > ASYMMETRY_SLIPPER or abs(d) > OFFSET_SLIPPER_UM else "parachute"
    # the body's rotation (Fig. 3.23): tumbling when the unwrapped θ turns by 180° or more in the window
    m["dtheta_run_deg"] = float(np.degrees(th[-1] - th[0]))
    m["dtheta_window_deg"] = float(np.degrees(th[w][-1] - th[w][0]))
    m["tumbling"] = bool(abs(m["dtheta_window_deg"]) >= 180.0)
    m["T_half_tip_ms"] = 0.5 * m["T_full_tip_ms"]
    m["tank_treading"] = bool(abs(m["dpsi_tip_window_deg"]) >= 180.0)
    m["drift_tip_window_deg"] = float(np.degrees(rate_tip * (tw[-1] - tw[0]))) if tw.size > 2 else float("nan")
    m["no_tank_treading"] = bool(abs(m["drift_tip_window_deg"]) < 90.0)
    m["steady_shape"] = bool(change / (R0_UM * 1e-6) < STEADY_SHAPE and m["theta_range_window_deg"] < STEADY_THETA_DEG)
    return m
# -

# ## Runs
#
# CPU time is measured per case (this process), since on a shared machine the wall time is not
# the cost. The cases are independent: under `mpiexec -n P` each rank runs every P-th case by
# itself and the results are gathered (:func:`rbc_fem.runs.run_cases`; one 2D case gains nothing
# from two ranks).

# +
def run_one(case, sub):
    name, alpha, ca, expected, spans, offset = case
    extra = knob_overrides(name)
    size = extra.get("domain", {}).get("size_um") or [load_scene(SCENE, profile=args.profile)["domain"]["size_um"][0],
                                                      WIDTH_UM.get(name, 10.0)]
    overrides = {"cell": {"alpha": alpha, "center_um": [size[0] / 2, size[1] / 2 + offset]},
                 "flow": {"capillary_number": ca}, "domain": {"size_um": size}, "time": {}}
    for key, group in extra.items():
        overrides.setdefault(key, {}).update(group)
    if args.profile in spans:
        overrides["time"]["t_end"] = spans[args.profile]
    if name in DT_S:
        overrides["time"]["dt"] = DT_S[name][args.profile]
    cpu0 = time.process_time()
    res = run_case(SCENE, out / name, profile=args.profile, overrides=overrides,
                   steps=4 if args.smoke else None, comm=sub)
    cpu = time.process_time() - cpu0
    m = analyse(res, res.scene["domain"]["size_um"][1])
    m.update(name=name, alpha=alpha, ca=ca, expected=expected, cpu_s=cpu, out=str(res.out))
    print(f"{name}: {json.dumps(m, default=str)}", flush=True)
    (res.out / "poiseuille_measures.json").write_text(json.dumps(m, indent=2, default=str))
    return m


def reused(case):
    """The measures of ``case`` from the ``--reuse`` folder, or None (not there, or not completed);
    with ``--reanalyse`` measured again from the run's folder (its CPU time kept: from the old
    measures, else from a ``cpu_s`` in ``driver.json`` there)."""
    if REUSE is None:
        return None
    f = REUSE / case[0] / "poiseuille_measures.json"
    old = json.loads(f.read_text()) if f.is_file() else None
    if not REANALYSE:
        return old
    run_dir = Path(old["out"]) if old is not None else REUSE / case[0]
    if not (run_dir / "summary.json").is_file():
        return old
    summary = json.loads((run_dir / "summary.json").read_text())
    if summary.get("status", "completed") != "completed":
        return None
    cpu = old["cpu_s"] if old is not None else json.loads((run_dir / "driver.json").read_text())["cpu_s"]
    res = RunResult(None, summary, read_rows(run_dir / "diagnostics.csv"), run_dir)
    name, alpha, ca, expected, spans, offset = case
    m = analyse(res, float(summary["domain"].split("×")[1].split()[0]))
    m.update(name=name, alpha=alpha, ca=ca, expected=expected, cpu_s=cpu, out=str(run_dir))
    return m


t_farm = time.perf_counter()
_reused = {c[0]: reused(c) for c in CASES}
if _known.reused_only:
    if comm.rank == 0:
        print("--reused-only: not run, left out:", ", ".join(c[0] for c in CASES if _reused[c[0]] is None) or "none")
    CASES = [c for c in CASES if _reused[c[0]] is not None]
todo = [c for c in CASES if _reused[c[0]] is None]  # only these are farmed out, so the ranks share them evenly
results = {c[0]: m for c, m in zip(todo, run_cases(run_one, todo, comm))}
results.update({c[0]: _reused[c[0]] for c in CASES if c not in todo})
farm_wall = time.perf_counter() - t_farm
PART_CASES = [c for c in CASES if c[3] in PART_KINDS and c[3] != "knob"]
KNOB_CASES = [c for c in CASES if c[3] == "knob"]
CASES = [c for c in CASES if c[3] not in PART_KINDS]
# -

# ## Table 3.1's other columns, Figs 3.25 and 3.27: the results
#
# Checked for a full run (each recorded, then asserted at the end; the periods are reported
# beside Table 3.1, not asserted): conservation as above; `tt-period`: the particle goes round
# (|Δψ| ≥ 180° in the window); `swinging-no-tt` (α = 0.01, Ca = 3.637 of the text): no full circuit
# over the run (|Δψ| < 180°) and no tumbling; `neither` (Fig. 3.25): neither tumbling nor TT in
# the window (|Δθ| and |Δψ| < 180°); `shape` (Fig. 3.27): at each α the highest Ca is a parachute
# (A ≤ 0.1 and |d| ≤ 0.25 µm) without TT, and where several Ca ran, the mirror asymmetry A does
# not rise with Ca (slipper → parachute). The results go to `ch3_5_table31_shapes.md` and the
# figure `ch3_5_table31_shapes.png` (the equilibrium shapes as in Fig. 3.27, and η of Fig. 3.25).

# +
PART_NAME = "ch3_5_table31_shapes"


def part_outcome(m) -> str:
    if m["tumbling"]:
        body = "tumbling"
    elif m["tank_treading"]:
        body = "TT"
    elif m["no_tank_treading"]:
        body = "no TT"
    else:
        body = "partial TT"
    return f"{body}, {'steady' if m['steady_shape'] else 'unsteady'} {m['shape']}"


PART_DISSERTATION = {"tt-period": "TT (Table 3.1)", "swinging-no-tt": "swinging without full TT (§3.5 text)",
                     "neither": "neither pure TB nor pure TT: half-tumbles and turns back (Fig. 3.25)",
                     "shape": "slipper at low Ca → parachute at high Ca; no TT, no breathing as a parachute (Fig. 3.27)"}
part_failures = []
if PART_CASES:
    def part_check(ok, what):
        if not ok and not args.smoke:
            part_failures.append(what)

    prow = []
    for name, alpha, ca, kind, spans_, offset in PART_CASES:
        m = results[name]
        ref = TABLE_3_1.get(alpha, {}).get(ca, "—") if kind in ("tt-period", "swinging-no-tt") else "—"
        ref_ms = 1e3 * ref if isinstance(ref, float) else None
        rel = lambda T: f"{100 * (T / ref_ms - 1):+.1f} %" if ref_ms and np.isfinite(T) else "—"  # noqa: E731
        prow.append([name, alpha, ca, f"{m['dt_s']:.2g}", f"{m['t_end_ms']:.0f}", PART_DISSERTATION[kind],
                     part_outcome(m), "swinging without TT" if ref is None else f"{ref_ms:.2f}" if ref_ms else "—",
                     f"{m['T_full_ms']:.2f}" if m["tank_treading"] else "—", rel(m["T_full_ms"]) if m["tank_treading"] else "—",
                     f"{m['T_half_ms']:.2f}" if m["tank_treading"] else "—", rel(m["T_half_ms"]) if m["tank_treading"] else "—",
                     f"{m['T_full_tip_ms']:.2f} / {m['T_half_tip_ms']:.2f}" if m["tank_treading"] else "—",
                     rel(m["T_half_tip_ms"]) if m["tank_treading"] else "—",
                     f"{m['dpsi_tip_run_deg']:.0f} / {m['dpsi_tip_window_deg']:.0f}",
                     f"{m['dpsi_run_deg']:.0f} / {m['dpsi_window_deg']:.0f}", f"{m['dtheta_window_deg']:.0f}",
                     f"{m['asymmetry']:.2f}", f"{m['offset_um']:+.2f}", f"{m['shape_change_over_R0']:.3f}",
                     f"{100 * m['max_area_error']:.3f} / {100 * m['max_perimeter_error']:.3f}", f"{m['cpu_s']:.0f}"])
        part_check(m["max_area_error"] < 1e-3 and m["max_perimeter_error"] < 5e-3,
                   f"{name}: area/perimeter error {m['max_area_error']:.2e}/{m['max_perimeter_error']:.2e}")
        if kind == "tt-period":
            part_check(m["tank_treading"], f"{name}: no TT (Δψ_tip window {m['dpsi_tip_window_deg']:.0f}°)")
        elif kind == "swinging-no-tt":
            part_check(m["no_tank_treading"] and not m["tumbling"],
                       f"{name}: not a swing without TT (ψ_tip drift {m['drift_tip_window_deg']:.0f}° in the window, "
                       f"Δθ window {m['dtheta_window_deg']:.0f}°)")
        elif kind == "neither":
            part_check(not m["tumbling"] and not m["tank_treading"],
                       f"{name}: {'tumbling' if m['tumbling'] else 'TT'} (Δθ {m['dtheta_window_deg']:.0f}°, "
                       f"Δψ_tip {m['dpsi_tip_window_deg']:.0f}° in the window)")
    for alpha in (0.0, 0.05):
        shp = sorted((c for c in PART_CASES if c[3] == "shape" and c[1] == alpha), key=lambda c: c[2])
        if not shp:
            continue
        top = results[shp[-1][0]]
        part_check(top["shape"] == "parachute" and not top["tank_treading"],
                   f"α = {alpha}, Ca = {shp[-1][2]}: {part_outcome(top)} (A = {top['asymmetry']:.3f}, d = {top['offset_um']:+.2f} µm)")
        A = [results[c[0]]["asymmetry"] for c in shp]
        part_check(all(a >= b for a, b in zip(A, A[1:])), f"α = {alpha}: asymmetry not falling with Ca: {A}")
    pverdict = ("not checked (smoke run)" if args.smoke else "all as in the dissertation" if not part_failures
                else "MISMATCH: " + "; ".join(part_failures))
    ptext = "\n\n".join([
        f"# §3.5: Table 3.1's α = 0.05 / 0.01 columns, Fig. 3.25, Fig. 3.27 (profile `{args.profile}`"
        f"{', SMOKE: 4 steps per case, no physics' if args.smoke else ''})",
        f"Demo `demos/ch3_5_poiseuille.py --part {' '.join(sorted(PARTS - {'outcomes', 'all', 'knobs'}))}`, scene `rbc_fem/scenes/{SCENE}.toml` "
        "(narrow channel, 10 µm; the quick profile 24 µm long, h = 1/4 µm). Δt: the profile's × 9.093 / Ca "
        "(u_max Δt as at Ca = 9.093, ≈ h), capped (column Δt). Start: the biconcave rest shape, long "
        "axis along the flow, 0.5 µm above the centre line (α = 0.05 in Table 3.1: 2 µm, as `slipper_alpha0.05`). "
        "Analysis window: the last half of each run; measures as in `ch3_5_poiseuille.md`.",
        markdown_table(["case", "α", "Ca", "Δt (s)", "span (ms)", "dissertation", "ours", "Table 3.1 (ms)",
                        "full circuit, η − θ (ms)", "rel. diff.", "half circuit, η − θ (ms)", "rel. diff.",
                        "tip: full / half circuit (ms)", "half circuit, tip: rel. diff.", "Δψ_tip run / window (°)",
                        "Δψ = η − θ run / window (°)",
                        "Δθ window (°)", "mirror asymmetry A", "offset d (µm)", "shape change (rms/R0)",
                        "max area / perimeter error (%)", "CPU (s)"], prow),
        "Table 3.1 does not say whether its period is the full circuit of the marked particle (Δψ = 360°) or half of "
        "it (dimple to dimple, §3.2's convention in shear flow); both are given. Table 3.1 puts \"swinging without TT\" "
        "under α = 0.05, Ca = 3.637 and 187.82 ms under α = 0.01; the text says α = 0.01 swings without full TT.",
        f"CPU {sum(results[c[0]]['cpu_s'] for c in PART_CASES):.0f} s in all; the demo's wall time {farm_wall:.0f} s on "
        f"{comm.size} rank(s) (`mpiexec -n {comm.size}`).",
        f"## Outcomes versus the dissertation\n\n{pverdict}",
        f"The equilibrium shapes (last frame; Fig. 3.27) and η of Fig. 3.25: ![shapes]({PART_NAME}.png)",
    ])
    pkeys = ("dpsi_run_deg", "dpsi_window_deg", "dtheta_window_deg", "T_full_ms", "asymmetry", "offset_um",
             "shape_change_over_R0", "max_area_error", "steps", "dt_s", "dpsi_tip_window_deg", "T_full_tip_ms")
    write_results(PART_NAME, ptext, out / "parts", args.record, comm,
                  numbers={c[0]: {k: results[c[0]][k] for k in pkeys} for c in PART_CASES})
    if comm.rank == 0:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        shp = [c for c in PART_CASES if c[3] == "shape"]
        others = [c for c in PART_CASES if c[3] != "shape"]
        alphas = sorted({c[1] for c in shp})
        cas = sorted({c[2] for c in shp})
        nrow = len(alphas) + len(others)
        fig, axes = plt.subplots(max(nrow, 1), max(len(cas), 1), figsize=(2.6 * max(len(cas), 2), 2.0 * max(nrow, 1)),
                                 squeeze=False)
        for ax in axes.flat:
            ax.set_visible(False)
        for name, alpha, ca, kind, _s, _o in shp:
            ax = axes[alphas.index(alpha), cas.index(ca)]
            ax.set_visible(True)
            F = 1e6 * membrane_frames(Path(results[name]["out"]))
            X, mk = F[-1], dimple_particle(F[0])   # the marked particle: the rest shape's dimple
            xc = center_of_mass(X)
            ax.fill(X[:, 0] - xc[0], X[:, 1], color="C3", alpha=0.6)
            ax.plot(X[mk, 0] - xc[0], X[mk, 1], "ko", ms=2)
            ax.axhline(0, color="k", lw=1)
            ax.axhline(10, color="k", lw=1)
            ax.axhline(5, color="k", ls=":", lw=0.6)
            ax.set_xlim(-5, 5)
            ax.set_ylim(0, 10)
            ax.set_aspect("equal")
            ax.set_title(f"α = {alpha:g}, Ca = {ca:g}\n{part_outcome(results[name])}", fontsize=7)
            ax.tick_params(labelsize=6)
        for k, (name, alpha, ca, kind, _s, _o) in enumerate(others):
            row = axes[len(alphas) + k]
            rows_ = read_rows(Path(results[name]["out"]) / "diagnostics.csv")
            ax = row[0] if len(row) == 1 else None
            if ax is None:  # span the row: η(t) in one wide axis
                for a in row:
                    a.remove()
                ax = fig.add_subplot(nrow, 1, len(alphas) + k + 1)
            ax.set_visible(True)
            ax.plot(1e3 * np.array([r["t_s"] for r in rows_]), [r["eta_deg"] for r in rows_], ".", ms=1)
            ax.set_ylim(-185, 185)
            ax.set_yticks([-180, 0, 180])
            ax.set_ylabel("η (°)", fontsize=7)
            ax.set_xlabel("t (ms)", fontsize=7)
            ax.set_title(f"{name} (α = {alpha:g}, Ca = {ca:g}): {part_outcome(results[name])}", fontsize=7)
            ax.tick_params(labelsize=6)
        fig.tight_layout()
        (out / "parts").mkdir(parents=True, exist_ok=True)
        fig.savefig(out / "parts" / f"{PART_NAME}.png", dpi=110)
        if args.record:
            fig.savefig(RESULTS_DIR / f"{PART_NAME}.png", dpi=110)
        plt.close(fig)
# ## The controlled experiment at α = 0.05: the results
#
# One row per knob beside its Table 3.1 case (when `--part table31` ran or was reused with it):
# the outcome and the tip measure ψ_tip (TT: |Δψ_tip| ≥ 180° in the window), its full and half
# circuit, Δψ = η − θ beside it, the mass centre's offset and the shape's asymmetry. Written to
# `ch3_5_alpha005_knobs.md`; nothing is asserted (the experiment reports what moves the outcome).

# +
KNOB_NAME = "ch3_5_alpha005_knobs"
if KNOB_CASES:
    krows = []
    refs = [c for c in PART_CASES if c[1] == 0.05 and c[2] in {k[2] for k in KNOB_CASES} and c[3] == "tt-period"]
    for name, alpha, ca, kind, spans_, offset in refs + KNOB_CASES:
        m = results[name]
        ref_ms = 1e3 * TABLE_3_1[0.05][ca]
        knob = KNOBS[name][1] if name in KNOBS else "— (the quick case)"
        tt = m["tank_treading"]
        krows.append([name, knob, ca, f"{m['dt_s']:.3g}", f"{m['t_end_ms']:.0f}", offset, part_outcome(m),
                      f"{m['dpsi_tip_run_deg']:.0f} / {m['dpsi_tip_window_deg']:.0f}",
                      f"{m['T_full_tip_ms']:.1f}" if tt else "—", f"{ref_ms:.2f}",
                      f"{100 * (m['T_half_tip_ms'] / ref_ms - 1):+.0f} %" if tt else "—",
                      f"{m['dpsi_window_deg']:.0f}", f"{m['offset_um']:+.2f}", f"{m['asymmetry']:.2f}",
                      f"{m['shape_change_over_R0']:.3f}", f"{m['r_marked_min_um']:.2f}",
                      f"{100 * m['max_area_error']:.3f} / {100 * m['max_perimeter_error']:.3f}", f"{m['cpu_s']:.0f}"])
    ktext = "\n\n".join([
        f"# §3.5, Table 3.1 at α = 0.05: the controlled experiment (profile `{args.profile}`"
        f"{', SMOKE: 4 steps per case, no physics' if args.smoke else ''})",
        "Demo `demos/ch3_5_poiseuille.py --part knobs` (with `table31` for the reference rows). Each knob changes "
        "one thing of the quick case (24 × 10 µm, h = 1/4 µm, N = 76, Δt = 1e-5 s × 9.093 / Ca, the start 2 µm above "
        "the centre line, long axis along the flow). Analysis window: the last half of each run.",
        markdown_table(["case", "knob", "Ca", "Δt (s)", "span (ms)", "start (µm)", "ours", "Δψ_tip run / window (°)",
                        "full circuit, tip (ms)", "Table 3.1 (ms)", "half circuit vs Table 3.1", "Δψ = η − θ window (°)",
                        "offset d (µm)", "mirror asymmetry A", "shape change (rms/R0)", "min |X_marked − x_c| (µm)",
                        "max area / perimeter error (%)", "CPU (s)"], krows),
        "ψ_tip: the marked particle's place on the membrane, counted in particles from the tip (the particle "
        "farthest along the long axis, θ unwrapped), 360° per N particles; TT: |Δψ_tip| ≥ 180° in the window. "
        "Full circuit: 360° / |dψ_tip/dt| (least squares over the window); Table 3.1 is compared with half of it "
        "(dimple to dimple). η − θ is the measure used before: η, the angle of the line from the mass centre "
        "to the marked particle, jumps by ≈ 180° when the dimple particle passes close to the mass centre "
        "(column min |X_marked − x_c|).",
    ])
    knumbers = {c[0]: {k: results[c[0]][k] for k in ("dpsi_tip_window_deg", "dpsi_tip_run_deg", "T_full_tip_ms",
                                                    "offset_um", "asymmetry", "max_area_error", "dt_s", "steps")}
                for c in KNOB_CASES}
    write_results(KNOB_NAME, ktext, out / "knobs", args.record, comm, numbers=knumbers)
if not CASES:  # only the new groups ran
    assert not part_failures, part_failures
    sys.exit(0)
# -

# ## The outcomes the dissertation reports
#
# Asserted for a full run (not with `--smoke`): conservation within §3.1.1's bounds (area
# 0.1 %, perimeter 0.5 %); α = 0.05 and α = 0 tank-tread (Fig. 3.24, Table 3.1) in a slipper shape
# (Figs 3.24 and 3.27 at Ca = 9.093), in the sense of the local vorticity; α = 0.5 (and α = 1)
# reach a steady shape without TT (Fig. 3.26); in the dissertation profile the α = 0 period falls
# as Ca rises (Table 3.1). The periods themselves are reported beside Table 3.1, not asserted.
# Every outcome is checked first; the verdict goes into the results table, then it is asserted
# (the message lists every mismatch).
#
# **Known mismatch (2026-12-15, monolithic fluid step): the start 0.5 µm above the centre line at
# α = 0.05** (not run by the quick profile; `snaking_alpha0.05` in the dissertation profile). The
# cell does not settle into the breathing tank-treading slipper of Fig. 3.24: it starts
# a lateral oscillation across the centre line ("snaking": y_c between 4.0 and 6.0 µm, period
# ≈ 16.5 ms, θ within ± 14°) whose amplitude grows for ≈ 50 ms and then stays (a 300 ms run on the
# quick lattice at Δt = 1e-5 s); the marked particle swings by ± 70° about its dimple without going
# round. On the dissertation's own grid (80 × 10 µm, h = 1/8 µm, Δt = 1e-5 s) the oscillation grows
# in the same way (y_c 3.7-5.95 µm within 50 ms), so neither the quick lattice nor the shorter period
# causes it. α = 0 does what the dissertation reports (a slipper, 0.13 µm above the centre line,
# tank-treading counter-clockwise, the local vorticity's sense, from ≈ 35 ms), but a circuit takes
# ≈ 93 ms, about twice Table 3.1's 41.3 ms — while half a circuit, dimple to dimple (the period
# of a φ restricted to [-90°, 90°], the dissertation's convention in shear flow, §3.2), takes
# 46.4 ms, +12 %; Table 3.1 does not say which of the two it tabulates. α = 0.5 reaches a steady
# slipper (θ ≈ -45°) from ≈ 70 ms, as in Fig. 3.26. Started 2 µm above the centre line, the α = 0.05 cell instead moves
# to the centre line within ≈ 10 ms, tumbles once, and becomes a slipper just below it that
# tank-treads clockwise at ≈ 3.3°/ms while its inclination breathes (θ between -107° and -137°
# over 60 ms): the dissertation's outcome, so at α = 0.05 the start selects one of two motions.
# The earlier record (α = 0 TT with a 47.5 ms circuit, α = 0.05 TT) was
# made on the Lie step, whose splitting error at this Δt is of order one: in this scene (α = 0,
# 2 ms, GMRES rtol 1e-6) its cell was 0.047 µm (y_c) and 2.5 % of R0 (shape) from the explicit scheme
# at Δt = 2e-8 s, the monolithic step's 0.001 µm and 0.29 %. Untested: other initial offsets (the
# dissertation does not state its own; the snaking may be one of two attractors) and spans of
# the dissertation's 0.5 s.

# +
failures = []
if not args.smoke:

    def check(ok, what):
        if not ok:
            failures.append(what)

    for name, alpha, ca, expected, spans, offset in CASES:
        m = results[name]
        check(m["max_area_error"] < 1e-3 and m["max_perimeter_error"] < 5e-3,
              f"{name}: area/perimeter error {m['max_area_error']:.2e}/{m['max_perimeter_error']:.2e} (bounds 1e-3/5e-3)")
        if expected == "snaking":  # a finding of this code, not an outcome the dissertation reports
            continue
        if expected == "tumbling":  # Fig. 3.23: the body turns over, and the cell leaves the centre line
            check(m["tumbling"], f"{name}: no tumbling (Δθ window {m['dtheta_window_deg']:.0f}°)")
            check(abs(m["offset_um"]) > WIDE_OFFSET_UM,
                  f"{name}: stays in the middle (mean offset {m['offset_um']:+.2f} µm in the window)")
            continue
        if expected == "tank-treading":
            check(m["tank_treading"], f"{name}: no TT (Δψ run {m['dpsi_run_deg']:.0f}°, window {m['dpsi_window_deg']:.0f}°)")
            check(m["shape"] == "slipper", f"{name}: not a slipper (A = {m['asymmetry']:.3f}, d = {m['offset_um']:+.2f} µm)")
            check((m["sense"] == "clockwise") == (m["offset_um"] < 0),
                  f"{name}: TT {m['sense']} at d = {m['offset_um']:+.2f} µm (against the local vorticity)")
        else:
            check(m["no_tank_treading"], f"{name}: TT (ψ_tip drift {m['drift_tip_window_deg']:.0f}° in the window)")
            check(m["steady_shape"], f"{name}: shape not steady (change {m['shape_change_over_R0']:.3f} R0, "
                                     f"θ range {m['theta_range_window_deg']:.0f}° in the window)")
    periods = [(ca, results[n]["T_full_ms"]) for n, a, ca, e, s, o in sorted(CASES, key=lambda c: c[2]) if a == 0.0]
    check(all(p > q for (_, p), (_, q) in zip(periods, periods[1:])), f"α = 0 periods not falling with Ca: {periods}")
# -

# ## The table: our numbers beside the dissertation's

# +
DISSERTATION = {("tank-treading", True): "breathing slipper with TT (Fig. 3.24)",
                ("snaking", True): "— (its start is not stated; from 0.5 µm this code finds snaking)",
                ("tank-treading", False): "TT (Table 3.1); slipper at Ca = 9.093 (Fig. 3.27)",
                ("steady", True): "a few swings, then a steady shape without TT (Figs 3.26, 3.28)",
                ("tumbling", True): "80 × 20 µm: tumbling after a series of swings, off the middle (Fig. 3.23)"}


def ours(m):
    if m["tumbling"]:
        return f"tumbling ({abs(m['dtheta_run_deg']) / 180:.1f} half-turns of θ), y_c − W/2 = {m['offset_um']:+.2f} µm"
    tt = "TT" if m["tank_treading"] else "no TT" if m["no_tank_treading"] else "partial TT"
    if not m["steady_shape"] and m["lateral_amplitude_um"] > OFFSET_SLIPPER_UM and np.isfinite(m["lateral_period_ms"]):
        return f"{tt}, snaking (y_c ± {m['lateral_amplitude_um']:.1f} µm, period {m['lateral_period_ms']:.1f} ms)"
    return f"{tt}, {'steady' if m['steady_shape'] else 'unsteady'} {m['shape']}"


outcome_rows = []
for name, alpha, ca, expected, spans, offset in CASES:
    m = results[name]
    outcome_rows.append([
        name, alpha, ca, DISSERTATION[(expected, alpha > 0)], ours(m), f"{m['t_end_ms']:.0f}",
        f"{m['dpsi_run_deg']:.0f} / {m['dpsi_window_deg']:.0f}",
        f"{m['dpsi_tip_run_deg']:.0f} / {m['dpsi_tip_window_deg']:.0f} / {m['drift_tip_window_deg']:.0f}", m["sense"], f"{m['asymmetry']:.2f}",
        f"{m['offset_um']:+.2f}", f"{m['yc_range_um'][0]:.2f}–{m['yc_range_um'][1]:.2f}",
        f"{m['shape_change_over_R0']:.3f}", f"{m['theta_range_window_deg']:.0f}",
        f"{100 * m['max_area_error']:.3f} / {100 * m['max_perimeter_error']:.3f}", f"{m['cpu_s']:.0f}"])
table_rows = []
for name, alpha, ca, expected, spans, offset in CASES:
    if alpha == 0.0:
        m, ref = results[name], 1e3 * TABLE_3_1_ALPHA0[ca]
        table_rows.append([ca, f"{ref:.2f}", f"{m['T_full_ms']:.2f}", f"{100 * (m['T_full_ms'] / ref - 1):+.1f} %",
                           f"{m['T_half_ms']:.2f}", f"{100 * (m['T_half_ms'] / ref - 1):+.1f} %",
                           f"{m['T_full_eta_ms']:.2f}", ", ".join(f"{p:.2f}" for p in m["circuit_periods_ms"]) or "—",
                           f"{m['window_ms'][0]:.0f}–{m['window_ms'][1]:.0f}",
                           f"{m['T_full_tip_ms']:.2f} / {m['T_half_tip_ms']:.2f}", f"{100 * (m['T_half_tip_ms'] / ref - 1):+.1f} %"])
r0 = results[CASES[0][0]]
changed = {k: v for k, v in load_scene(SCENE, profile=args.profile).changed.items() if k not in ("cell.alpha", "flow.capillary_number", "time.t_end")}
spans = ", ".join(f"{results[c[0]]['t_end_ms']:.0f}" for c in CASES)
text = "\n\n".join([
    f"# §3.5 Poiseuille flow in the narrow channel (profile `{args.profile}`"
    f"{', SMOKE: 4 steps per case, no physics' if args.smoke else ''})",
    f"Scene `rbc_fem/scenes/{SCENE}.toml`, demo `demos/ch3_5_poiseuille.py`. Channel width 10 µm "
    f"(confinement 0.56; `wide_alpha1`: 20 µm, u_max = 5 cm/s, Δt = {DT_S['wide_alpha1'][args.profile]:g} s "
    f"by the membrane CFL bound), walls at rest, body force; u_max = {100 * r0['u_max_m_per_s']:.3f} cm/s at Ca = 9.093 "
    f"(wall shear rate 4 u_max / W); Δt = {r0['dt_s']:.3g} s. The cell starts from its biconcave rest shape "
    "(s* = 0.481), long axis along the flow, 0.5 µm above the centre line (α = 0.05: 2 µm). Analysis window: the last half of "
    "each run.",
    f"Profile `{args.profile}` sets {', '.join(f'{k} = {v}' for k, v in changed.items())}; spans {spans} ms "
    "(the dissertation scene: 80 × 10 µm, h = 1/8 µm, Δt = 5e-6 s, 0.5 s). N = 76, the stiffnesses, Ca, α, s*, "
    "the confinement and the viscosity ratio are the dissertation's. "
    f"CPU {sum(m['cpu_s'] for m in results.values()):.0f} s in all; the demo's wall time {farm_wall:.0f} s on "
    f"{comm.size} rank(s) (`mpiexec -n {comm.size}`; each rank runs its share of the cases).",
    "## Outcomes",
    markdown_table(["case", "α", "Ca", "dissertation", "ours", "span (ms)", "Δψ run / window (°)", "Δψ_tip run / window / drift (°)", "TT sense",
                    "mirror asymmetry A", "offset d (µm)", "y_c range (µm)", "shape change (rms/R0)",
                    "θ range in window (°)", "max area / perimeter error (%)", "CPU (s)"], outcome_rows),
    "ψ = η − θ: the marked particle's angle on the membrane (η unwrapped, minus the body's unwrapped "
    "inclination θ); the TT sense is that of ψ in the window (the last half of the run). ψ_tip: the marked "
    "particle's place counted in particles from the tip (the particle farthest along the long axis), 360° per N; "
    "TT: |Δψ_tip| ≥ 180° in the window; no TT: ψ_tip's least-squares drift over the window below 90°; partial: "
    "neither. Slipper: A > 0.1 or |d| > 0.25 µm (else parachute). Steady: shape change < 2 % "
    "R0 (the largest rms distance between a window frame's polygon and the last one's, mass centres at 0: "
    "the shape, not the particles' places on it) and θ range < 5° in the window. The TT "
    "sense expected from the local vorticity: clockwise below the centre line (d < 0). Snaking: an unsteady shape "
    "whose mass centre oscillates across the channel by more than ± 0.25 µm in the window (amplitude: half the "
    "y_c range there; period: the mean time between upward crossings of its mean).",
    "## Table 3.1, α = 0: tank-treading period (ms)",
    markdown_table(["Ca", "Table 3.1", "ours: full circuit (Δψ = 360°)", "rel. diff.", "ours: half circuit",
                    "rel. diff.", "η alone, 360°", "single circuits", "window (ms)", "ψ_tip: full / half circuit",
                    "half circuit, ψ_tip: rel. diff."], table_rows),
    "Full circuit: 360° / |dψ/dt|, the mean rate by a least-squares line over the window; half circuit: half "
    "of it; η alone: the same from the unwrapped η without removing the body rotation; ψ_tip: the same from the "
    "tip measure.",
])
verdict = ("not checked (smoke run)" if args.smoke else "all as in the dissertation" if not failures
           else "MISMATCH: " + "; ".join(failures))
text += f"\n\n## Outcomes versus the dissertation\n\n{verdict}"
text += (f"\n\nη (the orientation angle of §3.5: mass centre to the marked particle) and the mass centre's height "
         f"y_c against t, one row per case (cf. Fig. 3.23 for `wide_alpha1`): ![histories]({SCENE}_histories.png)")
KEY_NUMBERS = ("dpsi_run_deg", "dpsi_window_deg", "theta_range_window_deg", "rate_psi_deg_per_ms", "T_full_ms", "T_full_tip_ms",
               "shape_change_over_R0", "asymmetry", "offset_um", "lateral_amplitude_um", "max_area_error",
               "max_perimeter_error", "u_max_m_per_s", "capillary_number", "steps", "dtheta_run_deg")
numbers = {name: {k: m[k] for k in KEY_NUMBERS} for name, m in results.items()}
write_results(SCENE, text, out, args.record, comm, numbers=numbers)
# -

# ## The histories of η and of the mass centre (cf. Fig. 3.23)
#
# η in (-180°, 180°] (left) and y_c (right, the centre line dashed) against t, one row per case:
# `ch3_5_poiseuille_histories.png` in the output folder.

# +
if comm.rank == 0:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(CASES), 2, figsize=(9, 1.6 * len(CASES) + 0.6), squeeze=False)
    for (ax_e, ax_y), (name, alpha, ca, expected, spans, offset) in zip(axes, CASES):
        rows = read_rows(Path(results[name]["out"]) / "diagnostics.csv")
        t_ms = 1e3 * np.array([r["t_s"] for r in rows])
        ax_e.plot(t_ms, [r["eta_deg"] for r in rows], ".", ms=1)
        ax_y.plot(t_ms, [r["yc_um"] for r in rows], lw=1, color="C1")
        ax_y.axhline(WIDTH_UM.get(name, 10.0) / 2, ls="--", lw=0.7, color="k")
        ax_e.set_ylabel(f"{name}\nη (°)", fontsize=8)
        ax_y.set_ylabel("y_c (µm)", fontsize=8)
        ax_y.set_title(ours(results[name]), fontsize=7, loc="right")
        ax_e.set_ylim(-185, 185)
        ax_e.set_yticks([-180, 0, 180])
        for ax in (ax_e, ax_y):
            ax.tick_params(labelsize=7)
    for ax in axes[-1]:
        ax.set_xlabel("t (ms)")
    fig.tight_layout()
    out.mkdir(parents=True, exist_ok=True)
    fig.savefig(out / f"{SCENE}_histories.png", dpi=110)
    if args.record:
        fig.savefig(RESULTS_DIR / f"{SCENE}_histories.png", dpi=110)
    plt.close(fig)
assert not failures, failures
assert not part_failures, part_failures
# -
