"""Benchmark: what a second rank gains on the 3D box (the lattice solvers in slabs, rbc_fem.fluid.lattice_mpi).

Runs the 64³-box rows of ``benchmarks/fluid_step.py`` (the monolithic step; the Lie step, schur
route, advection off and on) and of ``benchmarks/cell3d_step.py`` (the level-2 cell, explicit at
1e-7 s and semi-implicit at 1e-5 s) serially and under ``mpiexec -n 2``, alternating, ``--repeat``
times (this machine's per-step cost drifts by up to 30 % between minutes, so the pairs are
interleaved and each row gives every measurement), each in its own process, and prints ms per
step for 1 and 2 ranks, the speed-up of the medians and the peak resident memory per rank. ::

    python benchmarks/parallel_speedup.py                 # 2 repeats, about 8 minutes
    python benchmarks/parallel_speedup.py --repeat 3 --only fluid
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
PY = sys.executable
MPIEXEC = str(Path(PY).with_name("mpiexec"))

#: name -> (script arguments, the row's first cells, the column of ms/step, the column of the peak MiB)
ROWS = {
    "fluid": [
        (["fluid_step.py", "--case", "3d", "--step", "monolithic", "--steps", "30"],
         {"monolithic step": ("monolithic",)}, 3, 4),
        (["fluid_step.py", "--case", "3d", "--steps", "10"],
         {"Lie step, advection off": ("schur", "off"), "Lie step, advection on": ("schur", "on")}, 3, 8),
    ],
    "cell": [
        (["cell3d_step.py", "--dt", "1e-5", "--explicit-dt", "1e-7", "--steps", "10", "--warm", "2"],
         {"explicit coupling, 1e-7 s": ("ExplicitIB",), "semi-implicit coupling, 1e-5 s": ("SemiImplicitIB",)}, 3, 9),
    ],
}


def probe_ms() -> float:
    """This machine's speed now: one DST-I along axis 1 of a 64 × 63 × 64 × 3 array, best of 20
    (2.3 ms on the quiet machine on 2026-12-20 at 22:52; 3-6 ms were seen later the same night)."""
    import time

    import numpy as np
    import scipy.fft as sfft

    a = np.random.default_rng(0).random((64, 63, 64, 3))
    best = float("inf")
    for _ in range(20):
        t0 = time.perf_counter()
        sfft.dst(a, type=1, axis=1)
        best = min(best, time.perf_counter() - t0)
    return 1e3 * best


def run(args: list[str], ranks: int) -> str:
    cmd = [PY, str(HERE / args[0]), *args[1:]]
    if ranks > 1:
        cmd = [MPIEXEC, "-n", str(ranks), *cmd]
    res = subprocess.run(cmd, capture_output=True, text=True, check=True)
    return res.stdout


def rows_of(out: str, wanted: dict, col_ms: int, col_mib: int) -> dict[str, tuple[float, float]]:
    """The ms/step and peak MiB of each wanted row of a benchmark's markdown table."""
    got = {}
    for line in out.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        for name, head in wanted.items():
            if tuple(cells[:len(head)]) == head:
                got[name] = (float(cells[col_ms]), float(cells[col_mib]))
    missing = set(wanted) - set(got)
    if missing:
        raise RuntimeError(f"rows {sorted(missing)} not in the output:\n{out}")
    return got


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=2, help="interleaved (1 rank, 2 ranks) pairs per benchmark")
    ap.add_argument("--only", choices=sorted(ROWS), nargs="+", default=sorted(ROWS))
    a = ap.parse_args()
    if a.repeat < 1:
        ap.error(f"--repeat {a.repeat}: accepted: a whole number >= 1")
    before = probe_ms()
    ms: dict[tuple[str, int], list[float]] = {}
    mib: dict[tuple[str, int], float] = {}
    order = []
    for group in a.only:
        for args, wanted, col_ms, col_mib in ROWS[group]:
            order += list(wanted)
            for _ in range(a.repeat):
                for ranks in (1, 2):
                    for name, (t, m) in rows_of(run(args, ranks), wanted, col_ms, col_mib).items():
                        ms.setdefault((name, ranks), []).append(t)
                        mib[(name, ranks)] = max(mib.get((name, ranks), 0.0), m)
    print(f"64³ box (20 µm, h = 5/16 µm), {a.repeat} interleaved pair(s) per row; ms per step (each run), "
          "peak resident memory per rank (MiB; a row's peak includes its script's earlier rows); "
          f"machine probe (probe_ms) {before:.2f} ms before, {probe_ms():.2f} ms after")
    print("| row | 1 rank ms/step | 2 ranks ms/step | speed-up (medians) | peak MiB, 1 rank | peak MiB per rank, 2 ranks |")
    print("|---|---|---|---|---|---|")
    for name in order:
        one, two = ms[(name, 1)], ms[(name, 2)]
        fmt = " / ".join
        print(f"| {name} | {fmt(f'{x:.1f}' for x in one)} | {fmt(f'{x:.1f}' for x in two)} | "
              f"{statistics.median(one) / statistics.median(two):.2f} | {mib[(name, 1)]:.0f} | {mib[(name, 2)]:.0f} |")


if __name__ == "__main__":
    main()
