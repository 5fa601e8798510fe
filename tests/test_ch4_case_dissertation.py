"""The Chapter 4 demos' ``--case TAG`` switch (issue 24: one case of a section at the dissertation
profile): an unknown tag stops the demo before anything is built, naming the tag and listing the
profile's tags; a known one runs that case only. Heavy tier (each demo's imports and scene
checks take seconds; the smoke run of one go-and-stop case about a minute)."""

import json
import os
import subprocess
import sys

import pytest

from conftest import ROOT, run_script

#: demo -> (an unknown tag, tags the dissertation profile must accept)
DEMOS = {
    "ch4_4_duct_poiseuille.py": ("H10_g3e-07_a0", ("H10_g1e-07_a0", "H20_g1e-06_a0.1", "H10_g1e-07_a0_tilt45")),
    "ch4_2_2_tank_treading.py": ("L2_Ca1.2", ("L2_Ca0.1", "L2_Ca1.1", "L4_Ca2.8")),
    "ch4_2_3_go_and_stop.py": ("alpha0.5", ("alpha0", "alpha0.3", "alpha1")),
}


@pytest.mark.heavy
@pytest.mark.parametrize("demo", sorted(DEMOS))
def test_unknown_case_is_refused_with_the_accepted_tags(demo, tmp_path):
    bad, good = DEMOS[demo]
    res = subprocess.run([sys.executable, str(ROOT / "demos" / demo), "--profile", "dissertation", "--case", bad,
                          "--out", str(tmp_path / "out")], capture_output=True, text=True, timeout=300, cwd=tmp_path,
                         env=dict(os.environ, PYTHONPATH=str(ROOT)))
    assert res.returncode != 0
    last = res.stderr.strip().splitlines()[-1]
    assert last.startswith(f"--case {bad}: not a case of") and "accepted: " in last, res.stderr[-2000:]
    accepted = last.split("accepted: ", 1)[1].split(", ")
    assert set(good) <= set(accepted) and bad not in accepted
    assert not (tmp_path / "out" / "results.md").exists()


@pytest.mark.heavy
def test_go_and_stop_case_runs_that_case_only(tmp_path):
    """``--smoke --case alpha1``: one case's three legs, its table row and numbers only."""
    run_script((ROOT / "demos" / "ch4_2_3_go_and_stop.py").read_text(), tmp_path, timeout=900,
               args=("--smoke", "--case", "alpha1", "--out", "smoke"))
    out = tmp_path / "smoke"
    assert sorted(json.loads((out / "numbers.json").read_text())) == ["alpha1"]
    assert sorted(p.name for p in out.iterdir() if p.is_dir()) == ["alpha1_go", "alpha1_recover", "alpha1_rest"]
    assert (out / "results.md").read_text().count("| 1 (4.9) |") == 1
