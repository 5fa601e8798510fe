"""The case table of demos/ch3_dissertation_grid.py: every case's overrides load as a scene on the
dissertation's grid (h = 1/8 µm, N = 76, 80 µm long; 100 µm for §3.1.1), and the cases that claim
the quick profile's Δt and span have them: §3.2's rule of demos/ch3_2_motions.py (Δt = min(1e-5 s,
0.02/γ̇), span = factor × 40 ms × 500/γ̇) and the go-and-stop legs recorded in
docs/results/ch3_1_go_and_stop.md (t_stop, the relaxation leg, α, Ca, the width, Δt per leg)."""

import importlib.util
import re

import pytest

from conftest import ROOT
from rbc_fem.scene import load_scene

spec = importlib.util.spec_from_file_location("ch3_dissertation_grid", ROOT / "demos" / "ch3_dissertation_grid.py")
grid = importlib.util.module_from_spec(spec)
spec.loader.exec_module(grid)

#: demos/ch3_2_motions.py's span factors (on 40 ms × 500/γ̇) of the cases run here
SPAN_3_2 = {"s3.2_a_Ca0.455": 1.25, "s3.2_a_Ca9.093": 1.3, "s3.2_a_Ca90.93": 1.4,
            "s3.2_b_alpha0.05": 2.2, "s3.2_b_alpha0.1": 2.6}


def scenes(name):
    scene, o, _ = grid.CASES[name]
    legs = o.legs() if isinstance(o, grid.GoAndStop) else (o,)
    return [load_scene(scene, profile="dissertation", overrides=leg) for leg in legs]


@pytest.mark.parametrize("name", sorted(grid.CASES))
def test_case_is_on_the_dissertation_grid(name):
    for sc in scenes(name):
        assert sc["domain"]["h_um"] == 0.125
        assert sc["domain"]["size_um"][0] == (100.0 if name.startswith("s3.1.1") else 80.0)
        assert sc["cell"]["n_particles"] == 76


@pytest.mark.parametrize("name", sorted(SPAN_3_2))
def test_section_3_2_cases_keep_the_quick_step_and_span(name):
    (sc,) = scenes(name)
    gamma = sc["flow"]["shear_rate"]
    dt = min(1e-5, 0.02 / gamma)
    if name.startswith("s3.2_b"):
        dt = 2e-5      # the narrow-channel α cases were run at the quick profile's 2e-5 s comparison step
    assert sc["time"]["dt"] == pytest.approx(dt, rel=1e-12)
    assert sc["time"]["t_end"] == pytest.approx(SPAN_3_2[name] * 0.04 * 500.0 / gamma, rel=1e-12)


def quick_go_and_stop():
    """case -> (α, Ca, width, t_stop ms, relaxation ms, Δt go, Δt rest) from the recorded quick run."""
    text = (ROOT / "docs" / "results" / "ch3_1_go_and_stop.md").read_text()
    dts = dict((n, (float(a), float(b))) for n, a, b in re.findall(r"([ABC]): ([\d.e+-]+) / ([\d.e+-]+) s", text))
    out = {}
    for row in text.splitlines():
        cells = [c.strip() for c in row.strip("|").split("|")]
        if len(cells) > 6 and cells[0] in "ABC" and len(cells[0]) == 1:
            out[cells[0]] = (float(cells[1]), float(cells[2]), float(cells[3].split("×")[1]),
                             float(cells[4].split()[0]), float(cells[5]), *dts[cells[0]])
    return out


@pytest.mark.parametrize("name", [n for n, c in grid.CASES.items() if isinstance(c[1], grid.GoAndStop)])
def test_go_and_stop_cases_keep_the_quick_legs(name):
    alpha, ca, width, t_stop_ms, relax_ms, dt_go, dt_rest = quick_go_and_stop()[name.split("_")[1]]
    go, rest = scenes(name)
    assert go["cell"]["alpha"] == rest["cell"]["alpha"] == alpha
    assert go["flow"]["capillary_number"] == ca and rest["flow"]["capillary_number"] == 0.0
    assert go["domain"]["size_um"][1] == width
    assert go["time"]["t_end"] * 1e3 == pytest.approx(t_stop_ms, rel=1e-3)
    assert (rest["time"]["t_end"] - go["time"]["t_end"]) * 1e3 == pytest.approx(relax_ms, rel=1e-3)
    assert rest["time"]["dt"] == pytest.approx(dt_rest, rel=1e-3)
    if go["time"]["dt"] == "auto":    # γ̇Δt = 0.01 at the Ca's shear rate: 1.43e-6 s in case A
        assert 0.01 * 9.0934e-4 / ca == pytest.approx(dt_go, rel=3e-3)
    else:
        assert go["time"]["dt"] == pytest.approx(dt_go, rel=1e-3)
