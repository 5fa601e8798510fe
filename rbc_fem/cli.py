"""``rbc-fem``: run scenes and list the bundled ones.

    rbc-fem run [SCENE] [--out DIR] [--steps N]     (without SCENE: the bundled default scene)
    rbc-fem scenes
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

__all__ = ["main"]


def _cmd_scenes(args) -> int:
    from .scene import bundled_scenes, load_scene

    for name, path in sorted(bundled_scenes().items()):
        print(f"{name:32s} {load_scene(path).values['']['description']}")
    return 0


def _cmd_run(args) -> int:
    from ._dolfinx import MPI
    from .scene import SceneError, load_scene
    from .simulation import run_scene

    comm = MPI.COMM_WORLD
    try:
        scene = load_scene(args.scene)  # validated before anything is built or written
    except SceneError as e:
        if comm.rank == 0:
            print(f"rbc-fem: {e}", file=sys.stderr)
        return 2
    out = Path(args.out) if args.out else Path("output") / scene.name
    if comm.rank == 0:
        print(f"rbc-fem: scene {scene.name!r}: {scene.values['']['description']}")
    s = run_scene(scene, out, comm, steps=args.steps, progress=not args.quiet)
    if comm.rank == 0:
        print(f"  domain            {s['domain']}, {s['ranks']} rank(s)")
        print(f"  unknowns          velocity {s['velocity_unknowns']}, pressure {s['pressure_unknowns']}")
        print(f"  steps             {s['steps']} to t = {s['t_end_s']:.6g} s, {s['ms_per_step']:.1f} ms/step "
              f"(set-up {s['setup_s']:.1f} s)")
        print(f"  max |u_x|         {s['max_ux_m_per_s']:.6g} m/s")
        if "reference_max_error_relative" in s:
            print(f"  vs exact solution max error / max |u_exact| = {s['reference_max_error_relative']:.3e}")
        print(f"  divergence        {s['divergence']:.3e} (‖B u‖∞ / ‖B‖∞‖u‖∞)")
        if "cell" in s:
            c = s["cell"]
            print(f"  cell ({c['coupling']})  inclination {c['final_inclination_deg']:.2f}°, max area error "
                  f"{c['max_area_error']:.2e}, max perimeter error {c['max_perimeter_error']:.2e}")
            if c["tumbling_periods_s"]:
                print(f"  tumbling periods  {', '.join(f'{1e3 * p:.3f} ms' for p in c['tumbling_periods_s'])}")
        extra = ", membrane.xdmf, cell_history.csv" if "cell" in s else ""
        print(f"  output            {s['output']}/ (velocity.xdmf, pressure.xdmf{extra}, summary.json)")
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="rbc-fem", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="command")
    run = sub.add_parser("run", help="run a scene (default: the bundled default scene)")
    run.add_argument("scene", nargs="?", default=None, help="bundled scene name or path to a .toml file")
    run.add_argument("--out", default=None, help="output folder (default: output/<scene>; never overwritten)")
    run.add_argument("--steps", type=int, default=None, help="run this many steps instead of t_end/dt")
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
