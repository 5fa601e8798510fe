"""A scene run: the time loop, its recorder, checkpoints, the guard and signals.

:func:`run_scene` builds the :class:`~rbc_fem.simulation.Simulation`, advances it to ``t_end``
and writes its outputs in a fresh folder (never overwriting). Every output is readable at any
moment, also after a kill: the diagnostics CSV is flushed per row, the XDMF files are closed after
each frame, checkpoints are written atomically (:mod:`rbc_fem.checkpoint`). SIGTERM or Ctrl-C
(:mod:`rbc_fem.interrupt`) stop the run after the current step with a checkpoint and summary.
"""

from __future__ import annotations

import csv
import json
import sys
import time
from pathlib import Path

import numpy as np

from ._dolfinx import MPI
from .scene import Scene
from .simulation import Simulation

__all__ = ["run_scene", "fresh_folder", "Recorder", "CHECKPOINT_MINUTES"]

#: ``output.checkpoint_every = "auto"``: a checkpoint at the first record after this many minutes
CHECKPOINT_MINUTES = 10.0


def fresh_folder(folder: Path, comm=MPI.COMM_WORLD) -> Path:
    """``folder`` if it is new or empty, else ``folder-2``, ``folder-3``, ...: outputs of earlier
    runs are never overwritten."""
    cand = folder
    k = 1
    while cand.exists() and any(cand.iterdir()):
        k += 1
        cand = folder.with_name(f"{folder.name}-{k}")
    return Path(comm.bcast(str(cand), root=0))


class _Table:
    """The diagnostics CSV, flushed after every row (readable if the run stops)."""

    def __init__(self, path: Path, rank: int):
        self.path, self.rank, self._w, self._f = path, rank, None, None
        self.rows: list[dict] = []

    def add(self, row: dict) -> None:
        self.rows.append(row)
        if self.rank != 0:
            return
        if self._w is None:
            self._f = open(self.path, "w", newline="")
            self._w = csv.DictWriter(self._f, fieldnames=list(row), extrasaction="ignore")
            self._w.writeheader()
        self._w.writerow({k: (f"{v:.10g}" if isinstance(v, float) else v) for k, v in row.items()})
        self._f.flush()

    def close(self) -> None:
        if self._f is not None:
            self._f.close()


class Recorder:
    """The outputs of a run at its record steps: a diagnostics row, the shapes for the plots, the
    fluid and membrane XDMF frames (``output.xdmf``) and, for a triangulated (3D) membrane, a
    pyvista picture at every step that is a multiple of ``snapshot_steps`` (``output.every`` ×
    ``output.snapshots_every``: every k-th record of the run, a restarted leg included; in
    ``snapshots/``, each written atomically: :class:`rbc_fem.io.render3d.MembraneSnapshots`)."""

    def __init__(self, sim: Simulation, out: Path, xdmf, snapshot_steps: int = 0, log=print):
        self.sim, self.log = sim, log
        self.table = _Table(out / "diagnostics.csv", sim.comm.rank)
        self.shapes: list[tuple[float, np.ndarray]] = []
        self.fluid = self.membrane = self.snapshots = None
        self.snapshot_steps = snapshot_steps
        if snapshot_steps and sim.cell is not None and sim.membrane.cells.shape[1] == 3:
            from .io.render3d import MembraneSnapshots

            self.snapshots = MembraneSnapshots(out / "snapshots", sim.membrane.cells, sim.marked, rank=sim.comm.rank)
        if xdmf in (True, "fluid"):
            from .io.xdmf import FluidWriter

            self.fluid = FluidWriter(sim.system, out)
        if xdmf in (True, "membrane") and sim.cell is not None:
            from .io.membrane_xdmf import MembraneWriter

            self.membrane = MembraneWriter(out / "membrane.xdmf", sim.membrane.cells, sim.comm)

    @property
    def rows(self) -> list[dict]:
        return self.table.rows

    def write(self) -> None:
        sim = self.sim
        self.table.add(sim.record())
        if sim.cell is not None:
            self.shapes.append((sim.t, sim.cell.X.copy()))
        if self.fluid:
            self.fluid.write(sim.t, sim.fluid.u, sim.fluid.p)
        if self.membrane:
            self.membrane.write(sim.t, sim.cell.X, force=sim.cell.F, velocity=sim.cell.U)
        if self.snapshots is not None and sim.n % self.snapshot_steps == 0:
            self._snapshot()

    def _snapshot(self) -> None:
        """One picture; a missing pyvista or a failing renderer stops the pictures (said once), not the run."""
        try:
            self.snapshots.write(self.sim.t, self.sim.n, self.sim.cell.X)
        except Exception as e:  # ImportError (no pyvista) or a VTK failure
            if self.sim.comm.rank == 0:
                self.log(f"rbc-fem: no more membrane snapshots ({type(e).__name__}: {e})")
            self.snapshots = None

    def close(self) -> None:
        if self.fluid:
            self.fluid.close()
        self.table.close()


def _progress(n_steps, name, sim, enabled):
    if not enabled or sim.comm.rank != 0:
        return None
    from tqdm import tqdm

    return tqdm(total=n_steps, unit="step", desc=name, dynamic_ncols=True, mininterval=0.5,
                disable=not sys.stderr.isatty(), bar_format="{l_bar}{bar}| {n_fmt}/{total_fmt} "
                "[{elapsed}<{remaining}, {rate_fmt}] {postfix}")


class _CheckpointClock:
    """When to write a checkpoint: every ``every`` steps, or (``"auto"``) at the first record step
    after :data:`CHECKPOINT_MINUTES` of wall time since the last one (rank 0's clock, shared)."""

    def __init__(self, every, comm):
        self.every, self.comm = every, comm
        self.last = time.perf_counter()

    def due(self, n: int, recorded: bool) -> bool:
        if self.every == "auto":
            if not recorded:
                return False
            late = self.comm.bcast(time.perf_counter() - self.last >= 60.0 * CHECKPOINT_MINUTES, root=0)
            if late:
                self.last = time.perf_counter()
            return late
        return bool(self.every) and n % self.every == 0


def run_scene(scene: Scene, out: Path, comm=MPI.COMM_WORLD, steps: int | None = None, progress: bool = True,
              restart: Path | None = None, log=print, continue_from: Path | None = None,
              reference_X: np.ndarray | None = None) -> dict:
    """Run a scene; returns (and writes ``summary.json``) the run summary.

    Outputs in a fresh folder (never overwriting): ``velocity.xdmf``/``pressure.xdmf``,
    ``membrane.xdmf`` (with a cell; ``output.xdmf`` = ``"fluid"`` or ``"membrane"`` writes only
    that one, ``false`` neither), ``diagnostics.csv``, ``summary.json``, ``checkpoint.npz``
    (the last state; also every ``output.checkpoint_every`` steps, by default every
    :data:`CHECKPOINT_MINUTES` minutes), PNG plots. With ``restart`` the run continues from a
    checkpoint to ``t_end`` (or ``steps`` more steps), bit for bit; from a guard's
    ``checkpoint_last_good.npz`` it may change Δt and the coupling
    (:data:`rbc_fem.restart.LAST_GOOD_MAY_CHANGE`).
    ``continue_from`` continues from a checkpoint of a *different* scene on the same domain (the
    next leg of a go-and-stop run with its own Δt), measuring conservation against ``reference_X``
    (default: this scene's initial cell). SIGTERM or SIGINT stop the run after the current step
    (during set-up: before the first step, with nothing written): checkpoint, diagnostics and
    summary are written, then :class:`~rbc_fem.interrupt.RunInterrupted` is raised.
    """
    from .guard import Guard
    from .interrupt import Interrupt

    t_start = time.perf_counter()
    interrupt = Interrupt(comm)
    with interrupt:  # a signal during set-up stops the run before its first step
        sim, guard_state = _build(scene, comm, restart, continue_from)
        if interrupt.requested(0):
            _interrupted_in_setup(interrupt, sim)
        if reference_X is not None and sim.cell is not None:
            sim.measure_against(np.array(reference_X, dtype=float))
        out = fresh_folder(Path(out), comm)
        if comm.rank == 0:
            out.mkdir(parents=True, exist_ok=True)
            log(sim.describe())
        o = scene["output"]
        n_steps = steps if steps is not None else max(int(round((scene["time"]["t_end"] - sim.t) / sim.dt)), 0)
        guard = Guard(sim, scene["guard"], every_step=sim.effects["guard"].on)
        if guard_state:
            guard.set_state(guard_state)
        rec = Recorder(sim, out, o["xdmf"], o["every"] * o["snapshots_every"] if o["plots"] else 0, log=log)
        clock = _CheckpointClock(o["checkpoint_every"], comm)
        bar = _progress(n_steps, scene.name, sim, progress)
        stop, done, loop = None, n_steps, 0.0
        # records every output.every steps of the whole run: a restarted leg records where the straight
        # run does (a leg continued under another scene counts from its own start)
        grid0 = 0 if restart is not None else sim.n
        n0 = sim.n  # (a guard stop's step is counted from the scene's start: this run's steps are the difference)
        try:
            rec.write()
            t_loop = time.perf_counter()
            for k in range(1, n_steps + 1):
                try:
                    sim.step()
                except RuntimeError as e:  # a solver that diverged (e.g. the semi-implicit GMRES)
                    if not guard.every_step:
                        raise
                    stop = guard.solver_failure(e)
                    break
                if guard.every_step:
                    stop = guard.check()
                    if stop is not None:
                        break
                recorded = (sim.n - grid0) % o["every"] == 0 or k == n_steps
                if recorded:
                    rec.write()
                if clock.due(sim.n, recorded):
                    sim.checkpoint(out / "checkpoint.npz", guard.state())
                if bar is not None:
                    bar.update(1)
                    if k % 10 == 0:
                        bar.set_postfix_str(f"t = {sim.t * 1e3:.5g} ms")
                if k < n_steps and interrupt.requested(k):  # SIGTERM / SIGINT: stop, with a checkpoint of step k
                    done = k
                    if not recorded:  # the stopped step's row
                        rec.write()
                    break
            loop = time.perf_counter() - t_loop
        finally:
            if bar is not None:
                bar.close()
            rec.close()
        if stop is None and not guard.every_step:  # a run without the guard still reports a blow-up
            stop = guard.final_check()
        if stop is not None:
            if guard.restore_last_good():
                sim.checkpoint(out / "checkpoint_last_good.npz", {**guard.state(), "last_good": np.array(stop.step)})
            if comm.rank == 0:
                log(f"rbc-fem: STOPPED at step {stop.step} (t = {stop.t:.6g} s): {stop.message}")
        else:
            sim.checkpoint(out / "checkpoint.npz", guard.state())
        summary = _finish(sim, rec, out, stop, done if stop is None else stop.step - n0, n_steps, loop, t_start,
                          interrupt, log)
    if stop is None and done < n_steps:
        from .interrupt import RunInterrupted

        raise RunInterrupted(interrupt.name, summary)
    return summary


def _build(scene, comm, restart, continue_from) -> tuple[Simulation, dict]:
    """The simulation, restored from a checkpoint if asked; the guard's stored references."""
    sim = Simulation(scene, comm)
    state = {}
    if restart is not None:
        state = sim.restore(restart)
    elif continue_from is not None:
        sim.restore(continue_from, strict=False)
    return sim, {k: v for k, v in state.items() if k.startswith("guard_")}


def _interrupted_in_setup(interrupt, sim) -> None:
    from .interrupt import RunInterrupted

    raise RunInterrupted(interrupt.name, {"steps": 0, "step": sim.n, "t_end_s": sim.t, "output": None,
                                          "status": f"interrupted by {interrupt.name} during set-up"})


def _finish(sim, rec, out, stop, done, n_steps, loop, t_start, interrupt, log) -> dict:
    """The summary (written as ``summary.json``) and the plots."""
    from .summary import cell_summary, run_summary

    summary = run_summary(sim, out, done, loop, time.perf_counter() - t_start)
    summary["status"] = ("completed" if stop is None and done >= n_steps else
                         f"interrupted by {interrupt.name}" if stop is None else
                         "stopped by guard" if sim.effects["guard"].on else "failed at the end of the run (guard off)")
    if stop is not None:
        summary["guard"] = stop.as_dict()
    if sim.cell is not None:
        summary["cell"] = cell_summary(sim, rec.rows)
    if sim.comm.rank == 0:
        tmp = out / "summary.json.tmp"
        tmp.write_text(json.dumps(summary, indent=2, default=float))
        tmp.replace(out / "summary.json")
        o = sim.scene["output"]
        if o["plots"] and len(rec.rows) > 1:
            try:
                from .io.plots import plot_run

                three_d = sim.cell is not None and sim.membrane.cells.shape[1] == 3
                plot_run(rec.rows, out, sim.scene.name, marked=sim.marked,
                         shapes=None if three_d else rec.shapes or None)  # shapes.png draws 2D rings
                if three_d:
                    from .io.plots3d import plot_cell3d

                    plot_cell3d(rec.rows, out, sim.scene.name)
            except ImportError as e:  # matplotlib is an optional extra
                log(f"rbc-fem: no plots ({e})")
    return summary

