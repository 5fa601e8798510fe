"""Benchmark: the blow-up threshold of the explicit IB coupling, measured, against the a-priori estimate.

Issue 7 item 2. For each configuration (mesh size h, shear rate γ̇, stretching constant k_l) a 2D
cell (the s* = 0.481 rest shape, α = 1, N = 76, the dissertation's k_b and k_s) sits at the centre
of a 12 µm × 10 µm channel (the narrow channel of §3.2-§3.5, periodic length shortened to 12 µm) in
linear shear, the fluid started from the steady shear profile. At γ̇ = 1e5 1/s (Re = 4.2) advection
is on, at γ̇ = 500 1/s it is off (``numerics.advection = "auto"``).

A trial at a given Δt runs ``--steps`` steps (default 300) of the explicit coupling under the
run-time guard (:mod:`rbc_fem.guard`, checked every step) with the guard's area and perimeter
tolerances set to the §3.1.1 bounds (±0.1 %, ±0.5 %); the trial is *stable* if the guard does not
stop it. The threshold is bracketed by bisection on log Δt, starting from [estimate/2, 8 ×
estimate] (widened when an end is on the wrong side), until hi/lo <= ``--ratio``. The table gives
the a-priori estimate (:func:`rbc_fem.ib.stability.explicit_dt_estimate`, the λ_max of the
membrane's Hessian at the initial shape), the largest stable and smallest unstable Δt measured,
estimate / (largest stable), the wall time per step of the stable trials and the peak resident
memory of the process that ran the configuration (each configuration runs in its own process:
``resource.getrusage(RUSAGE_SELF).ru_maxrss`` of that process).

Supersedes ``benchmarks/ib_stable_dt.py`` (removed in 0a7aa90; fluid at rest, a stretched cell, ExplicitIB driven by
hand with ``midpoint`` off, area-only criterion, 3000 steps): this one runs scenes through
:class:`rbc_fem.simulation.Simulation` in flow, with the guard's criteria, over h, γ̇ and k_l, with
the scenes' default ``cell.midpoint = true`` (``--midpoint off`` for the other variant).

    python benchmarks/stable_dt.py                     # all 12 configurations (~2.5 min on 2 cores)
    python benchmarks/stable_dt.py --quick             # h = 0.5, 0.25 only, coarser bracket
    python benchmarks/stable_dt.py --h 0.25 --shear 500 --k-l 5e-8

Measured (2-core machine, loaded; ``python benchmarks/stable_dt.py``, 142 s wall, 46 s user):

| h µm | γ̇ 1/s | k_l N | estimate s | largest stable s | smallest unstable s | estimate / measured | ms/step |
|---|---|---|---|---|---|---|---|
| 0.5   | 500 | 5e-8 | 4.14e-8 | 8.28e-8 | 9.03e-8 | 0.50 | 3.2 |
| 0.5   | 500 | 5e-7 | 1.07e-8 | 1.17e-8 | 1.28e-8 | 0.92 | 3.1 |
| 0.5   | 1e5 | 5e-8 | 4.14e-8 | 7.59e-8 | 8.28e-8 | 0.55 | 3.7 |
| 0.5   | 1e5 | 5e-7 | 1.07e-8 | 1.17e-8 | 1.28e-8 | 0.92 | 3.8 |
| 0.25  | 500 | 5e-8 | 2.71e-8 | 4.18e-8 | 4.56e-8 | 0.65 | 3.9 |
| 0.25  | 500 | 5e-7 | 5.89e-9 | 5.40e-9 | 5.89e-9 | 1.09 | 4.0 |
| 0.25  | 1e5 | 5e-8 | 2.71e-8 | 3.84e-8 | 4.18e-8 | 0.71 | 4.4 |
| 0.25  | 1e5 | 5e-7 | 5.89e-9 | 5.40e-9 | 5.89e-9 | 1.09 | 5.6 |
| 0.125 | 500 | 5e-8 | 2.11e-8 | 2.31e-8 | 2.51e-8 | 0.92 | 6.5 |
| 0.125 | 500 | 5e-7 | 3.52e-9 | 2.72e-9 | 2.96e-9 | 1.30 | 6.3 |
| 0.125 | 1e5 | 5e-8 | 2.11e-8 | 2.31e-8 | 2.51e-8 | 0.92 | 12.1 |
| 0.125 | 1e5 | 5e-7 | 3.52e-9 | 2.72e-9 | 2.96e-9 | 1.30 | 11.8 |

The threshold does not depend on the flow (γ̇ = 500 and 1e5 agree but at h = 0.5, where 8.28e-8 s at
γ̇ = 1e5 drifts the area beyond 0.1 %); the estimate is *not* conservative for k_l = 5e-7 at h <= 0.25
(1.09, 1.30: the explicit step at the estimate itself blows up), while ``dt = "auto"`` (dt_safety 0.5)
is stable in all twelve (smallest margin 1.55×). With ``--midpoint off`` the threshold is higher
(h = 0.25, k_l = 5e-8: stable at 5.4e-8 s, unstable at 6.45e-8 s; ratio 0.50), as
``ib_stable_dt.py`` found (0.37 with 3000 steps at rest).

Trial length matters near the threshold: with ``--steps 6000`` (h = 0.125, γ̇ = 500, k_l = 5e-8;
`python benchmarks/stable_dt.py --h 0.125 --shear 500 --k-l 5e-8 --steps 6000`, 27 s) the largest
stable Δt is 2.11e-8 s and 2.31e-8 s is unstable (energy), ratio 1.00; and on the dissertation grid
(80 × 20 µm, the cell from 45°, ``benchmarks/explicit_period_2d.toml``) 2e-8 s grew unstable after
4243 steps (85 µs). The 300-step thresholds above are upper bounds; use ``dt = "auto"`` (or the
dissertation's 1e-8 s) for long runs.

3D rows (``--3d``; issue 23): the real network of ``cell.model = "network3d"`` (§4.1 rest shape,
α = 0, the scenes' default moduli) in a 12 × 8 × 12 µm shear box at h = 0.5 µm, Ca = 0.5
(K = 483 1/s), its symmetry axis on y. "model estimate" is the uncalibrated model's Δt, "estimate"
× ``CALIBRATION[3]`` = 0.4. Measured 2026-12-20 on the loaded 2-core machine (ms/step under load
8-11; level 2 in 177 s wall, level 3 in 303 s wall / 47 s user):

| level | steps | guard | model estimate s | estimate s | largest stable s | smallest unstable s | estimate / measured | measured / model | stopped by |
|---|---|---|---|---|---|---|---|---|---|
| 2 | 300  | §4.2.2 bounds          | 2.76e-6 | 1.10e-6 | 1.70e-6 | 1.86e-6 | 0.65 | 0.62 | local_area |
| 2 | 1000 | blow-up only (`--drift off --local-area 1`) | 2.76e-6 | 1.10e-6 | 1.70e-6 | 1.86e-6 | 0.65 | 0.62 | energy |
| 3 | 300  | blow-up only           | 2.38e-6 | 9.50e-7 | 1.34e-6 | 1.47e-6 | 0.71 | 0.57 | energy |

    python benchmarks/stable_dt.py --3d                                              # row 1
    python benchmarks/stable_dt.py --3d --drift off --local-area 1 --steps 1000      # row 2
    python benchmarks/stable_dt.py --3d --level 3 --drift off --local-area 1         # row 3

The blow-up threshold of the real network lies at 0.57-0.62 of the model, so the 3D calibration
0.4 (measured on the stiffer spring test membrane of ``tests/spring_sphere.py``, unstable there at
0.5 of the model) is conservative for it by 1.5-1.6x and is kept: raising it to the network's 0.57
would make the estimate unstable for that membrane. With §4.2.2's volume bound over 1000 steps the
run is stopped by the volume drift (0.4 % at t ≈ 0.77 ms, at every Δt from 7.8e-7 s up): a leak of
this cell on the coarse lattice (node spacing 1.8 h) that grows with time, not a Δt limit — at Δt = 1e-6 s the
volume falls by 0.47 % at 0.9 ms and 1.10 % at 3 ms while the area stays within 0.01 %; at
h = 5/16 µm (12.5 × 8.75 × 12.5 µm, dt = "auto" = 3.44e-7 s, spacing 2.9 h) by 0.11 % at 0.69 ms,
faster as it goes (0.24 %/ms then). Under the guard's default volume bound (±0.4 %, §4.2.2) a long
explicit 3D run is stopped by this drift: at 0.77 ms at h = 0.5 µm (measured), near 2 ms at
h = 5/16 µm (extrapolated from that rate). (Loops of 3000 and 2000 steps over Simulation.step.)
"""

from __future__ import annotations

import argparse
import itertools
import json
import resource
import subprocess
import sys
import time

import numpy as np


def scene_doc(h_um: float, shear_rate: float, k_l: float, dt, midpoint: bool = True, tol_area=1e-3,
              tol_perimeter=5e-3) -> dict:
    return {"domain": {"size_um": [12.0, 10.0], "h_um": h_um},
            "flow": {"kind": "shear", "shear_rate": shear_rate},
            "cell": {"k_l": k_l, "coupling": "explicit", "alpha": 1.0, "midpoint": midpoint},
            "time": {"dt": dt, "t_end": 1.0},
            "guard": {"area_tolerance": tol_area, "perimeter_tolerance": tol_perimeter, "every": 1},
            "output": {"xdmf": False, "plots": False}}


def scene_doc3d(h_um: float, capillary_number: float, level: int, dt, size_um=(12.0, 8.0, 12.0),
                local_area="auto", drift=(4e-3, 7e-3)) -> dict:
    """The 3D configuration: the level-``level`` network (§4.1 rest shape, the scenes' default moduli,
    α = 0) at the centre of a small shear box (walls in y, periodic in x and z), its symmetry axis on y
    (the walls' normal), under the guard with §4.2.2's bounds (volume ±0.4 %, area ±0.7 %; the local
    area bound of the level)."""
    return {"domain": {"kind": "box", "size_um": list(size_um), "h_um": h_um},
            "flow": {"kind": "shear", "capillary_number": capillary_number},
            "cell": {"model": "network3d", "level": level, "axis": [0.0, 1.0, 0.0], "coupling": "explicit"},
            "time": {"dt": dt, "t_end": 1.0},
            "guard": {"volume_tolerance": drift[0], "surface_area_tolerance": drift[1], "local_area_tolerance": local_area,
                      "every": 1},
            "output": {"xdmf": False, "plots": False}}


def trial(h_um, shear_rate, k_l, dt, steps, midpoint=True, doc=None):
    """Run ``steps`` explicit steps at Δt under the guard: (stable, check that stopped it or '',
    steps run, s per step). ``doc``: a scene document (its ``time.dt`` replaced by ``dt``) instead
    of the 2D configuration (h_um, shear_rate, k_l)."""
    from rbc_fem.guard import Guard
    from rbc_fem.scene import validate
    from rbc_fem.simulation import Simulation

    if doc is None:
        doc = scene_doc(h_um, shear_rate, k_l, float(dt), midpoint)
    else:
        doc = {**doc, "time": {**doc["time"], "dt": float(dt)}}
    scene = validate(doc, "stable_dt")
    sim = Simulation(scene)
    guard = Guard(sim, scene["guard"])
    t0 = time.perf_counter()
    for k in range(1, steps + 1):
        try:
            sim.step()
        except Exception as e:  # a solver that fails on non-finite data: unstable
            return False, f"exception ({type(e).__name__})", k, (time.perf_counter() - t0) / k
        stop = guard.check()
        if stop is not None:
            return False, stop.check, k, (time.perf_counter() - t0) / k
    return True, "", steps, (time.perf_counter() - t0) / steps


def one(h_um, shear_rate, k_l, steps, ratio, midpoint=True, doc=None) -> dict:
    """Bisection for one configuration (the 2D one of (h_um, shear_rate, k_l), or the scene
    document ``doc``); returns a JSON-able record."""
    from rbc_fem.ib.stability import CALIBRATION
    from rbc_fem.scene import validate
    from rbc_fem.simulation import Simulation

    t_start = time.perf_counter()
    auto = scene_doc(h_um, shear_rate, k_l, "auto", midpoint) if doc is None else {**doc, "time": {**doc["time"], "dt": "auto"}}
    sim = Simulation(validate(auto, "stable_dt"))
    est = sim.dt / sim.scene["numerics"]["dt_safety"]
    calibration = CALIBRATION[sim.domain.gdim]
    shear_rate = sim.flow.shear_rate
    trials = []

    def run(dt):
        ok, check, n, s = trial(h_um, shear_rate, k_l, dt, steps, midpoint, doc=doc)
        trials.append({"dt": dt, "stable": ok, "check": check, "steps": n, "s_per_step": s})
        return ok

    lo, hi = est / 2, 8 * est
    while not run(lo) and lo > est / 64:
        hi, lo = lo, lo / 2
    while run(hi) and hi < 512 * est:
        lo, hi = hi, hi * 2
    while hi / lo > ratio:
        mid = np.sqrt(lo * hi)
        if run(mid):
            lo = mid
        else:
            hi = mid
    stable_s = [t["s_per_step"] for t in trials if t["stable"]]
    unstable = [t for t in trials if not t["stable"] and t["dt"] == hi]
    return {"h_um": h_um, "shear_rate": shear_rate, "k_l": k_l, "advection": sim.effects["advection"].on,
            "dim": sim.domain.gdim, "calibration": calibration, "model_estimate": est / calibration,
            "estimate": est, "stable": lo, "unstable": hi, "stopped_by": unstable[0]["check"] if unstable else "",
            "ms_per_step": 1e3 * float(np.median(stable_s)) if stable_s else float("nan"),
            "trials": len(trials), "trial_log": trials, "wall_s": time.perf_counter() - t_start,
            "peak_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--h", type=float, nargs="+", default=[0.5, 0.25, 0.125], help="mesh sizes in µm")
    ap.add_argument("--shear", type=float, nargs="+", default=[500.0, 1e5], help="shear rates in 1/s")
    ap.add_argument("--k-l", type=float, nargs="+", default=[5e-8, 5e-7], help="stretching constants in N")
    ap.add_argument("--steps", type=int, default=300, help="steps per trial")
    ap.add_argument("--ratio", type=float, default=1.1, help="stop the bisection when hi/lo <= ratio")
    ap.add_argument("--quick", action="store_true", help="h = 0.5, 0.25 only and --ratio 1.25")
    ap.add_argument("--midpoint", choices=("on", "off"), default="on",
                    help="cell.midpoint (the scenes' default: on; ExplicitIB's and ib_stable_dt.py's: off)")
    ap.add_argument("--json", default=None, help="also write the records to this file")
    ap.add_argument("--3d", dest="three_d", action="store_true",
                    help="the 3D row instead: the network of --level in the 12 × 8 × 12 µm shear box at "
                         "--h (default 0.5) and capillary number --ca")
    ap.add_argument("--level", type=int, default=2, help="3D: the sphere mesh level (default 2, 194 nodes)")
    ap.add_argument("--local-area", type=lambda v: v if v == "auto" else float(v), default="auto",
                    help="3D: guard.local_area_tolerance (default 'auto', §4.2.2's figure; 1 = off: the blow-up alone)")
    ap.add_argument("--drift", choices=("on", "off"), default="on",
                    help="3D: the volume and area bounds (on: §4.2.2's ±0.4 %% and ±0.7 %%; off: 100 %%, the blow-up alone)")
    ap.add_argument("--ca", type=float, default=0.5, help="3D: the capillary number Ca = μ K a / G_s (§4.2.2)")
    ap.add_argument("--one", nargs=3, type=float, metavar=("H", "SHEAR", "K_L"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.one:
        print("RECORD " + json.dumps(one(*args.one, args.steps, args.ratio, args.midpoint == "on")), flush=True)
        return
    if args.three_d:
        main3d(args)
        return
    if args.quick:
        args.h = [h for h in args.h if h >= 0.25]
        args.ratio = max(args.ratio, 1.25)
    print(f"# explicit coupling (midpoint {args.midpoint}), 12 × 10 µm channel, s* = 0.481, α = 1, N = 76, "
          f"k_b = 5e-10 N, k_s = 1e-5 N; "
          f"{args.steps} steps per trial, stable = no guard stop (area ±0.1 %, perimeter ±0.5 %, energy ×100, "
          f"CFL, walls, finite); bisection to hi/lo <= {args.ratio}", flush=True)
    print("| h µm | γ̇ 1/s | k_l N | advection | estimate s | largest stable s | smallest unstable s | "
          "estimate / measured | unstable run stopped by | ms/step | trials | peak RSS MiB |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|", flush=True)
    records = []
    t0 = time.perf_counter()
    for h, g, kl in itertools.product(args.h, args.shear, args.k_l):
        cmd = [sys.executable, __file__, "--one", str(h), str(g), str(kl), "--steps", str(args.steps),
               "--ratio", str(args.ratio), "--midpoint", args.midpoint]
        res = subprocess.run(cmd, capture_output=True, text=True)
        lines = [ln for ln in res.stdout.splitlines() if ln.startswith("RECORD ")]
        if res.returncode != 0 or not lines:
            print(f"| {h} | {g:g} | {kl:g} | failed: {res.stderr.strip().splitlines()[-1:]} |", flush=True)
            continue
        r = json.loads(lines[0][len("RECORD "):])
        records.append(r)
        print(f"| {h} | {g:g} | {kl:g} | {'on' if r['advection'] else 'off'} | {r['estimate']:.3g} | "
              f"{r['stable']:.3g} | {r['unstable']:.3g} | {r['estimate'] / r['stable']:.2f} | {r['stopped_by']} | "
              f"{r['ms_per_step']:.2f} | {r['trials']} | {r['peak_rss_mib']:.0f} |", flush=True)
    print(f"# total wall time {time.perf_counter() - t0:.0f} s")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(records, f, indent=1)


def main3d(args) -> None:
    """The 3D row(s): one bisection per --h (in this process)."""
    hs = [0.5] if args.h == [0.5, 0.25, 0.125] else args.h
    print(f"# 3D explicit coupling (midpoint on), 12 × 8 × 12 µm shear box, level-{args.level} network "
          f"(§4.1 rest shape, α = 0, scenes' default moduli), Ca = {args.ca:g}; {args.steps} steps per trial, "
          "stable = no guard stop (volume and area drift "
          f"{args.drift}, local area {args.local_area}, inverted triangles, energy ×100, CFL, walls, finite); bisection to hi/lo <= {args.ratio}", flush=True)
    print("| h µm | level | K 1/s | model estimate s | calibration | estimate s | largest stable s | "
          "smallest unstable s | estimate / measured | measured / model | unstable run stopped by | ms/step | "
          "trials | peak RSS MiB |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|", flush=True)
    t0 = time.perf_counter()
    records = []
    for h in hs:
        r = one(h, 0.0, 0.0, args.steps, args.ratio,
                doc=scene_doc3d(h, args.ca, args.level, "auto", local_area=args.local_area,
                                drift=(4e-3, 7e-3) if args.drift == "on" else (1.0, 1.0)))
        r["level"] = args.level
        records.append(r)
        print(f"| {h} | {args.level} | {r['shear_rate']:.4g} | {r['model_estimate']:.3g} | {r['calibration']:g} | "
              f"{r['estimate']:.3g} | {r['stable']:.3g} | {r['unstable']:.3g} | {r['estimate'] / r['stable']:.2f} | "
              f"{r['stable'] / r['model_estimate']:.2f} | {r['stopped_by']} | {r['ms_per_step']:.1f} | "
              f"{r['trials']} | {r['peak_rss_mib']:.0f} |", flush=True)
    print(f"# total wall time {time.perf_counter() - t0:.0f} s")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(records, f, indent=1)


if __name__ == "__main__":
    main()
