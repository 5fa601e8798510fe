"""``rbc-fem``: run scenes and list the bundled ones.

    rbc-fem run [SCENE] [--profile NAME] [--out DIR] [--steps N] [--restart CHECKPOINT]
                [--max-memory SIZE]
        (without SCENE: the bundled default scene)
    rbc-fem scenes

Before anything is built the scene is validated (questionable values are warned about), the output
folder is checked to be writable, a --restart file to be a readable checkpoint of as many ranks,
and the run's memory is estimated from its unknown counts against the memory available
(MemAvailable, or --max-memory / RBC_FEM_MAX_MEMORY, e.g. 8G; 0 turns the check off).

Exit status: 0 done, 2 invalid scene or arguments (or a run too large), 3 stopped by the run-time
guard, 128 + the signal's number (143 SIGTERM, 130 SIGINT) interrupted after writing a checkpoint.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import warnings
from pathlib import Path

__all__ = ["main"]


def _cmd_scenes(args) -> int:
    from .scene import bundled_scenes, load_scene

    for name, path in sorted(bundled_scenes().items()):
        sc = load_scene(path)
        profiles = f"  [profiles: {', '.join(sc.profiles)}]" if sc.profiles else ""
        print(f"{name:34s} {sc.description}{profiles}")
    return 0


def _output_problem(out: Path) -> str | None:
    """Why the run cannot write its outputs under ``out`` (None: it can): a file there or above it,
    a folder it may not write in. The folder the run will create or fill (``out``, or ``out-2``, ...
    beside it when ``out`` holds files: :func:`rbc_fem.run.fresh_folder`) is probed by creating a
    file in its nearest existing folder."""
    if out.name in ("", ".", ".."):  # ., /, ..: no folder of the run's own (and no out-2 beside it)
        return (f"--out {str(out)!r} names no folder of its own; accepted: a folder path such as results/run1 "
                "(a new folder, or one whose files are kept: the run then writes beside it in run1-2)")
    if out.exists() and not out.is_dir():
        return f"--out {str(out)!r} is a file, not a folder; accepted: a new or an existing folder"
    cand, k = out, 1
    while cand.exists():
        if not cand.is_dir():
            return f"--out {str(out)!r}: {str(cand)!r}, where this run would write, is a file"
        if not any(cand.iterdir()):
            break
        k += 1
        cand = out.with_name(f"{out.name}-{k}")
    probe = cand
    while not probe.exists() and probe.parent != probe:
        probe = probe.parent
    if not probe.is_dir():
        return f"--out {str(out)!r} lies under {str(probe)!r}, which is a file; accepted: a folder path"
    try:
        fd, name = tempfile.mkstemp(dir=probe, prefix=".rbc-fem-probe-")
        os.close(fd)
        os.unlink(name)
    except OSError as e:
        return (f"--out {str(out)!r}: cannot write in {str(probe)!r} ({e.strerror or e}); accepted: a folder "
                "this user may write in")
    return None


def _load_scene_warned(args, say):
    """The scene, validated; its :class:`~rbc_fem.scene.SceneWarning` s printed, one line each."""
    from .scene import SceneWarning, load_scene

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", SceneWarning)
        scene = load_scene(args.scene, profile=args.profile)
    for w in caught:
        if issubclass(w.category, SceneWarning):
            say(f"rbc-fem: WARNING: {w.message}", file=sys.stderr)
        else:
            warnings.showwarning(w.message, w.category, w.filename, w.lineno)
    return scene


def _check_before_setup(args, scene, comm, say) -> Path:
    """The output folder, the restart file and the memory estimate, before anything is built;
    SceneError (exit status 2) for each problem. Returns the output folder."""
    from .checkpoint import read_checkpoint
    from .resources import check_memory
    from .scene import SceneError

    out = Path(args.out) if args.out else Path("output") / scene.name
    problem = comm.bcast(_output_problem(out) if comm.rank == 0 else None, root=0)
    if problem:
        raise SceneError(problem)
    if args.restart:  # CheckpointError: missing, empty, truncated, corrupt, foreign; SceneError: another scene
        from .restart import LAST_GOOD_MAY_CHANGE, RESTART_MAY_CHANGE, check_same_scene

        meta, state = read_checkpoint(Path(args.restart), comm)
        if meta["scene"] is not None:
            check_same_scene(Path(args.restart), meta["scene"], scene,
                             RESTART_MAY_CHANGE + (LAST_GOOD_MAY_CHANGE if "last_good" in state else ()))
    est = check_memory(scene, comm, args.max_memory)
    if est is not None:
        say(f"  memory estimate  {est.describe()}")
    return out


def _runner():
    """The run (imported only when a run is asked for: DOLFINx takes seconds to load)."""
    from .run import run_scene

    return run_scene


def _cmd_run(args) -> int:
    from ._dolfinx import MPI
    from .interrupt import RunInterrupted
    from .scene import SceneError

    run_scene = _runner()
    comm = MPI.COMM_WORLD
    say = print if comm.rank == 0 else (lambda *a, **k: None)
    try:
        scene = _load_scene_warned(args, say)  # validated before anything is built or written
        say(f"rbc-fem: scene {scene.name!r}" + (f" (profile {scene.profile!r})" if scene.profile else "")
            + f": {scene.description}")
        if scene.changed:
            say("  profile sets     " + ", ".join(f"{k} = {v!r}" for k, v in scene.changed.items()))
        out = _check_before_setup(args, scene, comm, say)
        s = run_scene(scene, out, comm, steps=args.steps, progress=not args.quiet,
                      restart=Path(args.restart) if args.restart else None, log=say)
    except SceneError as e:
        say(f"rbc-fem: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # a second Ctrl-C (or a third during a checkpoint write): stopped at once
        say("rbc-fem: stopped by Ctrl-C (SIGINT)", file=sys.stderr)
        return 130
    except RunInterrupted as e:
        if e.summary["output"] is None:  # during set-up: nothing was run or written
            say(f"rbc-fem: {e}: stopped before the first step, nothing written", file=sys.stderr)
        else:
            say(f"rbc-fem: {e}; checkpoint written: continue with --restart {e.summary['output']}/checkpoint.npz",
                file=sys.stderr)
        return e.exit_code
    say(f"  domain            {s['domain']}, {s['ranks']} rank(s)")
    say(f"  unknowns          velocity {s['velocity_unknowns']}, pressure {s['pressure_unknowns']}")
    say(f"  steps             {s['steps']} to t = {s['t_end_s']:.6g} s, dt = {s['dt_s']:.4g} s, "
        f"{s['ms_per_step']:.1f} ms/step (set-up {s['setup_s']:.1f} s, wall {s['wall_s']:.1f} s, "
        f"peak memory {s['peak_rss_mib']:.0f} MiB per rank)")
    say(f"  max |u|           {s['max_speed_m_per_s']:.6g} m/s")
    if "reference_max_error_relative" in s:
        say(f"  vs exact solution max error / max |u_exact| = {s['reference_max_error_relative']:.3e}")
    say(f"  divergence        {s['divergence']:.3e} (‖B u‖∞ / ‖B‖∞‖u‖∞)")
    if "cell" in s:
        c = s["cell"]
        drifts = ", ".join(f"{k[4:].replace('_', ' ')} {v:.2e}" for k, v in c.items() if k.startswith("max_"))
        say(f"  cell ({c['coupling']})  θ = {c['final_inclination_deg']:.2f}°; {drifts}")
        m = c.get("motion")
        if m:
            tb, tt = m["tumbling_periods"], m["tank_treading_periods"]
            say(f"  motion            {m['kind']}" + (f"; TB periods {', '.join(f'{1e3 * p:.3f}' for p in tb)} ms" if tb else "")
                + (f"; TT periods {', '.join(f'{1e3 * p:.3f}' for p in tt[:6])} ms" if tt else ""))
    say(f"  output            {s['output']}/ (XDMF, diagnostics.csv, summary.json, checkpoint, plots)")
    if (Path(s["output"]) / "shapes.png").exists():
        say(f"  picture           {s['output']}/shapes.png (the cell's shapes)")
    if s["status"] != "completed":
        say(f"rbc-fem: {s['status']}: {s['guard']['message']}", file=sys.stderr)
        return 3
    return 0


def _positive_int(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1:
        raise argparse.ArgumentTypeError(f"{text!r}; accepted: a whole number of steps >= 1")
    return n


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="rbc-fem", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="command")
    run = sub.add_parser("run", help="run a scene (default: the bundled default scene)")
    run.add_argument("scene", nargs="?", default=None, help="bundled scene name or path to a .toml file")
    run.add_argument("--out", default=None, help="output folder (default: output/<scene>; never overwritten)")
    run.add_argument("--steps", type=_positive_int, default=None, help="run this many steps instead of t_end/dt")
    run.add_argument("--profile", default=None, help="a [profiles.NAME] of the scene (e.g. quick, dissertation)")
    run.add_argument("--restart", default=None, metavar="CHECKPOINT",
                     help="continue from a checkpoint.npz of an earlier run of the same scene (bit for bit)")
    run.add_argument("--max-memory", default=None, metavar="SIZE",
                     help="refuse a run whose estimated memory exceeds SIZE (e.g. 8G, 500M; 0: no check; "
                          "default: RBC_FEM_MAX_MEMORY, else the memory available, MemAvailable)")
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    run.set_defaults(func=_cmd_run)
    sc = sub.add_parser("scenes", help="list the bundled scenes")
    sc.set_defaults(func=_cmd_scenes)
    args = ap.parse_args(argv)
    if args.command is None:
        args = ap.parse_args(["run", *(argv or [])])
    return args.func(args)


if __name__ == "__main__":
    raise SystemExit(main())
