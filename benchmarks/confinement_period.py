"""§3.4, Fig. 3.17 controlled: does the map's convergence in W come from the walls or from the period?

``demos/ch3_4_confinement.py`` (quick profile: a 24 µm period, h = 1/4 µm) finds the same
brackets at W = 30 and 40 µm (TB to Ca = 4.8, intermittent at 5.2, TT from 5.8), as Figure 3.17
says the map converges in W. With a 24 µm period the cell's periodic images are nearer than
the walls there, so the convergence could be the images'. This experiment changes one knob, the
channel's period L: the demo's cases at W = 40 and 60 µm (Ca = 4.8, 5.2, 5.8, and a second round
at W = 30 and 40 µm, see EXTRA; α = 1,
s* = 0.481, N = 76, the §3.4 quick lattice and coupling, advection off as in the demo, 104 strain
units, the first 15 left out) at L = 24 µm and at the dissertation's 80 µm.

``[mpiexec -n 2] python benchmarks/confinement_period.py [--smoke] [--only W/L/Ca ...] [--out DIR] [--record]``
(``--record`` writes ``docs/results/ch3_4_confinement_period.md``; cases are farmed over the
ranks, costliest first; ``--from numbers.json ...`` renders earlier runs).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from rbc_fem._dolfinx import MPI
from rbc_fem.analysis import classify_records
from rbc_fem.run import fresh_folder
from rbc_fem.runs import RESULTS_DIR, markdown_table, run_case, run_cases

__all__ = ["CASES", "case_overrides", "brackets"]

SCENE = "ch3_4_intermittency"
CA_PER_SHEAR = 9.0934e-4  # s: the dissertation's Ca / γ̇ (as the demo)
STRAIN, TRANSIENT = 104.0, 15.0  # strain units per case, and left out of the classification (the demo's quick values)
WIDTHS, LENGTHS, CAS = (40.0, 60.0), (24.0, 80.0), (4.8, 5.2, 5.8)
#: the second round (after the first found W = 40 µm, L = 80 µm intermittent at Ca = 4.8 and TT at
#: 5.2): that width's TB side, and W = 30 µm, the demo's first width whose brackets matched 40's
#: and the third: W = 10 and 20 µm, where the text gives windows (3.237-3.242, 4.274-4.456), at
#: the demo's Ca for them; the fourth: a 40 µm period at the five cases the dissertation's grid
#: decided (demos/ch3_dissertation_grid.py: W = 20 µm at 4.2 TB, 4.41 intermittent, 4.7 TT;
#: W = 30 µm at 4.8 intermittent; W = 40 µm at 4.8 TB), where neither 24 nor 80 µm agrees with all five
EXTRA = ((40.0, 80.0, 4.4), (30.0, 80.0, 4.4), (30.0, 80.0, 4.8), (30.0, 80.0, 5.2),
         (20.0, 80.0, 4.0), (20.0, 80.0, 4.2), (20.0, 80.0, 4.41), (20.0, 80.0, 4.7),
         (10.0, 80.0, 2.9), (10.0, 80.0, 3.3), (10.0, 80.0, 3.7),
         (20.0, 40.0, 4.2), (20.0, 40.0, 4.41), (20.0, 40.0, 4.7), (30.0, 40.0, 4.8), (40.0, 40.0, 4.8))
#: (W, L, Ca), the costliest (largest lattice) first
CASES = sorted([(w, l, ca) for w in WIDTHS for l in LENGTHS for ca in CAS] + list(EXTRA),
               key=lambda c: (-c[0] * c[1], c[2]))
RANK = {"tumbling": 0, "intermittent": 1, "swinging": 2, "tank-treading": 2}


def case_overrides(w: float, length: float, ca: float, strain: float = STRAIN) -> dict:
    """The scene overrides of one case: the demo's (``demos/ch3_4_confinement.py``) with the period."""
    gamma = ca / CA_PER_SHEAR
    return {"flow": {"shear_rate": gamma}, "cell": {"alpha": 1.0, "center_um": [length / 2, w / 2]},
            "domain": {"size_um": [length, w]}, "time": {"t_end": strain / gamma},
            "numerics": {"advection": False}, "output": {"xdmf": False, "plots": False}}


def brackets(results: list[dict]) -> dict:
    """Per (W, L): the highest Ca that tumbles and the lowest that does not; the lowest Ca of
    pure TT (swinging) and the highest below it that is not; the Ca found intermittent. A case run
    twice counts by its longer run."""
    longest = {}
    for m in results:
        k = (m["w"], m["l"], m["ca"])
        if k not in longest or m.get("strain", STRAIN) > longest[k].get("strain", STRAIN):
            longest[k] = m
    out = {}
    for key in sorted({(m["w"], m["l"]) for m in results}):
        rs = sorted((m for m in longest.values() if (m["w"], m["l"]) == key), key=lambda m: m["ca"])
        tb = [m["ca"] for m in rs if m["kind"] == "tumbling"]
        not_tb = [m["ca"] for m in rs if m["kind"] != "tumbling"]
        tt = [m["ca"] for m in rs if RANK.get(m["kind"]) == 2]
        not_tt = [m["ca"] for m in rs if RANK.get(m["kind"], 1) < 2]
        out[key] = {"tb_to": max(tb) if tb else None, "not_tb_from": min(not_tb) if not_tb else None,
                    "not_tt_to": max(not_tt) if not_tt else None, "tt_from": min(tt) if tt else None,
                    "intermittent": [m["ca"] for m in rs if m["kind"] == "intermittent"],
                    "kinds": [m["kind"] for m in rs]}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--smoke", action="store_true", help="4 steps per case (the code path only)")
    ap.add_argument("--only", nargs="*", help="run only these cases, named W/L/Ca (e.g. 60/80/5.2)")
    ap.add_argument("--strain", type=float, default=STRAIN, help=f"strain units per case (default {STRAIN:g})")
    ap.add_argument("--out", default="output/confinement_period")
    ap.add_argument("--record", action="store_true", help="write docs/results/ch3_4_confinement_period.md")
    ap.add_argument("--from", dest="sources", nargs="+", type=Path,
                    help="run nothing: render the numbers.json files of earlier runs as one table")
    args = ap.parse_args()
    comm = MPI.COMM_WORLD
    if args.sources:
        results = [m for src in args.sources for m in json.loads(src.read_text())]
        if comm.rank == 0:
            render(results, None, 0, args.record, Path(args.out), smoke=False, note=", ".join(map(str, args.sources)))
        return
    name = lambda c: f"{c[0]:g}/{c[1]:g}/{c[2]:g}"  # noqa: E731
    cases = [c for c in CASES if not args.only or name(c) in args.only]
    if args.only and len(cases) != len(args.only):
        raise SystemExit(f"--only {args.only}: known cases are {[name(c) for c in CASES]}")
    out = fresh_folder(Path(args.out)) if comm.rank == 0 else None
    out = Path(comm.bcast(str(out) if out else None, root=0))

    def run_one(case, sub):
        w, length, ca = case
        cpu0, wall0 = time.process_time(), time.perf_counter()
        r = run_case(SCENE, out / f"W{w:g}_L{length:g}_ca{ca:g}", profile="quick",
                     overrides=case_overrides(w, length, ca, args.strain), steps=4 if args.smoke else None,
                     comm=sub)
        gamma = r.summary["flow"]["shear_rate_1_per_s"]
        span = r.rows[-1]["t_s"] * gamma
        m = classify_records(r.rows, transient=TRANSIENT / gamma) if span > TRANSIENT else None
        c = r.summary["cell"]
        res = {"w": w, "l": length, "ca": ca, "strain": round(span, 1), "kind": m.kind if m else "-",
               "events": m.events if m else "",
               "tb_period": float(np.mean(m.tumbling_periods)) * gamma if m and len(m.tumbling_periods) else None,
               "tt_period": (float(np.mean(m.tank_treading_periods)) * gamma
                             if m and len(m.tank_treading_periods) else None),
               "status": r.summary["status"], "area": c["max_area_error"], "perimeter": c["max_perimeter_error"],
               "steps": r.summary["steps"], "cpu_s": time.process_time() - cpu0, "wall_s": time.perf_counter() - wall0,
               "out": str(r.out)}
        print(f"{name(case)}: {json.dumps(res)}", flush=True)
        return res

    t0 = time.perf_counter()
    results = run_cases(run_one, cases, comm)
    wall = time.perf_counter() - t0
    if comm.rank == 0:
        render(results, wall, comm.size, args.record, out, smoke=args.smoke)
    if not args.smoke:
        for m in results:  # the runs are sound: completed, the membrane's area and perimeter kept
            assert m["status"] == "completed", m
            assert m["area"] < 1e-3 and m["perimeter"] < 5e-3, m


def render(results: list[dict], wall: float | None, ranks: int, record: bool, out: Path, smoke: bool,
           note: str = "") -> None:
    """The Markdown tables of ``results``, written to ``out`` and, with ``record``, to
    docs/results/ch3_4_confinement_period.md (its hand-written "## Findings" kept)."""
    rows = [[f"{m['w']:g}", f"{m['l']:g}", f"{m['ca']:g}", f"{m['ca'] / 4:.3f}", f"{m.get('strain', STRAIN):g}",
             m["kind"], m["events"] or "—",
             m["tb_period"], m["tt_period"], f"{m['area']:.1e}", f"{m['perimeter']:.1e}", m["steps"],
             f"{m['cpu_s']:.0f}"] for m in sorted(results, key=lambda m: (m["w"], m["l"], m["ca"]))]
    def fmt(a, b):
        return "not bracketed" if a is None or b is None else f"{a:g} / {b:g} ({a / 4:.3f} / {b / 4:.3f})"

    summary = [[f"{w:g}", f"{l:g}", fmt(b["tb_to"], b["not_tb_from"]),
                ", ".join(f"{c:g}" for c in b["intermittent"]) or "none", fmt(b["not_tt_to"], b["tt_from"])]
               for (w, l), b in brackets(results).items()]
    text = "\n\n".join([
        "# §3.4, Fig. 3.17 controlled: the channel's period (24 and 80 µm) at W = 10-60 µm"
        + (" — SMOKE: 4 steps, no physics" if smoke else ""),
        "Written by `benchmarks/confinement_period.py` (scene `ch3_4_intermittency`, profile `quick`: h = 1/4 µm, "
        "semi-implicit coupling, γ̇Δt = 0.02, advection off; α = 1, s* = 0.481, N = 76, "
        f"{STRAIN:g} strain units per case unless the strain column says otherwise, the first {TRANSIENT:g} left "
        "out). One knob: the periodic length L "
        "(24 µm, the demo's quick profile; 80 µm, the dissertation's). Ca_B = Ca / 4.",
        markdown_table(["W (µm)", "L (µm)", "Ca", "Ca_B", "strain", "motion", "events", "TB period γ̇T",
                        "TT period γ̇T", "max area err", "max perim err", "steps", "CPU (s)"], rows),
        "Per (W, L): TB up to / not TB from; intermittent at; not TT up to / TT from (Ca, Ca_B in brackets):",
        markdown_table(["W (µm)", "L (µm)", "TB → not TB", "intermittent at", "→ TT"], summary),
        "Events: B = θ jump (TB), T = φ jump (TT). "
        + (f"Wall time {wall:.0f} s on {ranks} rank(s) (each rank runs its share of the cases); " if wall is not None
           else f"Rendered from {note}; ") + f"CPU {sum(m['cpu_s'] for m in results):.0f} s in all.",
    ])
    out.mkdir(parents=True, exist_ok=True)
    (out / "results.md").write_text(text + "\n")
    (out / "numbers.json").write_text(json.dumps(results, indent=1) + "\n")
    if record:
        doc = RESULTS_DIR / "ch3_4_confinement_period.md"
        old = doc.read_text() if doc.is_file() else ""
        keep = old[old.index("## Findings"):] if "## Findings" in old else ""
        doc.write_text(text + "\n" + ("\n" + keep if keep else ""))
    print(text)


if __name__ == "__main__":
    main()
