"""Stability suite in 3D (issue 24): hard cases of the 3D cell for both couplings, and runs the guard
must stop, in the form of ``tests/test_stability_suite.py``.

Every case is a scene built here: the level-2 network (§4.1 rest shape, α = 0, symmetry axis on y)
in the 12 × 10 × 12 µm shear box of ``benchmarks/cell3d_vs_explicit.py`` at h = 1/2 µm, Ca = 1.1,
from rest, with the bundled 3D scenes' volume penalty k_V = 5000 N/m² (k_V = 50 loses volume at
~5e-3 per strain unit through the membrane, docs/ib_volume3d.md: the guard's ±0.4 % stops it in
0.66 ms at 100 × Δt_e, a leak and not an instability). It runs through
:func:`rbc_fem.run.run_scene` with the guard on (checked every step) for a fixed number of steps:

* ``explicit``: the explicit coupling at ``time.dt = "auto"`` (dt_safety 0.5 × the calibrated
  estimate); this Δt is Δt_e of the case (the ``estimate`` case runs at the estimate itself);
* ``semi-implicit``: the semi-implicit coupling at ``semi_factor`` × Δt_e (100, as in 2D), or at a
  stated Δt (the stiff local-area case: the default cell's 100 × Δt_e).

Each asserts: no guard stop, a finite final state, conservation at every step (the guard, checked
every step, at §4.2.2's bounds: volume ±0.4 %, surface area ±0.7 %, local area 1 % at level 2, 2 %
at level 3) and over the records (the same bounds, asserted here on the diagnostics), no inverted
triangle at any record (:func:`rbc_fem.guard.inverted_triangles` on membrane.h5) and a
case-specific outcome. The deliberately unstable runs must be stopped by the guard with the cause
named. Run: ``.venv/bin/python -m pytest tests/test_stability3d.py -q -s`` (``-s`` prints the
measured numbers; ``-m heavy`` the costlier cases). Measured margins: docs/studies/stability3d.md.
"""

from __future__ import annotations

import copy
import csv
import json
import re
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Callable

import h5py
import numpy as np
import pytest

from conftest import run_script
from test_stability_suite import CLI, _toml
from rbc_fem.guard import inverted_triangles, local_area_bound, triangle_neighbours
from rbc_fem.membrane.sphere import mesh_counts
from rbc_fem.run import run_scene
from rbc_fem.scene import validate
from rbc_fem.simulation import Simulation

pytestmark = pytest.mark.stability

BOX_UM, H_UM = [12.0, 10.0, 12.0], 0.5
VOLUME_BOUND, AREA_BOUND = 4e-3, 7e-3  # §4.2.2: volume ±0.4 %, surface area ±0.7 %
K_V = 5000.0
HALF_THICKNESS_UM = 1.2214  # the level-2 rest shape's extent along its axis: 2.443 µm


def base_doc(**cell) -> dict:
    return {"domain": {"kind": "box", "size_um": list(BOX_UM), "h_um": H_UM},
            "flow": {"kind": "shear", "capillary_number": 1.1},
            "cell": {"model": "network3d", "level": 2, "center_um": [6.0, 5.0, 6.0], "axis": [0.0, 1.0, 0.0],
                     "k_V": K_V, **cell}}


@dataclass
class Run:
    coupling: str
    summary: dict
    rows: list[dict]
    X: list[np.ndarray]      # membrane positions at the records (m)
    triangles: np.ndarray
    dt_explicit: float
    case: "Case"

    def col(self, name) -> np.ndarray:
        return np.array([r[name] for r in self.rows])


@dataclass
class Case:
    name: str
    doc: dict
    explicit_steps: int
    semi_steps: int
    check: Callable[[Run], None]
    semi_factor: float = 100.0
    semi_dt: float | None = None          # a stated Δt instead of semi_factor × Δt_e
    explicit_overrides: dict = field(default_factory=dict)
    heavy: tuple[str, ...] = ()           # the couplings in the heavy tier
    measured: str = ""

    def scene(self, coupling: str, dt, steps: int, extra: dict | None = None) -> dict:
        doc = copy.deepcopy(self.doc)
        doc["cell"]["coupling"] = coupling
        doc["time"] = {"dt": dt, "t_end": 1.0}
        doc["output"] = {"every": max(steps // 5, 1), "plots": False}
        for sec, vals in (extra or {}).items():
            doc.setdefault(sec, {}).update(vals)
        return validate(doc, f"stability3d_{self.name}")


@lru_cache(maxsize=None)
def explicit_dt(name: str) -> float:
    """Δt_e of a case: the explicit coupling's ``dt = "auto"`` (dt_safety 0.5)."""
    return Simulation(CASES[name].scene("explicit", "auto", 1)).dt


def run_case(case: Case, coupling: str, out: Path) -> Run:
    dt_e = explicit_dt(case.name)
    if coupling == "explicit":
        scene, steps = case.scene("explicit", "auto", case.explicit_steps, case.explicit_overrides), case.explicit_steps
    else:
        dt = case.semi_dt if case.semi_dt is not None else case.semi_factor * dt_e
        scene, steps = case.scene("semi-implicit", dt, case.semi_steps), case.semi_steps
    s = run_scene(scene, out, steps=steps, progress=False, log=lambda *a: None)
    o = Path(s["output"])
    with open(o / "diagnostics.csv") as f:
        rows = [{k: float(v) for k, v in r.items() if v != ""} for r in csv.DictReader(f)]
    with h5py.File(o / "membrane.h5") as h5:
        X = [h5[f"X/{k}"][...] for k in range(len(h5["X"]))]
        T = h5["cells"][...]
    return Run(coupling, s, rows, X, T, dt_e, case)


def report(r: Run, **numbers) -> None:
    s, c = r.summary, r.summary["cell"]
    extra = ", ".join(f"{k} = {v:.4g}" if isinstance(v, float) else f"{k} = {v}" for k, v in numbers.items())
    print(f"\n[stability3d] {r.case.name:10s} {r.coupling:13s} dt = {s['dt_s']:.3g} s ({s['dt_s'] / r.dt_explicit:.3g} × "
          f"Δt_e = {r.dt_explicit:.3g} s), {s['steps']} steps, t = {s['t_end_s']:.3g} s, {s['ms_per_step']:.0f} ms/step, "
          f"max |volume err| = {c['max_volume_error']:.2e}, max |area err| = {c['max_area_error']:.2e}, "
          f"max local area = {c['max_local_area_error']:.2e}" + (f"; {extra}" if extra else ""))


# ------------------------------------------------------------------------------------------------
# the case-specific checks
# ------------------------------------------------------------------------------------------------

def centre_drift(r: Run) -> float:
    """The largest move of the cell's centre over the records, µm."""
    return max(np.abs(r.col(k) - r.col(k)[0]).max() for k in ("xc_um", "yc_um", "zc_um"))


def check_centre(r: Run):
    # the cell sits at the centre of the shear: it deforms and tank-treads in place (no drift)
    D = r.col("taylor_deformation")
    report(r, centre_drift_um=centre_drift(r), taylor_deformation_start=D[0], taylor_deformation_end=D[-1])
    assert centre_drift(r) < 0.05 * H_UM
    assert D[-1] > D[0]


def check_ca28(r: Run):
    # Ca = 2.8: the cell is stretched along the extensional axis (its x extent grows) and stays centred
    L = r.col("L_um")
    report(r, L_start_um=L[0], L_end_um=L[-1], inclination_end_deg=r.rows[-1]["theta_deg"],
           centre_drift_um=centre_drift(r))
    assert L[-1] > L[0] + 0.1 and centre_drift(r) < 0.05 * H_UM


def check_wall(r: Run):
    # 0.5 µm (one mesh cell) from the lower wall y = 0: never across it, the gap closing by less
    # than a fifth at every record
    gaps = np.array([X[:, 1].min() for X in r.X]) * 1e6
    report(r, min_gap_um=gaps.min(), final_gap_um=gaps[-1])
    assert abs(gaps[0] - 0.5) < 2e-3
    assert gaps.min() > 0.4
    assert all(X[:, 1].max() < BOX_UM[1] * 1e-6 for X in r.X)


def check_stiff_area(r: Run):
    # k_a × 10: the local areas are held tighter than level 2's 1 % bound needs (the default k_a:
    # 4.5e-3 over the same 20 steps at this Δt)
    report(r, k_a=r.case.doc["cell"]["k_a"], centre_drift_um=centre_drift(r))
    assert centre_drift(r) < 0.05 * H_UM
    assert r.summary["cell"]["max_local_area_error"] < 3e-3


CASES = {c.name: c for c in [
    Case("estimate", base_doc(), explicit_steps=500, semi_steps=20, check=check_centre,
         explicit_overrides={"numerics": {"dt_safety": 1.0}},
         heavy=("explicit",),  # 13 s; test_ib_stability's 3D estimate test stays in the default tier
         measured="the explicit coupling at the calibrated estimate itself (dt_safety = 1: 1.10e-6 s), 1.55× "
                  "below the measured blow-up threshold 1.70e-6 s (benchmarks/stable_dt.py --3d)"),
    Case("wall", base_doc(center_um=[6.0, 0.5 + HALF_THICKNESS_UM, 6.0]), explicit_steps=500, semi_steps=20,
         check=check_wall, heavy=("explicit", "semi-implicit"),  # 7 + 11 s: the default tier's budget
         measured="the cell 0.5 µm from the lower wall (y = 0) of the 10 µm box"),
    Case("stiff_ka", base_doc(k_a=0.1), explicit_steps=500, semi_steps=20, check=check_stiff_area,
         semi_dt=5.52e-5, heavy=("explicit", "semi-implicit"),
         measured="k_a = 0.1 N/m (10 × (2.19)'s 1e-2): Δt_e falls 9× to 6.1e-8 s; the semi-implicit run at the "
                  "default cell's 100 × Δt_e = 5.52e-5 s (907× its own). At 8e-5 s the default cell is stopped "
                  "by the volume check (+0.59 % at step 11: test_semi_implicit_overshoot_is_stopped)"),
    Case("ca28", base_doc(level=3), explicit_steps=400, semi_steps=10, check=check_ca28,
         heavy=("explicit", "semi-implicit"),
         measured="Ca = 2.8 at level 3, not 4 (level 4's table build alone took 298 s of CPU in the §4.2.2 box, "
                  "issue 23: over this tier's budget). 10 semi-implicit steps at 100× = 1.3 strain units; at "
                  "step 17 (2.2 strain units) the local area passes level 3's 2 % (2.14 %, guard stop)"),
]}
CASES["ca28"].doc["flow"]["capillary_number"] = 2.8


@pytest.mark.parametrize("name,coupling", [
    pytest.param(n, cp, id=f"{n}-{cp}", marks=pytest.mark.heavy if cp in c.heavy else ())
    for n, c in CASES.items() for cp in ("explicit", "semi-implicit")])
def test_hard_case_3d(name, coupling, tmp_path):
    case = CASES[name]
    r = run_case(case, coupling, tmp_path / "out")
    s, c = r.summary, r.summary["cell"]
    assert s["status"] == "completed", s.get("guard", {}).get("message")
    assert s["steps"] == (case.explicit_steps if coupling == "explicit" else case.semi_steps)
    if coupling == "explicit":
        safety = case.explicit_overrides.get("numerics", {}).get("dt_safety", 0.5)
        assert "explicit IB estimate" in s["dt_reason"]
        assert s["dt_s"] == pytest.approx(safety / 0.5 * r.dt_explicit, rel=1e-12)
    else:
        assert s["dt_s"] / r.dt_explicit >= 100 - 1e-9
    assert np.all(np.isfinite(r.X[-1]))
    level = case.doc["cell"]["level"]
    assert abs(r.col("volume_error")).max() <= VOLUME_BOUND and c["max_volume_error"] <= VOLUME_BOUND
    assert abs(r.col("area_error")).max() <= AREA_BOUND and c["max_area_error"] <= AREA_BOUND
    assert c["max_local_area_error"] <= local_area_bound(int(mesh_counts(level)[0]))
    nb = triangle_neighbours(r.triangles)
    assert all(inverted_triangles(X, r.triangles, nb).size == 0 for X in r.X)
    case.check(r)


# ------------------------------------------------------------------------------------------------
# deliberately unstable: the guard stops the run and names the cause
# ------------------------------------------------------------------------------------------------

def test_explicit_3d_at_10x_the_estimate_is_stopped_through_the_cli(tmp_path):
    """The explicit coupling at 10 × the calibrated estimate (5.9× the measured threshold 1.70e-6 s):
    exit status 3, the explicit-IB stiffness limit named, 0.8 × the estimate suggested, the records
    before the stop intact."""
    doc = base_doc(coupling="explicit")
    doc["time"] = {"dt": "auto", "t_end": 1.0}
    sim = Simulation(validate(copy.deepcopy(doc), "u3d"))
    estimate = sim.dt / sim.scene["numerics"]["dt_safety"]
    doc["time"]["dt"] = 10 * estimate
    doc["output"] = {"every": 1, "plots": False}
    doc["description"] = "3D explicit coupling at 10 x the estimated stable dt"
    (tmp_path / "s.toml").write_text(_toml(doc))
    res = run_script(CLI, tmp_path, args=("run", "s.toml", "--out", "o", "--quiet", "--steps", "100"), check=False)
    assert res.returncode == 3, res.stdout + res.stderr
    assert "explicit immersed-boundary stiffness limit" in res.stderr, res.stderr
    m = re.search(r"suggested dt = ([0-9.eE+-]+) s", res.stderr)
    assert m and float(m.group(1)) == pytest.approx(0.8 * estimate, rel=5e-3)
    s = json.loads((tmp_path / "o" / "summary.json").read_text())
    g = s["guard"]
    assert s["status"] == "stopped by guard" and 1 <= g["step"] < 100
    with open(tmp_path / "o" / "diagnostics.csv") as f:
        rows = list(csv.DictReader(f))
    assert [int(r["step"]) for r in rows] == list(range(g["step"]))
    assert all(np.isfinite(float(v)) for r in rows for v in r.values() if v != "")
    print(f"\n[stability3d] unstable explicit: dt = 10 × {estimate:.3g} s, stopped at step {g['step']} by "
          f"'{g['check']}': {g['message']}")


@pytest.mark.heavy  # 14 s; the explicit run at 10x the estimate is the default tier's unstable 3D case
def test_semi_implicit_overshoot_is_stopped(tmp_path):
    """The semi-implicit coupling at 8e-5 s (145 × Δt_e) with k_V = 5000: the volume penalty
    overshoots (the leak loses volume; this run gains it), and the guard's volume check stops it
    with the drift and a smaller Δt named (measured: +0.59 % at step 11; at 5.52e-5 s the same cell
    keeps its volume to 1.5e-4 over 20 steps)."""
    case = CASES["estimate"]
    s = run_scene(case.scene("semi-implicit", 8e-5, 30), tmp_path / "o", steps=30, progress=False,
                  log=lambda *a: None)
    g = s["guard"]
    assert s["status"] == "stopped by guard" and g["check"] == "volume", g
    drift = float(re.search(r"volume drift ([+-][0-9.]+)%", g["message"]).group(1))
    assert drift > 0.4
    assert "dt too large" in g["message"] and g["suggested_dt"] == pytest.approx(2e-5)
    assert 3 <= g["step"] < 30
    print(f"\n[stability3d] unstable semi-implicit 8e-5 s: stopped at step {g['step']} by '{g['check']}': "
          f"{g['message']}")
