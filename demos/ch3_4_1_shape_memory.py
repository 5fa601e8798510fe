# # §3.4.1: the intermittent state against the weighted bending capillary number (Figs. 3.20, 3.22)
#
# §3.4.1 scales the shear rate by the memory part of the bending stiffness: the weighted bending
# capillary number Ca_B^α = μ R0³ γ̇ / (α k_b l0) = Ca / (4α) (Ca = μγ̇R0³/B, B = k_b l0 / 4). In
# the narrow channel (80 × 10 µm) the dissertation reports:
#
# * Figure 3.20: the number of tank-treadings per tumbling in an intermittent cycle, n_TT / n_TB,
#   against x = 1/Ca_B^α − 1/Ca_B^α|_c (Ca_B^α|_c: the boundary between pure tank-treading and
#   intermittency), for α = 0.05 … 1: "almost linear with the slope of −0.45" in the "more TT
#   than TB" regime, a little sharper near 1 TB : 1 TT; the 1 : 1 regime is "not eliminated" at
#   α = 0.05;
# * Figure 3.22 (α = 0.05): the peaks of the cell energy over several periods against Ca_B^α,
#   with the energy barrier (the rest shape with its phase shifted by 90°) as a dashed line: the
#   largest peak reaches the barrier when at least one TT is performed per cycle, the smallest is
#   below it when at least one TB is; the pure TB case is the leftmost, the pure SW ones the
#   rightmost.
#
# This demo is separate from `demos/ch3_4_intermittency.py` (§3.4's wide-channel sweep), whose
# straight-line script runs its own cases; the scene and the quick profile are the same
# (`rbc_fem/scenes/ch3_4_intermittency.toml`: 24 µm periodic length, h = 1/4 µm, N = 76,
# semi-implicit coupling, γ̇Δt = 0.02, 130 strain units per case, the first 15 left out).
#
# `[mpiexec -n 2] python demos/ch3_4_1_shape_memory.py [--profile quick|dissertation] [--alphas A ...] [--ladder R ...] [--smoke] [--out DIR] [--record]`

# +
import argparse
import sys
import time
from pathlib import Path

import numpy as np
from scipy.signal import find_peaks

from rbc_fem._dolfinx import MPI
from rbc_fem.analysis.motion import classify_records
from rbc_fem.membrane import Ring2DParameters, get_rest_shape
from rbc_fem.runs import RESULTS_DIR, demo_arguments, markdown_table, run_case, run_cases, write_results
from rbc_fem.scene import load_scene

_extra = argparse.ArgumentParser(add_help=False)
_extra.add_argument("--alphas", nargs="+", type=float, help="quick profile: the α values (default 0.05)")
_extra.add_argument("--ladder", nargs="+", type=float, help="quick profile: the Ca/α values (default the ladder below)")
_known, sys.argv[1:] = _extra.parse_known_args()
args = demo_arguments("§3.4.1: n_TT/n_TB against 1/Ca_B^alpha (Fig. 3.20) and the energy peaks (Fig. 3.22)",
                      "output/ch3_4_1_shape_memory", parents=[_extra])
comm = MPI.COMM_WORLD
SCENE = "ch3_4_intermittency"
NAME = "ch3_4_1_shape_memory"
out = Path(args.out)
BASE = load_scene(SCENE, profile=args.profile)
CA_PER_SHEAR = 9.0934e-4   # s: the dissertation's Ca / γ̇ (as demos/ch3_4_intermittency.py)
GAMMA_BASE = 4850.0        # 1/s: the scene's t_end is the span at this shear rate
WIDTH_UM = 10.0            # the narrow channel
STRAIN = BASE["time"]["t_end"] * GAMMA_BASE
TRANSIENT = 15.0 if args.profile == "quick" else 50.0
SLOPE_DISSERTATION = -0.45
# -

# ## The cases
#
# Each case is (α, Ca/α): the transitions scale with α (Fig. 3.19), so one ladder of Ca/α serves
# every α. The quick profile runs α = 1 on the ladder 2.95 … 3.1, four cases of 130 strain units
# (the quick lattice's narrow-channel transition lies between Ca = 2.9, TB (§3.4's demo), and 3.1,
# SW, at α = 1: a first ladder 3.1 … 3.6 swung at 3.1 and 3.2 there, 2026-12-20); `--alphas` picks
# others (e.g. `--alphas 1 0.05`), `--ladder` other Ca/α values (e.g. a bisection of a gap). α = 0.05 is costly: at γ̇ ≈ 160 1/s the automatic Δt is capped
# at 400 × the explicit estimate, 1.08e-5 s (not γ̇Δt = 0.02), so 130 strain units are ≈ 74 000
# steps per case (≈ 10 min of CPU), against 6 500 at α = 1. The dissertation profile adds α = 0.1 and 0.5 and a finer ladder
# round the dissertation's window (3.237-3.242 at α = 1; Ca_B^α = 0.8137, 0.8140 at α = 0.05,
# Fig. 3.21), 485 strain units each, with the scene's explicit coupling at Δt = 1e-8 s: 1.4·10⁷
# steps per case at α = 1, 20 times that at α = 0.05, 4·10⁹ steps for the 36 cases (years of CPU
# at ≥ 10 ms per step on that grid); not run.

# +
if args.profile == "quick":
    LADDER = tuple(_known.ladder) if _known.ladder else (2.95, 3.0, 3.05, 3.1)
    ALPHAS = tuple(_known.alphas) if _known.alphas else (1.0,)
else:
    LADDER = (3.20, 3.230, 3.237, 3.240, 3.242, 3.25, 3.255, 3.26, 3.30)
    ALPHAS = (1.0, 0.5, 0.1, 0.05)
CASES = [(a, r) for a in ALPHAS for r in LADDER]


def ca_b_alpha(ca: float, alpha: float) -> float:
    """Ca_B^α = μ R0³ γ̇ / (α k_b l0) = Ca / (4α) (§3.4.1)."""
    return ca / (4.0 * alpha)


def overrides(alpha, ratio):
    gamma = alpha * ratio / CA_PER_SHEAR
    L = BASE["domain"]["size_um"][0]
    return {"flow": {"shear_rate": gamma}, "cell": {"alpha": alpha, "center_um": [L / 2, WIDTH_UM / 2]},
            "domain": {"size_um": [L, WIDTH_UM]}, "time": {"t_end": STRAIN / gamma}}
# -

# ## The energy barrier (Fig. 3.22's dashed line)
#
# "the cell has the initial biconcave shape but its phase angle is shifted by 90 degrees": the
# rest polygon with every particle moved a quarter of the membrane along it (N/4 = 19 places, so
# the marked dimple particle sits at the rim), its energy E_l + E_b + Γ_s (2.6)-(2.8) per unit
# thickness with the case's α; the rest shape itself has E_b = (1 − α) × its uniform part.

# +
def energy_barrier(alpha: float) -> float:
    c = BASE["cell"]
    p = Ring2DParameters(k_l=c["k_l"], k_b=c["k_b"], k_s=c["k_s"], R0=c["radius_um"] * 1e-6, N=c["n_particles"],
                         alpha=alpha)
    rest = get_rest_shape(p, swelling_ratio=c["swelling_ratio"])
    model = rest.model(alpha=alpha)
    return model.energy(np.roll(rest.X, -(p.N // 4), axis=0))


def energy_peaks(t, e, transient_s):
    """The local maxima of E(t) after the transient (prominence: 20 % of its range there)."""
    keep = t >= t[0] + transient_s
    e = np.asarray(e)[keep]
    if e.size < 3:
        return np.zeros(0)
    idx, _ = find_peaks(e, prominence=0.2 * float(np.ptp(e)) if np.ptp(e) > 0 else None)
    return e[idx]
# -

# ## The runs (farmed over the ranks, :func:`rbc_fem.runs.run_cases`)

# +
def run_one(case, sub):
    alpha, ratio = case
    t0, c0 = time.perf_counter(), time.process_time()
    r = run_case(SCENE, out / f"alpha{alpha:g}_ca_over_alpha{ratio:g}", profile=args.profile,
                 overrides=overrides(alpha, ratio), steps=4 if args.smoke else None, comm=sub)
    g = r.summary["flow"]["shear_rate_1_per_s"]
    t = np.array(r.column("t_s"))
    transient = 0.0 if args.smoke else TRANSIENT / g
    m = classify_records(r.rows, transient=transient)
    peaks = energy_peaks(t, r.column("E_total"), transient)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    print(f"α = {alpha:g} Ca/α = {ratio:g}: {m.kind} {m.events} ({wall:.0f} s wall, {cpu:.0f} s CPU)", flush=True)
    return dict(alpha=alpha, ratio=ratio, ca=alpha * ratio, kind=m.kind, events=m.events,
                n_tt=m.events.count("T"), n_tb=m.events.count("B"), tt_per_cycle=m.tt_per_cycle,
                tb_per_cycle=m.tb_per_cycle, peaks=peaks.tolist(), ca_rbc=r.summary["flow"]["capillary_number"],
                status=r.summary["status"], max_area_error=r.summary["cell"]["max_area_error"],
                max_perimeter_error=r.summary["cell"]["max_perimeter_error"], steps=r.summary["steps"],
                wall=wall, cpu=cpu)


t_farm = time.perf_counter()
results = run_cases(run_one, CASES, comm)
farm_wall = time.perf_counter() - t_farm
# -

# ## Fig. 3.20: n_TT / n_TB against 1/Ca_B^α − 1/Ca_B^α|_c
#
# n_TT / n_TB of a case: the ratio of its TT and TB events after the transient (0 for pure TB, ∞
# for pure SW; in an intermittent history the run lengths' means tt_per_cycle / tb_per_cycle are
# reported beside it). Ca_B^α|_c of an α: the midpoint between its highest non-SW case and its
# lowest SW case above it (the boundary's uncertainty is half that gap, stated in the table). The
# slope: a least-squares line through the intermittent cases with n_TT ≥ n_TB (all α together).

# +
def tt_over_tb(r):
    return r["n_tt"] / r["n_tb"] if r["n_tb"] else float("inf") if r["n_tt"] else float("nan")


SW = ("swinging", "tank-treading")   # pure TT: swinging, or tank-treading with a negligible swing


def tt_boundary(rs):
    """(Ca_B^α at the TT boundary, its half-uncertainty) from the cases of one α, or None."""
    rs = sorted(rs, key=lambda r: r["ca"])
    for lo, hi in zip(rs, rs[1:]):
        if lo["kind"] not in SW and all(r["kind"] in SW for r in rs if r["ca"] >= hi["ca"]):
            a, b = ca_b_alpha(lo["ca"], lo["alpha"]), ca_b_alpha(hi["ca"], hi["alpha"])
            return 0.5 * (a + b), 0.5 * (b - a)
    return None


boundaries = {a: tt_boundary([r for r in results if r["alpha"] == a]) for a in ALPHAS}
fig_rows, xs, ys = [], [], []
for r in results:
    cb = ca_b_alpha(r["ca"], r["alpha"])
    bnd = boundaries[r["alpha"]]
    x = 1.0 / cb - 1.0 / bnd[0] if bnd else float("nan")
    y = tt_over_tb(r)
    r.update(ca_b=cb, x=x, y=y)
    if r["kind"] == "intermittent" and np.isfinite(x) and y >= 1.0:
        xs.append(x)
        ys.append(y)
    fig_rows.append([f"{r['alpha']:g}", f"{r['ca']:.4g}", f"{r['ca_rbc']:.4g}", f"{cb:.4f}", r["kind"], r["events"] or "—",
                     r["n_tb"], r["n_tt"], f"{y:.3g}",
                     "—" if not np.isfinite(r["tt_per_cycle"]) else f"{r['tt_per_cycle']:.2g} : {r['tb_per_cycle']:.2g}",
                     f"{x:+.4f}" if np.isfinite(x) else "—", f"{r['max_area_error']:.1e}", r["steps"], f"{r['cpu']:.0f}"])
slope = float(np.polyfit(xs, ys, 1)[0]) if len(set(xs)) >= 2 else float("nan")
# -

# ## Fig. 3.22: the energy peaks at α = 0.05 against the barrier
#
# (At α = 0.05 when it runs; else at the smallest α run, stated in the results.)

# +
A_ENERGY = 0.05 if 0.05 in ALPHAS else min(ALPHAS)   # Fig. 3.22's α, or the smallest one run
barrier = energy_barrier(A_ENERGY)
energy_rows, checks = [], []
for r in (r for r in results if r["alpha"] == A_ENERGY):
    p = np.asarray(r["peaks"])
    r.update(peak_mean=float(p.mean()) if p.size else float("nan"), peak_min=float(p.min()) if p.size else float("nan"),
             peak_max=float(p.max()) if p.size else float("nan"))
    energy_rows.append([f"{r['ca_b']:.4f}", f"{r['ca']:.4g}", r["kind"], r["events"] or "—", p.size,
                        f"{1e12 * r['peak_min']:.4g}", f"{1e12 * r['peak_mean']:.4g}", f"{1e12 * r['peak_max']:.4g}",
                        "yes" if r["peak_max"] >= barrier else "no", "yes" if r["peak_min"] < barrier else "no"])
# -

# ## Checks: the dissertation's outcomes
#
# Asserted on a full run, each recorded first (the verdict goes into the results):
#
# 1. conservation (area 0.1 %, perimeter 0.5 %), every run completed;
# 2. at each α the ladder's lowest case is not SW and its highest is SW (the TT boundary is
#    bracketed), and n_TT / n_TB does not fall as Ca_B^α rises (Fig. 3.20's monotone trend);
# 3. at α = 0.05 an intermittent case with one TB and one TT per cycle exists ("not eliminated");
# 4. Fig. 3.22: in a case with at least one TT per cycle (SW or intermittent) the largest energy
#    peak reaches the barrier; in a case with at least one TB (TB or intermittent) the smallest
#    peak lies below it.
#
# The slope is reported beside −0.45, not asserted (the figure's scale of x is not in the text).

# +
failures = []
if not args.smoke:
    def check(ok, what):
        if not ok:
            failures.append(what)

    for r in results:
        check(r["status"] == "completed", f"α = {r['alpha']:g}, Ca = {r['ca']:.4g}: {r['status']}")
        check(r["max_area_error"] < 1e-3 and r["max_perimeter_error"] < 5e-3,
              f"α = {r['alpha']:g}, Ca = {r['ca']:.4g}: area/perimeter {r['max_area_error']:.1e}/{r['max_perimeter_error']:.1e}")
    for a in ALPHAS:
        rs = sorted((r for r in results if r["alpha"] == a), key=lambda r: r["ca"])
        check(boundaries[a] is not None, f"α = {a:g}: the TT boundary is not bracketed ({[r['kind'] for r in rs]})")
        y = [0.0 if r["kind"] == "tumbling" else r["y"] for r in rs if r["kind"] in ("tumbling", "intermittent") + SW]
        check(all(p <= q for p, q in zip(y, y[1:])), f"α = {a:g}: n_TT/n_TB not rising with Ca_B^α: {y}")
    one_one = [r for r in results if r["alpha"] == 0.05 and r["kind"] == "intermittent"
               and abs(r["tt_per_cycle"] - 1) < 0.5 and abs(r["tb_per_cycle"] - 1) < 0.5]
    if 0.05 in ALPHAS:  # (not checked when α = 0.05 did not run)
        check(bool(one_one), "α = 0.05: no intermittent case with 1 TB : 1 TT per cycle")
    for r in results:
        if r["alpha"] != A_ENERGY or not r["peaks"]:
            continue
        if r["n_tt"]:
            check(r["peak_max"] >= barrier, f"Ca_B^α = {r['ca_b']:.4f} ({r['kind']}): largest peak "
                                            f"{1e12 * r['peak_max']:.4g} pJ/m below the barrier {1e12 * barrier:.4g}")
        if r["n_tb"]:
            check(r["peak_min"] < barrier, f"Ca_B^α = {r['ca_b']:.4f} ({r['kind']}): smallest peak "
                                           f"{1e12 * r['peak_min']:.4g} above the barrier {1e12 * barrier:.4g}")
# -

# ## Results beside the dissertation's

# +
bnd_text = "; ".join(f"α = {a:g}: " + (f"{b[0]:.4f} ± {b[1]:.4f} (Ca = {4 * a * b[0]:.4g})" if b else "not bracketed")
                     for a, b in boundaries.items())
verdict = ("not checked (smoke run)" if args.smoke else "all as in the dissertation" if not failures
           else "MISMATCH: " + "; ".join(failures))
text = "\n\n".join([
    f"# §3.4.1: the intermittent state against Ca_B^α (profile {args.profile}{', SMOKE: 4 steps' if args.smoke else ''})",
    f"Demo `demos/{NAME}.py`, scene `rbc_fem/scenes/{SCENE}.toml` in the narrow channel ({BASE['domain']['size_um'][0]:g} × "
    f"{WIDTH_UM:g} µm, h = {BASE['domain']['h_um']:g} µm, N = {BASE['cell']['n_particles']}, {BASE['cell']['coupling']} "
    f"coupling), {STRAIN:.0f} strain units per case, the first {TRANSIENT:g} left out. γ̇ = Ca / {CA_PER_SHEAR} s "
    "(the dissertation's Ca; rbc_fem's own mapping, in the table, is 0.14 % higher). Ca_B^α = Ca / (4α).",
    "Dissertation (narrow channel): Fig. 3.20, n_TT/n_TB against 1/Ca_B^α − 1/Ca_B^α|_c for α = 0.05 … 1, slope "
    f"{SLOPE_DISSERTATION} in the more-TT-than-TB regime, the 1 : 1 regime kept at α = 0.05; Fig. 3.21, 1 TB : 1 TT at "
    "Ca_B^α = 0.8137 and 0.8140 (α = 0.05); Fig. 3.22, energy peaks around the intermittent state at α = 0.05 "
    "against the barrier (the rest shape, phase shifted by 90°).",
    "## Fig. 3.20",
    markdown_table(["α", "Ca", "Ca (rbc_fem)", "Ca_B^α", "motion", "events", "TB", "TT", "n_TT / n_TB",
                    "TT : TB per cycle (runs)", "x = 1/Ca_B^α − 1/Ca_B^α|_c", "max area err", "steps", "CPU (s)"], fig_rows),
    f"TT boundary Ca_B^α|_c (midpoint of the last non-SW and first SW case): {bnd_text} (dissertation, α = 1: "
    f"Ca = 3.242, Ca_B^α = {ca_b_alpha(3.242, 1):.4f}). Slope of n_TT/n_TB against x over the intermittent cases with "
    f"n_TT ≥ n_TB ({len(xs)} points): **{slope:.3g}** (dissertation: {SLOPE_DISSERTATION}"
    + (f", {slope / SLOPE_DISSERTATION:.2g}×" if np.isfinite(slope) else "; fewer than two distinct points here") + ").",
    f"## Fig. 3.22 (α = {A_ENERGY:g}; the dissertation's: 0.05)",
    f"Energy barrier (rest shape, particles moved N/4 along it): {1e12 * barrier:.4g} pJ/m (E per unit thickness, 1 pJ/m = 1e-12 N).",
    markdown_table(["Ca_B^α", "Ca", "motion", "events", "peaks", "min peak (pJ/m)", "mean", "max",
                    "max ≥ barrier", "min < barrier"], energy_rows),
    "Peaks: local maxima of E_total after the transient with a prominence of 20 % of its range.",
    f"CPU {sum(r['cpu'] for r in results):.0f} s in all; the demo's wall time {farm_wall:.0f} s on {comm.size} rank(s).",
    f"## Outcomes versus the dissertation\n\n{verdict}",
    f"![Figs. 3.20 and 3.22]({NAME}.png)",
])
numbers = {f"alpha{r['alpha']:g}_r{r['ratio']:g}": {k: r[k] for k in ("kind", "events", "n_tb", "n_tt", "ca_b", "steps",
                                                                     "max_area_error")} for r in results}
numbers["barrier"] = {"E_J_per_m": barrier}
write_results(NAME, text, out, args.record, comm, numbers=numbers)
# -

# ## The figure: Fig. 3.20 (left) and Fig. 3.22 (right)

# +
if comm.rank == 0:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 3.8))
    for k, a in enumerate(ALPHAS):
        rs = [r for r in results if r["alpha"] == a and r["kind"] == "intermittent" and np.isfinite(r["x"])]
        ax1.plot([r["x"] for r in rs], [r["y"] for r in rs], "os^vd"[k % 5], label=f"α = {a:g}")
    if np.isfinite(slope):
        xx = np.linspace(min(xs), max(xs), 2)
        ax1.plot(xx, np.polyval(np.polyfit(xs, ys, 1), xx), "k--", lw=0.8, label=f"slope {slope:.2g}")
    ax1.set_xlabel(r"$1/Ca_B^\alpha - 1/Ca_B^\alpha|_c$")
    ax1.set_ylabel(r"$n_{TT} / n_{TB}$ per cycle")
    ax1.set_title("Fig. 3.20: intermittent state, narrow channel", fontsize=9)
    ax1.legend(fontsize=8)
    rs = [r for r in results if r["alpha"] == A_ENERGY and r["peaks"]]
    if rs:
        cb = np.array([r["ca_b"] for r in rs])
        mean = np.array([r["peak_mean"] for r in rs]) * 1e12
        err = np.array([[r["peak_mean"] - r["peak_min"], r["peak_max"] - r["peak_mean"]] for r in rs]).T * 1e12
        ax2.errorbar(cb, mean, yerr=err, fmt="o", capsize=3)
    ax2.axhline(1e12 * barrier, ls="--", color="k", lw=0.8, label="energy barrier")
    ax2.set_xlabel(r"$Ca_B^\alpha$")
    ax2.set_ylabel("energy peaks (pJ/m)")
    ax2.set_title(f"Fig. 3.22: α = {A_ENERGY:g}, narrow channel", fontsize=9)
    ax2.legend(fontsize=8)
    fig.tight_layout()
    out.mkdir(parents=True, exist_ok=True)
    fig.savefig(out / f"{NAME}.png", dpi=110)
    if args.record:
        fig.savefig(RESULTS_DIR / f"{NAME}.png", dpi=110)
    plt.close(fig)
assert not failures, failures
# -
