"""Running scenes from scripts: the demos' and studies' common plumbing.

:func:`run_case` runs one scene (bundled name or path) with a profile and overrides and returns
its summary and diagnostics rows; :func:`run_cases` spreads a demo's independent cases over the
MPI ranks; :func:`demo_arguments` is the command line every demo shares
(``--profile``, ``--smoke``, ``--out``, ``--record``); :func:`markdown_table` and
:func:`write_results` put a demo's numbers beside the dissertation's.
"""

from __future__ import annotations

import argparse
import csv
import json
from dataclasses import dataclass
from pathlib import Path

from ._dolfinx import MPI
from .scene import Scene, load_scene
from .run import run_scene

__all__ = ["RunResult", "run_case", "run_cases", "select_cases", "demo_arguments", "markdown_table", "explicit_cost_text",
           "write_results", "read_rows", "RESULTS_DIR"]

RESULTS_DIR = Path(__file__).resolve().parent.parent / "docs" / "results"


@dataclass
class RunResult:
    scene: Scene
    summary: dict
    rows: list[dict]
    out: Path

    @property
    def initial_X(self):
        """The cell's initial positions (from the membrane XDMF's first frame's checkpoint-free
        source: the summary records the run's reference)."""
        import numpy as np

        return np.asarray(self.summary["cell"]["reference_X"]) if "cell" in self.summary else None

    def column(self, key: str) -> list[float]:
        return [r[key] for r in self.rows]


def read_rows(path: Path) -> list[dict]:
    """The rows of a diagnostics.csv, as floats."""
    with open(path, newline="") as f:
        return [{k: float(v) for k, v in r.items()} for r in csv.DictReader(f)]


def run_case(scene: str | Path, out: Path, *, profile: str | None = None, overrides: dict | None = None,
             steps: int | None = None, comm=MPI.COMM_WORLD, quiet: bool = True,
             continue_from: RunResult | None = None) -> RunResult:
    """Run one scene (with ``profile`` and ``overrides``) into a fresh folder ``out``;
    ``continue_from`` a previous leg (same domain): start from its final state, with conservation
    measured against that leg's initial cell."""
    sc = load_scene(scene, profile=profile, overrides=overrides)
    log = (lambda *a, **k: None) if quiet else (print if comm.rank == 0 else (lambda *a, **k: None))
    kw = {}
    if continue_from is not None:
        kw = dict(continue_from=continue_from.out / "checkpoint.npz", reference_X=continue_from.initial_X)
    s = run_scene(sc, Path(out), comm, steps=steps, progress=not quiet, log=log, **kw)
    rows = comm.bcast(read_rows(Path(s["output"]) / "diagnostics.csv") if comm.rank == 0 else None, root=0)
    return RunResult(sc, s, rows, Path(s["output"]))


def run_cases(run_one, cases, comm=MPI.COMM_WORLD) -> list:
    """Run independent cases as a task farm over the ranks of ``comm``: rank r runs cases r, r + P,
    r + 2P, ... (P = comm.size), each on ``MPI.COMM_SELF``, and every rank receives all results
    in the order of ``cases``. ``run_one(case, comm)`` must return a picklable value.

    A 2D case is too small to gain from domain decomposition (serially it takes the direct
    mobility solve, on several ranks GMRES with a collective fluid solve per iteration:
    ``cell_tumbling_2d`` ran 2.9x slower per step on 2 ranks than on 1 on this 2-core machine), so
    the demos with several cases use the ranks this way: ``mpiexec -n 2`` halves their wall time
    with the same numbers. (A 3D cell gains from the ranks: 1.4-2.1x on the 64³ box.)
    (The distributed single-scene path is tested in ``tests/test_scenes.py``.) An exception in
    any case is re-raised on every rank, after all ranks have finished their share, so that no
    rank hangs in the gather.
    """
    local = {}
    for i, case in enumerate(cases):
        if i % comm.size != comm.rank:
            continue
        try:
            local[i] = ("ok", run_one(case, MPI.COMM_SELF))
        except Exception as exc:  # re-raised below on every rank
            if comm.size == 1:
                raise
            local[i] = ("error", f"case {i} ({case!r:.80s}) failed on rank {comm.rank}: "
                                 f"{type(exc).__name__}: {exc}")
            break
    _idle_wait(comm)
    gathered = {}
    for part in comm.allgather(local):
        gathered.update(part)
    errors = [v for _, (status, v) in sorted(gathered.items()) if status == "error"]
    if errors:
        raise RuntimeError("; ".join(errors))
    return [gathered[i][1] for i in range(len(cases))]


def _idle_wait(comm, poll_s: float = 0.05) -> None:
    """Wait for every rank to finish its share while sleeping: MPICH's blocking collectives
    busy-poll, so a rank that finished early would take a core from a rank still computing (seen:
    a benchmark rank spun for 30 min of CPU in the final gather while the other computed)."""
    if comm.size == 1:
        return
    import time

    req = comm.Ibarrier()
    while not req.Test():
        time.sleep(poll_s)


def select_cases(cases: list, wanted: list[str] | None, tag_of, what: str) -> list:
    """The ``cases`` whose ``tag_of(case)`` is in ``wanted`` (a demo's ``--case TAG ...``; all of
    them without it). An unknown tag stops the demo before anything is built, naming the accepted
    ones (``what``: "the dissertation profile", "this demo")."""
    if not wanted:
        return list(cases)
    tags = [tag_of(c) for c in cases]
    unknown = [t for t in wanted if t not in tags]
    if unknown:
        raise SystemExit(f"--case {', '.join(unknown)}: not a case of {what}; accepted: " + ", ".join(tags))
    return [c for c in cases if tag_of(c) in wanted]


def demo_arguments(description: str, default_out: str, parents: list[argparse.ArgumentParser] = ()) -> argparse.Namespace:
    """The common command line of the demos (``parents``: a demo's own options, shown in its --help)."""
    from .run import fresh_folder

    ap = argparse.ArgumentParser(description=description, parents=list(parents))
    ap.add_argument("--profile", default="quick", choices=("quick", "dissertation"),
                    help="scene profile: quick (default) or dissertation")
    ap.add_argument("--smoke", action="store_true",
                    help="a few steps of every case (checks the code path; no physics asserted)")
    ap.add_argument("--out", default=default_out,
                    help="output folder (never overwritten: if it holds files, OUT-2, OUT-3, ... is used)")
    ap.add_argument("--record", action="store_true",
                    help=f"also write the results table to {RESULTS_DIR.relative_to(RESULTS_DIR.parents[1])}/")
    args = ap.parse_args()
    args.out = str(fresh_folder(Path(args.out)))
    return args


def explicit_cost_text(cases, ca_per_shear: float) -> str:
    """The dissertation profile's cost of a Chapter 3 sweep, for its results text: 485 strain units
    per case (W µm, Ca), γ̇ = Ca / ``ca_per_shear``, in explicit steps of 1e-8 s at the 10-33 ms per
    step of the fluid step on 80 × 20 µm at h = 1/8 µm (docs/results/ch3_dissertation_grid.md),
    scaled by W / 20 µm."""
    steps = sum(485.0 * ca_per_shear / ca / 1e-8 * w / 20.0 for (w, ca) in cases)
    return (f"Dissertation profile (80 µm long, h = 1/8 µm, explicit coupling at Δt = 1e-8 s, 485 strain units per "
            f"case, {len(cases)} cases): {steps:.2g} steps of the 80 × 20 µm grid's cost in all, "
            f"{steps * 0.010 / 86400:.0f}-{steps * 0.033 / 86400:.0f} days of CPU at 10-33 ms per step; not run.")


def markdown_table(header: list[str], rows: list[list]) -> str:
    def fmt(v):
        if isinstance(v, float):
            return f"{v:.4g}"
        return "" if v is None else str(v)

    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(fmt(v) for v in r) + " |" for r in rows]
    return "\n".join(lines)


def write_results(name: str, text: str, out: Path, record: bool, comm=MPI.COMM_WORLD,
                  numbers: dict | None = None) -> None:
    """Write ``text`` to ``out/results.md`` (and ``docs/results/<name>.md`` with ``record``), and
    ``numbers`` (the demo's key numbers, ``{case: {quantity: value}}``) to ``out/numbers.json``:
    the test suite compares a smoke run's with golden values."""
    if comm.rank != 0:
        return
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "results.md").write_text(text + "\n")
    if numbers is not None:
        (out / "numbers.json").write_text(json.dumps(numbers, indent=1, sort_keys=True, default=float) + "\n")
    if record:
        RESULTS_DIR.mkdir(parents=True, exist_ok=True)
        (RESULTS_DIR / f"{name}.md").write_text(text + "\n")
    print(text)
