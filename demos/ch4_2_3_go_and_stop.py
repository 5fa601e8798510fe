# # §4.2.3 Validation: go-and-stop of the 3D cell — dimple back to dimple only with memory
#
# The third flow test of Chapter 4 (§4.2.3, Figures 4.8-4.11). The level-2 cell of §4.1 lies flat
# midway between two walls moving at ±U (Ca = μKa/G_s = 1.1, the 20 µm box at Δx = 5/16 µm,
# periodic along the flow and the vorticity), the fluid at rest at t = 0. It tank-treads in an
# elongated ellipsoidal shape, carrying a marked membrane particle (in the dimple at rest) along
# the membrane. At t_stop the walls stop; the cell is watched for more than 40 ms at rest. The
# dissertation's outcome:
#
# | α | t_stop | reported |
# |---|---|---|
# | 0 (Fig. 4.8) | 16.7 ms | back to a biconcave disc quickly; the marked particle does not return to the dimple (> 40 ms at rest) |
# | 1 (Fig. 4.9) | 16.6 ms | the disc shape back very quickly with little rotation; then the cell rotates while the particle tank-treads back to the dimple |
# | 0.3 (Figs. 4.10, 4.11) | 16.6 ms | the same as α = 1 (shape back by 22 ms with no visible tank-treading, then back to the dimple), with less rotation |
#
# and the stretched length in shear: α = 0 slightly longer than α = 0.3, longer than α = 1.
#
# The scene is `rbc_fem/scenes/ch4_2_3_go_and_stop.toml` (α = 0); this script varies α and t_stop
# per case through `overrides`, each case one task of `rbc_fem.runs.run_cases` (one case per rank).
#
# `python demos/ch4_2_3_go_and_stop.py [--profile quick|dissertation] [--case TAG ...] [--smoke] [--out DIR] [--record]`
# (`--case TAG`, repeatable: only the cases of these tags, `alpha0`, `alpha0.3`, `alpha1`; an unknown
# tag stops the demo with the list of the tags, before anything is built; the asserts and comparisons
# between α are then those of the α that ran)

# +
import argparse
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from rbc_fem._dolfinx import MPI
from rbc_fem.analysis.cell3d import node_areas, principal_axes
from rbc_fem.analysis.shapes3d import biconcave_measures, is_biconcave_disc
from rbc_fem.io.membrane_xdmf import read_membrane
from rbc_fem.runs import demo_arguments, markdown_table, run_case, run_cases, select_cases, write_results
from rbc_fem.scene import load_scene

_case_parser = argparse.ArgumentParser(add_help=False)
_case_parser.add_argument("--case", action="append", default=[], metavar="TAG",
                          help="run only this case (repeatable; an unknown tag lists the accepted ones)")
_case_args, sys.argv[1:] = _case_parser.parse_known_args(sys.argv[1:])
args = demo_arguments("§4.2.3 go-and-stop of the 3D cell", "output/ch4_2_3_go_and_stop", parents=[_case_parser])
comm = MPI.COMM_WORLD
SCENE = "ch4_2_3_go_and_stop"
out = Path(args.out)
base = load_scene(SCENE, profile=args.profile)
A_UM = base["cell"]["capillary_radius_um"]   # a = 2.8 µm
steps = 3 if args.smoke else None
# -

# ## Three legs per case
#
# The go leg is the shear flow up to t_stop at the semi-implicit coupling's Δt with the stiff
# volume penalty k_V = 5000 N/m² (2.21) of the §4.2.2 scene: with the default 50 the cell loses
# volume to the lattice at ~5e-3 per strain unit in shear and the guard (±0.4 %) stops it within
# one strain unit (`docs/results/ch4_2_2_tank_treading.md`); k_V = 5000 needs Δt ≤ 2e-5 s. The
# legs at rest continue from the previous leg's state (fluid and membrane) with the walls at rest
# (Ca = 0): first the *recovery* leg, 5 ms with the go leg's k_V and Δt, in which the stretched
# cell goes back to a disc (§4.2.3: by 22 ms, 5.4 ms after the stop); then the *rest* leg to
# t_stop + 40 ms with the default k_V = 50 and a larger Δt: nothing shears the cell any more and
# its shape changes slowly. Measured on the quick lattice (α = 0.3, `/tmp` probes):
#
# * from 0.4 ms of shear (a cell close to its rest shape), 3 ms at rest: k_V = 5000 at
#   Δt = 5e-5 s grows an oscillation of the volume (the guard stopped it at -0.42 % after 48 steps),
#   at 1e-4 s it diverges; k_V = 50 at Δt = 1e-4 and 2e-4 s is stable, the volume within +1.7e-4,
#   and the two agree (L to 6e-3 µm at 3.4 ms);
# * straight from the stop of the full go leg (L = 11.2 µm), k_V = 50 at Δt = 2e-4 s: the guard
#   stopped α = 0 and 0.3 after 4 and 6 steps (the volume +0.47 % and +0.44 %: the fast recovery
#   of the shape, whose fluid crosses the coarse membrane), hence the recovery leg.
#
# * dissertation profile: h = 5/16 µm, t_stop = 16.7 / 16.6 / 16.6 ms, Δt = 1e-5 s in shear and in
#   the recovery (KΔt = 0.011; the dissertation's explicit coupling takes 1e-7 s), then at rest
#   Δt = 5e-5 s to t_stop + 40 ms;
# * quick profile: h = 1/2 µm, the same t_stop and spans, Δt = 2e-5 s in shear and in the recovery
#   (KΔt = 0.021), 1e-4 s at rest;
# * `--smoke`: the quick cases, 3 steps per leg (the code path; no physics asserted).

# +
@dataclass
class Case:
    alpha: float
    t_stop: float     # s (the dissertation's)
    returns: bool     # the dissertation's outcome: the particle comes back to the dimple
    figure: str


CASES = [Case(0.0, 16.7e-3, False, "4.8"), Case(0.3, 16.6e-3, True, "4.10, 4.11"), Case(1.0, 16.6e-3, True, "4.9")]


def tag_of(case: Case) -> str:
    return f"alpha{case.alpha:g}"


CASES = select_cases(CASES, _case_args.case, tag_of, "this demo")  # --case TAG: only these cases
PROFILE = {"dissertation": {"dt_go": 1e-5, "recover": 5e-3, "dt_recover": 1e-5, "dt_rest": 5e-5, "rest": 40e-3},
           "quick": {"dt_go": 2e-5, "recover": 5e-3, "dt_recover": 2e-5, "dt_rest": 1e-4, "rest": 40e-3}}[args.profile]
K_V_REST = 50.0           # N/m²: the default volume penalty (2.21) in the last leg
MOVIE_FRAMES = 60         # about this many frames per movie
EVERY_GO, EVERY_RECOVER, EVERY_REST = (2, 1, 1) if steps else ((20, 10, 5) if args.profile == "dissertation" else (10, 5, 2))
# -

# ## The marked particle's distance to its initial place, in the cell's frame
#
# The rest shape is axisymmetric up to the lattice of the level-2 network and the marked node lies
# on the symmetry axis (its body-frame coordinates at t = 0 are (0, 0, z_0), z_0 = 0.49 µm: the
# dimple's half thickness). The body frame is the shell's principal frame
# (:func:`rbc_fem.analysis.cell3d.principal_axes`); only its short axis n is needed, which stays
# defined for the disc (its two long axes are equal and turn freely). n is followed through the
# frames with its sign kept continuous (n(t)·n(t-Δ) > 0), starting on the marked particle's side.
# With p = x_marked - centre, the particle's body-frame place is (ρ, z) = (|p - (p·n)n|, p·n), and
# its distance to the initial place (0, z_0) is
#
# $$d = \sqrt{\rho^2 + (z - z_0)^2},$$
#
# 0 in its dimple, about the radius (3.9 µm) at the rim. The straight line through the thin disc
# is short between the faces (the opposite dimple is 2 z_0 = 0.98 µm away), so the way round the
# membrane is counted too, by the meridian angle
#
# $$\chi = \operatorname{atan2}\!\left(\frac{\rho}{(L + W)/4},\ \frac{z}{B/2}\right) \in [0°, 180°]:$$
#
# 0 on the axis on the particle's own face (its dimple), 90° at the rim, 180° in the opposite
# dimple (L ≥ W ≥ B the cell's extents along its principal axes).
#
# Both dimples are alike (§3.1.2's shape memory: "the rim always returns to the rim and the dimple
# is always back to the dimple"; the 2D demo counts φ modulo 180° for the same reason): a half
# turn of the membrane about an axis in its plane maps the rest shape, and the level-2 network's
# natural state, onto itself, so the memory term (2.17)-(2.18) is as low with the marked particle
# in the opposite dimple. Whether the particle is back *at a dimple* is therefore read from
# d_dimple = √(ρ² + (|z| − z_0)²), its distance to the nearer dimple place (≈ ρ), and the
# folded angle χ' = min(χ, 180° − χ) (0 at either dimple, 90° at the rim); d (to its own
# dimple) is reported beside them.
# The cell's rotation after the stop is measured twice: the angle turned by the short axis n
# (the shape's tilt), and the angle of the rigid rotation that best fits the whole membrane's
# nodes at the end onto their places at the stop (Kabsch, area-weighted: the material's turn,
# tank-treading included).

# +
def short_axes(X: np.ndarray, tri: np.ndarray, marked: int) -> np.ndarray:
    """The short principal axis n (frames, 3) of each frame, its sign continuous through the frames
    and, in the first frame, towards the marked node."""
    n = np.empty((X.shape[0], 3))
    for k, Xk in enumerate(X):
        c, _, V = principal_axes(Xk, tri)
        v = V[:, 2]
        ref = (Xk[marked] - c) if k == 0 else n[k - 1]
        n[k] = v if v @ ref >= 0 else -v
    return n


def body_place(X: np.ndarray, tri: np.ndarray, marked: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(ρ, z, n): the marked node's distance from the short axis and its height along it (m), and
    the axes (:func:`short_axes`), one per frame."""
    n = short_axes(X, tri, marked)
    p = np.empty((X.shape[0], 3))
    for k, Xk in enumerate(X):
        w = node_areas(Xk, tri)
        p[k] = Xk[marked] - w @ Xk / w.sum()
    z = np.einsum("ij,ij->i", p, n)
    rho = np.linalg.norm(p - z[:, None] * n, axis=1)
    return rho, z, n


def meridian_angle(rho: np.ndarray, z: np.ndarray, L: np.ndarray, W: np.ndarray, B: np.ndarray) -> np.ndarray:
    """χ (deg): the marked node's angle round the cell's cross-section from its own pole, 0 in its
    dimple, 90 at the rim, 180 in the opposite dimple (ρ, z from :func:`body_place`; L, W, B the
    extents)."""
    return np.degrees(np.arctan2(rho / (0.25 * (L + W)), z / (0.5 * B)))


def best_rotation(X_from: np.ndarray, X_to: np.ndarray, w: np.ndarray) -> np.ndarray:
    """The rotation R minimising Σ w |R (x_from - c_from) - (x_to - c_to)|² (Kabsch)."""
    P = X_from - w @ X_from / w.sum()
    Q = X_to - w @ X_to / w.sum()
    U, _, Vt = np.linalg.svd((P * w[:, None]).T @ Q)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T))])
    return Vt.T @ D @ U.T


def rotation_angle(R: np.ndarray) -> float:
    """The angle of a rotation matrix (rad)."""
    return float(np.arccos(np.clip(0.5 * (np.trace(R) - 1.0), -1.0, 1.0)))
# -

# ## One case

# +
def membrane(leg):
    m = read_membrane(Path(leg.out) / "membrane.xdmf")
    with h5py.File(Path(leg.out) / "membrane.h5", "r") as h5:
        tri = np.asarray(h5["cells"][()], dtype=np.int64)
    return m.t, m.X, tri


def run_one(case, sub):
    tag = tag_of(case)
    P = PROFILE
    cpu0 = time.process_time()
    common = {"cell": {"alpha": case.alpha}}
    go = run_case(SCENE, out / f"{tag}_go", profile=args.profile, steps=steps, comm=sub,
                  overrides={**common, "flow": {"t_stop": case.t_stop},
                             "time": {"dt": P["dt_go"], "t_end": case.t_stop},
                             "output": {"every": EVERY_GO, "xdmf": "membrane", "plots": False}})
    at_rest = {"capillary_number": 0.0, "t_stop": case.t_stop}
    recover = run_case(SCENE, out / f"{tag}_recover", profile=args.profile, steps=steps, continue_from=go, comm=sub,
                       overrides={**common, "flow": at_rest,
                                  "time": {"dt": P["dt_recover"], "t_end": case.t_stop + P["recover"]},
                                  "output": {"every": EVERY_RECOVER, "xdmf": "membrane", "plots": False}})
    rest = run_case(SCENE, out / f"{tag}_rest", profile=args.profile, steps=steps, continue_from=recover, comm=sub,
                    overrides={"cell": {"alpha": case.alpha, "k_V": K_V_REST}, "flow": at_rest,
                               "time": {"dt": P["dt_rest"], "t_end": case.t_stop + P["rest"]},
                               "output": {"every": EVERY_REST, "xdmf": "membrane", "plots": False}})
    return analyse(case, (go, recover, rest), time.process_time() - cpu0)


def analyse(case, legs, cpu_s):
    """The case's numbers from its three legs (:class:`rbc_fem.runs.RunResult`: go, recovery, rest)."""
    go, recover, rest = legs
    marked = go.summary["cell"]["marked_particle"]
    tX = [membrane(leg) for leg in legs]
    tri = tX[0][2]
    t = np.concatenate([tX[0][0]] + [tk[1:] for tk, _, _ in tX[1:]])
    X = np.concatenate([tX[0][1]] + [Xk[1:] for _, Xk, _ in tX[1:]])
    t_go = tX[0][0]
    i_stop = len(t_go) - 1
    rho, z, n = body_place(X, tri, marked)
    d = np.hypot(rho, z - z[0])
    ext = np.array([np.ptp((Xk - Xk.mean(axis=0)) @ principal_axes(Xk, tri)[2], axis=0) for Xk in X])
    chi = meridian_angle(rho, z, ext[:, 0], ext[:, 1], ext[:, 2])
    w = node_areas(X[i_stop], tri)
    turn_material = rotation_angle(best_rotation(X[i_stop], X[-1], w))
    turn_axis = float(np.arccos(np.clip(n[i_stop] @ n[-1], -1.0, 1.0)))
    after = np.arange(len(t)) > i_stop
    tail = t >= t[-1] - 0.25 * (t[-1] - t[i_stop])
    edge = float(np.mean(np.linalg.norm(X[0][tri] - X[0][np.roll(tri, 1, axis=1)], axis=2)))
    rows = go.rows + recover.rows[1:] + rest.rows[1:]
    L_go = [r["L_um"] for r in go.rows]
    d_dimple = np.hypot(rho, np.abs(z) - z[0])
    chi_fold = np.minimum(chi, 180.0 - chi)
    i_back = np.flatnonzero(after & (d_dimple < 0.5 * edge))
    a = {"alpha": case.alpha, "t_stop": float(t[i_stop]), "t_end": float(t[-1]),
         "t": t.tolist(), "d_um": (d * 1e6).tolist(), "chi_deg": chi.tolist(),
         "rho_um": (rho * 1e6).tolist(), "z_um": (z * 1e6).tolist(),
         "chi_stop": float(chi[i_stop]), "chi_max": float(chi.max()), "chi_end": float(chi[-1]),
         "d_dimple_um": (d_dimple * 1e6).tolist(), "dd_stop": float(d_dimple[i_stop] * 1e6),
         "dd_end": float(d_dimple[-1] * 1e6), "dd_tail_ptp": float(np.ptp(d_dimple[tail]) * 1e6),
         "dd_rate_end": float(np.polyfit(t[tail], d_dimple[tail], 1)[0]) if tail.sum() >= 2 else float("nan"),
         "chi_fold_stop": float(chi_fold[i_stop]), "chi_fold_end": float(chi_fold[-1]),
         "chi_tail_ptp": float(np.ptp(chi[tail])), "rim_passed": bool(chi.max() > 90.0),
         "d_stop": float(d[i_stop] * 1e6), "d_max": float(d.max() * 1e6), "d_end": float(d[-1] * 1e6),
         "d_tail_ptp": float(np.ptp(d[tail]) * 1e6), "edge_um": edge * 1e6,
         "t_back": float(t[i_back[0]] - t[i_stop]) if i_back.size else float("nan"),
         "turn_axis_deg": math.degrees(turn_axis), "turn_material_deg": math.degrees(turn_material),
         "L_stop": float(L_go[-1]), "L_max": float(max(L_go)), "B_stop": float(go.rows[-1]["B_um"]),
         "L_end": float(rows[-1]["L_um"]), "W_end": float(rows[-1]["W_um"]), "B_end": float(rows[-1]["B_um"]),
         "L_rest": float(rows[0]["L_um"]), "B_rest": float(rows[0]["B_um"]),
         "T_rest": biconcave_measures(X[0] * 1e6, tri), "T_end": biconcave_measures(X[-1] * 1e6, tri),
         "volume": max(abs(r["volume_error"]) for r in rows), "area": max(abs(r["area_error"]) for r in rows),
         "local_area": max(abs(r["max_local_area_error"]) for r in rows),
         "status": " / ".join(leg.summary["status"] for leg in legs),
         "steps": rest.summary["step"], "K": go.summary["flow"]["shear_rate_1_per_s"],
         "dt_go": go.summary["dt_s"], "dt_recover": recover.summary["dt_s"], "dt_rest": rest.summary["dt_s"],
         "wall_s": sum(leg.summary["wall_s"] for leg in legs), "cpu_s": cpu_s,
         "marked": marked, "X_stop": X[i_stop], "X_end": X[-1], "tri": tri,
         "face_stop": np.sign(z[i_stop]) * n[i_stop], "face_end": np.sign(z[-1]) * n[-1],
         "frames": X[::max(1, len(t) // MOVIE_FRAMES)], "frame_t": t[::max(1, len(t) // MOVIE_FRAMES)]}
    print(f"α = {case.alpha:g}: d(t_stop) = {a['d_stop']:.2f} µm, d(end) = {a['d_end']:.2f} µm (edge {edge * 1e6:.2f} µm), "
          f"χ(t_stop) = {a['chi_stop']:.0f}°, χ(end) = {a['chi_end']:.1f}° (max {a['chi_max']:.0f}°), "
          f"back in {a['t_back'] * 1e3:.3g} ms, axis turned {a['turn_axis_deg']:.1f}°, material {a['turn_material_deg']:.1f}°, "
          f"L(t_stop) = {a['L_stop']:.2f} µm, {a['status']}, {a['steps']} steps, {a['wall_s']:.0f} s wall, "
          f"{a['cpu_s']:.0f} s CPU (rank {comm.rank})", flush=True)
    return a


t_farm = time.perf_counter()
results = {case.alpha: a for case, a in zip(CASES, run_cases(run_one, CASES, comm))}
farm_wall = time.perf_counter() - t_farm
# -

# ## Pictures
#
# The marked particle's distance d against time for each α (like the sequences of Figs. 4.8-4.11,
# as one curve), and the cell at the stop and at the end with the marked particle as a red
# sphere, from two viewpoints: the front of the channel (Figs. 4.8-4.10: the dissertation's observer
# at (10, 0, 0) µm; we take it as looking along the vorticity onto the shear plane, flow to the
# right, gradient up — the plane in which the elongation shows) and the top of the cell (Fig. 4.11:
# looking down the cell's short axis onto the face the marked particle is on). render3d's panels are each zoomed on their own
# shape, so unlike the dissertation's figures they are not to one scale; L, W, B are in the table.
# The membranes' XDMF time series (`membrane.xdmf` in each leg's folder) open in ParaView.

# +
def onto_z(v: np.ndarray) -> np.ndarray:
    """The rotation taking the unit vector v onto +z (render3d's "xy" view looks down -z), Rodrigues."""
    v = v / np.linalg.norm(v)
    k, c = np.cross(v, [0.0, 0.0, 1.0]), float(v[2])
    if np.linalg.norm(k) < 1e-12:
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    Kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + Kx + Kx @ Kx / (1.0 + c)


pictures = []
if comm.rank == 0:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    fig, (ax, ax2) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    for al, a in results.items():
        line, = ax.plot(np.array(a["t"]) * 1e3, a["d_um"], label=f"α = {al:g}: d")
        ax.plot(np.array(a["t"]) * 1e3, a["d_dimple_um"], color=line.get_color(), ls=":", label=f"α = {al:g}: d_dimple")
        ax2.plot(np.array(a["t"]) * 1e3, a["chi_deg"], label=f"α = {al:g}")
        for x in (ax, ax2):
            x.axvline(a["t_stop"] * 1e3, color="0.7", lw=0.8, ls="--")
    ax.set_ylabel("d, d_dimple (µm)")
    ax2.set_ylabel("χ (deg)")
    ax2.set_yticks([0, 45, 90, 135, 180])
    ax2.set_xlabel("t (ms)")
    ax.set_title("§4.2.3 go-and-stop, Ca = 1.1: the marked particle in the cell's frame\n"
                 "d: to its initial place; d_dimple: to the nearer dimple; χ: 0 its dimple, 90 rim, 180 other dimple",
                 fontsize=9)
    ax.legend(fontsize=7, ncol=3)
    fig.tight_layout()
    fig.savefig(out / "distance.png", dpi=120)
    plt.close(fig)
    pictures.append("distance.png")
    try:
        from rbc_fem.io.render3d import render_membranes

        shapes, marks, titles = [], [], []
        for al, a in results.items():
            for when, Xw, tw, face in (("stop", a["X_stop"], a["t_stop"], a["face_stop"]),
                                       ("end", a["X_end"], a["t_end"], a["face_end"])):
                for view, Xv in (("front", Xw), ("top of the cell", Xw @ onto_z(face).T)):
                    shapes.append((Xv, a["tri"]))
                    marks.append(a["marked"])
                    titles.append(f"alpha = {al:g}, t = {tw * 1e3:.1f} ms ({when}, {view})")
        p = render_membranes(shapes, out / "shapes.png", marked=marks, views="xy", titles=titles,
                             grid=(len(results), 4), panel_size=(330, 280))
        pictures.append(p.name)
        from rbc_fem.io.render3d import write_membrane_movie

        for al, a in results.items():
            m = write_membrane_movie(a["frames"], a["tri"], out / f"movie_alpha{al:g}.gif", marked=a["marked"],
                                     view="xy", fps=8, titles=[f"alpha = {al:g}, t = {tk * 1e3:.1f} ms"
                                                               + (" (walls stopped)" if tk > a["t_stop"] + 1e-12 else "")
                                                               for tk in a["frame_t"]])
            pictures.append(m.name)
    except ImportError as exc:  # pyvista (or imageio) missing: the table and the curve still come
        print(f"no renders: {exc}")
# -

# ## Results beside the dissertation's

# +
reported = {0.0: "TT in shear; disc shape back quickly; the particle does not return (> 40 ms)",
            0.3: "as α = 1: shape back by 22 ms, then back to the dimple; less rotation than α = 1",
            1.0: "shape back very quickly, little rotation; then the cell rotates and the particle tank-treads back"}
header = ["α (Fig.)", "t_stop ms", "rest ms", "L/a at the stop (max)", "B/a at the stop",
          "d: at the stop / max / end µm", "d_dimple: at the stop / end µm", "d_dimple rate, last quarter µm/ms",
          "χ: at the stop / max / end deg", "χ' at the stop / end deg", "at a dimple (d_dimple < half an edge) after (ms)",
          "axis turn after the stop (deg)", "material turn after the stop (deg)", "L/a, B/a at the end",
          "largest, dimple thickness, rim range at the end (µm)",
          "max volume / area / local area err", "steps", "status", "wall / CPU s", "dissertation (§4.2.3)"]
table = []
for case in CASES:
    a = results[case.alpha]
    table.append([f"{case.alpha:g} ({case.figure})", f"{a['t_stop'] * 1e3:.4g}", f"{(a['t_end'] - a['t_stop']) * 1e3:.4g}",
                  f"{a['L_stop'] / A_UM:.3f} ({a['L_max'] / A_UM:.3f})", f"{a['B_stop'] / A_UM:.3f}",
                  f"{a['d_stop']:.2f} / {a['d_max']:.2f} / {a['d_end']:.2f}", f"{a['dd_stop']:.2f} / {a['dd_end']:.2f}",
                  f"{a['dd_rate_end'] * 1e3:.3f}", f"{a['chi_stop']:.0f} / {a['chi_max']:.0f} / {a['chi_end']:.1f}",
                  f"{a['chi_fold_stop']:.0f} / {a['chi_fold_end']:.1f}",
                  f"{a['t_back'] * 1e3:.3g}" if math.isfinite(a["t_back"]) else "not within the span",
                  round(a["turn_axis_deg"], 1), round(a["turn_material_deg"], 1),
                  f"{a['L_end'] / A_UM:.3f}, {a['B_end'] / A_UM:.3f}",
                  "{max_thickness:.2f}, {dimple_thickness:.2f}, {rim_min:.2f}-{rim_max:.2f}".format(**a["T_end"]),
                  f"{a['volume']:.1e} / {a['area']:.1e} / {a['local_area']:.1e}", a["steps"], a["status"],
                  f"{a['wall_s']:.0f} / {a['cpu_s']:.0f}", reported[case.alpha]])
a0 = results[CASES[0].alpha]   # (the numbers common to the cases: the first that ran)
cfg = (f"Profile `{args.profile}`{' (smoke: %d steps per leg, no physics asserted)' % steps if steps else ''}: "
       f"box {' × '.join(f'{s:g}' for s in base['domain']['size_um'])} µm, h = {base['domain']['h_um']:.4g} µm, "
       f"level 2, Ca = {base['flow']['capillary_number']} (K = {a0['K']:.0f} 1/s), semi-implicit coupling "
       f"(monolithic step, Krylov route, tabulated-mobility preconditioner); go leg and the {PROFILE['recover'] * 1e3:g} ms "
       f"of recovery after the stop Δt = {a0['dt_go']:.3g} / {a0['dt_recover']:.3g} s with k_V = {base['cell']['k_V']:g} "
       f"N/m², then at rest Δt = {a0['dt_rest']:.3g} s with k_V = {K_V_REST:g} N/m². Wall and CPU times: of each case on the rank that ran it (the machine shared, under "
       f"load); the demo's wall time {farm_wall:.0f} s on {comm.size} rank(s).")
changes = ("Quick profile versus the dissertation: h = 5/16 → 1/2 µm (a 40³ lattice), Δt = 2e-5 s in shear and "
           "the recovery, 1e-4 s at rest; kept: the box, level 2, Ca, α, t_stop, 40 ms at rest."
           if args.profile == "quick" else
           "Dissertation profile: h = 5/16 µm, Δt = 1e-5 s in shear and the recovery, 5e-5 s at rest.") + (
           " Both profiles: the semi-implicit coupling instead of the explicit one (the dissertation's Δt = 1e-7 s), "
           "the volume penalty k_V = 5000 N/m² in shear instead of 50 (the lattice's volume loss in shear, "
           "~5e-3 per strain unit, trips the ±0.4 % guard within one strain unit; a work-around until that loss is "
           "understood) and in the recovery, 50 at rest.")


def verdict(ok):
    return "(smoke run)" if steps else ("reproduced" if ok else "NOT reproduced")


r = results
memory = [al for al in (0.3, 1.0) if al in r]   # (all of them unless --case chose fewer)
checks = [
    ("every leg ran to its end (no guard stop)", all(a["status"] == "completed / completed / completed" for a in r.values())),
    ("the go leg moved the marked particle well away from the dimples (d_dimple(t_stop) > 2 edges) at every α",
     all(a["dd_stop"] > 2 * a["edge_um"] for a in r.values())),
    ("the cell is back to a biconcave disc at the end (the thickness profile's largest thickness within 5 % of the "
     "rest shape's and a dimple thinner than 0.6 of it; L/a within 5 %) at every α",
     all(is_biconcave_disc(a["T_end"], a["T_rest"], 0.05) and abs(a["L_end"] / a["L_rest"] - 1) < 0.05
         for a in r.values())),
]
if memory:
    checks.insert(2, (f"α = {', '.join(f'{al:g}' for al in memory)}: the marked particle is back at a dimple at the end "
                      "(d_dimple < half an edge)", all(r[al]["dd_end"] < 0.5 * r[al]["edge_um"] for al in memory)))
if 0.0 in r:
    checks.insert(len(checks) - 1, (
        "α = 0: the particle stays away from the dimples (d_dimple(end) > 2 edges) and has stopped "
        "(d_dimple moves by less than half an edge over the last quarter of the rest)",
        r[0.0]["dd_end"] > 2 * r[0.0]["edge_um"] and r[0.0]["dd_tail_ptp"] < 0.5 * r[0.0]["edge_um"]))
reported_only = []
if memory:
    reported_only.append((f"α = {', '.join(f'{al:g}' for al in memory)}: the particle is on its way back (d_dimple at the "
                          "end below half its value at the stop)", all(r[al]["dd_end"] < 0.5 * r[al]["dd_stop"] for al in memory)))
if len(memory) == 2:
    reported_only.append(("α = 1 goes back faster than α = 0.3 (smaller d_dimple at the end)", r[1.0]["dd_end"] < r[0.3]["dd_end"]))
if len(r) == 3:
    reported_only += [
        ("the stretched length at the stop: α = 0 ≥ α = 0.3 ≥ α = 1 (§4.2.3's 'slightly shorter' with memory)",
         r[0.0]["L_stop"] >= r[0.3]["L_stop"] >= r[1.0]["L_stop"]),
        ("the cell's axis turns more after the stop with memory: α = 1 > α = 0.3 > α = 0",
         r[1.0]["turn_axis_deg"] > r[0.3]["turn_axis_deg"] > r[0.0]["turn_axis_deg"]),
    ]
text = "\n".join([
    "# §4.2.3 Go-and-stop of the 3D cell (demos/ch4_2_3_go_and_stop.py)", "", cfg, "", changes, "",
    markdown_table(header, table), "",
    "d: the marked particle's distance to its initial place in the cell's frame, √(ρ² + (z − z_0)²) with ρ its "
    "distance from the cell's short axis and z its height along it (z_0 = 0.49 µm at rest: the dimple); 0 in its "
    "dimple, ≈ 3.9 µm at the rim, 0.98 µm in the opposite dimple (through the disc). d_dimple = √(ρ² + (|z| − z_0)²): "
    "the distance to the nearer dimple place (both dimples are alike: a half turn of the membrane maps the rest shape "
    "and its natural state onto themselves). χ = atan2(ρ/((L + W)/4), z/(B/2)): the way round the membrane, 0 in its "
    "dimple, 90° at the rim, 180° in the opposite dimple; χ' = min(χ, 180° − χ). Rate: the slope of d_dimple over the "
    "last quarter of the rest (negative: on its way to a dimple). Half an edge: of the level-2 network at rest "
    f"({a0['edge_um']:.2f} µm). Axis turn: the angle between the short axis at the stop and at the end; material "
    "turn: the angle of the rigid rotation best fitting the membrane's nodes at the end onto their places at the "
    "stop (tank-treading back included). L ≥ W ≥ B: extents along the principal axes; a = 2.8 µm (at rest L = "
    f"{a0['L_rest'] / A_UM:.3f}a, B = {a0['B_rest'] / A_UM:.3f}a). Thicknesses: the profile across the disc averaged over "
    "azimuths (largest, and at the dimple: `rbc_fem.analysis.shapes3d.biconcave_measures`), and the rim's thinnest and "
    f"thickest of 8 azimuthal sectors (at rest {a0['T_rest']['max_thickness']:.2f}, {a0['T_rest']['dimple_thickness']:.2f}, "
    f"{a0['T_rest']['rim_min']:.2f}-{a0['T_rest']['rim_max']:.2f} µm); B is the thickest point of the rim. "
    "Errors: the largest relative change over "
    "the legs against t = 0 (local area: of any element).", "",
    "The dissertation's outcome (§4.2.3), asserted, and this run:", "",
    *[f"- {c}: {verdict(ok)}" for c, ok in checks], "",
    "Reported, not asserted (the dissertation describes them from its pictures only):", "",
    *[f"- {c}: {verdict(ok)}" for c, ok in reported_only], "",
    "Pictures: " + ", ".join(pictures) + " (distance.png: d against t; shapes.png: each α at the stop and at the "
    "end, front view and the top of the cell (down its short axis onto the marked particle's face), marked particle red; movie_alpha*.gif: the front view through the legs); per-leg membrane.xdmf for ParaView.",
])
KEY = ("d_stop", "d_max", "d_end", "d_tail_ptp", "dd_stop", "dd_end", "dd_tail_ptp", "dd_rate_end", "chi_fold_end", "chi_stop", "chi_max", "chi_end", "chi_tail_ptp", "t_back", "turn_axis_deg", "turn_material_deg", "L_stop", "B_stop",
       "L_end", "B_end", "T_end", "volume", "area", "local_area", "steps")
numbers = {f"alpha{al:g}": {k: a[k] for k in KEY} for al, a in results.items()}
write_results("ch4_2_3_go_and_stop", text, out, args.record, numbers=numbers)
# -

# ## The dissertation's outcome, asserted
#
# The particle comes back to a dimple for α = 0.3 and 1 and stays away for α = 0, after a go leg
# that took it well away; the cell is a biconcave disc again at the end (the thickness
# profile across it, `rbc_fem.analysis.shapes3d.is_biconcave_disc`: the extent along the short axis
# is the rim's thickest point, and without full memory the rim stays thicker on one side,
# docs/results/ch4_2_3_go_and_stop.md); no guard stop.

# +
if not steps:
    failed = [c for c, ok in checks if not ok]
    assert not failed, failed
    if comm.rank == 0:
        print("§4.2.3 outcome reproduced: with memory (α = 0.3, 1) the marked particle comes back to a dimple; "
              "without (α = 0) it stays where the stop left it")
# -
