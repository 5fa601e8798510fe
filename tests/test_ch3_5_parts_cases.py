"""The case table of demos/ch3_5_poiseuille.py's new parts (Table 3.1's α = 0.05 / 0.01 columns,
Figs. 3.25 and 3.27) in the quick profile: which cases run, their kinds, starts, spans and Δt.
The demo runs on import, so its table functions are taken from its source (ast) and run alone."""

import ast
from functools import cache

import pytest

from conftest import ROOT
from rbc_fem.scene import load_scene

NAMES = ("SCENE", "TABLE_3_1", "NO_TT_TEXT", "FIG_3_27_CA", "DT_CAP", "part_span", "part_dt", "part_cases")


def _table_functions() -> dict:
    tree = ast.parse((ROOT / "demos" / "ch3_5_poiseuille.py").read_text())
    keep = [n for n in tree.body
            if (isinstance(n, ast.FunctionDef) and n.name in NAMES)
            or (isinstance(n, ast.Assign) and any(getattr(t, "id", None) in NAMES for t in n.targets))]
    ns = {"load_scene": cache(load_scene)}   # part_dt loads the scene per call
    exec(compile(ast.Module(body=keep, type_ignores=[]), "ch3_5_poiseuille.py", "exec"), ns)
    assert all(k in ns for k in NAMES), [k for k in NAMES if k not in ns]
    return ns


demo = _table_functions()


def quick(part):
    return {c[0]: c for c in demo["part_cases"]({part}, "quick")}


def test_quick_table31_runs_the_alpha005_column_and_two_alpha001_cases():
    cases = quick("table31")
    assert sorted(cases) == sorted([f"table_alpha0.05_Ca{ca}" for ca in (3.637, 5.456, 7.275, 9.093)]
                                   + ["table_alpha0.01_Ca3.637", "table_alpha0.01_Ca9.093"])
    # Table 3.1's "swinging without TT" (α = 0.05) and the text's (α = 0.01) at Ca = 3.637; TT elsewhere
    assert cases["table_alpha0.05_Ca3.637"][3] == cases["table_alpha0.01_Ca3.637"][3] == "swinging-no-tt"
    assert {cases[f"table_alpha0.05_Ca{ca}"][3] for ca in (5.456, 7.275, 9.093)} == {"tt-period"}
    assert {c[5] for n, c in cases.items() if c[1] == 0.05} == {2.0}   # as slipper_alpha0.05
    spans = {ca: cases[f"table_alpha0.05_Ca{ca}"][4]["quick"] for ca in (3.637, 5.456, 7.275, 9.093)}
    assert spans == {3.637: 0.4, 5.456: 0.2, 7.275: 0.13, 9.093: 0.13}


def test_quick_fig327_runs_seven_shapes_at_constant_steps():
    """Every Ca of Fig. 3.27 but α = 0.05 at 9.093 (it snakes from the 0.5 µm start); Δt ∝ 1/Ca and
    span ∝ 1/Ca above 9.093: 13 000 steps per shape (the quick Δt at 9.093 is 1e-5 s)."""
    cases = quick("fig3_27")
    assert sorted(cases) == sorted(f"shape_alpha{a}_Ca{ca}" for a in (0.0, 0.05) for ca in demo["FIG_3_27_CA"]
                                   if (a, ca) != (0.05, 9.093))
    for name, alpha, ca, kind, spans, offset in cases.values():
        assert kind == "shape" and offset == 0.5
        assert spans["quick"] / demo["part_dt"](ca, "quick") == pytest.approx(13000, rel=1e-3)
