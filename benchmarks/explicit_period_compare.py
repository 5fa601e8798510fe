"""Benchmark: the explicit whole period on the 2D dissertation grid against the semi-implicit coupling.

Issue 5's last check: "the tumbling period and inclination history of both agree within 2 %" on the
80 × 20 µm, h = 1/8 µm grid. The explicit run (Δt = 1e-8 s, 2.6 M steps, ≈ 6.6 h of one core at 9.2 ms per step) is
``benchmarks/explicit_period_2d.toml``, run in legs continued from checkpoints::

    ./rbc-fem run benchmarks/explicit_period_2d.toml --out output/explicit_period/leg1
    ./rbc-fem run benchmarks/explicit_period_2d.toml --out output/explicit_period/leg2 \\
        --restart output/explicit_period/leg1/checkpoint.npz

The legs run so far are kept in ``benchmarks/explicit_period_2d/`` (their records merged into one
``diagnostics.csv`` and the latest ``checkpoint.npz``, 1.9 MB), so that a run spanning several
working sessions continues from there::

    ./rbc-fem run benchmarks/explicit_period_2d.toml --out output/explicit_period/leg1 \
        --restart benchmarks/explicit_period_2d/checkpoint.npz
    python benchmarks/explicit_period_compare.py --archive   # merge the new legs into it

This script reads the legs' ``diagnostics.csv`` (θ every 0.2 ms; the archive first, then
``output/explicit_period/leg*``), runs the semi-implicit coupling
(direct solve, monolithic step) from the same start over the same span at ``--dt``, and prints θ at
the common record times, the largest difference (relative to the 180° of a tumbling period: the
2 % criterion is 3.6°), and both periods once the explicit history covers a whole turn (before
that: the time to turn as far as it has, in whole degrees). Also the semi-implicit run's wall time
per step and the peak memory of the process, and at the legs' checkpoint times (their last steps)
the largest node distance and shape distance (orientation removed) between the two runs.

    python benchmarks/explicit_period_compare.py                       # output/explicit_period/leg*
    python benchmarks/explicit_period_compare.py --dt 2e-5 1e-5 --legs DIR1 DIR2
"""

from __future__ import annotations

import argparse
import csv
import resource
import shutil
import zipfile
from pathlib import Path

import numpy as np

from rbc_fem.analysis import inclination_angle, polygon_distance, time_to_turn, unwrap_axis_angle

import semi_implicit_tumbling as bench


ARCHIVE = Path(__file__).with_name("explicit_period_2d")


def leg_rows(legs: list[Path]) -> list[dict]:
    """The records of the legs in order, the rows a continued leg repeats (its first state, or
    everything up to the checkpoint it restarted from) dropped."""
    rows: list[dict] = []
    for leg in legs:
        with open(leg / "diagnostics.csv", newline="") as f:
            rows += [r for r in csv.DictReader(f) if not rows or float(r["t_s"]) > float(rows[-1]["t_s"]) + 1e-12]
    return rows


def explicit_history(legs: list[Path]) -> tuple[np.ndarray, np.ndarray]:
    """(t, θ in rad) of the legs in order (:func:`leg_rows`)."""
    rows = leg_rows(legs)
    if len(rows) < 2:
        raise SystemExit(f"fewer than two records in {[str(p) for p in legs]}")
    return np.array([float(r["t_s"]) for r in rows]), np.radians([float(r["theta_deg"]) for r in rows])


def archive(legs: list[Path], folder: Path) -> None:
    """Merge the legs' records into ``folder/diagnostics.csv`` and keep the checkpoint of the
    latest step there (written to temporary files first: a failure leaves the old archive whole)."""
    rows = leg_rows(legs)

    def step(path):
        with np.load(path) as z:
            return int(z["r0/n"])

    latest = max(((step(p), p) for p in (leg / "checkpoint.npz" for leg in legs) if p.is_file()), default=None)
    if latest is None:
        raise SystemExit(f"no checkpoint in {[str(p) for p in legs]}")
    folder.mkdir(parents=True, exist_ok=True)
    tmp_csv, tmp_ck = folder / "diagnostics.csv.tmp", folder / "checkpoint.tmp.npz"
    with open(tmp_csv, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    if latest[1].resolve() != (folder / "checkpoint.npz").resolve():
        shutil.copyfile(latest[1], tmp_ck)
        tmp_ck.replace(folder / "checkpoint.npz")
    tmp_csv.replace(folder / "diagnostics.csv")
    print(f"{folder}: {len(rows)} records to t = {float(rows[-1]['t_s']) * 1e3:.3f} ms, "
          f"checkpoint of step {latest[0]} (from {latest[1]})")


def explicit_shapes(legs: list[Path]) -> list[tuple[float, np.ndarray]]:
    """(t, X) of each leg's checkpoint (its last step; serial runs: rank 0 holds the membrane)."""
    out = []
    for leg in legs:
        try:
            with np.load(leg / "checkpoint.npz") as d:
                out.append((float(d["r0/t"]), np.array(d["r0/X"])))
        except (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile) as e:  # none, or damaged
            print(f"# {leg}: no checkpoint shape ({e})")
    return out


def shape_rows(shapes, r) -> list[tuple[float, float, float]]:
    """(t, node distance, shape distance) in R0 between the explicit checkpoints and the semi-implicit
    run's records at the same times: the centred node positions (phase of the rotation included),
    and the polygons with orientation and position removed (:func:`semi_implicit_tumbling.shape_error`)."""
    rows = []
    for t, X in shapes:
        j = np.flatnonzero(np.abs(r["t"] - t) < 1e-9)
        if j.size == 0:  # a leg stopped by a signal ends off the record grid
            print(f"# checkpoint at t = {t * 1e3:.4f} ms is not a record time of the semi-implicit run: skipped")
            continue
        Y, Z = X - X.mean(axis=0), r["X"][j[0]]
        node = np.abs(Y - Z).max() / bench.R0
        shape = polygon_distance(bench.aligned(Y, inclination_angle(Y)),
                                 bench.aligned(Z, r["theta"][j[0]])) / bench.R0
        rows.append((t, node, shape))
    return rows


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--legs", type=Path, nargs="+", default=None,
                    help=f"leg folders in order (default: {ARCHIVE}, then output/explicit_period/leg* by number)")
    ap.add_argument("--dt", type=float, nargs="+", default=[1e-5], help="semi-implicit time steps in s")
    ap.add_argument("--archive", action="store_true",
                    help=f"only merge the legs into {ARCHIVE} (records and latest checkpoint)")
    args = ap.parse_args()
    legs = args.legs or ([ARCHIVE] if (ARCHIVE / "diagnostics.csv").is_file() else []) + sorted(
        (p for p in Path("output/explicit_period").glob("leg*") if (p / "diagnostics.csv").is_file()),
        key=lambda p: int("".join(c for c in p.name if c.isdigit()) or 0))
    if not legs:
        raise SystemExit("no legs found: run benchmarks/explicit_period_2d.toml first (see the docstring)")
    if args.archive:
        return archive(legs, ARCHIVE)
    t_ex, th_ex = explicit_history(legs)
    th_ex = unwrap_axis_angle(th_ex)
    system, model, X0 = bench.setup()
    print(f"# explicit (Δt = 1e-8 s): {len(legs)} leg(s), {len(t_ex)} records to t = {t_ex[-1] * 1e3:.3f} ms "
          f"(turned {np.degrees(th_ex[0] - th_ex[-1]):.2f}° of 180°)")
    shapes = explicit_shapes(legs)
    t_end = max([t_ex[-1]] + [t for t, _ in shapes])  # a running leg's checkpoint may be a record ahead
    rows = []
    for dt in sorted(args.dt, reverse=True):
        if abs(2e-4 / dt - round(2e-4 / dt)) > 1e-9:
            raise SystemExit(f"--dt {dt:g}: must divide the record interval 2e-4 s (the explicit legs' records)")
        # every step recorded: the explicit records of a leg restarted off the 0.2 ms grid (or
        # stopped by a signal) are compared with θ interpolated over one Δt, not over 0.2 ms
        r = bench.run("semi-implicit", system, model, X0, dt, t_end=t_end, record_every_s=dt,
                      fluid="monolithic", solve="direct")
        rows.append((dt, r))
    # only where every semi-implicit run has records (np.interp would hold the last value beyond)
    cover = t_ex <= min(r["t"][-1] for _, r in rows) + 1e-12
    t_ex, th_ex = t_ex[cover], th_ex[cover]
    rows = [(dt, r, th, np.degrees(np.abs(th - th_ex)))
            for dt, r in rows for th in [np.interp(t_ex, r["t"], unwrap_axis_angle(r["theta"]))]]
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print("| t (ms) | θ explicit (°) | " + " | ".join(f"θ semi-implicit {dt:g} s (°)" for dt, *_ in rows) + " |")
    print("|---|---|" + "---|" * len(rows))
    for k in range(len(t_ex)):
        print(f"| {t_ex[k] * 1e3:.3f} | {np.degrees(th_ex[k]):.4f} | "
              + " | ".join(f"{np.degrees(th[k]):.4f}" for _, _, th, _ in rows) + " |")
    print()
    # the period once every run has turned 180° by the explicit legs' last record; before that the
    # time to turn as far as all of them have (in whole degrees)
    turned = min([np.degrees(np.abs(th_ex[-1] - th_ex[0]))] + [np.degrees(np.abs(th[-1] - th[0])) for _, _, th, _ in rows])
    angle = 180.0 if turned >= 180.0 else float(np.floor(turned))
    if angle < 1.0:
        raise SystemExit(f"the explicit legs have turned {turned:.2f}°: nothing to compare yet")
    what = "period" if angle == 180.0 else f"time to turn {angle:.0f}°"
    T_ex = time_to_turn(t_ex, th_ex, np.radians(angle))
    print(f"| semi-implicit Δt (s) | ms/step | max Δθ (°) | max Δθ / 180° | {what}, explicit (ms) "
          f"| {what}, semi-implicit (ms) | difference |")
    print("|---|---|---|---|---|---|---|")
    for dt, r, th, d in rows:
        T = time_to_turn(r["t"], r["theta"], np.radians(angle))
        print(f"| {dt:g} | {r['ms_per_step']:.0f} | {d.max():.4f} | {d.max() / 180:.2%} | {T_ex * 1e3:.3f} "
              f"| {T * 1e3:.3f} | {(T - T_ex) / T_ex:+.3%} |")
    if shapes:
        print()
        print("| t (ms) | " + " | ".join(f"nodes / shape vs {dt:g} s (R0)" for dt, *_ in rows) + " |")
        print("|---|" + "---|" * len(rows))
        per_dt = [dict((t, (a, b)) for t, a, b in shape_rows(shapes, r)) for _, r, _, _ in rows]
        for t in sorted(set().union(*per_dt)):
            print(f"| {t * 1e3:.1f} | " + " | ".join(
                f"{d[t][0]:.1e} / {d[t][1]:.1e}" if t in d else "–" for d in per_dt) + " |")
    print(f"# peak RSS {rss:.0f} MiB")


if __name__ == "__main__":
    main()
