"""Smoke runs of the Chapter 3 figure demos of issue 25 part A (Figs. 3.8-3.9, 3.16, 3.17).

Each demo runs serially with ``--smoke`` (every case, four steps: the same code path, the tables
and the figure written, no physics asserted) and its ``numbers.json`` must match the golden values
below (recorded 2026-12-20 from smoke runs of the committed demos; the first cases' numbers are
shared with the §3.4 demo's golden values where the runs coincide: W = 20 µm, Ca = 4.41 and
W = 10 µm, Ca = 3.7 in ``tests/test_demos.py``). A change of what the code computes shows here.
The smoke runs of the two twelve-case demos took 33 and 43 s at a load of 13 on this 2-core machine:
they are in the heavy tier, and each has a default twin that runs the one case it adds that no
other test covers (four steps of run_case with the demo's overrides) against the same golden number.
"""

import json
import math
from pathlib import Path

import pytest

from conftest import ROOT, run_script

HEAVY = {"ch3_2_angles", "ch3_4_confinement"}

REL = 1e-6

GOLDEN: dict[str, dict[str, float | int | str]] = {
    "ch3_2_angles": {
        "W10_Ca0.4547/final_theta_deg": 0.1963752909,
        "W10_Ca90.93/perimeter": 0.00034508499185048613,
        "W20_Ca0.4547/area": 3.0495810179331784e-06,
        "W20_Ca9.093/final_theta_deg": 0.4250383169,
        "W20_Ca27.28/area": 1.5312281244073134e-06,
        "W20_Ca0.4547/steps": 4,
        "W20_Ca0.4547/kind": "undetermined",
    },
    "ch3_4_swelling": {
        "W10_ca0.5/final_theta_deg": 0.9116729730433425,
        "W10_ca2.5/perimeter": 0.0001622291449236979,
        "W20_ca0.8/area": 2.1441949261680193e-06,
        "W20_ca2.5/final_theta_deg": 2.848810777892026,
        "W20_ca2.5/steps": 4,
    },
    "ch3_4_confinement": {
        "W10_ca3.7/final_theta_deg": 0.4340890346694803,
        "W20_ca4.41/final_theta_deg": 0.40810642820865345,
        "W30_ca4.8/area": 7.183259467025138e-06,
        "W40_ca5.2/final_theta_deg": 0.4036332096956897,
        "W40_ca5.8/perimeter": 7.278654224607273e-05,
        "W40_ca5.8/final_theta_deg": 0.40774507590787057,
        "W40_ca5.8/steps": 4,
    },
}


def mismatches(numbers: dict, golden: dict) -> list[str]:
    bad = []
    for key, want in golden.items():
        case, quantity = key.rsplit("/", 1)
        got = numbers.get(case, {}).get(quantity, "missing")
        ok = (isinstance(got, (int, float)) and math.isclose(got, want, rel_tol=REL, abs_tol=0.0)
              if isinstance(want, float) else got == want)
        if not ok:
            bad.append(f"{key}: {got!r}, golden {want!r}")
    return bad


@pytest.mark.parametrize("name", [pytest.param(n, marks=[pytest.mark.heavy] if n in HEAVY else [])
                                  for n in sorted(GOLDEN)])
def test_figure_demo_smoke(name: str, tmp_path: Path):
    demo = ROOT / "demos" / f"{name}.py"
    run_script(demo.read_text(), tmp_path, ranks=1, timeout=600, args=("--smoke", "--out", "out"))
    out = tmp_path / "out"
    assert (out / "results.md").is_file()
    assert (out / f"{name}.png").stat().st_size > 10_000, "the figure is drawn"
    numbers = json.loads((out / "numbers.json").read_text())
    bad = mismatches(numbers, GOLDEN[name])
    assert not bad, f"{name}: " + "; ".join(bad)


def _four_steps(scene: str, overrides: dict, tmp_path: Path) -> dict:
    from rbc_fem._dolfinx import MPI
    from rbc_fem.runs import run_case

    r = run_case(scene, tmp_path / "case", profile="quick", overrides=overrides, steps=4, comm=MPI.COMM_SELF)
    c = r.summary["cell"]
    return {"final_theta_deg": c["final_inclination_deg"], "area": c["max_area_error"],
            "perimeter": c["max_perimeter_error"], "steps": r.summary["steps"]}


def test_angles_narrow_high_ca_case(tmp_path: Path):
    """ch3_2_angles' W = 10 µm, Ca = 90.93 case (γ̇ = 1e5 1/s, Δt = 0.02/γ̇), four steps."""
    g = 1e5
    got = _four_steps("ch3_2_motions", {"domain": {"size_um": [24.0, 10.0]}, "flow": {"shear_rate": g},
                                        "cell": {"alpha": 1.0}, "time": {"dt": 0.02 / g, "t_end": 56.0 / g}},
                      tmp_path)
    assert not mismatches({"W10_Ca90.93": got}, {k: v for k, v in GOLDEN["ch3_2_angles"].items()
                                                  if k.startswith("W10_Ca90.93/")} | {"W10_Ca90.93/steps": 4})


def test_confinement_wide_channel_case(tmp_path: Path):
    """ch3_4_confinement's W = 40 µm, Ca = 5.8 case (advection off), four steps."""
    g = 5.8 / 9.0934e-4
    got = _four_steps("ch3_4_intermittency", {"flow": {"shear_rate": g}, "domain": {"size_um": [24.0, 40.0]},
                                              "cell": {"alpha": 1.0, "center_um": [12.0, 20.0]},
                                              "numerics": {"advection": False}, "time": {"t_end": 104.0 / g}},
                      tmp_path)
    assert not mismatches({"W40_ca5.8": got}, {k: v for k, v in GOLDEN["ch3_4_confinement"].items()
                                               if k.startswith("W40_ca5.8/")})
