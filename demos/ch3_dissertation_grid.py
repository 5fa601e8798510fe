# # Chapter 3 on the dissertation's grid: one case per section, beside the quick profile
#
# The quick profiles of the Chapter 3 demos run a coarser grid (h = 1/4 µm) in a shorter periodic
# channel (24-40 µm); their claim to represent the dissertation rests on running the same cases on
# the dissertation's grid: 80 × 20 / 80 × 10 µm (100 × W for §3.1.1) at h = 1/8 µm, N = 76. This
# script runs one named case of a section there, with *the quick profile's coupling, Δt and span*
# (so the grid and the channel's length are the only differences), and prints the numbers the
# section's demo reports for it. The dissertation's own scheme, explicit coupling at Δt = 1e-8 s,
# is out of reach here: the §3.2 span at γ̇ = 500 1/s (0.05 s) is 5e6 explicit steps, ≈ 14 h at the
# 10 ms per step of the bare fluid step on this grid, ≈ 2 days at the 33 ms with advection.
#
# §3.1.2's go-and-stop cases run in two legs, as demos/ch3_1_go_and_stop.py runs them (the shear
# up to t_stop, then the walls at rest, continued from the go leg's state), with that demo's quick
# t_stop, relaxation and Δt per leg, and report what it reports (the marked particle's phase angle
# and membrane shift at the stop and at the end, the time it takes to come back, the energy).
#
# `python demos/ch3_dissertation_grid.py CASE [--out DIR]` (one case, serial; `--list` names them;
# `--steps N` for a timed start, N steps per leg). Results: docs/results/ch3_dissertation_grid.md.

# +
import argparse
import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rbc_fem._dolfinx import MPI
from rbc_fem.analysis import center_of_mass, inclination_angle
from rbc_fem.analysis.angles import unwrap_axis_angle
from rbc_fem.analysis.motion import classify_records, rotation_events
from rbc_fem.io.membrane_xdmf import read_membrane
from rbc_fem.runs import run_case

GRID = {"h_um": 0.125}
SEMI = {"coupling": "semi-implicit", "implicit_solve": "direct"}
OUT = {"every": 10, "xdmf": False, "plots": False}
CA_PER_SHEAR = 9.0934e-4   # s: the dissertation's Ca / γ̇ (demos/ch3_4_intermittency.py)


@dataclass(frozen=True)
class GoAndStop:
    """A §3.1.2 case in two legs (demos/ch3_1_go_and_stop.py's `Case`, with its quick t_stop,
    relaxation leg and Δt): shear at Ca up to t_stop, then the walls at rest for ``relax`` s."""
    alpha: float
    ca: float
    width_um: float
    t_stop: float
    relax: float
    dt_go: float | str
    dt_rest: float

    def legs(self) -> tuple[dict, dict]:
        """The overrides of the go leg and of the rest leg on the scene's dissertation profile."""
        common = {"domain": {"size_um": [80.0, self.width_um], **GRID},
                  "cell": {"alpha": self.alpha, "implicit_solve": "direct"},
                  "output": {"xdmf": "membrane", "plots": False}}
        go = {**common, "flow": {"capillary_number": self.ca, "t_stop": self.t_stop},
              "time": {"dt": self.dt_go, "t_end": self.t_stop}}
        rest = {**common, "flow": {"capillary_number": 0.0, "t_stop": self.t_stop},
                "time": {"dt": self.dt_rest, "t_end": self.t_stop + self.relax}}
        return go, rest


# name: (scene, overrides on the dissertation profile (a GoAndStop for the two-leg cases),
#        transient (s) left out of the classification (None for the two-leg cases))
CASES = {
    # §3.2 (b): Ca = 0.455 in the narrow channel, α = 0.05; quick span 2.2 × 40 ms, at Δt = 2e-5 s
    # (the quick profile's scene file records its TT period at 2e-5 s too: 34.23 ms, 33.80 at 1e-5 s)
    "s3.2_b_alpha0.05": ("ch3_2_motions", {
        "domain": {"size_um": [80.0, 10.0], **GRID}, "flow": {"shear_rate": 500.0},
        "cell": {"alpha": 0.05, **SEMI}, "time": {"dt": 2e-5, "t_end": 2.2 * 0.04}, "output": OUT}, 0.2 * 0.088),
    # §3.2 (b): α = 0.1, quick span 2.6 × 40 ms, at Δt = 2e-5 s (quick: 40.69 ms at 2e-5 s, 40.19 at 1e-5 s)
    "s3.2_b_alpha0.1": ("ch3_2_motions", {
        "domain": {"size_um": [80.0, 10.0], **GRID}, "flow": {"shear_rate": 500.0},
        "cell": {"alpha": 0.1, **SEMI}, "time": {"dt": 2e-5, "t_end": 2.6 * 0.04}, "output": OUT}, 0.2 * 0.104),
    # §3.2 (a): α = 1, Ca = 9.093 in the wide channel (SW with TT), quick span 1.3 × 40 ms × 500/1e4
    "s3.2_a_Ca9.093": ("ch3_2_motions", {
        "domain": {"size_um": [80.0, 20.0], **GRID}, "flow": {"shear_rate": 1e4},
        "cell": {"alpha": 1.0, **SEMI}, "time": {"dt": 2e-6, "t_end": 1.3 * 0.04 * 500 / 1e4},
        "numerics": {"advection": "auto"}, "output": OUT}, 0.2 * 0.0026),
    # §3.4: α = 1, wide channel, Ca = 4.41 (the dissertation's intermittent 1 TB : 1 TT), 130 γ̇t
    # (and Ca = 4.2, 4.7 on either side of the text's window 4.274-4.456: at the 80 µm period on the
    # quick lattice 4.2 is intermittent and 4.41 tank-treads, benchmarks/confinement_period.py)
    **{f"s3.4_wide_Ca{ca:g}": ("ch3_4_intermittency", {
        "domain": {"size_um": [80.0, 20.0], **GRID}, "flow": {"shear_rate": ca / CA_PER_SHEAR},
        "cell": {"alpha": 1.0, "center_um": [40.0, 10.0], **SEMI},
        "time": {"dt": "auto", "t_end": 130.0 * CA_PER_SHEAR / ca},
        "numerics": {"shear_strain_per_step": 0.02, "advection": "auto"}, "output": OUT}, 15.0 * CA_PER_SHEAR / ca)
       for ca in (4.41, 4.2, 4.7)},
    # W = 30 and 40 µm at Ca = 4.8: tumbling at the 24 µm period, intermittent at 80 µm on the quick
    # lattice (benchmarks/confinement_period.py); advection off as there (with it, "auto" takes the
    # Lie step above W ≈ 25 µm, which the guard stopped at γ̇Δt = 0.02: demos/ch3_4_confinement.py)
    **{f"s3.4_W{w:g}_Ca4.8": ("ch3_4_intermittency", {
        "domain": {"size_um": [80.0, w], **GRID}, "flow": {"shear_rate": 4.8 / CA_PER_SHEAR},
        "cell": {"alpha": 1.0, "center_um": [40.0, w / 2], **SEMI},
        "time": {"dt": "auto", "t_end": 130.0 * CA_PER_SHEAR / 4.8},
        "numerics": {"shear_strain_per_step": 0.02, "advection": False}, "output": OUT}, 15.0 * CA_PER_SHEAR / 4.8)
       for w in (30.0, 40.0)},
    # §3.1.1: α = 0, s* = 0.9, χ = 0.4 (W = 14 µm), 100 µm channel, γ̇Δt = 0.0025, 20 ms (quick span)
    "s3.1.1_W14_s0.9": ("ch3_1_tank_treading", {
        "domain": {"size_um": [100.0, 14.0], **GRID}, "cell": {"swelling_ratio": 0.9},
        "time": {"t_end": 0.02}, "numerics": {"shear_strain_per_step": 0.0025},
        "output": {"every": 20}}, 0.012),
    # §3.5: α = 0, Ca = 9.093 (Table 3.1), 80 × 10 µm, 130 ms (the quick span), Δt = 5e-6 s: the quick
    # profile's 1e-5 s moves the cell (2.5 cm/s) by 2 cells of h = 1/8 µm, beyond the membrane CFL bound
    "s3.5_alpha0_Ca9.093": ("ch3_5_poiseuille", {
        "domain": {"size_um": [80.0, 10.0], **GRID}, "flow": {"capillary_number": 9.093},
        "cell": {"alpha": 0.0, "center_um": [40.0, 5.5], "implicit_solve": "direct"},
        "time": {"dt": 5e-6, "t_end": 0.13}, "output": {"every": 40, "xdmf": False}}, 0.065),
    # §3.2 (a): α = 1, Ca = 0.455 (TB) and 90.934 (TT) in the wide channel: the quick spans
    # 1.25 and 1.4 × 40 ms × 500/γ̇, Δt = min(1e-5 s, 0.02/γ̇) (demos/ch3_2_motions.py)
    "s3.2_a_Ca0.455": ("ch3_2_motions", {
        "domain": {"size_um": [80.0, 20.0], **GRID}, "flow": {"shear_rate": 500.0},
        "cell": {"alpha": 1.0, **SEMI}, "time": {"dt": 1e-5, "t_end": 1.25 * 0.04},
        "numerics": {"advection": "auto"}, "output": OUT}, 0.2 * 0.05),
    "s3.2_a_Ca90.93": ("ch3_2_motions", {
        "domain": {"size_um": [80.0, 20.0], **GRID}, "flow": {"shear_rate": 1e5},
        "cell": {"alpha": 1.0, **SEMI}, "time": {"dt": 2e-7, "t_end": 1.4 * 0.04 * 500 / 1e5},
        "numerics": {"advection": "auto"}, "output": OUT}, 0.2 * 0.00028),
    # §3.1.2 go-and-stop, the quick legs of demos/ch3_1_go_and_stop.py: A (α = 1) 2 ms of shear
    # at γ̇Δt = 0.01, 6 ms at rest; C (α = 0) 40 + 15 ms; B (α = 0.05) 50 + 80 ms
    "s3.1.2_A_alpha1": ("ch3_1_go_and_stop", GoAndStop(1.0, 6.365, 20.0, 2.0e-3, 6e-3, "auto", 1e-5), None),
    "s3.1.2_C_alpha0": ("ch3_1_go_and_stop", GoAndStop(0.0, 0.091, 20.0, 40e-3, 15e-3, 2.5e-5, 2.5e-5), None),
    "s3.1.2_B_alpha0.05": ("ch3_1_go_and_stop", GoAndStop(0.05, 0.182, 10.0, 50e-3, 80e-3, 1e-5, 1e-5), None),
}
# -

# ## Run one case and measure it
#
# Shear flow: the motion classified from θ and φ (:func:`rbc_fem.analysis.motion.classify_records`,
# as the demos of §3.2-§3.4), θ's mean and amplitude over the window. Poiseuille flow: ψ = η − θ,
# the marked particle's angle on the membrane, and its mean rate over the last half of the run
# (the full-circuit period 360°/|dψ/dt| of demos/ch3_5_poiseuille.py), the mass centre's offset.

# +
def measure(rows, transient, poiseuille=False):
    t = np.array([r["t_s"] for r in rows])
    th = np.array([r["theta_deg"] for r in rows])
    w = t >= transient
    m = classify_records(rows, transient=transient)
    out = {"kind": m.kind, "events": m.events,
           "tumbling_period_ms": 1e3 * float(np.mean(m.tumbling_periods)) if m.tumbling_periods.size else None,
           "tank_treading_period_ms": 1e3 * float(np.mean(m.tank_treading_periods)) if m.tank_treading_periods.size else None,
           "theta_mean_deg": float(np.degrees(m.theta_mean)), "theta_amplitude_deg": float(np.degrees(m.theta_amplitude)),
           "theta_window_mean_deg": float(th[w].mean()), "theta_window_amplitude_deg": float(0.5 * np.ptp(th[w])),
           "event_times_ms": [1e3 * float(x) for x in m.event_times]}
    phi = np.array([r["phi_deg"] for r in rows])[t >= m.window[0]]
    out["phi_window_range_deg"] = None if "T" in m.events else [float(phi.min()), float(phi.max())]  # as ch3_2_motions
    if poiseuille:
        eta = np.unwrap(np.radians([r["eta_deg"] for r in rows]))
        psi = eta - unwrap_axis_angle(np.radians(th))
        h = t >= 0.5 * t[-1]
        rate = float(np.polyfit(t[h], psi[h], 1)[0])
        yc = np.array([r["yc_um"] for r in rows])
        out.update(dpsi_window_deg=float(np.degrees(psi[h][-1] - psi[h][0])),
                   T_full_ms=2e3 * np.pi / abs(rate), T_half_ms=1e3 * np.pi / abs(rate),
                   yc_window_um=[float(yc[h].min()), float(yc[h].max())], yc_mean_window_um=float(yc[h].mean()))
    return out


def membrane_shift(X, marked):
    """Δi of demos/ch3_1_go_and_stop.py: the particles between the marked one and the one at the
    centre of the dimple on its side, modulo N/2, in [−N/4, N/4] (0 in the dimple, ±N/4 at the rim)."""
    d = X - center_of_mass(X)
    th = inclination_angle(X)
    short, long_ = np.array([-np.sin(th), np.cos(th)]), np.array([np.cos(th), np.sin(th)])
    same_side = np.flatnonzero(np.sign(d @ short) == np.sign(d[marked] @ short))
    at_dimple = same_side[np.argmin(np.abs(d[same_side] @ long_))]
    half = X.shape[0] // 2
    di = (marked - at_dimple) % half
    return int(di - half if di > half // 2 else di)


def run_go_and_stop(case: GoAndStop, out: Path, steps):
    """Both legs of a §3.1.2 case and the numbers demos/ch3_1_go_and_stop.py reports for it."""
    o_go, o_rest = case.legs()
    go = run_case("ch3_1_go_and_stop", out / "go", profile="dissertation", overrides=o_go, steps=steps,
                  comm=MPI.COMM_SELF)
    rest = run_case("ch3_1_go_and_stop", out / "rest", profile="dissertation", overrides=o_rest, steps=steps,
                    continue_from=go, comm=MPI.COMM_SELF)
    rows = go.rows + rest.rows[1:]
    t, phi, E = (np.array([r[k] for r in rows]) for k in ("t_s", "phi_deg", "E_total"))
    t_go_end = go.rows[-1]["t_s"]
    after = t > t_go_end
    E_rest, E_peak = rows[0]["E_total"], E.max()
    back = np.flatnonzero(after & (np.abs(phi) < 5.0))
    tail = t >= t[-1] - 0.5 * (t[-1] - t_go_end)
    marked = go.summary["cell"]["marked_particle"]
    shift = [membrane_shift(read_membrane(r.out / "membrane.xdmf").X[-1], marked) for r in (go, rest)]
    return rest, {
        "t_stop_ms": 1e3 * t_go_end, "t_end_ms": 1e3 * t[-1],
        "phi_stop_deg": float(phi[~after][-1]), "phi_end_deg": float(phi[-1]),
        "rim_passages": int(len(rotation_events(t[~after], np.radians(phi[~after])))) if (~after).sum() > 1 else 0,
        "shift_stop": shift[0], "shift_end": shift[1], "n_quarter": go.initial_X.shape[0] // 4,
        "phi_drift_tail_deg": float(np.degrees(np.ptp(np.unwrap(np.radians(phi[tail]), period=np.pi)))),
        "E_rest": E_rest, "E_peak": E_peak, "E_end": float(E[-1]),
        "E_excess_end": float((E[-1] - E_rest) / (E_peak - E_rest)) if E_peak > E_rest else float("nan"),
        "t_back_ms": 1e3 * float(t[back[0]] - t_go_end) if back.size else float("nan"),
        "max_area_error": max(abs(r["area_error"]) for r in rows),
        "max_perimeter_error": max(abs(r["perimeter_error"]) for r in rows),
        "steps": go.summary["steps"] + rest.summary["steps"], "dt_go_s": go.summary["dt_s"],
        "dt_rest_s": rest.summary["dt_s"], "ms_per_step_go": go.summary["ms_per_step"],
        "ms_per_step_rest": rest.summary["ms_per_step"], "status": [go.summary["status"], rest.summary["status"]],
        "domain": go.summary["domain"], "capillary_number": go.summary["flow"]["capillary_number"],
        "shear_rate_1_per_s": go.summary["flow"]["shear_rate_1_per_s"]}


def main():
    ap = argparse.ArgumentParser(description="one Chapter 3 case on the dissertation's grid")
    ap.add_argument("case", nargs="?", choices=sorted(CASES))
    ap.add_argument("--out", default=None)
    ap.add_argument("--steps", type=int, default=None, help="a timed start of this many steps")
    ap.add_argument("--list", action="store_true")
    a = ap.parse_args()
    if a.list or a.case is None:
        print("\n".join(sorted(CASES)))
        return
    scene, overrides, transient = CASES[a.case]
    out = Path(a.out or f"output/ch3_dissertation_grid/{a.case}")
    c0, w0 = time.process_time(), time.perf_counter()
    if isinstance(overrides, GoAndStop):
        r, m = run_go_and_stop(overrides, out, a.steps)
        m.update(case=a.case, scene=scene, wall_s=time.perf_counter() - w0, cpu_s=time.process_time() - c0)
        (out / "grid_measures.json").write_text(json.dumps(m, indent=1, default=float) + "\n")
        print(json.dumps(m, default=float))
        return
    r = run_case(scene, out, profile="dissertation", overrides=overrides, steps=a.steps, comm=MPI.COMM_SELF)
    cpu, wall = time.process_time() - c0, time.perf_counter() - w0
    m = measure(r.rows, transient if a.steps is None else 0.0, poiseuille=scene == "ch3_5_poiseuille")
    c = r.summary["cell"]
    m.update(case=a.case, scene=scene, steps=r.summary["steps"], dt_s=r.summary["dt_s"],
             ms_per_step=r.summary["ms_per_step"], wall_s=wall, cpu_s=cpu, status=r.summary["status"],
             max_area_error=c["max_area_error"], max_perimeter_error=c["max_perimeter_error"],
             domain=r.summary["domain"], capillary_number=r.summary["flow"]["capillary_number"])
    (r.out / "grid_measures.json").write_text(json.dumps(m, indent=1, default=float) + "\n")
    print(json.dumps(m, default=float))


if __name__ == "__main__":
    main()
# -
