"""Benchmark: where the 3D monolithic step's time goes, serially and on 2 ranks (why a second rank
gains what it gains; ``benchmarks/parallel_speedup.py`` gives the speed-ups).

The 64³ box of ``benchmarks/fluid_step.py --case 3d --step monolithic``. Each phase of the saddle
solve (:class:`rbc_fem.fluid.fastsolve.LatticeStokesSchur` serially,
:class:`rbc_fem.fluid.lattice_mpi.DistributedStokesSchur` on 2 ranks) is timed by wrapping its
method (no barriers: a rank's wait for the other shows in the communicating phases), ms per step
per rank. A memory-bandwidth probe (numpy copy and add of 320 MB arrays, every rank at once) says
whether the ranks share the bandwidth. Serial and 2-rank runs alternate ``--repeat`` times (this
machine's speed drifts by up to 2× within minutes). ::

    python benchmarks/parallel_phases.py              # 2 rounds, about 3 minutes
    python benchmarks/parallel_phases.py --repeat 3
"""

from __future__ import annotations

import argparse
import collections
import json
import resource
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
PY = sys.executable
MPIEXEC = str(Path(PY).with_name("mpiexec"))

#: the phases' order in the table; "saddle solve" holds them all, "step" the whole step
PHASES = ["scatter to slabs", "transform solves", "  of which the transposes", "  of which all-to-all",
          "B u", "pressure solve", "Bᵀ p", "scatter from slabs", "saddle solve", "step"]


def bandwidth(comm) -> dict[str, float]:
    """GB/s of a numpy copy and add of 40 M doubles on every rank at once (best of 8)."""
    import numpy as np

    n = 40_000_000
    a, b, c = np.ones(n), np.ones(n), np.ones(n)

    def best(f):
        t = []
        for _ in range(8):
            comm.Barrier()
            t0 = time.perf_counter()
            f()
            t.append(time.perf_counter() - t0)
        return min(t)

    return {"copy GB/s": 16 * n / best(lambda: np.copyto(a, b)) / 1e9,
            "add GB/s": 24 * n / best(lambda: np.add(b, c, out=a)) / 1e9}


def worker(steps: int) -> None:
    """One run (serial or under mpiexec): the phases' ms per step on every rank, as JSON on rank 0."""
    import numpy as np

    sys.path.insert(0, str(HERE))
    from fluid_step import shear_flow

    from rbc_fem._dolfinx import MPI
    from rbc_fem.fluid import FluidSystem
    from rbc_fem.fluid.monolithic import MonolithicStokes
    from rbc_fem.params import FluidParameters

    comm = MPI.COMM_WORLD
    bw = bandwidth(comm)
    dom, flow, _, gamma = shear_flow("3d")
    system = FluidSystem(dom, FluidParameters(), flow)
    H, k = dom.lengths[1], 2 * np.pi / dom.lengths[0]

    def initial(x):  # fluid_step.py's perturbed shear
        y = x[1] - dom.lower[1]
        ux = gamma * (y - 0.5 * H) + 0.05 * gamma * H * np.sin(k * x[0]) * np.sin(np.pi * y / H)
        return np.vstack([ux] + [0 * x[0]] * 2)

    ms = MonolithicStokes(system, 4e-5)
    ms.set_velocity(initial)
    fast = ms.stokes.fast
    acc = collections.defaultdict(float)

    def wrap(obj, name, label):
        f = getattr(obj, name)

        def timed(*a, **kw):
            t0 = time.perf_counter()
            r = f(*a, **kw)
            acc[label] += time.perf_counter() - t0
            return r

        setattr(obj, name, timed)

    if comm.size > 1:
        T, S, D = fast.helmholtz.t, fast.helmholtz, fast.slab_stencil
        if D is None:
            raise SystemExit(f"the slab stencil declined: {fast.stencil_route}")
        for obj, name, label in [(T, "_alltoallv", "  of which all-to-all"), (T, "_transpose", "  of which the transposes"),
                                 (T, "_transpose_back", "  of which the transposes"), (T, "solve", "transform solves"),
                                 (S, "to_slab", "scatter to slabs"), (S, "from_slab", "scatter from slabs"),
                                 (D, "partial_divergence", "B u"), (D, "gradient", "Bᵀ p"),
                                 (fast.schur, "solve_array", "pressure solve"), (fast, "_solve_stencil", "saddle solve")]:
            wrap(obj, name, label)
    else:
        for obj, name, label in [(fast.helmholtz, "_interior_solve", "transform solves"),
                                 (fast.stencil, "mult_padded", "B u"), (fast.stencil, "mult_transpose_padded", "Bᵀ p"),
                                 (fast.schur, "solve_array", "pressure solve"), (fast, "solve_into", "saddle solve")]:
            wrap(obj, name, label)
    ms.step()
    ms.step()
    acc.clear()
    comm.Barrier()
    t0 = time.perf_counter()
    for _ in range(steps):
        ms.step()
    comm.Barrier()
    acc["step"] = time.perf_counter() - t0
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    got = comm.gather({"ms": {p: 1e3 * v / steps for p, v in acc.items()}, "bw": bw, "rss": rss})
    if comm.rank == 0:
        print("RESULT " + json.dumps({"route": getattr(fast, "stencil_route", ""), "ranks": got}))


def run(ranks: int, steps: int) -> dict:
    cmd = [PY, __file__, "--worker", "--steps", str(steps)]
    if ranks > 1:
        cmd = [MPIEXEC, "-n", str(ranks), *cmd]
    out = subprocess.run(cmd, capture_output=True, text=True, check=True).stdout
    return json.loads(next(ln for ln in out.splitlines() if ln.startswith("RESULT "))[7:])


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=2, help="rounds of (serial, 2 ranks); default 2")
    ap.add_argument("--steps", type=int, default=20, help="timed steps per run (after 2); default 20")
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.repeat < 1 or args.steps < 1:
        ap.error(f"--repeat {args.repeat}, --steps {args.steps}: accepted: whole numbers >= 1")
    if args.worker:
        worker(args.steps)
        return
    rounds = [(run(1, args.steps), run(2, args.steps)) for _ in range(args.repeat)]
    print(f"64³ box (20 µm, h = 5/16 µm), monolithic step; {args.steps} steps per run; ms per step; "
          f"serial | 2 ranks (rank 0 / rank 1), {args.repeat} alternating rounds")
    print(f"2-rank B route: {rounds[0][1]['route']}")
    head = " | ".join(f"round {i + 1}: serial | 2 ranks" for i in range(args.repeat))
    print(f"| phase | {head} |")
    print("|---|" + "---|---|" * args.repeat)
    for p in PHASES:
        cells = []
        for one, two in rounds:
            s = one["ranks"][0]["ms"].get(p)
            cells.append("-" if s is None else f"{s:.1f}")
            cells.append(" / ".join(f"{r['ms'][p]:.1f}" for r in two["ranks"]) if p in two["ranks"][0]["ms"] else "-")
        print(f"| {p.strip() if not p.startswith('  ') else '… ' + p.strip()} | " + " | ".join(cells) + " |")
    for key in ("copy GB/s", "add GB/s"):
        cells = []
        for one, two in rounds:
            cells.append(f"{one['ranks'][0]['bw'][key]:.1f}")
            cells.append(" / ".join(f"{r['bw'][key]:.1f}" for r in two["ranks"]))
        print(f"| {key} (each rank, all at once) | " + " | ".join(cells) + " |")
    cells = []
    for one, two in rounds:
        cells.append(f"{one['ranks'][0]['rss']:.0f}")
        cells.append(" / ".join(f"{r['rss']:.0f}" for r in two["ranks"]))
    print("| peak MiB | " + " | ".join(cells) + " |")
    sp = [one["ranks"][0]["ms"]["step"] / max(r["ms"]["step"] for r in two["ranks"]) for one, two in rounds]
    print("speed-up per round: " + ", ".join(f"{x:.2f}" for x in sp))


if __name__ == "__main__":
    main()
