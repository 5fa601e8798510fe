"""The §4.4 duct demo (issue 24 scene 4): the scene's gradient mapping against the text's Reynolds
and capillary numbers and the demo's shape classifier on constructed shapes (cheap, default
tier), and its ``--smoke`` run (every case 3 steps at h = 1 µm: tables, pictures, XDMF; heavy
tier: each 3D case's set-up with the tabulated mobility takes ~30 s CPU)."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from conftest import ROOT, run_script

DEMO = ROOT / "demos" / "ch4_4_duct_poiseuille.py"
#: §4.4's Reynolds numbers Re = ρ H U_max / μ, per H (µm), for the gradients 1, 2.5, 5, 7.5, 10 × 1e-7
TEXT_RE = {20: (0.0409, 0.1023, 0.2046, 0.3068, 0.4092), 15: (0.0220, 0.0549, 0.1098, 0.1647, 0.2196),
           10: (0.0079, 0.0198, 0.0395, 0.0593, 0.0791)}
#: its capillary numbers Ca = μ U_ave / G_s (the text's U_ave is U_max / 2)
TEXT_CA = {20: (0.4536, 1.1339, 2.2679, 3.4018, 4.5358), 15: (0.3246, 0.8114, 1.6229, 2.4343, 3.2458),
           10: (0.1753, 0.4382, 0.8764, 1.3146, 1.7527)}


def classifier():
    """The demo's 'Classifying the shape' cell, executed on its own (the demo runs at import)."""
    src = DEMO.read_text()
    ns = {"np": np, "math": math}
    exec(compile(src[src.index("# ## Classifying the shape"):src.index("# ## One case")], str(DEMO), "exec"), ns)
    return ns


def test_duct_scene_maps_the_texts_gradients_to_its_reynolds_and_capillary_numbers():
    """G = 1e12 × the text's "N per unit volume" (Pa/m) gives, through the duct series' centre speed,
    every one of the 15 quoted Re to 0.3 % and every quoted Ca = μ u_max / (2 G_s) to 0.3 %; the base
    scene is the duct 20 × 10 × 40 µm (periodic in z only) at 1e5 Pa/m, level 2, α = 0, vertical,
    from rest, k_V = 5000 N/m² in the coupling's K at Δt = 1e-4 s."""
    from rbc_fem.effects import imposed_flow
    from rbc_fem.scene import load_scene

    G_s = math.sqrt(3) / 4 * 7.5e-6
    for H, res in TEXT_RE.items():
        for i, g in enumerate((1e-7, 2.5e-7, 5e-7, 7.5e-7, 1e-6)):
            sc = load_scene("ch4_4_duct_poiseuille", overrides={"domain": {"size_um": [20.0, float(H), 40.0]},
                                                                "flow": {"pressure_gradient": g * 1e12},
                                                                "cell": {"center_um": [10.0, H / 2, 20.0]}})
            f = imposed_flow(sc)
            re = 1000.0 * H * 1e-6 * f.u_max / 1.2e-3
            assert re == pytest.approx(res[i], rel=3e-3), (H, g, re)
            assert 1.2e-3 * f.u_max / (2 * G_s) == pytest.approx(TEXT_CA[H][i], rel=3e-3), (H, g)
    base = load_scene("ch4_4_duct_poiseuille")
    assert base.profile == "quick" and base["domain"]["h_um"] == 0.5 and base["domain"]["geometry"] == "duct"
    assert base["domain"]["size_um"] == [20.0, 10.0, 40.0] and base["flow"]["pressure_gradient"] == 1e5
    c = base["cell"]
    assert c["level"] == 2 and c["alpha"] == 0.0 and c["axis"] == [0.0, 0.0, 1.0] and c["k_V"] == 5000.0
    assert base["flow"]["initial"] == "rest" and base["time"]["dt"] == 1e-4 and c["implicit_terms"] == "all"
    assert load_scene("ch4_4_duct_poiseuille", profile="dissertation")["domain"]["h_um"] == 0.3125


def test_shape_classifier_on_constructed_shapes():
    """The level-2 rest shape (axis along z) is a symmetric disc (mirror distance s = 0.035 µm and
    volume asymmetry A = 0.008 from its node layout); bent alike across x and y a parachute (depths
    1.6 µm), across y only a 2D parachute, bent about an off-centre line a slipper (s_xz = 1.10 µm,
    A_xz = 0.59); a disc shifted 0.3 µm off the axis a slipper."""
    from rbc_fem.membrane.network3d import Network3DParameters
    from rbc_fem.membrane.rest_shape3d import get_rest_shape_3d

    rest = get_rest_shape_3d(2, Network3DParameters())
    X = rest.X * 1e6
    ns = classifier()
    got = ns["self_check"](X, rest.triangles)
    assert {k: v[0] for k, v in got.items()} == {k: k for k in got}
    disc = got["disc"][1]
    assert disc["A_yz"] == pytest.approx(0.00837, abs=2e-4) and disc["L_z"] == pytest.approx(2.4429, abs=1e-3)
    assert disc["s_yz"] == pytest.approx(0.0351, abs=1e-3) and disc["s_xz"] == pytest.approx(0.0351, abs=1e-3)
    assert disc["L_x"] == pytest.approx(8.0136, abs=1e-3) and abs(disc["D_x"]) < 1e-12
    assert got["parachute"][1]["D_x"] == pytest.approx(0.1 * (8.0136 / 2) ** 2, rel=1e-3)
    assert got["slipper"][1]["A_xz"] == pytest.approx(0.591, abs=0.01)
    assert got["slipper"][1]["s_xz"] == pytest.approx(1.103, abs=0.01) and got["slipper"][1]["s_yz"] < 0.05
    m = ns["shape_measures"](X - X.mean(axis=0) + np.array([10.0, 5.3, 20.0]), rest.triangles, 10.0)
    assert m["d_y"] == pytest.approx(0.3, abs=1e-12) and ns["classify"](m) == "slipper"


@pytest.mark.heavy
def test_ch4_4_duct_poiseuille_smoke(tmp_path):
    """demos/ch4_4_duct_poiseuille.py --smoke (serial, 2-12 min under load): the table with every
    quick case, the mapping table, the pictures and the tilted case's movie, each case's membrane
    XDMF; after 3 steps the vertical cells are still the rest disc (L_z = thickness), the tilted one
    reads as a slipper (its initial asymmetry about the height's mid-plane), the classifier's
    self-check holds."""
    run_script(DEMO.read_text(), tmp_path, timeout=1500, args=("--smoke", "--out", "smoke"))
    out = tmp_path / "smoke"
    text = (out / "results.md").read_text()
    for row in ("| 10 | 1e-07 | 1e+05 | 0 | 0 |", "| 10 | 1e-06 | 1e+06 | 0 | 0 |", "| 10 | 1e-07 | 1e+05 | 0.1 | 0 |",
                "| 10 | 1e-07 | 1e+05 | 0 | 45 |", "| 20 | 1e-07 | 1e+05 | 0 | 0 |"):
        assert row in text, row
    assert "(smoke run)" in text and "Ca of the true mean" in text
    assert (out / "shapes.png").stat().st_size > 0 and (out / "H10_g1e-07_a0_tilt45.gif").stat().st_size > 0
    got = json.loads((out / "numbers.json").read_text())
    assert got["self_check"] == {k: k for k in ("disc", "parachute", "2D parachute", "slipper")}
    assert got["mapping"]["worst_re"] < 3e-3 and got["mapping"]["worst_ca"] < 3e-3
    cases = sorted(k for k in got if k.startswith("H"))
    assert cases == ["H10_g1e-06_a0", "H10_g1e-07_a0", "H10_g1e-07_a0.1", "H10_g1e-07_a0_tilt45", "H20_g1e-07_a0"]
    for case in cases:
        a = got[case]
        assert Path(out / case / "membrane.xdmf").is_file()
        assert 0 < a["volume"] < 2e-3, (case, a["volume"])
        if "tilt" in case:
            assert a["s_initial"] > 1.0 and a["shape"] == "slipper"
        else:
            assert a["s_initial"] < 0.05 and a["L_z_initial"] == pytest.approx(2.443, abs=0.01)
            assert a["shape"] == "disc"
