"""The cell-model registry (rbc_fem.cells): per-model scene keys, checks, and a second model that
plugs in without a change to the simulation, the guard or the summary."""

import json

import numpy as np
import pytest

from rbc_fem.cells import CELL_MODELS, cell_model, cell_schema, register
from rbc_fem.cells.ring2d import Ring2DCell
from rbc_fem.membrane.base import Membrane
from rbc_fem.scene import SceneError, SceneWarning, validate


def doc(**cell):
    return {"domain": {"size_um": [12.0, 8.0], "h_um": 0.5}, "flow": {"kind": "shear", "shear_rate": 500.0},
            "cell": {"center_um": [6.0, 4.0], **cell}, "time": {"dt": 2e-5, "t_end": 1.0},
            "output": {"every": 1, "plots": False, "xdmf": False}}


def test_the_ring_entry_owns_its_keys_and_the_coupling_keys_are_shared():
    spec = cell_schema("ring2d")
    assert list(spec)[:2] == ["model", "swelling_ratio"] and "coupling" in spec and "implicit_solve" in spec
    sc = validate(doc(), "s")
    assert sc["cell"]["model"] == "ring2d" and sc["cell"]["n_particles"] == 76
    with pytest.raises(SceneError, match=r"cell\.model = 'ring3d' is not accepted \(did you mean 'ring2d'\?\)"):
        validate(doc(model="ring3d"), "s")
    with pytest.raises(SceneError, match=r"unknown key 'cell.k_V'"):
        validate(doc(k_V=50.0), "s")  # a key of another model is not one of the ring's
    with pytest.raises(ValueError, match="accepted: 'network3d', 'ring2d'|accepted: 'ring2d', 'network3d'"):
        cell_model("nope")


def test_the_ring_satisfies_the_membrane_interface():
    sc = validate(doc(), "s")
    from rbc_fem.effects import plan_effects

    built = cell_model("ring2d").build(sc["cell"], plan_effects(sc))
    m = built.membrane
    assert isinstance(m, Membrane) and m.dim == 2 and m.n_nodes == 76 and m.cells.shape == (76, 2)
    inv = m.invariants(built.X0)
    assert inv == {"area": m.area(built.X0), "perimeter": m.perimeter(built.X0)}
    # B = k_b l0 / 4 gives the capillary time of the scene module (Ca/γ̇ = 9.1e-4 s, §3.2)
    assert cell_model("ring2d").capillary_time(sc["cell"], 1.2e-3) == pytest.approx(9.106e-4, rel=1e-3)
    assert m.bending_modulus == pytest.approx(5e-10 * 2 * 2.8e-6 * np.sin(np.pi / 76) / 4, rel=1e-14, abs=0)


@pytest.mark.parametrize("cell, match", [
    ({"initial_shape": "circle", "radius_um": 2.8, "center_um": [6.0, 2.0]}, "initial circle crosses a wall"),
    ({"n_particles": 8, "radius_um": 6.0}, r"particle spacing .* the immersed boundary needs at most 4 h"),
    ({"center_um": [6.0, 9.0]}, "lies outside the domain"),
    ({"marked": 80}, r"cell.marked = 80"),
])
def test_a_cell_that_does_not_fit_is_refused_before_anything_is_built(cell, match):
    with pytest.raises(SceneError, match=match):
        validate(doc(**cell), "s")


def test_a_coarse_membrane_is_warned_about():
    with pytest.warns(SceneWarning, match="fluid may leak"):
        validate(doc(n_particles=16), "s")  # spacing 1.09 µm = 2.2 h


def test_a_rest_shape_across_a_wall_or_in_an_obstacle_is_refused_when_placed():
    from rbc_fem.simulation import Simulation

    with pytest.raises(SceneError, match=r"spans y ∈ \[.*beyond the walls"):
        Simulation(validate(doc(center_um=[6.0, 1.5], angle_deg=90.0), "s"))
    d = doc()
    d["obstacles"] = [{"kind": "disc", "center_um": [8.0, 4.0], "radius_um": 1.0}]
    with pytest.raises(SceneError, match="nodes lie inside obstacle 'obstacle0'"):
        Simulation(validate(d, "s"))


class _AreaOnlyRing(Ring2DCell):
    """A second model for the test: the ring under another name, with a key of its own and only its
    area bounded by the guard."""

    name = "area_ring"
    guard_invariants = {"area": "area_tolerance"}
    schema = {**Ring2DCell.schema, "label": ((str,), "x", None, "a string")}


@pytest.fixture
def area_ring():
    register(_AreaOnlyRing())
    yield
    del CELL_MODELS["area_ring"]


def test_a_second_model_plugs_in_without_touching_the_simulation(area_ring, tmp_path):
    from rbc_fem.run import run_scene

    sc = validate(doc(model="area_ring", label="y"), "s")
    assert sc["cell"]["label"] == "y"
    with pytest.raises(SceneError, match="unknown key 'cell.label'"):
        validate(doc(label="y"), "s")  # the ring has no such key
    s = run_scene(sc, tmp_path / "o", steps=3, progress=False, log=lambda *a: None)
    assert s["status"] == "completed" and s["cell"]["max_area_error"] < 1e-4
    # its guard bounds the area only: a perimeter tolerance of 0 stops the ring but not this model
    tight = {"guard": {"perimeter_tolerance": 1e-12}}
    s2 = run_scene(validate({**doc(model="area_ring"), **tight}, "s"), tmp_path / "a", steps=3, progress=False,
                   log=lambda *a: None)
    s3 = run_scene(validate({**doc(), **tight}, "s"), tmp_path / "b", steps=3, progress=False, log=lambda *a: None)
    assert s2["status"] == "completed"
    assert s3["status"] == "stopped by guard" and s3["guard"]["check"] == "perimeter"
    json.dumps(s)


def doc3d(**cell):
    return {"domain": {"kind": "box", "size_um": [12.0, 8.0, 12.0], "h_um": 0.5},
            "flow": {"kind": "shear", "capillary_number": 0.5},
            "cell": {"model": "network3d", "axis": [0.0, 1.0, 0.0], **cell}, "time": {"dt": 1e-5, "t_end": 1.0}}


def test_the_3d_network_is_the_second_bundled_model():
    """Its own keys and checks, and the capillary number of §4.2.2, Ca = μ K a / G_s, G_s = (√3/4) k_l."""
    from rbc_fem.effects import imposed_flow, plan_effects

    sc = validate(doc3d(), "s")
    assert sc["cell"]["level"] == 2 and sc["cell"]["center_um"] == [6.0, 4.0, 6.0]
    flow = imposed_flow(sc)
    G_s = 3**0.5 / 4 * 7.5e-6
    assert flow.shear_rate == pytest.approx(0.5 * G_s / (1.2e-3 * 2.8e-6), rel=1e-14)  # K = 483 1/s
    eff = plan_effects(sc)
    assert not eff["shape_memory"].on and "area_penalty" not in eff
    assert plan_effects(validate(doc3d(alpha=0.3), "s"))["shape_memory"].on
    with pytest.raises(SceneError, match="needs domain.kind = 'box'"):
        validate({**doc3d(), "domain": {"size_um": [12.0, 8.0], "h_um": 0.5}}, "s")
    with pytest.raises(SceneError, match=r"cell.level = 1: the node spacing .* at most 4 h"):
        validate({**doc3d(level=1), "domain": {"kind": "box", "size_um": [12.0, 8.0, 12.0], "h_um": 0.25}}, "s")
    with pytest.raises(SceneError, match=r"cell.marked = 194"):
        validate(doc3d(marked=194), "s")
    with pytest.raises(SceneError, match=r"unknown key 'cell.n_particles'"):
        validate(doc3d(n_particles=76), "s")  # a ring's key


def test_the_3d_network_runs_through_the_same_simulation_guard_and_outputs(tmp_path):
    """The second model needs no branch above it: a level-2 cell in a 3D shear box runs with the
    explicit coupling, the guard bounding its volume and area, the 3D history in the CSV and the
    triangles in the membrane XDMF."""
    import csv

    from rbc_fem.io.membrane_xdmf import read_membrane
    from rbc_fem.run import run_scene

    d = doc3d(coupling="explicit")
    d["flow"] = {"kind": "shear", "shear_rate": 500.0}
    d["time"] = {"dt": 1e-8, "t_end": 1.0}
    d["output"] = {"every": 1, "plots": False, "xdmf": "membrane"}
    s = run_scene(validate(d, "c3d"), tmp_path / "o", steps=3, progress=False, log=lambda *a: None)
    assert s["status"] == "completed" and s["cell"]["coupling"] == "ExplicitIB"
    assert s["cell"]["max_volume_error"] < 1e-6 and s["cell"]["max_area_error"] < 1e-6
    rows = list(csv.DictReader(open(tmp_path / "o" / "diagnostics.csv")))
    assert len(rows) == 4 and {"volume_error", "taylor_deformation", "E_bend", "marked_body_z_um"} <= set(rows[0])
    # the rest shape's symmetry axis on y: its thickness B along the walls' normal, D_A = L across
    assert float(rows[0]["B_um"]) < 3.0 < 7.0 < float(rows[0]["L_um"])
    h = read_membrane(tmp_path / "o" / "membrane.xdmf")
    assert h.X.shape == (4, 194, 3)


def test_scene_obstacles_of_every_kind_and_the_domain_origin():
    """Cylinders and the constriction (4.4) in scenes: built by the obstacle geometry's own
    factory (its parameter checks), the constriction only where it fills the domain's box."""
    from rbc_fem.simulation import Simulation

    box3 = {"kind": "box", "size_um": [4.0, 4.0, 4.0], "h_um": 0.5}
    cyl = validate({"domain": box3, "obstacles": [{"kind": "cylinder", "center_um": [2.0, 2.0, 0.0],
                                                   "radius_um": 0.75, "axis": 2}],
                    "time": {"dt": 1e-6, "t_end": 1e-5}}, "s")
    assert cyl["obstacles"][0]["axis"] == 2
    con = {"domain": {"kind": "rectangle", "size_um": [50.0, 10.0], "origin_um": [0.0, -5.0], "h_um": 0.5},
           "obstacles": [{"kind": "constriction"}], "time": {"dt": 1e-6, "t_end": 1e-5}}
    sim = Simulation(validate(con, "s"))
    assert list(sim.domain.lower * 1e6) == [0.0, -5.0] and sim.constraints is not None
    assert sim.constraints.obstacles[0].name == "obstacle0"
    with pytest.raises(SceneError, match=r"obstacles\[0\] \(kind 'constriction'\) fills the box \[0.0, -5.0\]"):
        validate({**con, "domain": {"kind": "rectangle", "size_um": [50.0, 10.0], "h_um": 0.5}}, "s")
    with pytest.raises(SceneError, match=r"obstacles\[0\] \(kind 'cylinder'\): .*radius_um.*is required"):
        validate({"domain": box3, "obstacles": [{"kind": "cylinder", "center_um": [2.0, 2.0, 0.0]}],
                  "time": {"dt": 1e-6, "t_end": 1e-5}}, "s")
    with pytest.raises(SceneError, match=r"obstacles\[0\] \(kind 'disc'\): dim = 3: a disc obstacle exists in 2D"):
        validate({"domain": box3, "obstacles": [{"kind": "disc", "center_um": [2.0, 2.0, 2.0], "radius_um": 1.0}],
                  "time": {"dt": 1e-6, "t_end": 1e-5}}, "s")
