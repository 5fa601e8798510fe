"""Which scene a checkpoint may continue under: a strict restart continues the run that wrote it.

The scene may change only :data:`RESTART_MAY_CHANGE` (how long it runs, what it writes, what it
checks); a checkpoint of another scene on the same grid would otherwise load and run on.
"""

from __future__ import annotations

import json
from pathlib import Path

from .scene import Scene, SceneError, default_value

__all__ = ["RESTART_MAY_CHANGE", "LAST_GOOD_MAY_CHANGE", "check_same_scene", "scene_json"]

#: scene keys a restart may change: how long it runs, what it writes, what it checks
RESTART_MAY_CHANGE = ("description", "profile", "time.t_end", "output.", "guard.")

#: and from a guard's ``checkpoint_last_good.npz``: the guard's advice is another Δt or coupling
LAST_GOOD_MAY_CHANGE = ("time.dt", "cell.coupling", "cell.implicit_solve", "cell.rtol", "cell.midpoint",
                        "cell.block_margin", "numerics.fluid_step", "numerics.dt_safety",
                        "numerics.shear_strain_per_step")


def scene_json(scene: Scene) -> str:
    """The scene's values as the JSON text a checkpoint stores."""
    return json.dumps(scene.values, sort_keys=True, default=str)


def _flat(values, prefix="") -> dict:
    if isinstance(values, dict):
        out = {}
        for k, v in values.items():
            out.update(_flat(v, f"{prefix}{k}." if k else prefix))
        return out or {prefix.rstrip("."): None}
    return {prefix.rstrip("."): values}


def check_same_scene(path: Path, written: dict, scene: Scene, may_change: tuple[str, ...] = RESTART_MAY_CHANGE) -> list[str]:
    """SceneError naming the keys in which ``scene`` differs from the scene ``written`` with the
    checkpoint ``path``, beyond :data:`RESTART_MAY_CHANGE`. A key the checkpoint lacks (added since)
    is compared at its default; a key this version lacks is ignored; an optional section ([cell])
    present on one side only is reported as such. Returns the keys that differ within ``may_change``."""
    a, b = _flat(written), _flat(json.loads(scene_json(scene)))
    for x, y in ((a, b), (b, a)):  # an optional section ([cell]) given on one side only
        for k in [k for k, v in x.items() if v is None and any(j.startswith(k + ".") for j in y)]:
            for j in [j for j in y if j.startswith(k + ".")]:
                del y[j]
            y[k] = "[table]"

    def same(k):
        if k not in b:  # a key this version no longer has
            return True
        if k not in a:  # a key added since the checkpoint was written: its default is what that run had
            known, default = default_value(k)
            return known and json.loads(json.dumps(default, default=str)) == b[k]
        return a[k] == b[k]

    changed = [k for k in sorted(set(a) | set(b)) if not same(k)]
    differ = [k for k in changed if not any(k == m or k.startswith(m) for m in may_change)]
    if differ:
        shown = "; ".join(f"{k} = {a.get(k, '(absent)')!r} there, {b.get(k, '(absent)')!r} here" for k in differ[:5])
        raise SceneError(f"--restart {str(path)!r} was written by another scene: {shown}"
                         + (f" (and {len(differ) - 5} more)" if len(differ) > 5 else "")
                         + "; a restart may change only " + ", ".join(may_change))
    return changed
