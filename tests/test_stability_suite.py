"""Stability suite (issue 7 item 4): hard cases for both couplings, and two runs the guard must stop.

Every hard case is a scene built here (2D, h = 0.25 µm, the dissertation's channel widths 10 or
20 µm, periodic length shortened to 12 or 24 µm, the dissertation's membrane: s* = 0.481, α = 1,
N = 76, k_l = 5e-8 N, k_b = 5e-10 N, k_s = 1e-5 N), run through :func:`rbc_fem.simulation.run_scene`
with the run-time guard on (checked every step) for a fixed number of steps, twice:

* ``explicit``: the explicit coupling at ``time.dt = "auto"`` — ``numerics.dt_safety`` (0.5) × the
  a-priori estimate :func:`rbc_fem.ib.stability.explicit_dt_estimate`; this Δt is *the explicit Δt*
  Δt_e of the case (the dissertation-stiffness case runs at the estimate itself, dt_safety = 1);
* ``semi-implicit``: the semi-implicit coupling at ``SEMI_FACTOR`` × Δt_e, >= 100 wherever it is
  stable there. Where it is not, the case says so with the measured factors, and runs at a factor
  where it is (the assertions are not weakened).

Each asserts: no guard stop, a finite final state (checkpoint), conservation over the whole run
(§3.1.1: |area error| <= 1e-3, |perimeter error| <= 5e-3; the circle → s* case: the area converges
to the target s*·πR0², see its check) and a case-specific outcome. The two deliberately unstable
runs (explicit, 10× and 50× the estimate, through the CLI) must be stopped by the guard with the
explicit-IB message and a suggested Δt, exit status 3, and leave an intact output folder.

Run: ``.venv/bin/python -m pytest tests/test_stability_suite.py -q --durations=0 -s`` (marker
``stability``; ``-s`` prints one line of measured numbers per run). Measured 2026-12-15 (2-core
machine, the semi-implicit coupling on the monolithic fluid step, its direct solve — the scenes'
default; the earlier GMRES-route figures were the same to the digits shown — except the drift
case, on GMRES; Δt_e = 1.36e-8 s at h = 0.25 µm; the circle's 1.38e-8 s; 21 passed in 53 s):

| case | coupling | Δt / Δt_e | steps | max area err | max perimeter err | case-specific |
|---|---|---|---|---|---|---|
| dissertation k_l | explicit | 2 (the estimate) | 1500 | 7.5e-6 | 4.5e-5 | centre drift 0 |
| | semi-implicit | 100 | 200 | 6.9e-6 | 3.6e-5 | centre drift 0 |
| α = 1, Ca = 90.9 | explicit | 1 | 1500 | 1.3e-4 | 1.3e-3 | E ×2.0e4, shape change 0.39 R0 |
| | semi-implicit | 100 | 60 | 3.8e-4 | 2.8e-3 | E ×6.7e4, shape change 0.92 R0 |
| 0.5 µm from a wall | explicit | 1 | 1500 | 7.2e-6 | 4.6e-5 | min gap 0.500 µm |
| | semi-implicit | 100 | 200 | 7.2e-6 | 3.7e-5 | min gap 0.497 µm |
| circle → s* | explicit | 1 | 2000 | vs target 1.2e-4 (end) | 4.0e-4 (end) | |
| | semi-implicit | 3 (not 100) | 300 | vs target 2.8e-4 (end) | 5.9e-4 (end) | |
| go-and-stop | explicit | 1 | 3000 | 8.1e-6 | 5.6e-5 | E end/peak 0.66, u 2.3 % |
| | semi-implicit | 100 | 300 | 5.9e-6 | 8.5e-5 | E end/peak 0.44, u 2.9 % |
| Poiseuille Ca = 9.093 | explicit | 1 | 1500 | 7.8e-6 | 4.5e-5 | speed 0.96 u_max, E ×7 |
| | semi-implicit | 100 | 200 | 6.9e-6 | 3.7e-5 | speed 0.96 u_max, E ×188 |
| DLM gap 1.5 µm | explicit | 1 | 1500 | 3.9e-5 | 1.9e-4 | E ×9.5, shape change 1.8e-3 R0 |
| | semi-implicit | 100 (was 3 on the Lie step) | 400 | 8.9e-6 | 7.1e-5 | E ×569, shape change 1.8e-2 R0 |
| DLM gap 3 µm | explicit | 1 | 1000 | 1.5e-5 | 1.4e-4 | E ×9.8 |
| | semi-implicit | 100 | 300 | 1.1e-5 | 1.0e-4 | E ×267, enters the gap |
| fast drift, γ̇ = 2000 1/s | explicit | 1 | 1500 | 6.9e-6 | 4.4e-5 | speed 1.03 γ̇y |
| | semi-implicit (GMRES) | 3000 | 50 | 2.7e-4 | 3.5e-4 | drift 7.15 µm, 1.7e-4 R0 from direct |

(The semi-implicit runs cover 100× the explicit runs' physical time in fewer steps, so their
energy gains are larger.)

The two deliberately unstable runs: 10× the estimate in shear, stopped at step 5, 50× in Poiseuille
flow, stopped at step 2 (both by the fluid-speed 'energy' check). The ``Case.measured`` notes give
the measured factors where the semi-implicit coupling is not stable at 100×.
"""

from __future__ import annotations

import copy
import csv
import json
import math
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import h5py
import numpy as np
import pytest

from conftest import run_script
from rbc_fem.membrane import signed_area
from rbc_fem.scene import validate
from rbc_fem.run import run_scene
from rbc_fem.simulation import Simulation

pytestmark = pytest.mark.stability

H_UM = 0.25
R0_UM = 2.8
S_STAR = 0.481
N = 76
AREA_BOUND, PERIMETER_BOUND = 1e-3, 5e-3  # §3.1.1: area ±0.1 %, perimeter ±0.5 %
REST_HALF_THICKNESS_UM = 0.9911  # the s* = 0.481 rest shape: 7.651 µm × 1.982 µm
GUARD_STOP_CHECKS = {"non-finite", "wall", "cfl", "energy", "area", "perimeter"}


# ------------------------------------------------------------------------------------------------
# running a case
# ------------------------------------------------------------------------------------------------

@dataclass
class Run:
    coupling: str
    summary: dict
    rows: list[dict]
    times: np.ndarray          # output times (s)
    X: list[np.ndarray]        # membrane positions at the output times (m)
    final: dict                # the final checkpoint (rank 0's arrays)
    dt_explicit: float         # Δt_e of the case
    factor: float              # this run's Δt / Δt_e
    case: "Case"

    def col(self, name) -> np.ndarray:
        return np.array([r[name] for r in self.rows])


@dataclass
class Case:
    name: str
    doc: dict
    explicit_steps: int
    semi_steps: int
    semi_factor: float
    check: Callable[[Run], None]
    every: int = 50
    explicit_overrides: dict = field(default_factory=dict)
    conservation: str = "initial"   # "initial": §3.1.1 bounds vs the initial cell; "target": see circle
    measured: str = ""

    def scene(self, coupling: str, dt, steps: int, extra: dict | None = None):
        doc = copy.deepcopy(self.doc)
        doc.setdefault("cell", {})["coupling"] = coupling
        doc["time"] = {"dt": dt, "t_end": 1.0}
        doc["output"] = {"every": max(steps // 25, 1) if coupling == "semi-implicit" else self.every,
                         "plots": False}
        for sec, vals in (extra or {}).items():
            doc.setdefault(sec, {}).update(vals)
        return validate(doc, f"stability_{self.name}")


def explicit_dt(case: Case) -> float:
    """Δt_e: the explicit coupling's ``dt = "auto"`` (dt_safety 0.5 × the a-priori estimate)."""
    return Simulation(case.scene("explicit", "auto", 1)).dt


def run_case(case: Case, coupling: str, out: Path) -> Run:
    dt_e = explicit_dt(case)
    if coupling == "explicit":
        scene = case.scene("explicit", "auto", case.explicit_steps, case.explicit_overrides)
        steps = case.explicit_steps
    else:
        scene = case.scene("semi-implicit", case.semi_factor * dt_e, case.semi_steps)
        steps = case.semi_steps
    if scene["flow"]["schedule"] == "go-and-stop":      # t_stop given in steps of this run
        dt = Simulation(scene).dt
        scene["flow"]["t_stop"] = (scene["flow"]["t_stop"] * steps - 0.5) * dt
    s = run_scene(scene, out, steps=steps, progress=False, log=lambda *a: None)
    o = Path(s["output"])
    with open(o / "diagnostics.csv") as f:
        rows = [{k: float(v) for k, v in r.items() if v != ""} for r in csv.DictReader(f)]
    with h5py.File(o / "membrane.h5") as h5:
        X = [h5[f"X/{k}"][...] for k in range(len(h5["X"]))]
    name = "checkpoint.npz" if s["status"] == "completed" else "checkpoint_last_good.npz"
    with np.load(o / name) as z:
        final = {k[3:]: z[k] for k in z.files if k.startswith("r0/")}
    return Run(coupling, s, rows, np.array([r["t_s"] for r in rows]), X, final, dt_e, s["dt_s"] / dt_e, case)


def shape_change(X: np.ndarray, X0: np.ndarray) -> float:
    """RMS distance between X and X0 after removing translation and rotation (Procrustes), m."""
    A, B = X - X.mean(0), X0 - X0.mean(0)
    U, _, Vt = np.linalg.svd(A.T @ B)
    R = U @ Vt
    return float(np.sqrt(np.mean(np.sum((A @ R - B) ** 2, axis=1))))




def report(run: Run, **numbers) -> None:
    """One line of measured numbers (shown with ``pytest -s``)."""
    s = run.summary
    extra = ", ".join(f"{k} = {v:.4g}" if isinstance(v, float) else f"{k} = {v}" for k, v in numbers.items())
    print(f"\n[stability] {run.case.name:14s} {run.coupling:13s} dt = {s['dt_s']:.3g} s ({run.factor:.3g} × Δt_e = "
          f"{run.dt_explicit:.3g} s), {s['steps']} steps, t = {s['t_end_s']:.3g} s, {s['ms_per_step']:.1f} ms/step, "
          f"max |area err| = {s['cell']['max_area_error']:.2e}, max |perimeter err| = "
          f"{s['cell']['max_perimeter_error']:.2e}" + (f"; {extra}" if extra else ""))


# ------------------------------------------------------------------------------------------------
# the case-specific checks
# ------------------------------------------------------------------------------------------------

def check_dissertation(r: Run):
    # the cell sits at the centre of the shear flow: it rotates in place (no drift of the centre)
    xc, yc = r.col("xc_um"), r.col("yc_um")
    drift = max(np.abs(xc - xc[0]).max(), np.abs(yc - yc[0]).max())
    theta = r.col("theta_deg")
    report(r, centre_drift_um=drift, theta_end_deg=theta[-1])
    assert drift < 1e-2
    # from θ = 0 (long axis along x) the cell turns steadily towards the extensional axis (measured
    # 0.086° explicit over 41 µs, 0.33° semi-implicit over 0.27 ms), without a spurious spin
    assert abs(theta[0]) < 1e-9 and np.all(np.diff(theta) > 0) and 0.02 < theta[-1] < 1.0


def check_ca90(r: Run):
    # Ca = 90.9: advection is on (Re = 16.6); the cell is stretched into the tank-treading
    # ellipse, stays on the centre line of the 20 µm channel
    assert r.summary["effects"]["advection"]["on"]
    E = r.col("E_total")
    dev = shape_change(r.X[-1], r.X[0]) / (R0_UM * 1e-6)
    yc = r.col("yc_um")
    report(r, energy_gain=E[-1] / E[0], shape_change_R0=dev, yc_drift_um=np.abs(yc - 10).max())
    assert E[-1] > 1e3 * E[0] and dev > 0.05
    assert np.abs(yc - 10.0).max() < 0.1


def check_wall(r: Run):
    # the cell starts 0.5 µm from the lower wall of the 10 µm channel and never crosses it (the
    # guard checks the walls every step; here the gap at every output)
    gaps = np.array([X[:, 1].min() for X in r.X]) * 1e6
    report(r, min_gap_um=gaps.min(), final_gap_um=gaps[-1])
    assert abs(gaps[0] - 0.5) < 1e-3
    assert gaps.min() > H_UM            # at least one mesh cell clear of the wall, at every output
    assert np.all([X[:, 1].max() < 10e-6 for X in r.X])


def check_circle(r: Run):
    # from a circle of radius R0 the area penalty (2.8) reduces the area to s* πR0² (area error
    # vs the initial circle -51.9 %): the area converges to the target, |A/A* - 1| <= 1e-3 at the
    # end; the perimeter returns to the circle's (the rest perimeter) within the §3.1.1 bound
    # ±0.5 % at the end, after a transient compression (explicit: -12.2 % at step ~23) that the
    # model's k_l cannot prevent (the area force outweighs the springs ~10×).
    A_circle = signed_area(r.X[0])
    target = S_STAR * math.pi * (R0_UM * 1e-6) ** 2
    area_vs_target = (1 + r.col("area_error")) * A_circle / target - 1
    pe = r.col("perimeter_error")
    tail = slice(len(r.rows) * 3 // 4, None)
    report(r, area_vs_target_end=area_vs_target[-1], area_vs_target_tail=np.abs(area_vs_target[tail]).max(),
           perimeter_end=pe[-1], perimeter_max_at_outputs=np.abs(pe).max())
    assert area_vs_target[0] > 1.0          # the circle starts 1/s* - 1 = 108 % above the target
    assert abs(area_vs_target[-1]) <= AREA_BOUND
    assert np.abs(area_vs_target[tail]).max() <= 2 * AREA_BOUND
    assert abs(pe[-1]) <= PERIMETER_BOUND
    # the transient is bounded by the guard's perimeter_tolerance = 0.15 (checked every step; measured
    # -12.2 % explicit, -3.8 % semi-implicit at 3×), not by the §3.1.1 bound
    assert np.abs(pe).max() <= 0.15


def check_gostop(r: Run):
    # the walls stop suddenly at half the run: the fluid comes to rest and the cell relaxes (its
    # elastic energy falls from its peak after the stop)
    half = len(r.rows) // 2
    E, u = r.col("E_total"), r.col("max_u")
    U = r.summary["flow"]["wall_speed_m_per_s"]
    k_peak = half + int(E[half:].argmax())
    peak = E[k_peak]
    report(r, energy_end_over_peak=E[-1] / peak, max_u_end_over_wall_speed=u[-1] / U)
    assert k_peak < len(E) - 3                           # the energy peaks after the stop, then falls
    assert E[-1] < 0.8 * peak
    assert u[-1] < 0.1 * U


def check_poiseuille(r: Run):
    # Poiseuille flow at Ca = 9.093 (u_max = 2.5 cm/s in the 10 µm channel): the cell, 0.5 µm off
    # the centre line, is carried downstream at nearly u_max and deforms
    u_max = r.summary["flow"]["u_max_m_per_s"]
    speed = (r.rows[-1]["xc_um"] - r.rows[0]["xc_um"]) * 1e-6 / r.rows[-1]["t_s"]
    E = r.col("E_total")
    report(r, cell_speed_over_u_max=speed / u_max, energy_gain=E[-1] / E[0])
    assert 0.8 * u_max < speed < 1.05 * u_max
    assert E[-1] > 5 * E[0]


def check_dlm(r: Run):
    # two discs (radius 4.25 µm, centred on the walls at x = 13 µm) leave a gap of 1.5 µm, less
    # than the cell's thickness (1.98 µm); the cell starts with its front in the constriction's
    # entrance: it is squeezed (it deforms), stays conserved and does not enter the discs
    # (the DLM's no-slip holds ~h/2 from the disc boundary, so a membrane point may sit up to h/2
    # inside the geometric disc)
    discs = [(np.array(o["center_um"]) * 1e-6, o["radius_um"] * 1e-6) for o in r.case.doc["obstacles"]]
    depth = max(float(max(R - np.linalg.norm(X - c, axis=1).min(), 0.0)) for X in r.X for c, R in discs)
    E, u = r.col("E_total"), r.col("max_u")
    dev = shape_change(r.X[-1], r.X[0]) / (R0_UM * 1e-6)
    report(r, energy_gain=E[-1] / E[0], shape_change_R0=dev, max_depth_in_discs_um=depth * 1e6,
           front_x_um=r.X[-1][:, 0].max() * 1e6, max_u_growth=u[1:].max() / u[1])
    assert E[-1] > 5 * E[0] and dev > 1e-3
    assert depth < 0.5 * H_UM * 1e-6
    # no membrane noise in the fluid: after the start-up (the first record: the flow through the
    # gap settles, max|u| ×1.6 then ×0.4 in the 3 µm gap) the largest speed does not grow (the
    # unstable Lie-step run at 10× reached max|u| ×5)
    assert u[1:].max() < 1.2 * u[1]


def check_drift(r: Run):
    # a cell 1.5 µm above the centre line of a fast shear flow (γ̇ = 2000 1/s) is carried along
    # the periodic axis at about the local fluid speed γ̇·y; at 3000× (γ̇Δt = 0.08) by ~0.6 lattice
    # nodes per step, faster than the GMRES route's lagged preconditioner is rebuilt (the case in
    # which GMRES, stopping on the left-preconditioned residual, once lost the cell). The
    # semi-implicit run (Krylov route) must stay with the exact-mobility run (direct solve).
    xc, yc = r.col("xc_um"), r.col("yc_um")
    g = r.summary["flow"]["shear_rate_1_per_s"]
    ratio = (xc[-1] - xc[0]) * 1e-6 / (r.times[-1] - r.times[0]) / (g * (yc[0] - 5.0) * 1e-6)
    numbers = {"drift_um": xc[-1] - xc[0], "speed_over_local_fluid_speed": ratio}
    if r.coupling == "semi-implicit":
        assert r.summary["cell"]["implicit"]["solve"] == "krylov"
        doc = r.case.scene("semi-implicit", r.summary["dt_s"], r.case.semi_steps, {"cell": {"implicit_solve": "direct"}})
        out = Path(r.summary["output"]).parent / "direct"
        run_scene(doc, out, steps=r.case.semi_steps, progress=False, log=lambda *a: None)
        with np.load(out / "checkpoint.npz") as z:
            dX = np.abs(z["r0/X"] - r.final["X"]).max() / (R0_UM * 1e-6)
        numbers["X_vs_direct_R0"] = dX
        assert xc[-1] - xc[0] > 16 * H_UM          # more than sixteen lattice nodes
        assert dX < 1e-3
    report(r, **numbers)
    assert 0.9 < ratio < 1.3


# ------------------------------------------------------------------------------------------------
# the cases
# ------------------------------------------------------------------------------------------------

CASES = [
    Case("dissertation", {"domain": {"size_um": [12.0, 10.0], "h_um": H_UM},
                          "flow": {"kind": "shear", "shear_rate": 500.0}, "cell": {}},
         explicit_steps=1500, semi_steps=200, semi_factor=100, check=check_dissertation,
         explicit_overrides={"numerics": {"dt_safety": 1.0}},
         measured="dissertation k_l at the estimate itself (dt_safety = 1); γ̇ = 500 1/s, 10 µm channel"),
    Case("ca90", {"domain": {"size_um": [12.0, 20.0], "h_um": H_UM},
                  "flow": {"kind": "shear", "capillary_number": 90.934}, "cell": {"alpha": 1.0}},
         explicit_steps=1500, semi_steps=60, semi_factor=100, check=check_ca90,
         measured="α = 1, Ca = 90.934 (γ̇ = 1e5 1/s), 20 µm channel, advection on"),
    Case("wall", {"domain": {"size_um": [12.0, 10.0], "h_um": H_UM},
                  "flow": {"kind": "shear", "shear_rate": 500.0},
                  "cell": {"center_um": [6.0, 0.5 + REST_HALF_THICKNESS_UM]}},
         explicit_steps=1500, semi_steps=200, semi_factor=100, check=check_wall,
         measured="cell 0.5 µm from the lower wall of the 10 µm channel, γ̇ = 500 1/s"),
    Case("circle", {"domain": {"size_um": [12.0, 10.0], "h_um": H_UM}, "flow": {"kind": "rest"},
                    "cell": {"initial_shape": "circle"},
                    "guard": {"area_tolerance": 0.6, "perimeter_tolerance": 0.15}},
         explicit_steps=2000, semi_steps=300, semi_factor=3, check=check_circle, conservation="target",
         measured="semi-implicit NOT stable at 100×: the guard stops it at step 1 (a particle crosses a "
                  "wall). The limit is the membrane CFL of the collapse (particle speeds ~5 m/s in the first "
                  "~40 steps): 5× and 10× are stopped by the guard's CFL check (1.48, 2.86 cells per step); "
                  "without that check the state stays finite up to 20×, GMRES (left-preconditioned) diverged at 25×. "
                  "Run at 3×."),
    Case("gostop", {"domain": {"size_um": [12.0, 10.0], "h_um": H_UM},
                    "flow": {"kind": "shear", "capillary_number": 6.365, "schedule": "go-and-stop",
                             "t_stop": 0.5}, "cell": {}},
         explicit_steps=3000, semi_steps=300, semi_factor=100, check=check_gostop,
         measured="go-and-stop, α = 1, Ca = 6.365 (γ̇ = 7000 1/s), 10 µm channel; walls stop at half "
                  "the run (flow.t_stop here: the fraction of the run)"),
    Case("poiseuille", {"domain": {"size_um": [12.0, 10.0], "h_um": H_UM},
                        "flow": {"kind": "poiseuille", "capillary_number": 9.093},
                        "cell": {"center_um": [6.0, 5.5]}},
         explicit_steps=1500, semi_steps=200, semi_factor=100, check=check_poiseuille,
         measured="Poiseuille, Ca = 9.093 (largest of Table 3.1; u_max = 2.5 cm/s), 10 µm channel"),
    Case("dlm", {"domain": {"size_um": [24.0, 10.0], "h_um": H_UM},
                 "flow": {"kind": "poiseuille", "capillary_number": 9.093},
                 "cell": {"center_um": [8.4, 5.0]},
                 "obstacles": [{"kind": "disc", "center_um": [13.0, 0.0], "radius_um": 4.25},
                               {"kind": "disc", "center_um": [13.0, 10.0], "radius_um": 4.25}]},
         explicit_steps=1500, semi_steps=400, semi_factor=100, check=check_dlm,
         measured="gap 1.5 µm < the cell's thickness, the cell 0.1 µm from the discs. On the Lie fluid step "
                  "the semi-implicit coupling was not stable at 100× (guard stop at step 110; 10×: max|u| ×5) "
                  "and ran at 3×; on the monolithic step (the default since) it is, with either solve "
                  "(GMRES or direct: the same run, max|u| ×1.0 over 400 steps at 3×, 10×, 30×, 100×)."),
    Case("dlm_gap3", {"domain": {"size_um": [24.0, 10.0], "h_um": H_UM},
                      "flow": {"kind": "poiseuille", "capillary_number": 9.093},
                      "cell": {"center_um": [6.0, 5.0]},
                      "obstacles": [{"kind": "disc", "center_um": [14.0, 0.0], "radius_um": 3.5},
                                    {"kind": "disc", "center_um": [14.0, 10.0], "radius_um": 3.5}]},
         explicit_steps=1000, semi_steps=300, semi_factor=100, check=check_dlm,
         measured="gap 3 µm: narrower than the cell's length and diameter, wider than its thickness; the "
                  "cell starts 0.85 µm upstream of the discs and (semi-implicit) enters the gap"),
    Case("drift", {"domain": {"size_um": [12.0, 10.0], "h_um": H_UM},
                   "flow": {"kind": "shear", "shear_rate": 2000.0},
                   "cell": {"center_um": [6.0, 6.5], "implicit_solve": "krylov"}},
         explicit_steps=1500, semi_steps=50, semi_factor=3000, check=check_drift,
         measured="cell 1.5 µm above the centre line, γ̇ = 2000 1/s, 10 µm channel; semi-implicit at 3000× "
                  "(γ̇Δt = 0.08) on the Krylov route, compared with the direct solve"),
]


#: the explicit runs in the heavy tier (the costliest: 3000 steps, or a 24 µm channel); the explicit
#: coupling at its estimate stays in the default run with the dissertation, ca90, wall and circle cases
HEAVY_EXPLICIT = ("dlm", "dlm_gap3", "drift", "gostop", "poiseuille")


@pytest.mark.parametrize("case,coupling", [
    pytest.param(c, cp, id=f"{c.name}-{cp}",
                 marks=pytest.mark.heavy if cp == "explicit" and c.name in HEAVY_EXPLICIT else ())
    for c in CASES for cp in ("explicit", "semi-implicit")])
def test_hard_case(case, coupling, tmp_path):
    r = run_case(case, coupling, tmp_path / "out")
    s = r.summary
    assert s["status"] == "completed", s.get("guard", {}).get("message")
    steps = case.explicit_steps if coupling == "explicit" else case.semi_steps
    assert s["steps"] == steps and int(r.final["n"]) == steps
    for k in ("u", "p", "X", "U", "F"):
        assert np.all(np.isfinite(r.final[k])), k
    if coupling == "explicit":
        safety = case.explicit_overrides.get("numerics", {}).get("dt_safety", 0.5)
        assert "explicit IB estimate" in s["dt_reason"]
        assert s["dt_s"] == pytest.approx(safety / 0.5 * r.dt_explicit, rel=1e-12)
    else:
        assert r.factor == pytest.approx(case.semi_factor, rel=1e-12)
        assert case.semi_factor >= 100 or "NOT stable at 100×" in case.measured
    if case.conservation == "initial":
        assert s["cell"]["max_area_error"] <= AREA_BOUND
        assert s["cell"]["max_perimeter_error"] <= PERIMETER_BOUND
    case.check(r)


def test_circle_semi_implicit_at_100x_is_stopped_by_the_guard(tmp_path):
    """The limit the circle case states: at 100 × Δt_e the first step of the semi-implicit coupling
    throws the membrane across the walls; the guard stops the run (it does not crash)."""
    case = next(c for c in CASES if c.name == "circle")
    dt_e = explicit_dt(case)
    s = run_scene(case.scene("semi-implicit", 100 * dt_e, 20), tmp_path / "o", steps=20, progress=False,
                  log=lambda *a: None)
    assert s["status"] == "stopped by guard" and s["guard"]["check"] in GUARD_STOP_CHECKS
    assert s["guard"]["step"] <= 5


# ------------------------------------------------------------------------------------------------
# deliberately unstable: the guard stops the run
# ------------------------------------------------------------------------------------------------

UNSTABLE = {
    "shear_10x": ({"domain": {"size_um": [12.0, 10.0], "h_um": H_UM}, "flow": {"kind": "shear", "shear_rate": 500.0},
                   "cell": {"coupling": "explicit"}}, 10.0),
    "poiseuille_50x": ({"domain": {"size_um": [12.0, 10.0], "h_um": H_UM},
                        "flow": {"kind": "poiseuille", "capillary_number": 9.093},
                        "cell": {"coupling": "explicit", "center_um": [6.0, 5.5]}}, 50.0),
}

CLI = "import sys\nfrom rbc_fem.cli import main\nraise SystemExit(main(sys.argv[1:]))\n"


def _toml(doc: dict) -> str:
    def val(v):
        if isinstance(v, str):
            return json.dumps(v)
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, list):
            return "[" + ", ".join(val(a) for a in v) + "]"
        return repr(v)

    lines = [f'description = "{doc.get("description", "")}"']
    for sec, vals in doc.items():
        if isinstance(vals, dict):
            lines.append(f"[{sec}]")
            lines += [f"{k} = {val(v)}" for k, v in vals.items()]
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize("name", list(UNSTABLE))
def test_guard_stops_explicit_runs_above_the_estimate(name, tmp_path):
    base, factor = UNSTABLE[name]
    doc = copy.deepcopy(base)
    doc["time"] = {"dt": "auto", "t_end": 1.0}
    sim = Simulation(validate(copy.deepcopy(doc), name))
    estimate = sim.dt / sim.scene["numerics"]["dt_safety"]
    every, max_steps = 1, 400
    doc["time"]["dt"] = factor * estimate
    doc["output"] = {"every": every, "plots": False}
    doc["description"] = f"explicit coupling at {factor:g} × the estimated stable dt"
    (tmp_path / "s.toml").write_text(_toml(doc))
    res = run_script(CLI, tmp_path, args=("run", "s.toml", "--out", "o", "--quiet", "--steps", str(max_steps)),
                     check=False)
    assert res.returncode == 3, res.stdout + res.stderr
    assert "explicit immersed-boundary stiffness limit" in res.stderr, res.stderr
    m = re.search(r"suggested dt = ([0-9.eE+-]+) s", res.stderr)
    assert m, res.stderr
    assert float(m.group(1)) == pytest.approx(0.8 * estimate, rel=5e-3)
    o = tmp_path / "o"
    s = json.loads((o / "summary.json").read_text())
    g = s["guard"]
    assert s["status"] == "stopped by guard" and g["check"] in GUARD_STOP_CHECKS
    assert g["suggested_dt"] == pytest.approx(0.8 * estimate, rel=1e-12)
    assert f"{factor * estimate:.3g}" in g["message"] and f"{estimate:.3g}" in g["message"]
    stop = g["step"]
    assert 1 <= stop < max_steps and s["steps"] == stop
    # the output folder is intact: every row written before the stop, readable and finite
    with open(o / "diagnostics.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 1 + (stop - 1) // every
    assert [int(r["step"]) for r in rows] == list(range(0, stop, every))
    assert all(math.isfinite(float(v)) for r in rows for v in r.values() if v != "")
    for x in ("velocity.xdmf", "pressure.xdmf", "membrane.xdmf"):
        ET.parse(o / x)
    grids = [g_ for g_ in ET.parse(o / "membrane.xdmf").iter("Grid") if g_.find("Time") is not None]
    assert len(grids) == len(rows)
    with h5py.File(o / "membrane.h5") as h5:
        assert len(h5["X"]) == len(rows) and all(np.all(np.isfinite(h5[f"X/{k}"][...])) for k in h5["X"])
    with np.load(o / "checkpoint_last_good.npz") as z:
        assert all(np.all(np.isfinite(z[k])) for k in z.files if k != "scene")
        assert int(z["r0/n"]) == stop - 1
    print(f"\n[stability] unstable {name}: dt = {factor:g} × estimate {estimate:.3g} s, stopped at step {stop} "
          f"by '{g['check']}': {g['message']}")
