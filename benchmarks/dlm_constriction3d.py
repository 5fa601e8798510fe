"""Benchmark: the monolithic step of the §4.5 3D constriction with its DLM blockage (MUMPS saddle point).

The box (-5, 5) × (-5, 5) × (0, 50) µm on the lattice, periodic along z, no-slip on the four side
walls, flow driven by a body force G = 1e5 N/m³ along z, the blockage ω = {y < Y1(z)} ∪ {y > -Y1(z)}
of eq. (4.4) held by the multipliers of :class:`rbc_fem.fluid.dlm.PointConstraints` (§2.3.6), and
the backward-Euler saddle point of :class:`rbc_fem.fluid.monolithic.MonolithicStokes` at Δt = 1e-5 s
(the semi-implicit coupling's step), factored once by MUMPS. Per fine mesh size h, each in its own
process under an address-space cap (``--cap-gib``, default 8: the budget asked for; MUMPS then fails
cleanly with INFOG(1) = -13 instead of swapping a shared machine): the unknowns (velocity,
pressure, multipliers), the set-up (system + points + factorisation), the wall and CPU time per step
(mean over ``--steps`` after the first), the peak resident memory (``ru_maxrss``), MUMPS's own
memory figures (INFOG(16)/(17): estimated MB, max per rank / total; INFOG(21)/(22): used), the
constraint violation max |u(x_i)| / max |u| and the flux through z = 25 µm.

    python benchmarks/dlm_constriction3d.py                      # h = 5/8 and 5/16 µm, 8 GiB cap
    python benchmarks/dlm_constriction3d.py --h 0.625 --cap-gib 4 --steps 3
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
UM = 1e-6
G = 1e5
DT = 1e-5


def worker(h: float, steps: int, layout: str) -> dict:
    sys.path.insert(0, str(ROOT))
    from rbc_fem._dolfinx import PETSc
    from rbc_fem.domain import box
    from rbc_fem.fluid import BodyForce, FlowConditions, FluidSystem, Wall
    from rbc_fem.fluid.dlm import PointConstraints
    from rbc_fem.fluid.monolithic import MonolithicStokes
    from rbc_fem.fluid.obstacles import ConstrictedChannel
    from rbc_fem.fluid.points import PointEvaluator

    t0, c0 = time.perf_counter(), time.process_time()
    s = FluidSystem(box((10, 10, 50), h, origin_um=(-5, -5, 0)),
                    flow=FlowConditions(periodic=(2,), walls=[Wall(("xmin", "xmax", "ymin", "ymax"))],
                                        body_forces=[BodyForce((0.0, 0.0, G))]))
    pc = PointConstraints(s, ConstrictedChannel(3), layout=layout)
    out = {"h_um": h, "layout": layout, "velocity_unknowns": s.Ru.n_reduced_global,
           "pressure_unknowns": s.new_pressure().getSize(), "points": pc.n_global,
           "points_nodes": pc.n_nodes_global, "points_boundary": pc.n_boundary_global,
           "multipliers": 3 * pc.n_global}
    fl = MonolithicStokes(s, DT, constraints=pc)
    st = fl.stokes
    ok = st._factored()
    F = st.ksp.getPC().getFactorMatrix()
    out.update({f"infog{k}": int(F.getMumpsInfog(k)) for k in (1, 2, 16, 17, 21, 22)})
    out["factored"] = bool(ok)
    out["note"] = st.factor_note
    out["setup_s"], out["setup_cpu_s"] = time.perf_counter() - t0, time.process_time() - c0
    if ok:
        fl.step()
        t1, c1 = time.perf_counter(), time.process_time()
        for _ in range(steps):
            fl.step()
        out["step_s"] = (time.perf_counter() - t1) / steps
        out["step_cpu_s"] = (time.process_time() - c1) / steps
        umax = fl.u.norm(PETSc.NormType.INFINITY)
        out["violation"] = pc.max_violation(fl.u) / umax
        m = 81
        y = np.linspace(-5, 5, m)
        xx, yy = np.meshgrid(y, y, indexing="ij")
        P = np.column_stack([xx.ravel(), yy.ravel(), np.full(m * m, 25.0)]) * UM
        v = np.nan_to_num(PointEvaluator(s, P).values(fl.u)[:, 2]).reshape(m, m)
        out["flux_m3_s"] = float(np.trapezoid(np.trapezoid(v, y * UM, axis=1), y * UM))
    out["peak_rss_mib"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    return out


def _spawn(h: float, steps: int, layout: str, cap_gib: float) -> dict:
    cap = int(cap_gib * 2**30)

    def limit():
        resource.setrlimit(resource.RLIMIT_AS, (cap, cap))

    res = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--worker", str(h), str(steps), layout],
                         capture_output=True, text=True, preexec_fn=limit)
    lines = [ln for ln in res.stdout.splitlines() if ln.startswith("{")]
    if not lines:
        tail = (res.stderr or res.stdout).strip().splitlines()[-3:]
        return {"h_um": h, "layout": layout, "failed": f"exit {res.returncode}: {' | '.join(tail)}"}
    return json.loads(lines[-1])


def _mb(v: int) -> str:
    return f"{v if v >= 0 else -v * 1e6:.0f}" if v else "-"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--h", type=float, nargs="+", default=[0.625, 0.3125], help="fine mesh sizes (µm)")
    ap.add_argument("--steps", type=int, default=5)
    ap.add_argument("--cap-gib", type=float, default=8.0, help="address-space cap per run (GiB)")
    ap.add_argument("--layout", default="dissertation", choices=["dissertation", "hat-inset"],
                    help="the points of Λ_h (PointConstraints(layout=...))")
    ap.add_argument("--worker", nargs=3, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        h, steps, layout = args.worker
        print(json.dumps(worker(float(h), int(steps), layout)), flush=True)
        return
    if args.steps < 1 or args.cap_gib <= 0:
        ap.error(f"--steps {args.steps} --cap-gib {args.cap_gib}: accepted are steps >= 1 and a positive cap")
    print(f"# §4.5 3D constriction, monolithic step Δt = {DT:g} s with the DLM blockage (MUMPS LU of the saddle "
          f"point), serial, address space capped at {args.cap_gib:g} GiB per run; layout {args.layout!r}")
    print("| h µm | velocity | pressure | multipliers (points: nodes + ∂ω) | factored | set-up s (CPU s) | "
          "s/step (CPU s) | peak RSS MiB | MUMPS est. MB (INFOG 17) | used MB (INFOG 22) | slip: max ‖u(x_i)‖ / max ‖u‖ | "
          "flux m³/s |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for h in args.h:
        r = _spawn(h, args.steps, args.layout, args.cap_gib)
        if "failed" in r:
            print(f"| {h:g} | | | | no: {r['failed']} | | | | | | | |", flush=True)
            continue
        fac = "yes" if r["factored"] else f"no (INFOG(1) = {r['infog1']}, INFOG(2) = {r['infog2']})"
        step = f"{r['step_s']:.2f} ({r['step_cpu_s']:.2f})" if r["factored"] else "-"
        viol = f"{r['violation']:.1e}" if r["factored"] else "-"
        flux = f"{r['flux_m3_s']:.4e}" if r["factored"] else "-"
        print(f"| {h:g} | {r['velocity_unknowns']} | {r['pressure_unknowns']} | {r['multipliers']} "
              f"({r['points_nodes']} + {r['points_boundary']}) | {fac} | {r['setup_s']:.1f} ({r['setup_cpu_s']:.1f}) | "
              f"{step} | {r['peak_rss_mib']:.0f} | {_mb(r['infog17'])} | {_mb(r['infog22'])} | {viol} | {flux} |",
              flush=True)


if __name__ == "__main__":
    main()
