"""Scene files (TOML): what to simulate, validated before anything is built or written.

This first version describes fluid-only scenes (domain, fluid, flow, time, numerics, output);
cells, obstacles and effects are added on the same schema. Every key is checked: an unknown key,
a wrong type or a value out of range raises :class:`SceneError` naming the key, the value and
what is accepted (with a suggestion for a misspelt key).

Units: lengths in µm (keys ending in ``_um``), everything else SI (m/s, s, kg/m³, Pa·s, N/m³).
"""

from __future__ import annotations

import difflib
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

__all__ = ["SceneError", "Scene", "load_scene", "bundled_scenes", "DEFAULT_SCENE"]

DEFAULT_SCENE = "poiseuille_startup_2d"


class SceneError(ValueError):
    """A scene file is invalid; the message names the key, the value and what is accepted."""


_SCHEMA: dict[str, dict[str, tuple]] = {
    # section: key -> (types, default, check(value) -> bool, accepted text)
    "": {"description": ((str,), "", None, "a string")},
    "domain": {
        "kind": ((str,), "rectangle", lambda v: v in ("rectangle", "box"), "'rectangle' or 'box'"),
        "size_um": ((list,), None, lambda v: len(v) in (2, 3) and all(isinstance(a, (int, float)) and a > 0 for a in v),
                    "a list of 2 (rectangle) or 3 (box) positive lengths in µm"),
        "h_um": (((int, float),), None, lambda v: v > 0, "a positive mesh size in µm"),
    },
    "fluid": {
        "rho": (((int, float),), 1000.0, lambda v: v > 0, "a positive density in kg/m³"),
        "mu": (((int, float),), 1.2e-3, lambda v: v > 0, "a positive viscosity in Pa·s"),
    },
    "flow": {
        "kind": ((str,), "rest", lambda v: v in ("rest", "shear", "poiseuille"), "'rest', 'shear' or 'poiseuille'"),
        "shear_rate": (((int, float),), None, lambda v: v >= 0, "a shear rate >= 0 in 1/s"),
        "u_max": (((int, float),), None, lambda v: v >= 0, "a steady centre-line speed >= 0 in m/s"),
        "t_stop": (((int, float),), None, lambda v: v > 0, "a positive time in s (walls stop then)"),
    },
    "time": {
        "dt": (((int, float),), None, lambda v: v > 0, "a positive time step in s"),
        "t_end": (((int, float),), None, lambda v: v > 0, "a positive end time in s"),
    },
    "numerics": {
        "projection": ((str,), "schur", lambda v: v in ("schur", "uzawa"), "'schur' or 'uzawa'"),
        "advection": ((bool,), True, None, "true or false"),
        "mass": ((str,), "lumped", lambda v: v in ("lumped", "consistent"), "'lumped' or 'consistent'"),
    },
    "cell": {  # optional: without a [cell] section the scene is fluid only
        "model": ((str,), "ring2d", lambda v: v == "ring2d", "'ring2d' (the 2D spring membrane of §2.1)"),
        "swelling_ratio": (((int, float),), 0.481, lambda v: 0 < v <= 1, "a number in (0, 1] (s*, §2.1)"),
        "alpha": (((int, float),), 1.0, lambda v: 0 <= v <= 1, "a number in [0, 1] (shape memory, (2.7))"),
        "n_particles": ((int,), 76, lambda v: v >= 8 and v % 2 == 0, "an even integer >= 8"),
        "center_um": ((list,), [0.0, 0.0], lambda v: len(v) == 2 and all(isinstance(a, (int, float)) for a in v),
                      "a list of 2 coordinates in µm"),
        "angle_deg": (((int, float),), 0.0, None, "an angle in degrees (long axis vs the flow)"),
        "coupling": ((str,), "semi-implicit", lambda v: v in ("explicit", "semi-implicit"),
                     "'explicit' (the dissertation's scheme) or 'semi-implicit'"),
        "midpoint": ((bool,), True, None, "true or false (kinematics at the predicted midpoint)"),
    },
    "output": {
        "every": ((int,), 100, lambda v: v > 0, "a positive number of steps"),
        "xdmf": ((bool,), True, None, "true or false"),
    },
}

_REQUIRED = {("domain", "size_um"), ("domain", "h_um"), ("time", "dt"), ("time", "t_end")}


@dataclass
class Scene:
    """A validated scene: ``values[section][key]``, defaults filled in."""

    name: str
    values: dict[str, dict[str, Any]] = field(default_factory=dict)

    def __getitem__(self, section: str) -> dict[str, Any]:
        return self.values[section]


def _suggest(word: str, choices) -> str:
    close = difflib.get_close_matches(word, list(choices), n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


def validate(raw: dict, name: str = "scene") -> Scene:
    """Check a parsed TOML document against the schema; fill defaults."""
    values: dict[str, dict[str, Any]] = {}
    top = {k: v for k, v in raw.items() if not isinstance(v, dict)}
    for section in raw:
        if isinstance(raw[section], dict) and section not in _SCHEMA:
            raise SceneError(f"{name}: unknown section [{section}]{_suggest(section, _SCHEMA)}; "
                             f"accepted: {', '.join(s for s in _SCHEMA if s)}")
    for section, spec in _SCHEMA.items():
        given = top if section == "" else raw.get(section, {})
        for key in given:
            if key not in spec:
                where = key if section == "" else f"{section}.{key}"
                raise SceneError(f"{name}: unknown key {where!r}{_suggest(key, spec)}; "
                                 f"accepted in [{section or 'top level'}]: {', '.join(spec)}")
        out = {}
        for key, (types, default, check, accepted) in spec.items():
            where = key if section == "" else f"{section}.{key}"
            if key not in given:
                if (section, key) in _REQUIRED:
                    raise SceneError(f"{name}: {where} is required ({accepted})")
                out[key] = default
                continue
            v = given[key]
            if isinstance(v, bool) and bool not in types or not isinstance(v, types):
                raise SceneError(f"{name}: {where} = {v!r} has the wrong type; accepted: {accepted}")
            if check is not None and not check(v):
                raise SceneError(f"{name}: {where} = {v!r} is not accepted; accepted: {accepted}")
            out[key] = v
        values[section] = out
    if "cell" not in raw:
        values["cell"] = None
    elif values["domain"]["kind"] != "rectangle":
        raise SceneError(f"{name}: a [cell] of model 'ring2d' needs domain.kind = 'rectangle' (2D)")
    d, f = values["domain"], values["flow"]
    n = len(d["size_um"])
    if (d["kind"] == "rectangle") != (n == 2):
        raise SceneError(f"{name}: domain.size_um = {d['size_um']!r} does not fit domain.kind = {d['kind']!r} "
                         "(a rectangle has 2 lengths, a box 3)")
    if f["kind"] == "shear" and f["shear_rate"] is None:
        raise SceneError(f"{name}: flow.kind = 'shear' needs flow.shear_rate (1/s)")
    if f["kind"] == "poiseuille" and f["u_max"] is None:
        raise SceneError(f"{name}: flow.kind = 'poiseuille' needs flow.u_max (m/s)")
    if values["time"]["t_end"] < values["time"]["dt"]:
        raise SceneError(f"{name}: time.t_end = {values['time']['t_end']!r} is shorter than time.dt")
    return Scene(name, values)


def bundled_scenes() -> dict[str, Path]:
    """Name -> path of the scenes shipped with the package."""
    folder = resources.files("rbc_fem") / "scenes"
    return {p.name[:-5]: Path(str(p)) for p in folder.iterdir() if p.name.endswith(".toml")}


def load_scene(name_or_path: str | Path | None = None) -> Scene:
    """Load a bundled scene by name, or a TOML file by path (default: :data:`DEFAULT_SCENE`)."""
    name_or_path = DEFAULT_SCENE if name_or_path is None else name_or_path
    bundled = bundled_scenes()
    path = bundled.get(str(name_or_path), Path(name_or_path))
    if not path.is_file():
        raise SceneError(f"scene {str(name_or_path)!r}: no such file, and not a bundled scene "
                         f"({', '.join(sorted(bundled))}){_suggest(str(name_or_path), bundled)}")
    try:
        raw = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as e:
        raise SceneError(f"scene {path}: not valid TOML: {e}") from None
    return validate(raw, name=path.stem)
