"""Every demo of :data:`GOLDEN` runs serially and under mpiexec -n 2 in its cheapest mode
(``--smoke`` where it has one: every case, a few steps, the same code path, tables written;
ch2_fluid_core as it is, passing its own verification block), and its key numbers
(``numbers.json``, written by :func:`rbc_fem.runs.write_results`) match the golden values of
:data:`GOLDEN`: a smoke run asserts no physics, but any change of what the code computes shows.
The heavy tier holds the 2-rank runs of the demos that farm their cases (:func:`demo_params`)
and the whole ch3_cell_in_shear_quick demo (its verification block and :data:`FULL_GOLDEN`).

A new demo adds its row to :data:`GOLDEN` (from the numbers.json of a run of the code it was
checked with) and, where round-off-tight equality cannot hold, its tolerance to :data:`TOLERANCE`.
"""

import json
import math
from pathlib import Path

import pytest

from conftest import ROOT, run_script

#: demo -> {"case/quantity": value} from its numbers.json (smoke run where the demo has one),
#: recorded 2026-12-20 from commit bce2c0c. Strings and integers (step counts) must match exactly.
GOLDEN: dict[str, dict[str, float | int | str]] = {
    "ch2_fluid_core": {
        "start-up Poiseuille, t = 0.02 W²/ν/max_error": 0.001057022347583092,
        "start-up Poiseuille, t = 0.10 W²/ν/max_error": 0.00205714471503797,
        "start-up Poiseuille, t = 0.50 W²/ν/max_error": 0.00020088077808122495,
        "go-and-stop Couette, t = 0.02 W²/ν after stop/max_error": 0.0007255993262254845,
    },
    "ch3_1_go_and_stop": {
        "A/phi_stop": 3.075504785,
        "A/phi_end": 8.993151532,
        "A/area": 6.816544424e-06,
        "B/phi_end": 0.6212903455,
        "B/E_peak": 8.833356736e-11,
        "C/phi_end": 0.7631061712,
        "C/perimeter": 3.728133817e-07,
        "C/steps": 8,
    },
    "ch3_1_tank_treading": {
        "chi0.8_s0.9/theta": 0.1753772512,
        "chi0.8_s0.9/v_tt": 0.4000068805824003,
        "chi0.4_s0.6/theta": 0.06487725037,
        "chi0.4_s0.6/v_tt": 0.2441965282547154,
        "chi0.4_s0.9/area": 7.939260063e-07,
    },
    "ch3_2_motions": {
        "a_Ca0.455/final_theta_deg": 0.09331539720779321,
        "a_Ca90.93/final_theta_deg": 0.4488120191510939,
        "a_Ca90.93/max_perimeter_error": 0.000339829313132034,
        "b_alpha0/final_theta_deg": 0.10759359751359966,
        "b_alpha1/max_area_error": 6.095112367154876e-06,
        "b_alpha1/steps": 4,
    },
    "ch3_3_swinging": {
        "alpha0.5_Ca1.818/d_max": 0.005057566789431935,
        "alpha0.05_Ca0.182/final_theta_deg": 0.04297840819474591,
        "W20_alpha0.5_Ca1.818/final_theta_deg": 0.3823144912678059,
        "alpha0.1_Ca0.364/floor": 0.001442576523120731,
        "alpha0.1_Ca0.364/max_perimeter_error": 4.71886344621808e-06,
    },
    "ch3_4_intermittency": {
        "case2_wide_ca4.41/capillary_number": 4.416284088328389,
        "case2_wide_ca4.41/final_theta_deg": 0.40810642820865345,
        "case5_alpha_0.5_ca2.1/max_area_error": 1.1105089710250482e-05,
        "case8_narrow_ca3.7/final_theta_deg": 0.4340890346694803,
    },
    "ch3_5_poiseuille": {
        "table_alpha0_Ca9.093/dpsi_run_deg": 3.164025847400012,
        "slipper_alpha0.05/dpsi_run_deg": 11.7651359412,
        "slipper_alpha0.05/offset_um": 1.9985807729999996,
        "steady_alpha0.5/dpsi_run_deg": 3.1288964453999997,
        "steady_alpha0.5/max_area_error": 8.502442814251054e-07,
        "steady_alpha0.5/u_max_m_per_s": 0.024963328473404184,
        "wide_alpha1/dpsi_run_deg": 0.6383192284399867,
        "wide_alpha1/offset_um": 0.4999984899999994,
        "wide_alpha1/u_max_m_per_s": 0.04992665694680837,
    },
    "ch3_cell_in_shear_quick": {
        "cell/final_theta_deg": 39.901661575959714,
        "cell/max_area_error": 0.0006176111872295831,
        "cell/max_perimeter_error": 0.0035488191441390704,
        "cell/steps": 200,
    },
}

#: demo -> relative tolerance of its floats (default DEFAULT_REL). The chapter demos farm whole
#: cases over the ranks (each on MPI.COMM_SELF), so 1 and 2 ranks give the same numbers (bit for
#: bit); ch2_fluid_core and ch3_cell_in_shear_quick decompose one domain over the ranks, whose
#: sums in another order differ at round-off (measured: 1e-10 and 4e-14 relative). The CSV the
#: chapter demos read their rows from keeps 10 digits.
DEFAULT_REL = 1e-6
TOLERANCE: dict[str, float] = {}

#: The demos with golden numbers (a demo without a row in GOLDEN is not run here).
DEMOS = [ROOT / "demos" / f"{name}.py" for name in sorted(GOLDEN)]

#: demo -> golden numbers of its whole run (no --smoke), for the demos that fit the heavy tier.
FULL_GOLDEN: dict[str, dict[str, float | int | str]] = {
    "ch3_cell_in_shear_quick": {
        "cell/final_theta_deg": 18.93690048700185,
        "cell/max_area_error": 0.0004509714955115429,
        "cell/max_perimeter_error": 0.004271078597977818,
        "cell/steps": 5000,
    },
}


def golden_mismatches(numbers: dict, golden: dict, rel: float) -> list[str]:
    """The entries of ``golden`` that ``numbers`` (``{case: {quantity: value}}``) misses or differs in."""
    bad = []
    for key, want in golden.items():
        case, quantity = key.rsplit("/", 1)
        got = numbers.get(case, {}).get(quantity, "missing")
        if isinstance(want, float):
            ok = isinstance(got, (int, float)) and math.isclose(got, want, rel_tol=rel, abs_tol=0.0)
        else:
            ok = got == want
        if not ok:
            bad.append(f"{key}: {got!r}, golden {want!r}")
    return bad


def test_golden_mismatches_reports_a_changed_number():
    numbers = {"A": {"theta": 10.0, "kind": "tumbling"}}
    assert golden_mismatches(numbers, {"A/theta": 10.0 * (1 + 1e-7), "A/kind": "tumbling"}, 1e-6) == []
    bad = golden_mismatches(numbers, {"A/theta": 10.0 * (1 + 1e-5), "A/kind": "swinging", "B/x": 1.0}, 1e-6)
    assert len(bad) == 3 and "missing" in bad[2], bad


def demo_arguments(demo: Path, smoke: bool) -> tuple[str, ...]:
    """The command line of ``demo`` writing into ./out (``smoke``: its ``--smoke`` mode where it has one)."""
    text = demo.read_text()
    if "demo_arguments" in text:  # the chapter demos' common command line (rbc_fem.runs)
        return (*(("--smoke",) if smoke else ()), "--out", "out")
    return (*(("--smoke",) if smoke and '"--smoke"' in text else ()), "out")


def run_demo(demo: Path, ranks: int, tmp_path: Path, smoke: bool, golden: dict, timeout: int = 900) -> None:
    """Run ``demo`` (fails on a non-zero exit) and compare its numbers.json with ``golden``."""
    run_script(demo.read_text(), tmp_path, ranks=ranks, timeout=timeout, args=demo_arguments(demo, smoke))
    out = tmp_path / "out"
    assert (out / "results.md").is_file(), "a demo writes its results table"
    numbers = json.loads((out / "numbers.json").read_text())
    bad = golden_mismatches(numbers, golden, TOLERANCE.get(demo.stem, DEFAULT_REL))
    assert not bad, f"{demo.stem} on {ranks} rank(s): " + "; ".join(bad)


def farms_cases(demo: Path) -> bool:
    """Whether ``demo`` farms whole cases over the ranks (:func:`rbc_fem.runs.run_cases`)."""
    return "run_cases(" in demo.read_text()


def demo_params():
    """Every demo on 1 and 2 ranks; the 2-rank run of a demo that farms its cases is in the heavy
    tier: its cases run on MPI.COMM_SELF either way, so both runs compute the same numbers (bit
    for bit) and check the same golden values, and the smoke runs, set-up bound, took twice as long
    on 2 ranks (62 s against 129 s for the six, 2026-12-20); the farm over 2 ranks has its own tests
    in tests/test_runs.py."""
    return [pytest.param(demo, ranks, id=f"{ranks}-{demo.stem}",
                         marks=[pytest.mark.heavy] if ranks == 2 and farms_cases(demo) else [])
            for ranks in (1, 2) for demo in DEMOS]


@pytest.mark.parametrize("demo,ranks", demo_params())
def test_demo_runs(demo: Path, ranks: int, tmp_path):
    run_demo(demo, ranks, tmp_path, smoke=True, golden=GOLDEN[demo.stem])


@pytest.mark.heavy
@pytest.mark.timeout(3000)  # 4.3 min serially and 12 min on 2 ranks at load 8-14 on this 2-core machine
@pytest.mark.parametrize("name", sorted(FULL_GOLDEN))
@pytest.mark.parametrize("ranks", [1, 2])
def test_demo_full_run(name: str, ranks: int, tmp_path):
    """The demos whose whole run fits a test (minutes): their own verification block and golden numbers."""
    run_demo(ROOT / "demos" / f"{name}.py", ranks, tmp_path, smoke=False, golden=FULL_GOLDEN[name], timeout=2700)


#: the Chapter 4 membrane demos' smoke numbers (their numbers.json, run of 2026-12-20 on the
#: rest shapes of rbc_fem.membrane.rest_shape3d cache version 2)
#: The 3D rest shapes converge to a force residual of ~1e-20 N, but their shape measures keep the
#: last bits of the equalised sphere they start from: a sphere cached by an earlier run against one
#: computed afresh (round-off apart, 1e-19 m at a pole) moves the level-1 diameter by 5e-6 and its
#: height by 3.3e-5 relative (measured, 2026-12-20). 1e-4 bounds that on a fresh machine and in a warm
#: cache alike; a change of the model moves these numbers by far more.
CH4_REL = 1e-4

CH4_GOLDEN: dict[str, dict[str, float]] = {
    "ch4_1_initial_shape": {
        "level 1/volume": 9.400000481919978e-17, "level 1/area": 1.34990275178205e-10,
        "level 1/diameter": 8.133130925073202e-06, "level 1/height_z": 2.9008920318937617e-06,
        "level 2/volume": 9.399992032021589e-17, "level 2/area": 1.3499184430526904e-10,
        "level 2/diameter": 8.013643559988752e-06, "level 2/max_thickness": 2.439455326632775e-06,
        "level 2/dimple_thickness": 9.797915229446949e-07,
    },
    "ch4_2_1_stretching": {
        "level 2 dissertation/D_A at 96 pN": 1.1660124190839179e-05,
        "level 2 dissertation/D_T at 96 pN": 5.917057167711936e-06,
        "level 2 dissertation/D_A at 192 pN": 1.5226039059961814e-05,
        "level 2 dissertation/D_T at 192 pN": 4.176158722091252e-06,
        "level 2 per_end/D_A at 96 pN": 1.5226039061885484e-05,
        "level 2 per_end/D_A at 192 pN": 1.92843497723685e-05,
        "dynamic/D_A": 1.1660124274372436e-05,
    },
}


# 2 ranks: the model is replicated, the numbers are those of 1 rank (heavy tier: 28 s)
@pytest.mark.parametrize("ranks", [1, pytest.param(2, marks=pytest.mark.heavy)])
@pytest.mark.parametrize("demo, files", [
    ("ch4_1_initial_shape", ("rest_shapes.png",)),
    ("ch4_2_1_stretching", ("D_vs_F.png", "stretched.png", "stretched_L2.xdmf", "stretched_L2.h5"))])
def test_chapter4_membrane_demos_smoke(demo, files, ranks, tmp_path):
    """The §4.1/§4.2.1 demos in smoke mode, serially and on 2 ranks: their table with every
    statement reproduced, their golden numbers, pictures and (§4.2.1) the stretched shapes'
    membrane XDMF, which reads back."""
    run_script((ROOT / "demos" / f"{demo}.py").read_text(), tmp_path, ranks=ranks, timeout=600,
               args=("--smoke", "--out", "smoke"))
    out = tmp_path / "smoke"
    text = (out / "results.md").read_text()
    assert "reproduced" in text and "NOT reproduced" not in text
    bad = golden_mismatches(json.loads((out / "numbers.json").read_text()), CH4_GOLDEN[demo], CH4_REL)
    assert not bad, f"{demo} on {ranks} rank(s): " + "; ".join(bad)
    for name in files:
        assert (out / name).stat().st_size > 0, name
    if demo == "ch4_2_1_stretching":
        from rbc_fem.io.membrane_xdmf import read_membrane
        m = read_membrane(out / "stretched_L2.xdmf", names=("loaded",))
        assert m.X.shape == (3, 194, 3) and list(m.t) == [0.0, 96.0, 192.0]
