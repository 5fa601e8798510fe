"""The case table of demos/ch3_5_poiseuille.py's new parts (Table 3.1's α = 0.05 / 0.01 columns,
Figs. 3.25 and 3.27) in the quick profile: which cases run, their kinds, starts, spans and Δt.
The demo runs on import, so its table functions are taken from its source (ast) and run alone."""

import ast
from functools import cache

import numpy as np
import pytest

from conftest import ROOT
from rbc_fem.scene import load_scene

NAMES = ("SCENE", "TABLE_3_1", "NO_TT_TEXT", "FIG_3_27_CA", "DT_CAP", "part_span", "part_dt", "part_cases",
         "KNOB_N", "KNOBS", "knob_cases", "knob_overrides", "tip_angle")


def _table_functions() -> dict:
    tree = ast.parse((ROOT / "demos" / "ch3_5_poiseuille.py").read_text())
    keep = [n for n in tree.body
            if (isinstance(n, ast.FunctionDef) and n.name in NAMES)
            or (isinstance(n, ast.Assign) and any(getattr(t, "id", None) in NAMES for t in n.targets))]
    ns = {"load_scene": cache(load_scene), "np": np}   # part_dt loads the scene per call
    exec(compile(ast.Module(body=keep, type_ignores=[]), "ch3_5_poiseuille.py", "exec"), ns)
    assert all(k in ns for k in NAMES), [k for k in NAMES if k not in ns]
    return ns


demo = _table_functions()


def quick(part):
    return {c[0]: c for c in demo["part_cases"]({part}, "quick")}


def test_quick_table31_runs_the_alpha005_column_and_three_alpha001_cases():
    cases = quick("table31")
    assert sorted(cases) == sorted([f"table_alpha0.05_Ca{ca}" for ca in (3.637, 5.456, 7.275, 9.093)]
                                   + [f"table_alpha0.01_Ca{ca}" for ca in (3.637, 5.456, 7.275, 9.093)])
    # Table 3.1's "swinging without TT" (α = 0.05) and the text's (α = 0.01) at Ca = 3.637; TT elsewhere
    assert cases["table_alpha0.05_Ca3.637"][3] == cases["table_alpha0.01_Ca3.637"][3] == "swinging-no-tt"
    assert {cases[f"table_alpha{a}_Ca{ca}"][3] for a in (0.05, 0.01) for ca in (5.456, 7.275, 9.093)} == {"tt-period"}
    assert {c[5] for n, c in cases.items() if c[1] == 0.05} == {2.0}   # as slipper_alpha0.05
    assert {c[5] for n, c in cases.items() if c[1] == 0.01} == {0.5}
    spans = {ca: cases[f"table_alpha0.05_Ca{ca}"][4]["quick"] for ca in (3.637, 5.456, 7.275, 9.093)}
    assert spans == {3.637: 0.4, 5.456: 0.2, 7.275: 0.13, 9.093: 0.13}


def test_quick_fig327_runs_eight_shapes_at_constant_steps():
    """Every Ca of Fig. 3.27; α = 0.05 at 9.093 from 2 µm (from 0.5 µm it snakes), the same case as
    Table 3.1's; Δt ∝ 1/Ca and span ∝ 1/Ca above 9.093: 13 000 steps per shape (1e-5 s at 9.093)."""
    cases = quick("fig3_27")
    assert sorted(cases) == sorted(f"shape_alpha{a}_Ca{ca}" for a in (0.0, 0.05) for ca in demo["FIG_3_27_CA"])
    for name, alpha, ca, kind, spans, offset in cases.values():
        assert kind == "shape" and offset == (2.0 if (alpha, ca) == (0.05, 9.093) else 0.5)
        assert spans["quick"] / demo["part_dt"](ca, "quick") == pytest.approx(13000, rel=1e-3)
    assert cases["shape_alpha0.05_Ca9.093"][1:] == quick("table31")["table_alpha0.05_Ca9.093"][1:3] + (
        "shape",) + quick("table31")["table_alpha0.05_Ca9.093"][4:]


def test_knobs_change_one_thing_each():
    """The α = 0.05 experiment: each knob case differs from its quick Table 3.1 case in one setting;
    N = 152 keeps the moduli (k_b, k_l × l0(76)/l0(152) ≈ 2.0); the dissertation grid halves Δt."""
    cases = quick("knobs")
    dt = {ca: demo["part_dt"](ca, "quick") for ca in (5.456, 7.275)}
    ov = {n: demo["knob_overrides"](n) for n in cases}
    assert ov["knob_Ca5.456_y1"] == ov["knob_Ca5.456_y3"] == {"time": {"dt": dt[5.456]}}
    assert (cases["knob_Ca5.456_y1"][5], cases["knob_Ca5.456_y3"][5]) == (1.0, 3.0)
    assert ov["knob_Ca5.456_dt"]["time"]["dt"] == pytest.approx(0.5 * dt[5.456])
    assert ov["knob_Ca5.456_grid"]["domain"] == {"size_um": [80.0, 10.0], "h_um": 0.125}
    assert ov["knob_Ca5.456_grid"]["time"]["dt"] == pytest.approx(0.5 * dt[5.456])
    assert ov["knob_Ca5.456_L48"]["domain"] == {"size_um": [48.0, 10.0]}
    c = load_scene("ch3_5_poiseuille", profile="quick")["cell"]
    n = ov["knob_Ca5.456_N152"]["cell"]
    assert n["n_particles"] == 152 and n["k_b"] / c["k_b"] == pytest.approx(np.sin(np.pi / 76) / np.sin(np.pi / 152))
    assert n["k_b"] * np.sin(np.pi / 152) == pytest.approx(c["k_b"] * np.sin(np.pi / 76))   # B ∝ k_b l0 kept
    assert cases["knob_Ca7.275_long"][4]["quick"] == 2 * 0.13
    assert all(c[1] == 0.05 and c[3] == "knob" for c in cases.values())
    assert demo["knob_overrides"]("table_alpha0.05_Ca5.456") == {}
    with pytest.raises(SystemExit, match="accepted profile: quick"):
        demo["knob_cases"]("dissertation")


def test_tip_angle_counts_particles_passing_the_tip():
    """A ring of N particles turning counter-clockwise by k particles per frame (material moves, the
    shape, an ellipse along x, stays): ψ_tip advances by 360° k / N per frame; a rigid rotation of
    the whole ellipse with θ does not move it."""
    N, k = 76, 3
    s = 2 * np.pi * np.arange(N) / N
    frames, frames_rigid = [], []
    for f in range(40):
        u = s + 2 * np.pi * k * f / N           # particle i sits at the ellipse's parameter u_i
        frames.append(np.stack([2 * np.cos(u), np.sin(u)], axis=1))
        R = np.array([[np.cos(0.05 * f), -np.sin(0.05 * f)], [np.sin(0.05 * f), np.cos(0.05 * f)]])
        frames_rigid.append(np.stack([2 * np.cos(s), np.sin(s)], axis=1) @ R.T)
    psi = np.degrees(demo["tip_angle"](np.array(frames), np.zeros(40), 19))
    assert np.diff(psi) == pytest.approx(np.full(39, 360.0 * k / N))
    psi_r = demo["tip_angle"](np.array(frames_rigid), 0.05 * np.arange(40), 19)
    assert np.ptp(psi_r) == pytest.approx(0.0, abs=1e-12)


def test_part_all_takes_the_knobs_in_the_quick_profile_only():
    """`--part all` in the dissertation profile leaves the quick-only experiment out (no error)."""
    parts = {"table31", "fig3_25", "fig3_27", "knobs", "all"}
    assert not [c for c in demo["part_cases"](parts, "dissertation") if c[3] == "knob"]
    assert len([c for c in demo["part_cases"](parts, "quick") if c[3] == "knob"]) == len(demo["KNOBS"])
