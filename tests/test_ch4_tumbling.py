"""The §4.3 tumbling demo (issue 24 scene 3): its scene's numbers against the dissertation's (cheap,
default tier: the capillary and Reynolds numbers §4.3 quotes, the box, the time step "auto" gives)
and its ``--smoke`` run (every quick case 3 steps, tables, pictures and movie written; heavy tier:
four 3D set-ups take ~1-2 min)."""

import json
from types import SimpleNamespace

import pytest

from conftest import ROOT, run_script

SCENE = "ch4_3_tumbling"
#: §4.3: K (1/s) -> (Re, Ca) as the text quotes them
SECTION_4_3 = {15: (9.8e-5, 0.0155), 20: (1.3066e-4, 0.0207), 25: (1.6333e-4, 0.0259), 30: (1.96e-4, 0.0310)}


def test_ch4_3_scene_gives_the_capillary_and_reynolds_numbers_of_section_4_3():
    """§4.3 quotes Re and Ca for K = 15, 20, 25, 30 1/s: Ca = μKa/G_s (a = 2.8 µm, G_s = (√3/4) k_l)
    matches to the 3 digits given, Re = ρKa²/μ to 0.1 % (the text's 9.8e-5 at K = 15 has two digits:
    9.80e-5 exactly). The box is 20 µm cubed at h = 5/16 µm (dissertation) and 1/2 µm (quick),
    walls in y, level 2, α = 0, the §4.2.2 volume penalty k_V = 5000 N/m² (in the coupling's K), the fluid at rest at t = 0."""
    from rbc_fem.effects import imposed_flow
    from rbc_fem.scene import load_scene

    for K, (re, ca) in SECTION_4_3.items():
        sc = load_scene(SCENE, profile="quick", overrides={"flow": {"shear_rate": K}})
        f, fl, c = imposed_flow(sc), sc["fluid"], sc["cell"]
        a = c["capillary_radius_um"] * 1e-6
        assert f.capillary_number == pytest.approx(ca, abs=5e-5)
        assert fl["rho"] * K * a * a / fl["mu"] == pytest.approx(re, rel=1e-3)
        assert f.wall_speed == pytest.approx(K * 10e-6, rel=1e-12)   # ±U at y = 0, 20 µm
    d = load_scene(SCENE, profile="dissertation")
    assert d["domain"]["size_um"] == [20.0, 20.0, 20.0] and d["domain"]["h_um"] == 0.3125
    assert sc["domain"]["h_um"] == 0.5 and sc["cell"]["level"] == 2 and sc["cell"]["alpha"] == 0.0
    assert sc["cell"]["k_V"] == 5000.0 and sc["cell"]["implicit_terms"] == "all"
    assert sc["flow"]["initial"] == "rest" and sc["cell"]["axis"] == [0.0, 1.0, 0.0]


def test_ch4_3_auto_time_step_is_the_strain_rule_or_the_low_shear_cap():
    """time.dt = "auto" (semi-implicit): Δt = KΔt / K with KΔt = 0.01 unless 400 explicit estimates are
    smaller. For the quick lattice the level-2 cell's cap is 4.419e-4 s (measured by the demo's smoke
    run: the estimate 1.105e-6 s), so K = 25 and 30 take the strain rule (4e-4, 3.33e-4 s) and
    K = 15, 20 the cap."""
    from rbc_fem.cells.network3d import Network3DCell
    from rbc_fem.effects import imposed_flow
    from rbc_fem.ib.stability import auto_time_step
    from rbc_fem.params import FluidParameters
    from rbc_fem.scene import load_scene

    sc = load_scene(SCENE, profile="quick")
    cell = Network3DCell()
    built = cell.build(sc["cell"], {"shape_memory": SimpleNamespace(on=False)})
    got = {}
    for K in (15, 20, 25, 30):
        s = load_scene(SCENE, profile="quick", overrides={"flow": {"shear_rate": K}})
        got[K] = auto_time_step(built.membrane, built.X0, imposed_flow(s), 0.5e-6, 3,
                                FluidParameters(rho=1000.0, mu=1.2e-3), s["numerics"], "semi-implicit", False, 1.0)[0]
    assert got[25] == pytest.approx(4e-4, rel=1e-12) and got[30] == pytest.approx(0.01 / 30, rel=1e-12)
    assert got[15] == pytest.approx(4.419233183464247e-4, rel=1e-6) and got[20] == pytest.approx(got[15], rel=1e-9)


@pytest.mark.heavy
def test_ch4_3_tumbling_smoke(tmp_path):
    """demos/ch4_3_tumbling.py --smoke (serial, ~1.5 min under load): the table with the four quick
    cases, the energy and angle plots, the renders and the GIF, each case's membrane XDMF; after 3
    steps (Kt = 0.12) nothing is classified, the energy starts at the rest shape's (5.0729e-17 J) and
    stays within 1.5e-2 of it, the volume within 1e-3 (measured after the 3 steps at K Δt = 0.04:
    energy +0.92e-2 to +1.17e-2, volume 5.1e-4 to 7.7e-4. The start from rest overshoots at this Δt:
    at K = 25 the energy peaks at +1.09e-2 at Kt = 0.16 and decays to +7.4e-3 by Kt = 0.88, where
    K Δt = 0.02 rises to a +5.9e-3 peak at Kt = 0.8; the half cycles agree to 0.3 %)."""
    run_script((ROOT / "demos" / "ch4_3_tumbling.py").read_text(), tmp_path, timeout=900,
               args=("--smoke", "--out", "smoke"))
    out = tmp_path / "smoke"
    text = (out / "results.md").read_text()
    assert text.count("| 2 | ") == 4 and "(smoke run)" in text
    for name in ("energy.png", "angles.png"):
        assert (out / name).stat().st_size > 0
    assert list(out.glob("half_cycle_L2_*.png")) and list(out.glob("movie_L2_*.gif"))
    got = json.loads((out / "numbers.json").read_text())
    assert sorted(got) == ["L2_K15", "L2_K20", "L2_K25", "L2_K30"]
    for case, a in got.items():
        assert (out / case / "membrane.xdmf").is_file()
        assert a["kind"] == "undetermined" and a["half_cycle_s"] == []
        assert a["E_first"] == pytest.approx(5.072871594e-17, rel=1e-6, abs=0)
        assert abs(a["E_last"] / a["E_first"] - 1) < 1.5e-2, (case, a["E_last"])
        assert 0 < a["volume"] < 1e-3, (case, a["volume"])


def _stored_history(name: str):
    """A stored run's diagnostics rows (tests/data/NAME, numbers) and their §4.3 motion."""
    import csv

    from conftest import ROOT
    from rbc_fem.analysis.motion3d import classify_records_3d

    rows = [{k: float(v) for k, v in r.items()} for r in csv.DictReader(open(ROOT / "tests" / "data" / name))]
    return rows, classify_records_3d(rows)


def test_ch4_3_dissertation_profile_K30_from_its_stored_history():
    """The dissertation profile's level-2 case at K = 30 1/s (h = 5/16 µm, Δt = 2.75e-4 s, k_V = 5000
    in the coupling's K; 2026-12-21, 2057 s CPU): its θ, φ history (every 10 steps,
    tests/data/ch4_3_dissertation_L2_K30.csv) classified again. One whole half cycle, tumbling,
    628-984 ms (10.67 strain units, a rigid disc's Jeffery half cycle is ~10.8), Δθ = -180°, Δφ ≈ 0°:
    the dissertation has tank-treading here (its bracket 25-30 1/s), a difference the results file
    reports. The volume stays within 4.1e-5 (the dissertation's bound 0.4 %)."""
    import math

    rows, m = _stored_history("ch4_3_dissertation_L2_K30.csv")
    assert m.kind == "tumbling" and len(m.half_cycles) == 1
    h = m.half_cycles[0]
    assert (h.t0, h.t1) == pytest.approx((0.6284, 0.9842), abs=2e-4)
    assert 30 * (h.t1 - h.t0) == pytest.approx(10.67, abs=0.01)
    assert math.degrees(h.orientation_shift) == pytest.approx(-180.0, abs=1.0)
    assert abs(math.degrees(h.phase_shift)) < 10.0
    assert max(abs(r["volume_error"]) for r in rows) == pytest.approx(4.05e-5, rel=0.01)
    assert rows[-1]["t_s"] * 30 == pytest.approx(34.0, abs=0.01)


def test_ch4_3_dissertation_profile_k30_tumbles_at_half_the_time_step_too():
    """The dissertation profile's level-2 case at K = 30 1/s again at half its auto Δt (1.375e-4 s,
    KΔt = 0.0041; 2026-12-21, 8242 steps, 2560 s wall on 2 ranks), its stored history classified:
    the same tumbling half cycle as at 2.75e-4 s (628.4–984.2 ms, 10.67 strain units) to 3 ms, so
    the time step is not what keeps K = 30 tumbling where the dissertation tank-treads."""
    import math

    rows, m = _stored_history("ch4_3_dissertation_L2_K30_halfdt.csv")
    assert m.kind == "tumbling" and len(m.half_cycles) == 1
    h = m.half_cycles[0]
    assert (h.t0, h.t1) == pytest.approx((0.6254, 0.9828), abs=2e-4)
    assert (h.t0, h.t1) == pytest.approx((0.6284, 0.9842), abs=3.5e-3)  # the auto Δt's half cycle
    assert math.degrees(h.orientation_shift) == pytest.approx(-180.0, abs=1.0)
    assert abs(math.degrees(h.phase_shift)) < 10.0
    assert max(abs(r["volume_error"]) for r in rows) < 4.6e-5
    assert rows[-1]["t_s"] * 30 == pytest.approx(34.0, abs=0.01)


@pytest.mark.parametrize("K, window, strain", [(35, (0.2395, 0.6581), 14.65), (40, (0.2098, 0.5608), 14.04)])
def test_ch4_3_dissertation_profile_tank_treads_above_30_from_its_stored_histories(K, window, strain):
    """The dissertation profile's level-2 cases at K = 35 and 40 1/s (h = 5/16 µm, the auto Δt
    2.75e-4 / 2.5e-4 s, k_V = 5000 in K; 2026-12-21, 1745 / 1718 s CPU), their stored histories
    classified again: one whole tank-treading half cycle each (Δθ ≈ 0, Δφ = 180°), so with K = 30
    tumbling the level-2 transition lies between 30 and 35 1/s (the dissertation: between 25 and
    30). The volume within 4e-5."""
    import math

    rows, m = _stored_history(f"ch4_3_dissertation_L2_K{K}.csv")
    assert m.kind == "tank-treading" and len(m.half_cycles) == 1
    h = m.half_cycles[0]
    assert (h.t0, h.t1) == pytest.approx(window, abs=2e-4)
    assert K * (h.t1 - h.t0) == pytest.approx(strain, abs=0.01)
    assert abs(math.degrees(h.orientation_shift)) < 10.0
    assert abs(math.degrees(h.phase_shift)) == pytest.approx(180.0, abs=1.0)
    assert max(abs(r["volume_error"]) for r in rows) < 4e-5
    assert rows[-1]["t_s"] * K == pytest.approx(34.0, abs=0.01)
