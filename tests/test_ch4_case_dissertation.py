"""The Chapter 4 demos' ``--case TAG`` switch (issue 24: one case of a section at the dissertation
profile): an unknown tag stops the demo before anything is built, naming the tag and listing the
profile's tags; a known one runs that case only. Heavy tier (each demo's imports and scene
checks take seconds; the smoke run of one go-and-stop case about a minute). Also the §4.2.3
cases run at the dissertation profile: their recorded numbers against their stored shapes (< 1 s)."""

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from conftest import ROOT, run_script

#: demo -> (an unknown tag, tags the dissertation profile must accept)
DEMOS = {
    "ch4_4_duct_poiseuille.py": ("H10_g3e-07_a0", ("H10_g1e-07_a0", "H20_g1e-06_a0.1", "H10_g1e-07_a0_tilt45")),
    "ch4_2_2_tank_treading.py": ("L2_Ca1.2", ("L2_Ca0.1", "L2_Ca1.1", "L4_Ca2.8")),
    "ch4_2_3_go_and_stop.py": ("alpha0.5", ("alpha0", "alpha0.3", "alpha1")),
    "ch4_3_tumbling.py": ("L2_K35", ("L2_K15", "L2_K30", "L3_K10", "L4_K30")),
    "ch4_5_constriction.py": ("alpha0.5", ("alpha0", "alpha0.3")),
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


# The §4.2.3 cases run at the dissertation profile (docs/results/ch4_2_3_go_and_stop.md): the
# demo's numbers (its numbers.json) and each case's membrane at t = 0, at the stop and at the end
# (tests/data/ch4_2_3_dissertation_<tag>.npz, 17 KB each), so that the recorded numbers are checked
# against the stored shapes without rerunning the 26-minute case.
GS_DATA = ROOT / "tests" / "data"
GS_TAGS = sorted(p.stem.rsplit("_", 1)[1] for p in GS_DATA.glob("ch4_2_3_dissertation_alpha*.npz"))
A_UM = 2.8  # the capillary radius a (µm)


def _short_axis_place(X, tri, marked):
    """(ρ, z, n): the marked node's distance from the short principal axis n and its height along it."""
    from rbc_fem.analysis.cell3d import node_areas, principal_axes

    n = principal_axes(X, tri)[2][:, 2]
    w = node_areas(X, tri)
    p = X[marked] - w @ X / w.sum()
    z = float(p @ n)
    return float(np.linalg.norm(p - z * n)), z, n


@pytest.mark.heavy
@pytest.mark.parametrize("tag", GS_TAGS)
def test_go_and_stop_dissertation_numbers_from_the_stored_shapes(tag):
    """The recorded d_dimple at the stop and at the end, L/a and B/a, the axis and material turns
    after the stop, recomputed from the stored membranes (the Kabsch turn by scipy's
    ``Rotation.align_vectors``, not the demo's SVD), and §4.2.3's outcome: back at a dimple
    (d_dimple < half an edge) with memory, more than two edges away without."""
    from scipy.spatial.transform import Rotation

    from rbc_fem.analysis.cell3d import node_areas, principal_axes

    rec = json.loads((GS_DATA / "ch4_2_3_dissertation.json").read_text())[tag]
    s = np.load(GS_DATA / f"ch4_2_3_dissertation_{tag}.npz")
    tri, marked = s["tri"].astype(np.int64), int(s["marked"])
    rho0, z0, _ = _short_axis_place(s["X0"], tri, marked)
    assert rho0 < 1e-8 and abs(abs(z0) - 0.49e-6) < 0.01e-6   # in its dimple at t = 0
    got = {}
    for when in ("stop", "end"):
        X = s[f"X_{when}"]
        rho, z, got[f"n_{when}"] = _short_axis_place(X, tri, marked)
        got[f"dd_{when}"] = math.hypot(rho, abs(z) - abs(z0)) * 1e6
        ext = np.ptp((X - X.mean(axis=0)) @ principal_axes(X, tri)[2], axis=0) * 1e6
        got[f"L_{when}"], got[f"B_{when}"] = ext[0], ext[2]
    assert got["dd_stop"] == pytest.approx(rec["dd_stop"], rel=1e-9)
    assert got["dd_end"] == pytest.approx(rec["dd_end"], rel=1e-9, abs=1e-9)
    assert s["d_dimple_um"][s["i_stop"]] == pytest.approx(rec["dd_stop"], rel=1e-9)
    assert s["d_dimple_um"][-1] == pytest.approx(rec["dd_end"], rel=1e-9, abs=1e-9)
    for k in ("L_stop", "B_stop", "L_end", "B_end"):   # the demo's come from the run's diagnostics rows
        assert got[k] == pytest.approx(rec[k], rel=1e-6), k
    axis = math.degrees(math.acos(min(1.0, abs(float(got["n_stop"] @ got["n_end"])))))
    assert axis == pytest.approx(min(rec["turn_axis_deg"], 180.0 - rec["turn_axis_deg"]), abs=1e-6)
    w = node_areas(s["X_stop"], tri)
    P = s["X_stop"] - w @ s["X_stop"] / w.sum()
    Q = s["X_end"] - w @ s["X_end"] / w.sum()
    turn = math.degrees(Rotation.align_vectors(Q, P, weights=w)[0].magnitude())
    assert turn == pytest.approx(rec["turn_material_deg"], abs=1e-4)
    X0 = s["X0"]
    edge = float(np.mean(np.linalg.norm(X0[tri] - X0[np.roll(tri, 1, axis=1)], axis=2))) * 1e6
    t, dd = s["t"], s["d_dimple_um"]
    back = np.flatnonzero((np.arange(t.size) > s["i_stop"]) & (dd < 0.5 * edge))
    if tag == "alpha0":
        assert rec["dd_end"] > 2 * edge and back.size == 0 and math.isnan(rec["t_back"])
    else:
        assert rec["dd_end"] < 0.5 * edge and rec["dd_stop"] > 2 * edge
        assert t[back[0]] - t[s["i_stop"]] == pytest.approx(rec["t_back"], rel=1e-12)
