"""Accuracy versus time: sweep the knobs that trade one for the other, one at a time, on a scene.

A study is a base scene (bundled name or path, a profile, base overrides), a *metric* computed from
each run (an error against an exact solution, or a quantity compared with the study's finest
reference run) and *knobs*: named lists of settings, each a dict of dotted scene keys
(``{"domain.h_um": 0.25}``). Every setting of every knob is run from the base (the other knobs at
their base values); the reference run sets every knob to its most accurate setting (the first
of each list, by convention: lists go from accurate to cheap).

For each run the study records the knob, the setting, the metric, the error, the wall time per
step and in total, and writes ``study.csv``, ``study.md`` (a Markdown table) and ``pareto.png``
(error against wall time, one colour per knob, the Pareto front drawn): read it as "for this much
time, the best accuracy any single knob gives"; the knob whose points lie lowest at the left is
the one to turn first.
"""

from __future__ import annotations

import csv
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from ._dolfinx import MPI
from .runs import RunResult, markdown_table, run_case
from .scene import merge_tables
from .scene import load_scene

__all__ = ["Study", "run_study", "pareto_front", "nested", "METRICS"]


def nested(dotted: dict) -> dict:
    """``{"a.b": 1}`` -> ``{"a": {"b": 1}}`` (scene overrides)."""
    out: dict = {}
    for key, v in dotted.items():
        d = out
        *head, last = key.split(".")
        for k in head:
            d = d.setdefault(k, {})
        d[last] = v
    return out


# -- metrics: (value, is_error) from a run ----------------------------------------------------------

def _exact_error(r: RunResult):
    return r.summary["reference_max_error_relative"], True


def _tumbling_period(r: RunResult):
    p = r.summary.get("cell", {}).get("motion", {}).get("tumbling_periods") or []
    if not p:  # fall back on all rotations of the axis (no transient skipped)
        from .analysis import rotation_periods

        t = np.array(r.column("t_s"))
        p = rotation_periods(t, np.radians(r.column("theta_deg"))).tolist()
    return (float(np.mean(p[-2:])) if p else math.nan), False


def _steady_inclination(r: RunResult):
    th = np.array(r.column("theta_deg"))
    k = max(len(th) // 2, 1)
    return float(np.mean(th[-k:])), False


def _obstacle_drag(r: RunResult):
    keys = [k for k in r.rows[-1] if k.endswith("_Fx")]
    return (float(r.rows[-1][keys[0]]) if keys else math.nan), False


def _area_error(r: RunResult):
    return r.summary["cell"]["max_area_error"], True


def _perimeter_error(r: RunResult):
    return r.summary["cell"]["max_perimeter_error"], True


METRICS: dict[str, Callable] = {"exact_error": _exact_error, "tumbling_period": _tumbling_period,
                                "steady_inclination": _steady_inclination, "area_error": _area_error,
                                "obstacle_drag": _obstacle_drag,
                                "perimeter_error": _perimeter_error}


@dataclass
class Study:
    name: str
    scene: str
    metric: str
    knobs: dict[str, list[dict]]
    base: dict = field(default_factory=dict)      # dotted keys
    profile: str | None = None
    extra_metrics: tuple[str, ...] = ()
    description: str = ""

    def __post_init__(self):
        for key, m in [("metric", self.metric)] + [("extra_metrics", m) for m in self.extra_metrics]:
            if m not in METRICS:
                raise ValueError(f"study {self.name!r}: {key} = {m!r} is not a metric; accepted: {', '.join(METRICS)}")
        for knob, settings in self.knobs.items():
            if not isinstance(settings, list) or not settings or not all(isinstance(v, dict) for v in settings):
                raise ValueError(f"study {self.name!r}: knobs[{knob!r}] = {settings!r}; accepted: a non-empty list "
                                 "of settings, each a dict of dotted scene keys")


def pareto_front(cost: np.ndarray, err: np.ndarray) -> np.ndarray:
    """Indices of the points not dominated in (cost, error), by increasing cost."""
    order = np.argsort(cost)
    front, best = [], math.inf
    for i in order:
        if np.isfinite(err[i]) and err[i] < best:
            front.append(i)
            best = err[i]
    return np.array(front, dtype=int)


def _label(setting: dict) -> str:
    return ", ".join(f"{k.split('.')[-1]}={v:.4g}" if isinstance(v, float) else f"{k.split('.')[-1]}={v}"
                     for k, v in setting.items())


def run_study(study: Study, out: Path, comm=MPI.COMM_WORLD, log=print) -> list[dict]:
    """Run the study (see the module docstring) into a fresh folder (``out``, else ``out-2``, ...:
    earlier studies are never overwritten); returns its rows (``rows[0]["folder"]`` the folder)."""
    from .run import fresh_folder

    reference = {k: v for s in study.knobs.values() for k, v in s[0].items()}
    runs: list[tuple[str, dict]] = [("reference", reference)]
    for knob, settings in study.knobs.items():
        runs += [(knob, s) for s in settings]
    # every run's scene is validated before the first one runs (a bad setting fails at once)
    overrides = [merge_tables(nested(study.base), nested(setting)) for _, setting in runs]
    keys = [repr(load_scene(study.scene, profile=study.profile, overrides=o).values) for o in overrides]
    out = fresh_folder(Path(out), comm)
    results = []
    done: dict[str, tuple] = {}  # a setting equal to the base (or to an earlier run) is run once
    for i, ((knob, setting), overrides_i, key) in enumerate(zip(runs, overrides, keys)):
        if key in done:
            r, wall, cpu = done[key]
        else:
            t0, c0 = time.perf_counter(), time.process_time()
            r = run_case(study.scene, out / f"run{i:02d}", profile=study.profile, overrides=overrides_i, comm=comm)
            wall, cpu = time.perf_counter() - t0, time.process_time() - c0
            done[key] = (r, wall, cpu)
        value, is_error = METRICS[study.metric](r)
        extras = {m: METRICS[m](r)[0] for m in study.extra_metrics}
        results.append(dict(knob=knob, setting=_label(setting), value=value, is_error=is_error,
                            wall_s=wall, cpu_s=cpu, ms_per_step=r.summary["ms_per_step"], steps=r.summary["steps"],
                            status=r.summary["status"], **extras))
        if comm.rank == 0:
            log(f"  [{i + 1}/{len(runs)}] {knob:16s} {_label(setting):40s} {study.metric} = {value:.6g} "
                f"({wall:.1f} s)")
    ref = results[0]["value"]
    for row in results:
        row["error"] = abs(row["value"]) if row["is_error"] else abs(row["value"] - ref) / max(abs(ref), 1e-300)
    for row in results:
        row["folder"] = str(out)
    if comm.rank == 0:
        _write(study, results, out)
    return results


def _write(study: Study, rows: list[dict], out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    keys = ["knob", "setting", "value", "error", "wall_s", "cpu_s", "ms_per_step", "steps", "status", *study.extra_metrics]
    with open(out / "study.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    what = "error vs exact" if rows[0]["is_error"] else "relative difference from the reference run"
    table = markdown_table(["knob", "setting", study.metric, what, "wall s", "CPU s (rank 0)", "ms/step", "steps", "status",
                            *study.extra_metrics],
                           [[r["knob"], r["setting"], r["value"], r["error"], r["wall_s"], r["cpu_s"], r["ms_per_step"],
                             r["steps"], r["status"], *[r[m] for m in study.extra_metrics]] for r in rows])
    (out / "study.md").write_text(f"## Study `{study.name}`: {study.description}\n\nScene `{study.scene}`"
                                  f" (profile {study.profile}), base {study.base}.\n\n{table}\n")
    _plot(study, rows, out / "pareto.png", what)


def _plot(study: Study, rows: list[dict], path: Path, what: str, cost_key: str = "wall_s") -> None:
    """The Pareto plot: error against ``cost_key`` ("wall_s", or "cpu_s" on a shared machine)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cost = np.array([r[cost_key] for r in rows])
    err = np.array([r["error"] for r in rows], dtype=float)
    fig, ax = plt.subplots(figsize=(7, 5))
    knobs = list(dict.fromkeys(r["knob"] for r in rows))
    for k, knob in enumerate(knobs):
        sel = [i for i, r in enumerate(rows) if r["knob"] == knob and (r["error"] > 0 or r["is_error"])]
        ax.plot(cost[sel], np.maximum(err[sel], 1e-16), "o-" if knob != "reference" else "k*", ms=7,
                label=knob)
        for i in sel:
            ax.annotate(rows[i]["setting"], (cost[i], max(err[i], 1e-16)), fontsize=6, alpha=0.7,
                        xytext=(3, 3), textcoords="offset points")
    front = pareto_front(cost, np.where(err > 0, err, np.nan) if not rows[0]["is_error"] else err)
    if front.size > 1:
        ax.plot(cost[front], err[front], "k--", lw=1, alpha=0.6, label="Pareto front")
    ax.set_xscale("log")
    if np.any(np.isfinite(err) & (err > 0)):
        ax.set_yscale("log")
    ax.set_xlabel("wall time of the run (s)" if cost_key == "wall_s" else "CPU time of the run (s, rank 0)")
    ax.set_ylabel(f"{study.metric}: {what}")
    ax.set_title(f"{study.name}: accuracy versus time")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
