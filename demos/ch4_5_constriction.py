# # §4.5 The RBC through the constricted micro-channel (Figures 4.22-4.26)
#
# The cell of §4.1 (level 2) carried by Poiseuille flow along the channel
# Ω = (−5, 5) × (−5, 5) × (0, 50) µm (periodic along the flow z, no-slip walls on x = ±5 and
# y = ±5) with the blockage ω = {y < Y1(z)} ∪ {y > −Y1(z)} of eq. (4.4) held by the distributed
# Lagrange multipliers of (2.79)-(2.82): the gap narrows from 10 µm at z = 10 to about 5 µm
# (less than the cell's diameter, 7.8 µm) and opens abruptly back to 10 µm at z = 40. The
# dissertation reports, with U_max = 0.1 cm/s in the wide part and, once the cell is out, the flow
# reduced to 1 %:
#
# 1. α = 0 (Figs. 4.23-4.24): the cell is compressed into a (2D) parachute entering the narrow
#    part and stays almost a parachute; out of it, it turns quickly into a cup shape (by
#    137.2 ms), keeps it about 200 ms, then becomes a biconcave disc without tank-treading
#    dimple back to dimple and without turning; 200 ms more change nothing;
# 2. α = 0.3 (Figs. 4.25-4.26): a slipper (with tank-treading) in the narrow part, a cup shape
#    quickly after it (115.4 ms), then a biconcave disc (one side deeper first), after which the
#    membrane tank-treads dimple back to dimple, and the cell keeps rotating.
#
# The scene is `rbc_fem/scenes/ch4_5_constriction.toml`; this script runs each α (farmed over the
# ranks, `rbc_fem.runs.run_cases`) in legs: the *passage* at the full gradient in chunks, each
# continued from the previous one, until the cell's rearmost node is past z = 40 µm (or the
# profile's passage span is spent), then the *relaxation* at 1 % of the gradient.
#
# `python demos/ch4_5_constriction.py [--profile quick|dissertation] [--smoke] [--out DIR] [--record]
# [--case alpha0|alpha0.3 ...]` (`--case`: only these α; the asserts then cover the α that ran)

# +
import argparse
import math
import sys
import time
from pathlib import Path

import h5py
import numpy as np

from rbc_fem._dolfinx import MPI
from rbc_fem.analysis.cell3d import node_areas, principal_axes
from rbc_fem.effects import imposed_flow
from rbc_fem.io.membrane_xdmf import read_membrane
from rbc_fem.runs import demo_arguments, markdown_table, run_case, run_cases, select_cases, write_results
from rbc_fem.scene import load_scene

_case_parser = argparse.ArgumentParser(add_help=False)
_case_parser.add_argument("--case", action="append", default=[], metavar="TAG",
                          help="run only this α, alpha0 or alpha0.3 (repeatable; an unknown tag lists the accepted ones)")
_case_args, sys.argv[1:] = _case_parser.parse_known_args(sys.argv[1:])
args = demo_arguments("§4.5 the 3D cell through the constricted micro-channel", "output/ch4_5_constriction",
                      parents=[_case_parser])
comm = MPI.COMM_WORLD
SCENE = "ch4_5_constriction"
out = Path(args.out)
base = load_scene(SCENE, profile=args.profile)
steps = 3 if args.smoke else None
#: the two α of §4.5 (`--case alpha0` / `alpha0.3`: one of them; an unknown tag stops here)
ALPHAS = tuple(select_cases([0.0, 0.3], _case_args.case, lambda al: f"alpha{al:g}", "this demo"))
# -

# ## The flow: U_max = 0.1 cm/s "in the wider part"
#
# The scene gives `flow.u_max = 1e-3` m/s, which the duct geometry maps to the gradient whose
# centre speed in the 10 × 10 µm duct *without* the blockage is 1 mm/s (the duct series,
# `rbc_fem.fluid.exact.duct_poiseuille`): G = μ u_max / (k a²), k = 0.07367 for a square of side a,
# G = 1.629e5 Pa/m. With the blockage the same gradient drives much less flow (the 30 µm long
# 5 µm gap is most of the resistance): the demo measures the steady Stokes flow of the channel
# with its multipliers at this G (`flow.initial = "stokes"`, no cell) on the profile's lattice and
# reports its largest speed in the wide part (the section z = 5 µm) and in the throat (z = 30 µm).
# (The relaxation leg's `flow.u_max` is 1 % of the scene's: the same map, 1 % of G.)
# This reading is the one the dissertation's time axis supports: its cell needs 137.2 ms from the
# entrance to the cup after the exit (~40 µm at ~0.3 mm/s); a wide-part maximum of 1 mm/s *with*
# the blockage would carry it through ~3x faster (docs/results/ch4_5_constriction.md).
# Once the cell is out, the gradient is 1 % of G.

# +
MU = base["fluid"]["mu"]
G = imposed_flow(base).pressure_gradient
RELAX_FACTOR = 0.01          # §4.5: "the flow maximum velocities is reduced into 1 % of the original"
Z_NARROW_UM = 10.0 * (1.0 - math.log(0.1) / 2.5)   # the gap 2|Y1(z)| < 5.5 µm from here to z = 40
Z_EXIT_UM = 40.0             # the abrupt opening


def channel_flow(profile):
    """The steady Stokes flow of the channel with its blockage at G (no cell): the largest speed
    in the sections z = 5 µm (wide part) and z = 30 µm (throat), and the flux through z = 30 µm."""
    from rbc_fem.fluid.points import PointEvaluator
    from rbc_fem.simulation import Simulation

    sim = Simulation(load_scene(SCENE, profile=profile, overrides={
        "flow": {"initial": "stokes"}, "domain": {"h_um": 1.25} if args.smoke else {}}), comm=MPI.COMM_SELF)
    m = 81
    y = np.linspace(-5, 5, m)
    xx, yy = np.meshgrid(y, y, indexing="ij")
    res = {}
    for name, zs in (("wide", 5.0), ("throat", 30.0)):
        P = np.column_stack([xx.ravel(), yy.ravel(), np.full(m * m, zs)]) * 1e-6
        w = np.nan_to_num(PointEvaluator(sim.system, P).values(sim.fluid.u)[:, 2]).reshape(m, m)
        res[f"u_max_{name}"] = float(w.max())
        res[f"flux_{name}"] = float(np.trapezoid(np.trapezoid(w, y * 1e-6, axis=1), y * 1e-6))
    res["h_um"] = float(sim.domain.h * 1e6)
    return res


FLOW = comm.bcast(channel_flow(args.profile) if comm.rank == 0 else None, root=0)
if comm.rank == 0:
    print(f"G = {G:.4g} Pa/m: steady Stokes flow with the blockage at h = {FLOW['h_um']:g} µm: u_max "
          f"{FLOW['u_max_wide'] * 1e3:.3f} mm/s in the wide part (z = 5 µm), {FLOW['u_max_throat'] * 1e3:.3f} mm/s "
          f"in the throat (z = 30 µm); flux {FLOW['flux_throat']:.4e} m³/s", flush=True)
# -

# ## Profiles and legs
#
# * **passage**: the full gradient at the scene's Δt and k_V, in chunks of `chunk` s, until the
#   rearmost node is past z = 40 µm or `passage` s are spent. The scene's k_V = 5000 N/m² enters the
#   coupling's K (`cell.implicit_terms = "all"`): explicit, it would need Δt ≤ 2e-5 s; at the
#   scene's 1e-4 s the quick profile's first 60 ms agree with a 2e-5 s run (explicit volume term) to
#   0.01-0.04 µm in every extent, at 0.28 of its CPU (docs/results/ch4_5_constriction.md);
# * **relaxation**: 1 % of the gradient, the same k_V, for `relax` s at a larger Δt (the cell hardly
#   moves: 2.5e-4 s, 1040 steps for the dissertation's 260 ms).
#
# The quick profile is the coarse lattice h = 5/6 µm (6 lattice cells across the 5 µm gap) with the
# cell started at z = 8 µm, and the first 100 ms of the passage only: the entry and the narrow part
# (the exit and the relaxation are the dissertation profile's). The dissertation profile is h = 5/8 µm
# (the scene's note: 5/16 does not fit this machine). `--smoke`: 3 steps of a passage chunk and of the
# relaxation at h = 1.25 µm (the code path; no physics asserted).

# +
PROFILE = {"dissertation": {"dt_pass": 1e-4, "chunk": 20e-3, "passage": 200e-3, "dt_relax": 2.5e-4, "relax": 260e-3},
           "quick": {"dt_pass": 1e-4, "chunk": 20e-3, "passage": 100e-3, "dt_relax": 2e-4, "relax": 0.0}}[args.profile]
K_V_RELAX = base["cell"]["k_V"]  # (implicit: the passage's penalty holds at the relaxation's Δt too)
FRAMES_PER_CHUNK = 10
SMOKE_H = 1.25
if args.profile == "dissertation" and comm.rank == 0 and not args.smoke:
    print("dissertation profile at h = 5/8 µm (5/16 does not fit: the monolithic step's MUMPS factors need about "
          "21 GB, docs/dlm.md): Δt = 1e-4 s, ~1500 steps of passage (about 1.1 s CPU each: GMRES on MUMPS's solves and the exact "
          "block's rebuilds) and 1040 of relaxation per α, 3 GB per rank: about 40-60 min CPU per α "
          "(docs/results/ch4_5_constriction.md)",
          flush=True)
# -

# ## Shapes
#
# From the membrane's nodes X (µm) in the frame of their mean c, as `demos/ch4_4_duct_poiseuille.py`
# classifies them (its "Classifying the shape" cell, the same thresholds): the mirror distances
# s_yz, s_xz about the planes x = c_x and y = c_y (rms distance of the reflected nodes to the
# membrane), the centre's offset from the channel's axis d = (c_x, c_y), the extents L_x, L_y, L_z
# and the bend depths D_x, D_y of the fit z − c_z = z₀ + p (x − c_x)² + q (y − c_y)²
# (> 0: the rim lags behind the centre). **slipper** if s > 0.28 µm or |d| > 0.25 µm; else
# **disc** if both depths < 0.25 µm; else **parachute** if the smaller depth is at least half the
# larger, **2D parachute** otherwise. In the narrow part the text's parachute is the bent,
# symmetric class (parachute or 2D parachute: "compressed into a (2D) parachute shape"); in the
# wide part after the exit the same bent symmetric classes are the **cup** (a bowl; the text does
# not define it further), and the **biconcave disc** is the class disc whose thickness profile
# across the disc (`rbc_fem.membrane.rest_shape3d.shape_measures`, the profile of §4.1's Fig. 4.4)
# has its largest thickness within 10 % of the rest shape's (2.44 µm at level 2) and a dimple
# thinner than 0.6 of it (rest: 0.98 µm, 0.40) (`rbc_fem.analysis.shapes3d.is_biconcave_disc`, the
# rule the §4.2.3 demo shares). Until 2026-12-21 the demo took the extent B along the short axis
# instead, which is the thickest point of the rim: at the dissertation profile's end B = 2.89 µm
# (+18 %), while the averaged profile's largest thickness is 2.62 µm (+7 %) and the dimple
# 0.87 µm. The cell's rim is thicker on one side (2.35-2.89 µm around it; the rest shape's is
# uniform): the table reports that range beside the assert, which judges the biconcave form.
#
# After the exit the measures are taken in the cell's principal frame
# (`rbc_fem.analysis.shapes3d.cell_frame_measures`: mirror planes through the short axis, the bend
# fitted along it): the squeeze in the gap turns the disc's axis from z towards y (at the
# dissertation profile it lies along y after the exit), and the channel frame's plane y = c_y then
# cuts a cup across its axis, reading it as a slipper (s_xz = 0.32 µm). Before the exit the
# channel's frame stays: in the gap the squeezed cell's principal axes reorder (L_z > L_y), and
# the channel's axes are the ones the text's "(2D) parachute" refers to.

# +
from rbc_fem.analysis.shapes3d import biconcave_measures, cell_frame_measures, channel_frame_measures, is_biconcave_disc
from rbc_fem.analysis.shapes3d import classify_shape as classify  # the rules above (one copy, in the library)
DISC_T_TOL = 0.10


def shape_measures(X_um, tri):
    """The channel-frame measures (`rbc_fem.analysis.shapes3d.channel_frame_measures`, the channel's
    axis at x = y = 0) and the node mean's z and the z extremes."""
    c = X_um.mean(axis=0)
    return {**channel_frame_measures(X_um, tri, (0.0, 0.0)), "z_c": float(c[2]),
            "z_min": float(X_um[:, 2].min()), "z_max": float(X_um[:, 2].max())}


# -

# ## The marked particle and the rotation
#
# As in `demos/ch4_2_3_go_and_stop.py`: the marked particle starts in the dimple on the
# downstream face; its place in the cell's frame is (ρ, z) with ρ its distance from the cell's
# short principal axis n (followed through the frames with a continuous sign) and z its height
# along it; d_dimple = √(ρ² + (|z| − z_0)²) is its distance to the nearer dimple place (both
# dimples are alike). The cell's turn after the exit: the angle turned by n from the first frame
# past z = 40 µm to the end, and the angle of the rigid rotation that best fits the nodes at the
# end onto their places at the exit (Kabsch, area-weighted).

# +
def short_axes(X, tri, marked):
    n = np.empty((X.shape[0], 3))
    for k, Xk in enumerate(X):
        c, _, V = principal_axes(Xk, tri)
        v = V[:, 2]
        ref = (Xk[marked] - c) if k == 0 else n[k - 1]
        n[k] = v if v @ ref >= 0 else -v
    return n


def body_place(X, tri, marked):
    n = short_axes(X, tri, marked)
    p = np.empty((X.shape[0], 3))
    for k, Xk in enumerate(X):
        w = node_areas(Xk, tri)
        p[k] = Xk[marked] - w @ Xk / w.sum()
    z = np.einsum("ij,ij->i", p, n)
    return np.linalg.norm(p - z[:, None] * n, axis=1), z, n


def best_rotation(X_from, X_to, w):
    P = X_from - w @ X_from / w.sum()
    Q = X_to - w @ X_to / w.sum()
    U, _, Vt = np.linalg.svd((P * w[:, None]).T @ Q)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T))])
    return Vt.T @ D @ U.T


def rotation_angle(R):
    return float(np.arccos(np.clip(0.5 * (np.trace(R) - 1.0), -1.0, 1.0)))
# -

# ## One case
#
# The legs' membrane frames (XDMF, `FRAMES_PER_CHUNK` per chunk) are joined; each frame gets its
# measures and class; the stages are the times at which the cell's front (largest z) enters the
# narrow part (z > 19.2 µm, where the gap is below 5.5 µm), its rear (smallest z) is in it, its
# rear is past z = 40 µm (out), the first bent symmetric frame after the exit (cup), and the first
# biconcave-disc frame after the cup.

# +
def membrane(leg):
    m = read_membrane(Path(leg.out) / "membrane.xdmf")
    with h5py.File(Path(leg.out) / "membrane.h5", "r") as h5:
        tri = np.asarray(h5["cells"][()], dtype=np.int64)
    return np.asarray(m.t), np.asarray(m.X), tri


def run_one(alpha, sub):
    P = PROFILE
    tag = f"alpha{alpha:g}"
    cpu0, wall0 = time.process_time(), time.perf_counter()
    common = {"cell": {"alpha": alpha}, "domain": {"h_um": SMOKE_H} if args.smoke else {}}
    legs, prev, t_end = [], None, 0.0
    while True:
        t_end += P["chunk"]
        n = round(P["chunk"] / P["dt_pass"])
        ov = {**common, "time": {"dt": P["dt_pass"], "t_end": t_end},
              "output": {"every": 1 if steps else max(1, n // FRAMES_PER_CHUNK), "xdmf": "membrane", "plots": False}}
        leg = run_case(SCENE, out / f"{tag}_pass{len(legs)}", profile=args.profile, steps=steps, comm=sub,
                       overrides=ov, continue_from=prev)
        legs.append(("pass", leg))
        prev = leg
        _, X, _ = membrane(leg)
        rear = float(X[-1][:, 2].min() * 1e6)
        if leg.summary["status"] != "completed" or steps or rear > Z_EXIT_UM or t_end >= P["passage"] - 1e-12:
            break
    if (P["relax"] > 0 or steps) and legs[-1][1].summary["status"] == "completed":
        span = P["relax"] if P["relax"] > 0 else 3 * P["dt_relax"]  # (smoke: 3 steps)
        n = round(span / P["dt_relax"])
        ov = {"cell": {"alpha": alpha, "k_V": K_V_RELAX}, "domain": common["domain"],
              "flow": {"u_max": RELAX_FACTOR * base["flow"]["u_max"]},
              "time": {"dt": P["dt_relax"], "t_end": legs[-1][1].summary["t_end_s"] + span},
              "output": {"every": 1 if steps else max(1, n // (3 * FRAMES_PER_CHUNK)), "xdmf": "membrane", "plots": False}}
        legs.append(("relax", run_case(SCENE, out / f"{tag}_relax", profile=args.profile, steps=steps, comm=sub,
                                       overrides=ov, continue_from=prev)))
    return analyse(alpha, legs, time.process_time() - cpu0, time.perf_counter() - wall0)


def analyse(alpha, legs, cpu_s, wall_s):
    parts = [membrane(leg) for _, leg in legs]
    tri = parts[0][2]
    t = np.concatenate([parts[0][0]] + [p[0][1:] for p in parts[1:]])
    X = np.concatenate([parts[0][1]] + [p[1][1:] for p in parts[1:]])
    kind = np.concatenate([[legs[0][0]] * len(parts[0][0])] + [[k] * (len(p[0]) - 1) for (k, _), p in zip(legs[1:], parts[1:])])
    marked = legs[0][1].summary["cell"]["marked_particle"]
    Xu = X * 1e6
    meas = [shape_measures(Xk, tri) for Xk in Xu]
    B = np.array([np.ptp((Xk - Xk.mean(axis=0)) @ principal_axes(Xk, tri)[2][:, 2]) for Xk in X]) * 1e6
    zmin, zmax = np.array([m["z_min"] for m in meas]), np.array([m["z_max"] for m in meas])
    inside = (zmin > Z_NARROW_UM) & (zmax < Z_EXIT_UM)
    out_ = zmin > Z_EXIT_UM
    # after the exit in the cell's frame (the disc may have turned), before it in the channel's
    own = [cell_frame_measures(Xk, tri, (0.0, 0.0)) if o else None for Xk, o in zip(Xu, out_)]
    cls = [classify(c if c is not None else m) for m, c in zip(meas, own)]
    depth = np.array([max(c["D_x"], c["D_y"]) if c is not None else np.nan for c in own])
    T = {k: biconcave_measures(Xu[k], tri) for k in np.flatnonzero(out_ | (np.arange(len(t)) == 0))
         if k == 0 or cls[k] == "disc"}      # thickness measures (µm) where out and flat

    def first(mask):
        i = np.flatnonzero(mask)
        return int(i[0]) if i.size else None

    i_front, i_in, i_out = first(zmax > Z_NARROW_UM), first(inside), first(out_)
    bent = np.isin(cls, ("parachute", "2D parachute"))
    i_cup = first(out_ & bent)
    disc = np.array([k in T and is_biconcave_disc(T[k], T[0], DISC_T_TOL) for k in range(len(t))])
    i_disc = first(out_ & disc & (np.arange(len(t)) > (i_cup if i_cup is not None else len(t))))
    narrow_classes = [cls[i] for i in np.flatnonzero(inside)]
    narrow = max(set(narrow_classes), key=narrow_classes.count) if narrow_classes else "not reached"
    rho, z, nax = body_place(X, tri, marked)
    d_dimple = np.hypot(rho, np.abs(z) - z[0]) * 1e6
    edge = float(np.mean(np.linalg.norm(X[0][tri] - X[0][np.roll(tri, 1, axis=1)], axis=2))) * 1e6
    turn_axis = turn_mat = float("nan")
    if i_out is not None and i_out < len(t) - 1:
        turn_axis = math.degrees(float(np.arccos(np.clip(nax[i_out] @ nax[-1], -1.0, 1.0))))
        turn_mat = math.degrees(rotation_angle(best_rotation(X[i_out], X[-1], node_areas(X[i_out], tri))))
    rows = [r for k, (_, leg) in enumerate(legs) for r in (leg.rows if k == 0 else leg.rows[1:])]
    tt = lambda i: float(t[i] * 1e3) if i is not None else float("nan")  # noqa: E731 (ms)
    a = {"alpha": alpha, "t": t.tolist(), "kind": list(kind), "classes": cls, "z_c": [m["z_c"] for m in meas],
         "t_front_ms": tt(i_front), "t_in_ms": tt(i_in), "t_out_ms": tt(i_out), "t_cup_ms": tt(i_cup),
         "t_disc_ms": tt(i_disc), "t_end_ms": float(t[-1] * 1e3), "narrow": narrow,
         "narrow_frames": len(narrow_classes), "narrow_share": (narrow_classes.count(narrow) / len(narrow_classes)
                                                               if narrow_classes else 0.0),
         "after_exit": cls[i_out:] if i_out is not None else [],
         "cup_depth_out": float(depth[i_out]) if i_out is not None else float("nan"),
         "cup_depth_end": float(depth[-1]), "channel_class_end": classify(meas[-1]),
         "z_end": meas[-1]["z_c"], "zmin_end": float(zmin[-1]), "zmax_end": float(zmax[-1]),
         "L_z_end": meas[-1]["L_z"], "class_end": cls[-1], "B_end": float(B[-1]), "B_rest": float(B[0]),
         "T_rest": [T[0][q] for q in ("max_thickness", "dimple_thickness", "rim_min", "rim_max")],
         "T_end": [T.get(len(t) - 1, {}).get(q, float("nan")) for q in ("max_thickness", "dimple_thickness", "rim_min", "rim_max")],
         "d_dimple_um": d_dimple.tolist(), "dd_out": float(d_dimple[i_out]) if i_out is not None else float("nan"),
         "dd_end": float(d_dimple[-1]), "dd_max": float(d_dimple.max()), "edge_um": edge,
         "turn_axis_deg": turn_axis, "turn_material_deg": turn_mat,
         "speed_mm_s": float((meas[-1]["z_c"] - meas[0]["z_c"]) / max(t[-1] * 1e3, 1e-30)),
         "volume": max(abs(r["volume_error"]) for r in rows), "area": max(abs(r["area_error"]) for r in rows),
         "local_area": max(abs(r["max_local_area_error"]) for r in rows),
         "status": " / ".join(leg.summary["status"] for _, leg in legs), "legs": len(legs),
         "steps": sum(leg.summary["steps"] for _, leg in legs),
         "ms_per_step": float(np.mean([leg.summary["ms_per_step"] for k, leg in legs if k == "pass"])),
         "peak_rss_mib": max(leg.summary["peak_rss_mib"] for _, leg in legs),
         "setup_s": legs[0][1].summary["setup_s"],
         "implicit": legs[0][1].summary["cell"].get("implicit", {}),
         "gmres": float(np.mean([r["gmres_iterations"] for r in rows[1:]])) if len(rows) > 1 else float("nan"),
         "wall_s": wall_s, "cpu_s": cpu_s, "marked": marked, "tri": tri,
         "snap": {name: (Xu[i] if i is not None else None, tt(i))
                  for name, i in (("start", 0), ("narrow", i_in), ("out", i_out), ("cup", i_cup),
                                  ("disc", i_disc), ("end", len(t) - 1))},
         "frames": Xu[::max(1, len(t) // 60)], "frame_t": t[::max(1, len(t) // 60)]}
    print(f"α = {alpha:g}: narrow part: {narrow} ({a['narrow_frames']} frames), in at {a['t_in_ms']:.1f} ms, out at "
          f"{a['t_out_ms']:.1f} ms, cup at {a['t_cup_ms']:.1f} ms, disc at {a['t_disc_ms']:.1f} ms; end "
          f"{a['t_end_ms']:.1f} ms at z = {a['z_end']:.2f} µm ({a['class_end']}); volume {a['volume']:.1e}, "
          f"{a['ms_per_step']:.0f} ms/step, {a['status']}, {wall_s:.0f} s wall, {cpu_s:.0f} s CPU (rank {comm.rank})",
          flush=True)
    return a


t_farm = time.perf_counter()
results = dict(zip(ALPHAS, run_cases(run_one, ALPHAS, comm)))
farm_wall = time.perf_counter() - t_farm
# -

# ## Pictures
#
# The cell at its stages (start, in the narrow part, out, cup, disc, end), side view from
# (10, 0, 0) µm (render3d's "yz": looking down −x, y across, the flow z up) and top view from
# (0, 10, 0) µm (the captions of Figs. 4.23-4.26; rendered as the "xz" view of the shape turned
# half a turn about z, which is the view from +y: x across, z up), the marked particle red; a movie of each α's
# passage from the side; the membranes' XDMF time series (membrane.xdmf in each leg's folder)
# open in ParaView. The panels are each zoomed on their own shape (not to one scale: the table has
# the lengths).

# +
pictures = []
if comm.rank == 0:
    try:
        from rbc_fem.io.render3d import render_membranes, write_membrane_movie

        half_turn = np.diag([-1.0, -1.0, 1.0])
        for al, a in results.items():
            stages = [(k, v) for k, v in a["snap"].items() if v[0] is not None]
            shapes, titles, views = [], [], []
            for view, R in (("yz", np.eye(3)), ("xz", half_turn)):
                for k, (Xs, ts) in stages:
                    shapes.append((Xs @ R.T * 1e-6, a["tri"]))
                    views.append(view)
                    titles.append(f"a={al:g} {k} t={ts:.1f} ms ({'side (10,0,0)' if view == 'yz' else 'top (0,10,0)'})")
            p = render_membranes(shapes, out / f"stages_alpha{al:g}.png", marked=a["marked"], views=views,
                                 titles=titles, grid=(2, len(stages)), panel_size=(300, 260))
            pictures.append(p.name)
            m = write_membrane_movie(np.asarray(a["frames"]) * 1e-6, a["tri"], out / f"movie_alpha{al:g}.gif",
                                     marked=a["marked"], view="yz", fps=8,
                                     titles=[f"alpha = {al:g}, t = {tk * 1e3:.1f} ms" for tk in a["frame_t"]])
            pictures.append(m.name)
    except ImportError as exc:  # pyvista missing: the tables still come
        print(f"no pictures: {exc}")
# -

# ## Results beside the dissertation's

# +
reported = {0.0: "(2D) parachute in the narrow part; cup by 137.2 ms, kept ~200 ms; then a biconcave disc, "
                 "no dimple back to dimple, no turn (Figs. 4.23-4.24)",
            0.3: "slipper (tank-treading) in the narrow part; cup by 115.4 ms; biconcave disc, then dimple back "
                 "to dimple; keeps rotating (Figs. 4.25-4.26)"}
header = ["α", "narrow part: class (share of frames)", "front in / whole cell in / out (ms)", "cup from (ms)",
          "biconcave disc from (ms)", "end: t (ms), z_c (µm), class", "cup depth: out / end (µm)",
          "extent B along the short axis: rest / end (µm)", "largest, dimple thickness, rim range: rest / end (µm)",
          "cell speed (mm/s)",
          "d_dimple: out / end (µm)", "turn after the exit: axis / material (deg)", "max volume / area / local err",
          "steps (legs)", "status", "ms/step", "peak RSS MiB", "wall / CPU s", "dissertation (§4.5)"]
table = []
for al, a in results.items():
    table.append([al, f"{a['narrow']} ({a['narrow_share']:.0%} of {a['narrow_frames']})",
                  f"{a['t_front_ms']:.1f} / {a['t_in_ms']:.1f} / {a['t_out_ms']:.1f}", f"{a['t_cup_ms']:.1f}",
                  f"{a['t_disc_ms']:.1f}", f"{a['t_end_ms']:.1f}, {a['z_end']:.2f}, {a['class_end']}",
                  f"{a['cup_depth_out']:.2f} / {a['cup_depth_end']:.2f}", f"{a['B_rest']:.2f} / {a['B_end']:.2f}",
                  "{:.2f}, {:.2f}, {:.2f}-{:.2f} / {:.2f}, {:.2f}, {:.2f}-{:.2f}".format(*a["T_rest"], *a["T_end"]),
                  f"{a['speed_mm_s']:.3f}", f"{a['dd_out']:.2f} / {a['dd_end']:.2f}",
                  f"{a['turn_axis_deg']:.1f} / {a['turn_material_deg']:.1f}",
                  f"{a['volume']:.1e} / {a['area']:.1e} / {a['local_area']:.1e}", f"{a['steps']} ({a['legs']})",
                  a["status"], round(a["ms_per_step"]), round(a["peak_rss_mib"]), f"{a['wall_s']:.0f} / {a['cpu_s']:.0f}",
                  reported[al]])
r = results
a0 = next(iter(r.values()))
impl = a0["implicit"]


def verdict(ok):
    return "(smoke run)" if steps else ("reproduced" if ok else "NOT reproduced")


def reached(a, key):
    return math.isfinite(a[key])


checks = [("every leg ran to its end (no guard stop)", all(set(a["status"].split(" / ")) == {"completed"} for a in r.values())),
          ("the cell reached the narrow part (its whole body past z = 19.2 µm) at every α",
           all(reached(a, "t_in_ms") for a in r.values()))]
if 0.0 in r:
    checks.append(("α = 0: a (2D) parachute in the narrow part (most of its frames there)",
                   r[0.0]["narrow"] in ("parachute", "2D parachute")))
if 0.3 in r:
    checks.append(("α = 0.3: a slipper in the narrow part (most of its frames there)", r[0.3]["narrow"] == "slipper"))
if PROFILE["relax"] > 0:
    checks += [("the cell left the narrow part and became a cup (bent, symmetric) after the exit at every α",
                all(reached(a, "t_cup_ms") for a in r.values())),
               ("then a biconcave disc at every α", all(reached(a, "t_disc_ms") for a in r.values()))]
    if 0.0 in r:
        checks.append(("α = 0: no dimple back to dimple (d_dimple at the end > 2 edges) and no turn (< 10°) after the exit",
                       r[0.0]["dd_end"] > 2 * r[0.0]["edge_um"] and r[0.0]["turn_axis_deg"] < 10.0))
    if 0.3 in r:
        checks.append(("α = 0.3: back at a dimple at the end (d_dimple < half an edge), and the cell turned (> 10°)",
                       r[0.3]["dd_end"] < 0.5 * r[0.3]["edge_um"] and r[0.3]["turn_axis_deg"] > 10.0))
pm = SMOKE_H if args.smoke else base["domain"]["h_um"]
cfg = (f"Profile `{args.profile}`{' (smoke: 3 steps per leg at h = %g µm, no physics asserted)' % SMOKE_H if steps else ''}: "
       f"channel (−5, 5) × (−5, 5) × (0, 50) µm, periodic along z, the blockage (4.4) as DLM point constraints "
       f"(layout '{base['numerics']['dlm_layout']}'), h = {pm:.4g} µm, level {base['cell']['level']}, the cell vertical at z = "
       f"{base['cell']['center_um'][2]:g} µm, semi-implicit coupling on the monolithic Stokes step ("
       f"{impl.get('route') or impl.get('solve')}; preconditioner {impl.get('preconditioner')}); passage: G = "
       f"{G:.4g} Pa/m, Δt = {PROFILE['dt_pass']:g} s, k_V = {base['cell']['k_V']:g} N/m², chunks of "
       f"{PROFILE['chunk'] * 1e3:g} ms up to {PROFILE['passage'] * 1e3:g} ms; relaxation: "
       + (f"{RELAX_FACTOR:g} G, Δt = {PROFILE['dt_relax']:g} s, k_V = {K_V_RELAX:g}, {PROFILE['relax'] * 1e3:g} ms"
          if PROFILE["relax"] > 0 else "not in this profile")
       + f". The flow at G without the cell (steady Stokes with the multipliers, h = {FLOW['h_um']:g} µm): u_max "
       f"{FLOW['u_max_wide'] * 1e3:.3f} mm/s at z = 5 µm (wide part), {FLOW['u_max_throat'] * 1e3:.3f} mm/s at z = 30 "
       f"µm (throat); flux {FLOW['flux_throat']:.4e} m³/s. Farm wall time {farm_wall:.0f} s on {comm.size} rank(s).")
text = "\n".join([
    "# §4.5 The cell through the constricted micro-channel (demos/ch4_5_constriction.py)", "", cfg, "",
    markdown_table(header, table), "",
    "Stages: front in = the largest node z past 19.2 µm (the gap below 5.5 µm); whole cell in = the smallest node z "
    "past 19.2 µm and the largest below 40 µm; out = the smallest node z past 40 µm; cup = the first bent symmetric "
    "frame (parachute or 2D parachute class) after the exit; disc = the first frame after the cup of class disc whose "
    f"largest thickness is within {DISC_T_TOL:.0%} of the rest shape's and whose dimple is thinner than 0.6 of it "
    "(the thickness profile across the disc averaged over azimuths, `rbc_fem.analysis.shapes3d.is_biconcave_disc`); "
    "rim range: the thinnest and the thickest of 8 azimuthal sectors of the rim (reported, not asserted). Classes after the exit in the cell's principal frame (its disc "
    "may have turned), before it in the channel's; cup depth = the larger bend depth in the cell's frame. The class of the narrow part is the commonest class among the "
    "frames with the whole cell in it. d_dimple: the marked particle's distance to the nearer dimple place in the "
    f"cell's frame (level-{base['cell']['level']} edge {a0['edge_um']:.2f} µm). Errors: the largest relative change over the legs.", "",
    "The dissertation's outcome (§4.5), asserted, and this run:", "",
    *[f"- {c}: {verdict(ok)}" for c, ok in checks], "",
    "Pictures: " + ", ".join(pictures) + " (stages_alpha*.png: side view from (10, 0, 0) and top view from (0, 10, 0) "
    "at the stages, marked particle red; movie_alpha*.gif: the side view through the legs); per-leg membrane.xdmf for "
    "ParaView.",
])
KEY = ("t_front_ms", "t_in_ms", "t_out_ms", "t_cup_ms", "t_disc_ms", "t_end_ms", "narrow", "narrow_share", "z_end",
       "L_z_end", "class_end", "channel_class_end", "cup_depth_out", "cup_depth_end", "B_end", "B_rest", "T_end", "T_rest", "speed_mm_s", "dd_end", "turn_axis_deg", "volume", "area", "local_area", "steps",
       "ms_per_step", "peak_rss_mib")
numbers = {f"alpha{al:g}": {k: a[k] for k in KEY} for al, a in results.items()}
numbers["flow"] = FLOW
numbers["G"] = G
write_results("ch4_5_constriction", text, out, args.record, numbers=numbers)
# -

# ## The dissertation's outcome, asserted

# +
if not steps:
    failed = [c for c, ok in checks if not ok]
    assert not failed, failed
    if comm.rank == 0:
        print("§4.5 outcome reproduced for the stages this profile runs")
# -
