"""Chapter 3, issue 25 part B: the smoke runs of the new parts — §3.4.1's Figs. 3.20 / 3.22
(``demos/ch3_4_1_shape_memory.py``), §3.5's Table 3.1 columns and Figs. 3.25 / 3.27
(``demos/ch3_5_poiseuille.py --part ...``) and §3.3's controlled experiment
(``benchmarks/swing_asymmetry.py``) — against golden numbers (recorded 2026-12-20 from the
smoke runs of the code they were checked with), and the N scaling of that experiment.
"""

import json
import math

import pytest

from conftest import ROOT, run_script
from test_demos import golden_mismatches

REL = 1e-6

GOLDEN_341 = {
    "barrier/E_J_per_m": 1.002379546062082e-10,
    "alpha0.05_r3/ca_b": 0.75,
    "alpha0.05_r3/max_area_error": 2.4505535045626914e-07,
    "alpha1_r3.1/max_area_error": 4.359439161882861e-06,
    "alpha1_r3.1/steps": 4,
}
GOLDEN_35_FIG3_25 = {
    "fig3_25_alpha0.1/dpsi_run_deg": 3.1569739757000037,
    "fig3_25_alpha0.1/asymmetry": 0.009403383793410507,
    "fig3_25_alpha0.1/max_area_error": 1.94014276178045e-06,
    "fig3_25_alpha0.1/dt_s": 1e-05,
}
GOLDEN_35_PARTS = {
    **GOLDEN_35_FIG3_25,
    "shape_alpha0.05_Ca36.373/dt_s": 2.499931267698568e-06,
    "shape_alpha0.05_Ca36.373/max_area_error": 3.514161395212767e-07,
    "shape_alpha0.0_Ca36.373/max_area_error": 1.2416952244187485e-08,
    "table_alpha0.01_Ca3.637/dt_s": 2e-05,
    "table_alpha0.01_Ca3.637/dpsi_run_deg": 2.452153481999998,
    "table_alpha0.01_Ca9.093/offset_um": 0.4998782500000001,
}
GOLDEN_SWING = {
    "base/ca": 1.8212715523267742,
    "base/max_area_error": 8.604757930186224e-06,
    "N50/ca": 1.8212715523267742,
    "N50/max_area_error": 8.205892326307307e-06,
    "N50/steps": 4,
}


def _numbers(path):
    return json.loads(path.read_text())


def test_ch3_4_1_smoke(tmp_path):
    """Every case of Figs. 3.20 / 3.22 for 4 steps; the energy barrier (rest shape, phase + 90°)."""
    demo = ROOT / "demos" / "ch3_4_1_shape_memory.py"
    run_script(demo.read_text(), tmp_path, args=("--alphas", "1", "0.05", "--smoke", "--out", "out"))
    assert (tmp_path / "out" / "ch3_4_1_shape_memory.png").is_file()
    bad = golden_mismatches(_numbers(tmp_path / "out" / "numbers.json"), GOLDEN_341, REL)
    assert not bad, bad


def test_ch3_5_fig3_25_smoke(tmp_path):
    """The Fig. 3.25 group alone (one case, 4 steps): its own results file, not the outcomes'."""
    demo = ROOT / "demos" / "ch3_5_poiseuille.py"
    run_script(demo.read_text(), tmp_path, args=("--part", "fig3_25", "--smoke", "--out", "out"))
    parts = tmp_path / "out" / "parts"
    assert (parts / "results.md").is_file() and (parts / "ch3_5_table31_shapes.png").is_file()
    assert not (tmp_path / "out" / "results.md").exists()
    bad = golden_mismatches(_numbers(parts / "numbers.json"), GOLDEN_35_FIG3_25, REL)
    assert not bad, bad


@pytest.mark.heavy
def test_ch3_5_new_parts_smoke(tmp_path):
    """Table 3.1's columns, Figs. 3.25 and 3.27 (quick cases, 4 steps each): Δt per Ca and the numbers."""
    demo = ROOT / "demos" / "ch3_5_poiseuille.py"
    run_script(demo.read_text(), tmp_path, args=("--part", "table31", "fig3_25", "fig3_27", "--smoke", "--out", "out"))
    bad = golden_mismatches(_numbers(tmp_path / "out" / "parts" / "numbers.json"), GOLDEN_35_PARTS, REL)
    assert not bad, bad


def test_swing_asymmetry_smoke(tmp_path):
    """Two cases of the §3.3 experiment for 4 steps: N = 50 keeps Ca (scaled k_b, k_l)."""
    script = ROOT / "benchmarks" / "swing_asymmetry.py"
    run_script(script.read_text(), tmp_path, args=("--smoke", "--only", "base", "N50", "--out", "out"))
    bad = golden_mismatches(_numbers(tmp_path / "out" / "numbers.json"), GOLDEN_SWING, REL)
    assert not bad, bad


def test_swing_asymmetry_n_scaling_keeps_the_moduli():
    """At N ≠ 76 the experiment scales k_b and k_l by l0(76)/l0(N): B = k_b l0 / 4 and k_l l0 unchanged."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("swing_asymmetry", ROOT / "benchmarks" / "swing_asymmetry.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    base = mod.case_overrides(dict(mod.BASE))["cell"]
    assert "k_b" not in base and base["n_particles"] == 76
    for n in (50, 114):
        c = mod.case_overrides({**mod.BASE, "n": n})["cell"]
        l0 = lambda N: math.sin(math.pi / N)  # noqa: E731
        assert math.isclose(c["k_b"] * l0(n), 5e-10 * l0(76), rel_tol=1e-12)
        assert math.isclose(c["k_l"] * l0(n), 5e-8 * l0(76), rel_tol=1e-12)


def _confinement_period():
    import importlib.util

    spec = importlib.util.spec_from_file_location("confinement_period", ROOT / "benchmarks" / "confinement_period.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_confinement_period_brackets_and_cases():
    """The §3.4 period experiment: 28 cases in four rounds, costliest first, the demo's overrides with the period;
    the brackets per (W, L) from the motions."""
    mod = _confinement_period()
    assert len(mod.CASES) == 28 and mod.CASES[0] == (60.0, 80.0, 4.8) and mod.CASES[-1] == (20.0, 40.0, 4.7)
    assert mod.CASES[3] == (40.0, 80.0, 4.4) and set(mod.EXTRA) < set(mod.CASES)
    o = mod.case_overrides(60.0, 80.0, 5.2)
    assert o["domain"]["size_um"] == [80.0, 60.0] and o["cell"]["center_um"] == [40.0, 30.0]
    assert math.isclose(o["flow"]["shear_rate"], 5.2 / 9.0934e-4) and o["numerics"]["advection"] is False
    assert math.isclose(o["time"]["t_end"] * o["flow"]["shear_rate"], 104.0)
    rows = [{"w": 40.0, "l": 24.0, "ca": 4.8, "kind": "tumbling"}, {"w": 40.0, "l": 24.0, "ca": 5.2, "kind": "intermittent"},
            {"w": 40.0, "l": 24.0, "ca": 5.8, "kind": "swinging"}, {"w": 60.0, "l": 80.0, "ca": 4.8, "kind": "tumbling"},
            {"w": 60.0, "l": 80.0, "ca": 5.2, "kind": "tumbling"}, {"w": 60.0, "l": 80.0, "ca": 5.8, "kind": "intermittent"}]
    b = mod.brackets(rows)
    assert (b[(40.0, 24.0)]["tb_to"], b[(40.0, 24.0)]["not_tb_from"], b[(40.0, 24.0)]["tt_from"]) == (4.8, 5.2, 5.8)
    assert b[(40.0, 24.0)]["not_tt_to"] == 5.2 and b[(40.0, 24.0)]["intermittent"] == [5.2]
    assert (b[(60.0, 80.0)]["tb_to"], b[(60.0, 80.0)]["not_tb_from"], b[(60.0, 80.0)]["tt_from"]) == (5.2, 5.8, None)


def test_confinement_period_smoke(tmp_path):
    """Two cases of the period experiment for 4 steps (the narrowest-shortest and the
    widest-longest lattice): golden area and perimeter errors (recorded 2026-12-21)."""
    script = ROOT / "benchmarks" / "confinement_period.py"
    run_script(script.read_text(), tmp_path, args=("--smoke", "--only", "40/24/4.8", "60/80/5.8", "--out", "out"))
    got = {(m["w"], m["l"], m["ca"]): m for m in _numbers(tmp_path / "out" / "numbers.json")}
    assert set(got) == {(40.0, 24.0, 4.8), (60.0, 80.0, 5.8)} and all(m["steps"] == 4 for m in got.values())
    assert got[(40.0, 24.0, 4.8)]["area"] == pytest.approx(7.274653805344755e-06, rel=REL)
    assert got[(40.0, 24.0, 4.8)]["perimeter"] == pytest.approx(6.996651287072275e-05, rel=REL)
    assert got[(60.0, 80.0, 5.8)]["area"] == pytest.approx(6.496815651457766e-06, rel=REL)
    assert got[(60.0, 80.0, 5.8)]["perimeter"] == pytest.approx(7.288052608633855e-05, rel=REL)
