# # §4.4 The 3D cell in Poiseuille flow along a rectangular duct (Figures 4.17-4.21)
#
# The cell of §4.1 (level 2) in the duct 20 µm × H × 40 µm, H = 10, 15, 20 µm, periodic along
# the flow (z) and with no-slip walls on the four other faces ((2.14)-(2.16)), the fluid at rest
# at t = 0 and driven for t > 0 by a pressure gradient along z, one of the five of the text
# ("1, 2.5, 5, 7.5, 10 × 10⁻⁷ N per unit volume"). The cell starts at the duct's centre,
# vertical (its axis along the flow: the disc fills the cross-section), or tilted about x
# (Fig. 4.18). The dissertation reports
#
# 1. α = 0 (Fig. 4.17): a parachute at every gradient in the widest duct (H = 20); narrower
#    ducts give "2D parachutes" (bent across the height only, like Chapter 3's 2D parachutes);
#    the faster the flow, the deeper the parachute and the shorter the cell along the flow;
# 2. the equilibrium shape does not depend on the initial inclination: a tilted cell (H = 10,
#    Fig. 4.18) becomes a slipper quickly, then slowly the symmetric (2D) parachute;
# 3. α = 0.1 (Figs. 4.19, 4.20): in the narrow duct a slipper at the lower gradients (after a
#    transient parachute), a 2D parachute at the higher ones; in the widest duct at the two
#    lowest gradients the shape is not symmetric about the yz-plane (Fig. 4.21).
#
# The scene is `rbc_fem/scenes/ch4_4_duct_poiseuille.toml`; this script runs one case per
# (H, gradient, α, inclination) through `overrides`, farmed over the ranks (`rbc_fem.runs.run_cases`).
#
# `python demos/ch4_4_duct_poiseuille.py [--profile quick|dissertation] [--case TAG ...] [--smoke] [--out DIR] [--record]`
# (`--case TAG`, repeatable: only the profile's cases of these tags, e.g. `H10_g1e-07_a0`; an
# unknown tag stops the demo with the list of the profile's tags, before anything is built)

# +
import json
import math
import argparse
import os
import sys
import time
from pathlib import Path

import h5py
import numpy as np

from rbc_fem._dolfinx import MPI
from rbc_fem.effects import imposed_flow, scene_geometry
from rbc_fem.io.membrane_xdmf import read_membrane
from rbc_fem.runs import RunResult, demo_arguments, markdown_table, read_rows, run_case, run_cases, select_cases, write_results
from rbc_fem.scene import load_scene

_case_parser = argparse.ArgumentParser(add_help=False)
_case_parser.add_argument("--case", action="append", default=[], metavar="TAG",
                          help="run only this case (repeatable; an unknown tag lists the accepted ones)")
_case_args, sys.argv[1:] = _case_parser.parse_known_args(sys.argv[1:])
args = demo_arguments("§4.4 the 3D cell in rectangular-duct Poiseuille flow", "output/ch4_4_duct_poiseuille", parents=[_case_parser])
comm = MPI.COMM_WORLD
SCENE = "ch4_4_duct_poiseuille"
out = Path(args.out)
base = load_scene(SCENE, profile=args.profile)
# -

# ## The pressure gradients in SI, from the text's Reynolds and capillary numbers
#
# The text defines Re = ρ H U_max / μ (U_max the centre speed without the cell) and
# Ca = μ U_ave / G_s (G_s = (√3/4) k_l = 3.25e-6 N/m) and quotes both for every (H, gradient).
# With ρ = 1000 kg/m³, μ = 1.2e-3 Pa·s, each Re gives U_max, and the duct's series
# (`rbc_fem.fluid.exact.duct_poiseuille`, u_max = k G / μ with k the centre value of the
# 20 µm × H section) gives the gradient: **G = 1e12 × the quoted number, in Pa/m**, for all 15
# (H, gradient) pairs to 0.2 % (the quoted Re are rounded to 3-4 digits), i.e. the text's
# "1e-7 N per unit volume" is 1e5 Pa/m, 1e-7 N per (100 µm)³ = 1e-12 m³. The quoted Ca are
# those of U_ave = U_max / 2 exactly (ratios 0.4991-0.5004), not of the duct's true mean
# (0.477 U_max at H = 20, 0.481 at 15, 0.502 at 10): the text's Ca is μ U_max / (2 G_s). The
# table of results lists both, ours computed the same way. (`_mapping()` below recomputes the
# table; the demo asserts it.)

# +
MU, RHO = base["fluid"]["mu"], base["fluid"]["rho"]
G_S = math.sqrt(3.0) / 4.0 * base["cell"]["k_l"]
TEXT_GRADIENTS = (1e-7, 2.5e-7, 5e-7, 7.5e-7, 1e-6)       # "N per unit volume" (§4.4)
SI_PER_TEXT = 1e12                                         # Pa/m per the text's unit
TEXT_RE = {20: (0.0409, 0.1023, 0.2046, 0.3068, 0.4092), 15: (0.0220, 0.0549, 0.1098, 0.1647, 0.2196),
           10: (0.0079, 0.0198, 0.0395, 0.0593, 0.0791)}
TEXT_CA = {20: (0.4536, 1.1339, 2.2679, 3.4018, 4.5358), 15: (0.3246, 0.8114, 1.6229, 2.4343, 3.2458),
           10: (0.1753, 0.4382, 0.8764, 1.3146, 1.7527)}


def case_overrides(H, gradient, alpha, tilt_deg):
    """The scene overrides of one case: the duct's height, the gradient in Pa/m, α, the axis."""
    t = math.radians(tilt_deg)
    return {"domain": {"size_um": [20.0, float(H), 40.0]},
            "flow": {"pressure_gradient": gradient * SI_PER_TEXT},
            "cell": {"alpha": alpha, "center_um": [10.0, H / 2.0, 20.0],
                     "axis": [0.0, math.sin(t), math.cos(t)]}}


def _mapping():
    """(H, text gradient) -> (G Pa/m, u_max, Re, Ca = μ u_max/(2 G_s), Ca of the true mean, the text's Re, Ca)."""
    table = {}
    for H in (10, 15, 20):
        for i, g in enumerate(TEXT_GRADIENTS):
            sc = load_scene(SCENE, profile=args.profile, overrides=case_overrides(H, g, 0.0, 0.0))
            f, geo = imposed_flow(sc), scene_geometry(sc)
            mean = geo.mean_velocity_of(f.pressure_gradient, MU)
            table[(H, g)] = dict(G=f.pressure_gradient, u_max=f.u_max, re=RHO * H * 1e-6 * f.u_max / MU,
                                 ca=MU * f.u_max / (2 * G_S), ca_mean=MU * mean / G_S,
                                 text_re=TEXT_RE[H][i], text_ca=TEXT_CA[H][i])
    return table


MAPPING = _mapping()
worst_re = max(abs(m["re"] / m["text_re"] - 1) for m in MAPPING.values())
worst_ca = max(abs(m["ca"] / m["text_ca"] - 1) for m in MAPPING.values())
assert worst_re < 3e-3 and worst_ca < 3e-3, (worst_re, worst_ca)
# -

# ## The cases
#
# * dissertation profile: h = 5/16 µm (§4.4 gives none; §4.2.3 and §4.3 use 5/16), H = 10, 15,
#   20 µm × the five gradients × α = 0, 0.1, vertical, and the tilted case of Fig. 4.18 (H = 10,
#   1e-7, α = 0, 45°): 31 cases of SPAN_DISSERTATION = 40 ms each (the text gives no span; 40 ms
#   carry the slowest cell, H = 10 at 1e-7, about 30 µm down the duct, many capillary times
#   μa/G_s = 1.0 ms);
# * quick profile: h = 1/2 µm, H = 10 µm (the narrow duct of Figs. 4.18-4.19, where α matters):
#   the lowest and the highest gradient (1e-7, 1e-6) at α = 0, the lowest at α = 0.1, and the
#   tilted case; and the square duct H = 20 µm at 1e-7, α = 0 (the parachute): 5 cases of 20 ms
#   (5 ms until 2026-12-21, when the scene's Δt was 2e-5 s);
# * `--smoke`: the quick cases at h = 1 µm, 3 steps each (the code path; no physics asserted).
#
# Both profiles: the semi-implicit coupling (monolithic unsteady-Stokes step; in 3D the Krylov
# route preconditioned by the tabulated lattice mobility: `rbc_fem.ib.mobility_table`, whose
# class budget along the two wall axes is coarser in a duct) at the scene's Δt = 1e-4 s and the
# volume penalty k_V = 5000 N/m² instead of 50 (2.21), as the §4.2.2 scene: with 50 the 3D cell
# loses volume to the lattice at ~5e-3 per strain unit. The volume and global area are in the
# coupling's K (`cell.implicit_terms = "all"`); explicit, k_V = 5000 would need Δt ≤ 2e-5 s, the
# scene's Δt until 2026-12-21. The dissertation's own scheme is explicit at Δt = 1e-7 s.

# +
SPAN_DISSERTATION, SPAN_QUICK = 0.04, 0.02
TILT_DEG = 45.0
if args.profile == "dissertation":
    CASES = [(H, g, a, 0.0) for a in (0.0, 0.1) for H in (10, 15, 20) for g in TEXT_GRADIENTS]
    CASES.append((10, 1e-7, 0.0, TILT_DEG))
    SPAN = SPAN_DISSERTATION
else:
    CASES = [(10, 1e-7, 0.0, 0.0), (10, 1e-6, 0.0, 0.0), (10, 1e-7, 0.1, 0.0), (10, 1e-7, 0.0, TILT_DEG),
             (20, 1e-7, 0.0, 0.0)]
    SPAN = SPAN_QUICK
def tag_of(case):
    H, g, a, tilt = case
    return f"H{H}_g{g:.2g}_a{a:g}" + (f"_tilt{tilt:g}" if tilt else "")


CASES = select_cases(CASES, _case_args.case, tag_of, f"the {args.profile} profile")  # --case TAG ...
steps = 3 if args.smoke else None
if args.profile == "dissertation" and comm.rank == 0 and not args.smoke:
    # measured by a timed start (docs/results/ch4_4_duct_poiseuille.md): H = 10 at h = 5/16 µm sets up in
    # 126 s CPU (the first step included) and steps at 0.21-0.30 s CPU; H = 15 and 20 do not run (below)
    print("dissertation profile: about 12-20 min CPU per H = 10 case (2000 steps), 6.2 GiB per rank; the "
          "H = 15 and 20 µm cases stop at their first fluid solve on this code (the slab solver declines "
          "their cross-sections, MUMPS cannot factor 1.6 M unknowns): see docs/results/ch4_4_duct_poiseuille.md",
          flush=True)
#: CH4_4_REANALYSE=DIR: analyse the case folders of an earlier run in DIR again (same profile), run nothing
REANALYSE = os.environ.get("CH4_4_REANALYSE")
FRAMES = 40                 # membrane frames written per case (XDMF)
STEADY_FROM = 0.8           # shape measures averaged over the last 20 % of the frames
# -

# ## Classifying the shape
#
# From the membrane's nodes X (and its triangles), in the frame of the node mean c:
#
# * **mirror distance** about a plane through c: s = the rms distance from the reflected nodes
#   to the membrane itself (VTK's implicit distance to the triangulation). s_yz about the plane
#   x = c_x (parallel to the yz-plane: the text's "symmetry about the yz-plane"), s_xz about
#   y = c_y (parallel to the xz-plane: the height's mid-plane for a centred cell). The level-2
#   rest shape gives s = 0.035 µm (its 194 nodes are not mirror symmetric); the 45°-tilted disc
#   s_xz = 1.43 µm; the symmetric 2D parachutes of the quick runs up to 0.19 µm (the coarse mesh's
#   own asymmetry grows as it bends);
# * the **volume asymmetry** A = |S Δ S'| / (2 |S|) (S the enclosed volume, S' its reflection;
#   0: symmetric, 1: disjoint; Chapter 3's 2D measure, §3.5) on a raster of 32³ points symmetric
#   about the plane (inside by casting each raster column through the triangulation), A_yz and
#   A_xz; reported, not used to classify: a 2.5 µm thin shell doubles a small displacement's
#   share of its volume (rest shape 0.008, the symmetric quick-run parachutes up to 0.10);
# * the centre's offset from the duct's axis, d_x = c_x − 10 µm, d_y = c_y − H/2;
# * the extents: L_z along the flow (the text's "length of the cell, the distance from highest to
#   lowest positions"), L_x across the width, L_y across the height;
# * the bends: a least-squares fit z − c_z = z₀ + p (x − c_x)² + q (y − c_y)² over the nodes, and
#   the depths D_x = −p (L_x/2)², D_y = −q (L_y/2)² (> 0: the rim lags behind the centre, as a
#   parachute's).
#
# **Slipper** if s_yz or s_xz > 0.28 µm (0.1 a, a = 2.8 µm) or |d| > 0.25 µm (§3.5's offset
# threshold); else **disc** if both
# depths are below 0.25 µm (no parachute formed); else **parachute** if the smaller depth is at
# least half the larger (bent alike across width and height), **2D parachute** otherwise (bent
# across one side only).

# +
from rbc_fem.analysis.shapes3d import channel_frame_measures  # the measures above (one copy, in the library)
from rbc_fem.analysis.shapes3d import classify_shape as classify  # the rules above


def inside_raster(X, tri, g):
    """Inside-ness of the raster g = (gx, gy, gz) (its points' coordinates along each axis) for
    the closed triangulation (X, tri): each column (x, y) is cast along z through the triangles'
    projections (barycentric coordinates, vectorised over columns × triangles), and a point is
    inside where an odd number of crossings lies below it. Returns a (nx, ny, nz) bool array."""
    gx, gy, gz = g
    P = np.stack(np.meshgrid(gx, gy, indexing="ij"), axis=-1).reshape(-1, 2)
    A, B, C = X[tri[:, 0]], X[tri[:, 1]], X[tri[:, 2]]
    e1, e2 = (B - A)[:, :2], (C - A)[:, :2]
    det = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    ok = np.abs(det) > 1e-300
    r = P[:, None, :] - A[None, :, :2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = (r[..., 0] * e2[:, 1] - r[..., 1] * e2[:, 0]) / det
        v = (e1[:, 0] * r[..., 1] - e1[:, 1] * r[..., 0]) / det
    hit = ok & (u >= 0) & (v >= 0) & (u + v < 1)
    z = np.where(hit, A[:, 2] + u * (B - A)[:, 2] + v * (C - A)[:, 2], np.inf)
    below = (z[:, :, None] < gz[None, None, :]).sum(axis=1)
    return (below % 2 == 1).reshape(len(gx), len(gy), len(gz))


def mirror_asymmetry(X, tri, axis, n=32):
    """A = |S Δ S'| / (2|S|) about the plane through the node mean normal to ``axis``."""
    c = X.mean(axis=0)
    r = np.abs(X - c).max(axis=0) * 1.05
    # (the raster is offset by an irrational fraction of its step so that no column meets an edge)
    g = [c[k] + np.linspace(-r[k], r[k], n) + (0 if k == axis else r[k] * 0.0123 * math.sqrt(2) / n)
         for k in range(3)]
    M = X.copy()
    M[:, axis] = 2 * c[axis] - X[:, axis]
    a, b = inside_raster(X, tri, g), inside_raster(M, tri, g)
    return float((a ^ b).sum() / max(a.sum() + b.sum(), 1))


def shape_measures(X_um, tri, H):
    """The measures above for one frame, X in µm (`rbc_fem.analysis.shapes3d.channel_frame_measures`
    and the volume asymmetries)."""
    return {"A_yz": mirror_asymmetry(X_um, tri, 0), "A_xz": mirror_asymmetry(X_um, tri, 1),
            **channel_frame_measures(X_um, tri, (10.0, H / 2.0))}


def self_check(X_rest_um, tri):
    """The classifier on constructed shapes from the rest shape (axis along z): the rest shape
    (disc), bent alike across x and y (parachute), across y only (2D parachute), and bent across y
    about an off-centre line (slipper). Returns {name: (class, measures)}."""
    X = X_rest_um - X_rest_um.mean(axis=0)
    shapes = {"disc": X}
    r2x, r2y = X[:, 0] ** 2, X[:, 1] ** 2
    shapes["parachute"] = X + np.column_stack([0 * r2x, 0 * r2x, -0.1 * (r2x + r2y)])
    shapes["2D parachute"] = X + np.column_stack([0 * r2x, 0 * r2x, -0.1 * r2y])
    shapes["slipper"] = X + np.column_stack([0 * r2x, 0 * r2x, -0.1 * (X[:, 1] - 2.0) ** 2])
    res = {}
    for name, Y in shapes.items():
        m = shape_measures(Y + np.array([10.0, 5.0, 20.0]), tri, 10.0)
        res[name] = (classify(m), m)
    return res
# -

# ## One case
#
# The cell's frames come from its membrane XDMF (FRAMES per case); the measures are averaged
# over the last 20 % of them, the class is that of the averaged measures and, for the record,
# of the final frame.

# The time step: the scene's Δt = 1e-4 s, or less where the flow carries the cell more than
# STEP_TRAVEL_UM per step (the fast cases: at 1e-4 s the H = 10 µm, 1e-6 cell would move 0.8 µm, a
# lattice cell of the smoke run, per step, and its local areas left the 2 % bound in the first step):
# H = 10 µm, 1e-6: 2.5e-5 s (the scene's 2e-5 s until 2026-12-21 moved it 0.16 µm); H = 20 µm,
# 1e-7: 9.8e-5 s.

# +
STEP_TRAVEL_UM = 0.2


def case_time_step(H, g):
    return min(base["time"]["dt"], STEP_TRAVEL_UM * 1e-6 / MAPPING[(H, g)]["u_max"])


def run_one(case, sub):
    H, g, alpha, tilt = case
    tag = tag_of(case)
    ov = case_overrides(H, g, alpha, tilt)
    dt = case_time_step(H, g)
    n_steps = steps if steps else round(SPAN / dt)
    ov["time"] = {"dt": dt, "t_end": n_steps * dt}
    ov["output"] = {"every": 1 if steps else max(1, n_steps // FRAMES), "xdmf": "membrane", "plots": False}
    if args.smoke:
        ov["domain"]["h_um"] = 1.0
    cpu0, wall0 = time.process_time(), time.perf_counter()
    if REANALYSE:  # a previous run's case folder: its outputs analysed again, nothing run
        old = Path(REANALYSE) / tag
        summary = json.loads((old / "summary.json").read_text())
        r = RunResult(None, summary, read_rows(old / "diagnostics.csv"), old)
        times = json.loads((old / "case.json").read_text()) if (old / "case.json").is_file() else {}
    else:
        r = run_case(SCENE, out / tag, profile=args.profile, steps=steps, comm=sub, overrides=ov)
        times = {}
    m = read_membrane(r.out / "membrane.xdmf")
    with h5py.File(r.out / "membrane.h5", "r") as h5:
        tri = np.asarray(h5["cells"][()], dtype=np.int64)
    frames = np.asarray(m.X) * 1e6
    k0 = min(int(STEADY_FROM * (len(frames) - 1)), len(frames) - 1)
    per = [shape_measures(X, tri, H) for X in frames[k0:]]
    mean = {k: float(np.mean([q[k] for q in per])) for k in per[0]}
    first = shape_measures(frames[0], tri, H)
    rows = r.rows
    a = {"H": H, "g": g, "alpha": alpha, "tilt": tilt, **mean, "shape": classify(mean),
         "shape_final": classify(per[-1]), "shape_initial": classify(first), "s_initial": max(first["s_yz"], first["s_xz"]),
         "L_z_initial": first["L_z"],
         "u_cell": float((rows[-1]["zc_um"] - rows[0]["zc_um"]) * 1e-6 / max(rows[-1]["t_s"], 1e-30)),
         "volume": max(abs(q["volume_error"]) for q in rows), "area": max(abs(q["area_error"]) for q in rows),
         "local_area": max(abs(q["max_local_area_error"]) for q in rows),
         "gmres": float(np.mean([q["gmres_iterations"] for q in rows[1:]])) if len(rows) > 1 else float("nan"),
         "status": r.summary["status"], "t_end": float(rows[-1]["t_s"]), "steps": r.summary["steps"],
         "setup_s": r.summary["setup_s"], "ms_per_step": r.summary["ms_per_step"], "dt": r.summary["dt_s"],
         "peak_rss_mib": r.summary["peak_rss_mib"], "re_run": r.summary["flow"]["reynolds"],
         "wall_s": time.perf_counter() - wall0, "cpu_s": time.process_time() - cpu0,
         "out": str(r.out), "marked": r.summary["cell"]["marked_particle"],
         "guard": (r.summary.get("guard") or {}).get("message", "")}
    if REANALYSE:  # the run's own times (CPU: where the run recorded it in case.json)
        a["wall_s"], a["cpu_s"] = times.get("wall_s", r.summary["wall_s"]), times.get("cpu_s", float("nan"))
    else:
        (r.out / "case.json").write_text(json.dumps({"wall_s": a["wall_s"], "cpu_s": a["cpu_s"]}))
    print(f"{tag}: {a['shape']} (final frame {a['shape_final']}), s_yz = {a['s_yz']:.3f} s_xz = {a['s_xz']:.3f} µm, "
          f"d = ({a['d_x']:+.2f}, {a['d_y']:+.2f}) µm, L = ({a['L_x']:.2f}, {a['L_y']:.2f}, {a['L_z']:.2f}) µm, "
          f"D = ({a['D_x']:.2f}, {a['D_y']:.2f}) µm, t = {a['t_end'] * 1e3:.2f} ms, volume {a['volume']:.1e}, "
          f"{a['ms_per_step']:.0f} ms/step, {a['wall_s']:.0f} s wall, {a['cpu_s']:.0f} s CPU (rank {comm.rank})",
          flush=True)
    return a


t_farm = time.perf_counter()
results = dict(zip(CASES, run_cases(run_one, CASES, comm)))
farm_wall = time.perf_counter() - t_farm
# -

# ## Pictures
#
# The final shape of each case seen along x (the yz-plane: flow to the right, height up; the
# text's observer at (10 µm, 0, 0)), along the flow (the cross-section) and isometrically, the
# marked particle (initially at the dimple on the downstream side) as a red sphere; a movie of
# the tilted case (the motion from slipper towards the symmetric shape is the point of Fig. 4.18);
# the membranes' XDMF time series (membrane.xdmf in each case's folder) open in ParaView.

# +
def frames_of(a):
    m = read_membrane(Path(a["out"]) / "membrane.xdmf")
    with h5py.File(Path(a["out"]) / "membrane.h5", "r") as h5:
        tri = np.asarray(h5["cells"][()], dtype=np.int64)
    return np.asarray(m.X), np.asarray(m.t), tri


pictures = []
if comm.rank == 0:
    try:
        from rbc_fem.io.render3d import render_membranes, write_membrane_movie

        shapes, marks, views, titles = [], [], [], []
        for case, a in results.items():
            F, _, tri = frames_of(a)
            for v in ("yz", "xy", "iso"):
                shapes.append((F[-1], tri))
                marks.append(a["marked"])
                views.append(v)
                titles.append(f"{tag_of(case)}: {a['shape']} ({v})")
        p = render_membranes(shapes, out / "shapes.png", marked=marks, views=views, titles=titles,
                             grid=(len(results), 3), panel_size=(340, 280))
        pictures.append(p.name)
        for case, a in results.items():
            if case[3]:
                F, t, tri = frames_of(a)
                mv = write_membrane_movie(F, tri, out / f"{tag_of(case)}.gif", marked=a["marked"], view="yz",
                                          titles=[f"t = {1e3 * s:.2f} ms" for s in t], fps=8)
                pictures.append(mv.name)
    except ImportError as exc:  # pyvista missing: the tables still come
        print(f"no pictures: {exc}")
# -

# ## Results beside the dissertation's

# +
def dissertation_shape(H, g, alpha, tilt):
    """What §4.4's text says of the case (the figures' shapes are not in the text for every case)."""
    if alpha == 0:
        if tilt:
            return "slipper first, then the symmetric 2D parachute (Fig. 4.18)"
        return "parachute (Fig. 4.17)" if H == 20 else "2D parachute (Fig. 4.17)" if H == 10 else \
            "between: 'more 2D like' as H narrows (Fig. 4.17)"
    if H == 10:
        return "slipper (Fig. 4.19)" if g <= 2.5e-7 else "2D parachute ('at higher gradients')"
    if H == 20 and g <= 2.5e-7:
        return "not symmetric about the yz-plane (Fig. 4.21)"
    return "figure only (Fig. 4.20)"


header = ["H (µm)", "∇p (text)", "G (Pa/m)", "α", "tilt (°)", "Re", "Ca (text's: U_max/2)", "dissertation (text)",
          "ours: shape (final frame)", "s_yz, s_xz (µm)", "A_yz, A_xz", "d_x, d_y (µm)", "L_z (µm)", "L_x, L_y (µm)", "D_x, D_y (µm)",
          "cell speed (mm/s)", "t (ms)", "Δt (s)", "status", "max vol / area / local err", "GMRES its", "ms/step",
          "wall / CPU s"]
rows = []
for case, a in results.items():
    H, g, alpha, tilt = case
    mp = MAPPING[(H, g)]
    rows.append([H, f"{g:.2g}", f"{mp['G']:.3g}", alpha, tilt, f"{mp['re']:.4f} ({mp['text_re']})",
                 f"{mp['ca']:.4f} ({mp['text_ca']})", dissertation_shape(*case),
                 f"{a['shape']} ({a['shape_final']})", f"{a['s_yz']:.3f}, {a['s_xz']:.3f}", f"{a['A_yz']:.3f}, {a['A_xz']:.3f}",
                 f"{a['d_x']:+.2f}, {a['d_y']:+.2f}", round(a["L_z"], 2), f"{a['L_x']:.2f}, {a['L_y']:.2f}",
                 f"{a['D_x']:.2f}, {a['D_y']:.2f}", round(1e3 * a["u_cell"], 3), round(1e3 * a["t_end"], 2),
                 f"{a['dt']:.3g}", a["status"] + (f" ({a['guard'].split(';')[0]})" if a["guard"] else ""),
                 f"{a['volume']:.1e} / {a['area']:.1e} / {a['local_area']:.1e}", round(a["gmres"], 1),
                 round(a["ms_per_step"]), f"{a['wall_s']:.0f} / {a['cpu_s']:.0f}"])
map_rows = [[H, f"{g:.2g}", f"{m['G']:.4g}", f"{1e3 * m['u_max']:.4g}", f"{m['re']:.4f}", m["text_re"],
             f"{m['ca']:.4f}", m["text_ca"], f"{m['ca_mean']:.4f}"] for (H, g), m in MAPPING.items()]
map_table = markdown_table(["H (µm)", "∇p (text)", "G (Pa/m)", "u_max (mm/s)", "Re", "Re (text)",
                            "Ca = μu_max/(2G_s)", "Ca (text)", "Ca of the true mean"], map_rows)
pm = base["domain"]["h_um"] if not args.smoke else 1.0
cfg = (f"Profile `{args.profile}`{' (smoke: %d steps per case at h = 1 µm, no physics asserted)' % steps if steps else ''}: "
       f"duct 20 × H × 40 µm (periodic along z), h = {pm:.4g} µm, level 2, semi-implicit coupling (monolithic "
       f"step, Krylov route, tabulated-mobility preconditioner), Δt = {base['time']['dt']:g} s or what moves the "
       f"cell at most {STEP_TRAVEL_UM:g} µm per step at u_max (the table's Δt), k_V = "
       f"{base['cell']['k_V']:g} N/m², {SPAN * 1e3:g} ms per case, the fluid at rest at t = 0. Shape measures "
       f"averaged over the last {100 * (1 - STEADY_FROM):.0f} % of {FRAMES} frames. Wall and CPU times: of each "
       f"case on the rank that ran it (the machine shared, under load); the demo's wall time {farm_wall:.0f} s "
       f"on {comm.size} rank(s)" + (f" (re-analysing the outputs of {REANALYSE}: the cases' times are the run's)."
                                    if REANALYSE else "."))
changes = ("Quick profile versus the dissertation: h = 5/16 → 1/2 µm, H = 10 µm: the gradients 1e-7 and "
           f"1e-6 at α = 0, 1e-7 at α = 0.1, the tilted case; H = 20 µm: 1e-7 at α = 0; {SPAN_QUICK * 1e3:g} ms per "
           f"case (of the dissertation profile's {SPAN_DISSERTATION * 1e3:g} ms)."
           if args.profile == "quick" else "Dissertation profile: all 15 (H, gradient) at α = 0 and 0.1, and the "
           "tilted case; h = 5/16 µm assumed (§4.4 states none), 40 ms per case (the text states no span).")
changes += (" Both: the semi-implicit coupling instead of the explicit one, k_V = 5000 instead of 50 N/m² "
            f"(the 3D volume-loss work-around of the §4.2.2 scene; implicit_terms = '{base['cell']['implicit_terms']}') "
            f"at Δt ≤ {base['time']['dt']:g} s.")

by = {c: a for c, a in results.items()}
checks = []
if (10, 1e-7, 0.0, 0.0) in by:
    checks.append(("H = 10, α = 0, 1e-7: a 2D parachute (Fig. 4.17 top left)", by[(10, 1e-7, 0.0, 0.0)]["shape"] == "2D parachute"))
if (10, 1e-6, 0.0, 0.0) in by:
    checks.append(("H = 10, α = 0, 1e-6: a 2D parachute (Fig. 4.17 top right)", by[(10, 1e-6, 0.0, 0.0)]["shape"] == "2D parachute"))
    if (10, 1e-7, 0.0, 0.0) in by:
        lo_, hi_ = by[(10, 1e-7, 0.0, 0.0)], by[(10, 1e-6, 0.0, 0.0)]
        checks.append(("H = 10, α = 0: the faster flow gives the deeper parachute and the shorter cell, 'the distance "
                       "from highest to lowest positions' read as the extent L_y across the height, up in the "
                       "side view (§4.4)",
                       max(hi_["D_x"], hi_["D_y"]) > max(lo_["D_x"], lo_["D_y"]) and hi_["L_y"] < lo_["L_y"]))
for H in (15, 20):
    for g in TEXT_GRADIENTS:
        if (H, g, 0.0, 0.0) in by and H == 20:
            checks.append((f"H = 20, α = 0, {g:.2g}: a parachute (Fig. 4.17 bottom)", by[(H, g, 0.0, 0.0)]["shape"] == "parachute"))
if (10, 1e-7, 0.1, 0.0) in by:
    checks.append(("H = 10, α = 0.1, 1e-7: a slipper (Fig. 4.19 top)", by[(10, 1e-7, 0.1, 0.0)]["shape"] == "slipper"))
if (10, 1e-7, 0.0, TILT_DEG) in by:
    checks.append((f"H = 10, α = 0, tilted {TILT_DEG:g}°: ends symmetric, a 2D parachute (Fig. 4.18)",
                   by[(10, 1e-7, 0.0, TILT_DEG)]["shape"] == "2D parachute"))
checks.append(("every case ran to its end (no guard stop)", all(a["status"] == "completed" for a in results.values())))
verdicts = [f"- {c}: {'reproduced' if ok else 'NOT reproduced'}" if not steps else f"- {c}: (smoke run)"
            for c, ok in checks]
if steps:
    F0, _, tri0 = frames_of(results[CASES[0]])
    check = self_check(F0[0] * 1e6, tri0)
    verdicts.append("- classifier on constructed shapes: " + ", ".join(f"{k} → {v[0]}" for k, v in check.items()))
text = "\n".join([
    "# §4.4 The 3D cell in rectangular-duct Poiseuille flow (demos/ch4_4_duct_poiseuille.py)", "", cfg, "", changes, "",
    markdown_table(header, rows), "",
    "Shape: slipper if the mirror distance s_yz or s_xz > 0.28 µm (0.1a) or the centre's offset from the axis > 0.25 µm; else disc if both bend "
    "depths D_x, D_y < 0.25 µm; else parachute if min(D)/max(D) ≥ 0.5, 2D parachute otherwise (the demo's "
    "'Classifying the shape'). s_yz: the rms distance to the membrane of its nodes mirrored in the plane through "
    "the centre parallel to the yz-plane (the text's 'symmetry about the yz-plane'), s_xz: parallel to the xz-plane; "
    "A_yz, A_xz: the volume asymmetries about the same planes (reported, not used). L_z: the length along the flow; "
    "L_y: the extent across the height (the text's 'distance from highest to lowest positions' in its side view). "
    "D_x, D_y: the bend depths across the width and the height. "
    "Re = ρHu_max/μ and Ca = μu_max/(2G_s) as the text computes them (the text's values in brackets). "
    "Errors: the largest relative change over the run (local area: of any element).", "",
    "The gradients' mapping to SI (G = 1e12 × the text's number, Pa/m; worst Re mismatch "
    f"{100 * worst_re:.2f} %, worst Ca mismatch {100 * worst_ca:.2f} %):", "", map_table, "",
    "Derivation: the text's Re = ρHU_max/μ gives U_max = Re μ/(ρH) (ρ = 1000 kg/m³, μ = 1.2e-3 Pa·s); the steady "
    "duct flow has U_max = k G/μ with k the centre value of the series for the 20 µm × H section (k = 1.1387e-11, "
    "2.1087e-11, 2.9469e-11 m² at H = 10, 15, 20 µm), so G = μU_max/k, which is 1e12 × the quoted gradient for "
    "every pair: the text's unit is N per (100 µm)³ = 1e-12 m³. Its Ca = μU_ave/G_s (G_s = (√3/4)k_l = "
    "3.248e-6 N/m) gives U_ave = U_max/2 for every pair (0.4991-0.5004), not the duct's mean/max ratio (0.5021, "
    "0.4814, 0.4770 at H = 10, 15, 20): the text's Ca is μU_max/(2G_s); with the true mean it is +0.4 %, "
    "-3.7 %, -4.6 % different.", "",
    "Dissertation (§4.4): α = 0: parachutes in the 20 µm square duct, 2D parachutes in narrower ones, deeper and "
    "shorter at higher gradients; the shape does not depend on the initial inclination; α = 0.1: slippers at the "
    "lower gradients in the narrow duct, 2D parachutes at the higher; in the widest duct at the two lowest "
    "gradients not symmetric about the yz-plane. This run:", "",
    *verdicts, "", "Pictures: " + (", ".join(pictures) if pictures else "none (pyvista missing)")
    + " (final shapes seen along x, along the flow, and isometric; marked particle red); per-case membrane.xdmf "
      "for ParaView.",
])
KEY = ("s_yz", "s_xz", "A_yz", "A_xz", "d_x", "d_y", "L_x", "L_y", "L_z", "D_x", "D_y", "u_cell", "volume", "area", "local_area",
       "s_initial", "L_z_initial")
numbers = {tag_of(c): {**{k: a[k] for k in KEY}, "shape": a["shape"]} for c, a in results.items()}
if steps:
    numbers["self_check"] = {k: v[0] for k, v in check.items()}
numbers["mapping"] = {"worst_re": worst_re, "worst_ca": worst_ca}
write_results("ch4_4_duct_poiseuille", text, out, args.record, numbers=numbers)
# -

# ## The dissertation's outcome, asserted

# +
if steps:
    assert all(k == v[0] for k, v in check.items()), {k: v[0] for k, v in check.items()}
else:
    failed = [c for c, ok in checks if not ok]
    assert not failed, failed
    if comm.rank == 0:
        print("§4.4 outcome reproduced")
# -
