"""Costs of the 3D membrane (§2.2, §4.1, §4.2.1): forces and Hessians of a level-4 cell, the rest
shapes, the level-3 stretching curve. Prints one row per item: wall time, the peak of numpy/Python
allocations during the item (tracemalloc) and the process's peak RSS so far.

Aims (issue 22): forces ≤ 5 ms and Gauss–Newton Hessian ≤ 50 ms at level 4 (3074 nodes), the
level-3 rest shape from the sphere ≤ 1 min, level 4 ≤ 5 min, the level-3 stretching curve
(13 forces) ≤ 2 min.

    python benchmarks/membrane3d.py [--repeat 20] [--skip-rest] [--level4-from-sphere]
"""

import argparse
import os
import resource
import tempfile
import time
import tracemalloc

import numpy as np

from rbc_fem.membrane.rest_shape3d import RestShapeSolver3D, get_rest_shape_3d
from rbc_fem.membrane.stretching import FORCES_PN, stretching_curve

ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
ap.add_argument("--repeat", type=int, default=20, help="calls per kernel timing (the median is shown)")
ap.add_argument("--skip-rest", action="store_true", help="skip the rest-shape and stretching rows")
ap.add_argument("--level4-from-sphere", action="store_true",
                help="also the level-4 rest shape from the sphere (long)")
args = ap.parse_args()
if args.repeat < 1:
    ap.error(f"--repeat {args.repeat}: accepted integers >= 1")

rows = []
print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs", flush=True)


def row(name, seconds, aim, peak_bytes, note=""):
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    rows.append((name, seconds, aim, peak_bytes / 2**20, rss, note))
    unit = f"{seconds * 1e3:9.2f} ms" if seconds < 1 else f"{seconds:9.2f} s "
    print(f"{name:48s} {unit}  aim {aim:>8s}  peak alloc {peak_bytes / 2**20:7.1f} MiB  "
          f"peak RSS {rss:7.0f} MiB  {note}", flush=True)


def timed(fn, repeat):
    """Median wall time and median CPU time of ``repeat`` calls (CPU time: less sensitive to other
    processes on a shared machine), and the allocation peak."""
    fn()
    tracemalloc.start()
    ts, cs = [], []
    for _ in range(repeat):
        t, c = time.perf_counter(), time.process_time()
        fn()
        ts.append(time.perf_counter() - t)
        cs.append(time.process_time() - c)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return float(np.median(ts)), float(np.median(cs)), peak


def once(fn):
    tracemalloc.start()
    t = time.perf_counter()
    out = fn()
    dt = time.perf_counter() - t
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return out, dt, peak


rest4 = get_rest_shape_3d(4)
m4 = rest4.model(0.3)
X = rest4.X + 0.02e-6 * np.random.default_rng(0).standard_normal(rest4.X.shape)
for name, fn, aim in [
        ("level 4: forces (all five terms)", lambda: m4.forces(X), "5 ms"),
        ("level 4: Gauss-Newton Hessian (stiff terms)", lambda: m4.hessian(X, psd=True), "50 ms"),
        ("level 4: exact Hessian, sparse part (all terms)", lambda: m4.hessian_parts(X, "all"), "-"),
        ("level 4: Hessian-vector product (complex step)", lambda: m4.hessian_vector(X, X), "-")]:
    t, cpu, peak = timed(fn, args.repeat)
    row(name, t, aim, peak, f"median of {args.repeat}; CPU {cpu * 1e3:.2f} ms")

if not args.skip_rest:
    with tempfile.TemporaryDirectory() as tmp:
        sphere = RestShapeSolver3D(start="sphere")
        r3, t, peak = once(lambda: get_rest_shape_3d(3, solver=sphere, cache_dir=tmp))
        row("rest shape level 3 from the sphere", t, "1 min", peak,
            f"{r3.diagnostics['iterations']} Newton its, {r3.diagnostics['factorisations']} LU")
        r4, t, peak = once(lambda: get_rest_shape_3d(4, solver=sphere, cache_dir=tmp)) \
            if args.level4_from_sphere else (None, None, None)
        if r4 is not None:
            row("rest shape level 4 from the sphere", t, "5 min", peak,
                f"{r4.diagnostics['iterations']} Newton its")
        coarse = RestShapeSolver3D(start="coarser")
        get_rest_shape_3d(3, solver=coarse, cache_dir=tmp)
        r4c, t, peak = once(lambda: get_rest_shape_3d(4, solver=coarse, cache_dir=tmp))
        row("rest shape level 4 from the level-3 shape", t, "5 min", peak,
            f"{r4c.diagnostics['iterations']} Newton its, {r4c.diagnostics['factorisations']} LU")
    rest3 = get_rest_shape_3d(3)
    pts, t, peak = once(lambda: stretching_curve(rest3.model(0.0), rest3.X, FORCES_PN))
    row("level 3: stretching curve, 13 forces (F/2 per end)", t, "2 min", peak,
        f"{sum(p.iterations for p in pts)} Newton its; D_A(192 pN) = {pts[-1].D_A * 1e6:.3f} µm")
