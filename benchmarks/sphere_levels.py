"""The sphere meshes of §4.1 (eqs. (4.1)-(4.3)), levels 1-4: counts, edge-length spread before and
after the equalisation (4.2)-(4.3), its cost and the process's peak memory.

    .venv/bin/python benchmarks/sphere_levels.py [--levels 1 2 3 4] [--markdown] [--png FILE]

Each level is built from scratch in a temporary cache folder (so the equalisation is timed, not
read back). Rows per level: "subdivided" is plain 4-way subdivision + projection from level 0
(``sphere_mesh(level, equalise=False)``), "start" the equalised level n-1 subdivided and projected
(where (4.2) starts), "equalised" the result of (4.2)-(4.3).
"""

from __future__ import annotations

import argparse
import resource
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from rbc_fem.membrane.sphere import R_SPHERE, edge_length_stats, sphere_mesh  # noqa: E402


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--levels", type=int, nargs="+", default=[1, 2, 3, 4])
    ap.add_argument("--markdown", action="store_true", help="print a Markdown table")
    ap.add_argument("--png", type=Path, help="also draw the equalised levels side by side (pyvista)")
    args = ap.parse_args(argv)
    bad = [L for L in args.levels if not 1 <= L <= 6]
    if bad:
        ap.error(f"--levels {bad}: accepted integers 1..6")
    um = 1e6
    head = ["level", "N_p", "N_s", "N_e", "mesh", "min µm", "mean µm", "max µm", "std µm",
            "std/mean", "max/min", "iterations", "time s", "peak MiB"]
    rows, meshes = [], []
    with tempfile.TemporaryDirectory() as cache:
        for L in sorted(args.levels):
            plain = sphere_mesh(L, equalise=False)
            t0 = time.perf_counter()
            eq = sphere_mesh(L, cache_dir=cache)   # also equalises the coarser levels not yet done
            wall = time.perf_counter() - t0
            peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
            meshes.append(eq)
            d = eq.diagnostics[str(L)]
            start = {k: v * R_SPHERE for k, v in d["stats_before"].items()}   # unit sphere -> m
            for name, s, extra in (("subdivided", plain.edge_length_stats(), ["", "", ""]),
                                   ("start", start, ["", "", ""]),
                                   ("equalised", eq.edge_length_stats(),
                                    [str(d["iterations"]), f"{d['wall_time_s']:.2f}",
                                     f"{peak:.0f}"])):
                rows.append([str(L), *map(str, eq.counts), name,
                             *(f"{s[k] * um:.4f}" for k in ("min", "mean", "max", "std")),
                             f"{s['std'] / s['mean']:.4f}", f"{s['max'] / s['min']:.4f}", *extra])
            rows[-1][12] += f" ({wall:.2f} total)"
    if args.markdown:
        print("| " + " | ".join(head) + " |")
        print("|" + "---|" * len(head))
        for r in rows:
            print("| " + " | ".join(r) + " |")
    else:
        w = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(head)]
        print("  ".join(h.rjust(w[i]) for i, h in enumerate(head)))
        for r in rows:
            print("  ".join(c.rjust(w[i]) for i, c in enumerate(r)))
    print(f"\nradius R_SPHERE = {R_SPHERE * um:.6f} µm (area 135 µm²); time s: L-BFGS-B of (4.2) "
          "for this level (and the whole sphere_mesh call, coarser levels included); peak MiB: "
          "the process's peak RSS so far")
    if args.png:
        from rbc_fem.io.render3d import render_membranes

        render_membranes([(m.X, m.triangles) for m in meshes], args.png, views="iso",
                         titles=[f"level {m.level}: " + "/".join(map(str, m.counts)) for m in meshes],
                         panel_size=(300, 300))
        print(f"picture: {args.png}")


if __name__ == "__main__":
    main()
