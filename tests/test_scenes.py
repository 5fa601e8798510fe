"""Scene files: profiles, flow specifications, the capillary-number mapping, effects (runs: test_run.py)."""

import numpy as np
import pytest

from rbc_fem.effects import imposed_flow, plan_effects
from rbc_fem.scene import SceneError, capillary_time, load_scene, validate

BASE = {"domain": {"size_um": [8.0, 4.0], "h_um": 0.5}, "time": {"dt": 1e-6, "t_end": 1e-5}}


def scene(**sections):
    doc = {k: dict(v) for k, v in BASE.items()}
    for k, v in sections.items():
        doc[k] = {**doc.get(k, {}), **v} if isinstance(v, dict) else v
    return validate(doc, "test")


# -- the capillary number (§3.2, §3.5) -----------------------------------------------------------

def test_capillary_mapping_reproduces_the_dissertation():
    tc = capillary_time(1.2e-3, 2.8e-6, 5e-10, 76)
    assert tc == pytest.approx(9.1e-4, rel=2e-3)
    cell = {"center_um": [4.0, 2.0]}
    sh = imposed_flow(scene(flow={"kind": "shear", "capillary_number": 0.455}, cell=cell))
    assert sh.shear_rate == pytest.approx(500.0, rel=2e-3)          # §3.2: Ca = 0.455 at 500 1/s
    assert sh.wall_speed == pytest.approx(sh.shear_rate * 4e-6 / 2)
    doc = {**BASE, "domain": {"size_um": [20.0, 10.0], "h_um": 0.5}}
    po = imposed_flow(validate({**doc, "flow": {"kind": "poiseuille", "capillary_number": 9.093},
                                "cell": {"center_um": [10.0, 5.0]}}, "p"))
    assert po.u_max == pytest.approx(0.025, rel=2e-3)                 # §3.5: 2.5 cm/s in 10 µm
    back = imposed_flow(validate({**doc, "flow": {"kind": "poiseuille", "u_max": 0.025},
                                  "cell": {"center_um": [10.0, 5.0]}}, "p"))
    assert back.capillary_number == pytest.approx(9.093, rel=2e-3)
    g = imposed_flow(validate({**doc, "flow": {"kind": "poiseuille", "pressure_gradient": back.pressure_gradient}}, "p"))
    assert g.u_max == pytest.approx(0.025, rel=1e-12)
    assert g.pressure_gradient == pytest.approx(8 * 1.2e-3 * 0.025 / 1e-10, rel=1e-12)
    w = imposed_flow(scene(flow={"kind": "shear", "wall_speed": 0.01}))
    assert w.shear_rate == pytest.approx(2 * 0.01 / 4e-6, rel=1e-12)


@pytest.mark.parametrize("sections,match", [
    ({"flow": {"kind": "shear", "shear_rate": 1.0, "wall_speed": 1.0}},
     r"flow.kind = 'shear' needs exactly one of flow.shear_rate, flow.wall_speed, flow.capillary_number; "
     r"got \['shear_rate', 'wall_speed'\]"),
    ({"flow": {"kind": "poiseuille"}}, r"needs exactly one of flow.u_max, flow.pressure_gradient"),
    ({"flow": {"kind": "shear", "capillary_number": 1.0}}, r"flow.capillary_number = 1.0 needs a \[cell\]"),
    ({"flow": {"kind": "rest", "u_max": 1.0}}, r"flow.u_max = 1.0 does not apply to flow.kind = 'rest'"),
    ({"flow": {"kind": "shear", "shear_rate": 1.0, "t_stop": 1e-3}}, r"'go-and-stop' needs flow.t_stop"),
    ({"flow": {"kind": "poiseuille", "u_max": 1.0, "schedule": "go-and-stop", "t_stop": 1.0}},
     r"applies to flow.kind = 'shear'"),
    ({"cell": {"center_um": [9.0, 2.0]}}, r"cell.center_um = \[9.0, 2.0\] lies outside the domain"),
    ({"cell": {"marked": 80}}, r"cell.marked = 80; accepted: 'dimple' or an index in \[0, 75\]"),
    ({"cell": {"alpah": 1.0}}, r"unknown key 'cell.alpah' \(did you mean 'alpha'\?\)"),
    ({"obstacles": [{"center_um": [1.0, 1.0, 1.0], "radius_um": 0.5}]},
     r"obstacles\[0\].center_um = \[1.0, 1.0, 1.0\] has 3 coordinates; accepted: 2 in this 2D domain"),
    ({"obstacles": [{"center_um": [1.0, 1.0]}]}, r"obstacles\[0\] \(kind 'disc'\): .*'radius_um' is required"),
    ({"obstacles": [{"center_um": [1.0, 1.0], "radius_um": 1, "shape": "x"}]}, r"unknown key 'obstacles\[0\].shape'"),
    ({"time": {"dt": "fast"}}, r"time.dt = 'fast' is not accepted; accepted: a positive time step in s or 'auto'"),
    ({"numerics": {"advection": "maybe"}}, r"numerics.advection = 'maybe' is not accepted"),
    ({"output": {"xdmf": "cell"}}, r"output.xdmf = 'cell' is not accepted; accepted: true \(fluid and membrane\), "
                                   r"false, 'fluid' or 'membrane'"),
    ({"output": {"xdmf": 1}}, r"output.xdmf = 1 has the wrong type"),
])
def test_bad_flow_cell_and_obstacle_specifications(sections, match):
    with pytest.raises(SceneError, match=match):
        scene(**sections)


def test_profiles_merge_and_record_what_they_changed(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text('profile = "quick"\n[domain]\nsize_um = [8.0, 4.0]\nh_um = 0.125\n[time]\ndt = 1e-6\n'
                    't_end = 1e-3\n[profiles.quick]\ndomain.h_um = 0.5\ntime.t_end = 1e-4\n'
                    '[profiles.dissertation]\n')
    quick = load_scene(path)
    assert quick.profile == "quick" and quick["domain"]["h_um"] == 0.5 and quick["time"]["t_end"] == 1e-4
    assert quick.changed == {"domain.h_um": 0.5, "time.t_end": 1e-4}
    full = load_scene(path, profile="dissertation")
    assert full["domain"]["h_um"] == 0.125 and full.changed == {}
    assert load_scene(path, overrides={"time": {"dt": 2e-6}})["time"]["dt"] == 2e-6
    with pytest.raises(SceneError, match=r"profile = 'quik' is not defined \(did you mean 'quick'\?\)"):
        load_scene(path, profile="quik")
    path.write_text(path.read_text() + "domain.hh_um = 1\n")
    with pytest.raises(SceneError, match=r"unknown key 'domain.hh_um'"):
        load_scene(path, profile="dissertation")


def test_every_bundled_scene_and_profile_validates():
    from rbc_fem.scene import bundled_scenes

    for name in bundled_scenes():
        for prof in (None, *load_scene(name).profiles):
            s = load_scene(name, profile=prof)
            assert s.description, name


# -- effects ---------------------------------------------------------------------------------------

def test_advection_auto_follows_the_reynolds_number():
    slow = plan_effects(scene(flow={"kind": "shear", "shear_rate": 500.0}))
    assert not slow["advection"].on and "Re = ρUW/μ = 0.00333 < 1" in slow["advection"].reason
    fast = plan_effects(scene(flow={"kind": "shear", "wall_speed": 1.0}))   # Re = 1000·1·4e-6/1.2e-3 = 3.3
    assert fast["advection"].on and ">= 1" in fast["advection"].reason
    assert not plan_effects(scene(flow={"kind": "shear", "wall_speed": 1.0},
                                  numerics={"reynolds_threshold": 5.0}))["advection"].on
    assert plan_effects(scene(numerics={"advection": True}))["advection"].on
    rest = plan_effects(scene())
    assert not rest["advection"].on and not rest["moving_walls"].on and not rest["body_force"].on
    assert not rest["membrane"].on and "coupling" not in rest and not rest["dlm"].on


class _Forbidden:
    def __init__(self, *a, **k):
        raise AssertionError("a disabled effect was constructed")


def test_disabled_effects_are_never_built_nor_run(monkeypatch):
    import rbc_fem.fluid.dlm as dlm
    import rbc_fem.fluid.splitting as splitting
    from rbc_fem.simulation import Simulation

    monkeypatch.setattr(splitting, "AdvectionStep", _Forbidden)
    monkeypatch.setattr(dlm, "PointConstraints", _Forbidden)
    sim = Simulation(scene(flow={"kind": "shear", "shear_rate": 500.0}, cell={"alpha": 0.0, "center_um": [4.0, 2.0]},
                           time={"dt": 1e-6, "t_end": 1e-5}, numerics={"fluid_step": "lie"}))
    assert isinstance(sim.fluid, splitting.LieSplitting)  # the scheme with an advection step to skip
    assert sim.fluid.advection is None and sim.constraints is None
    assert sim.conditions.body_forces == [] and not sim.effects["shape_memory"].on
    # α = 0: the memory sum of (2.7) is never evaluated — poisoning its data changes nothing
    assert np.all(sim.membrane.theta0 == 0)
    sim.membrane.theta0[:] = np.nan
    for _ in range(3):
        sim.step()
    assert np.all(np.isfinite(sim.cell.X))
    # the effects that are on are the ones constructed
    with pytest.raises(AssertionError, match="disabled effect"):
        Simulation(scene(flow={"kind": "shear", "wall_speed": 1.0}))
    with pytest.raises(AssertionError, match="disabled effect"):
        Simulation(scene(obstacles=[{"center_um": [4.0, 2.0], "radius_um": 1.0}]))


def test_fluid_step_auto_and_the_scheme_not_chosen_is_never_built(monkeypatch):
    """auto: monolithic under the semi-implicit coupling in Stokes flow, Lie otherwise; the
    other scheme's solvers are never constructed; monolithic with advection is refused."""
    import rbc_fem.fluid.monolithic as monolithic
    import rbc_fem.fluid.splitting as splitting
    from rbc_fem.scene import SceneError
    from rbc_fem.simulation import Simulation

    cell = {"center_um": [4.0, 2.0]}
    semi = plan_effects(scene(flow={"kind": "shear", "shear_rate": 500.0}, cell=cell))
    assert semi["monolithic"].on and "semi-implicit" in semi["monolithic"].reason
    expl = plan_effects(scene(flow={"kind": "shear", "shear_rate": 500.0}, cell={**cell, "coupling": "explicit"}))
    assert not expl["monolithic"].on and "explicit coupling" in expl["monolithic"].reason
    fast = plan_effects(scene(flow={"kind": "shear", "wall_speed": 1.0}, cell=cell))
    assert not fast["monolithic"].on and "advection is on" in fast["monolithic"].reason
    assert not plan_effects(scene(cell=cell, numerics={"fluid_step": "lie"}))["monolithic"].on

    with monkeypatch.context() as mp:
        mp.setattr(splitting, "ProjectionStep", _Forbidden)
        mp.setattr(splitting, "DiffusionStep", _Forbidden)
        sim = Simulation(scene(flow={"kind": "shear", "shear_rate": 500.0}, cell=cell,
                               time={"dt": 1e-5, "t_end": 1e-4}))
        assert isinstance(sim.fluid, monolithic.MonolithicStokes)
        sim.step()
        assert np.all(np.isfinite(sim.cell.X))
    with monkeypatch.context() as mp:
        mp.setattr(monolithic, "StokesSolver", _Forbidden)
        sim = Simulation(scene(flow={"kind": "shear", "shear_rate": 500.0}, cell={**cell, "coupling": "explicit"},
                               time={"dt": 1e-8, "t_end": 1e-7}))
        assert isinstance(sim.fluid, splitting.LieSplitting)
    with pytest.raises(SceneError, match="numerics.fluid_step = 'monolithic' has no advection"):
        scene(numerics={"fluid_step": "monolithic", "advection": True})
    with pytest.raises(SceneError, match="advection is on"):
        Simulation(scene(flow={"kind": "shear", "wall_speed": 1.0}, numerics={"fluid_step": "monolithic"}))


def test_poiseuille_builds_a_body_force_and_still_walls():
    from rbc_fem.simulation import Simulation

    sim = Simulation(scene(flow={"kind": "poiseuille", "u_max": 0.01}))
    (f,) = sim.conditions.body_forces
    assert f.density[0] == pytest.approx(8 * 1.2e-3 * 0.01 / 16e-12)
    assert all(np.all(w.values(np.zeros((2, 3)), 2) == 0) for w in sim.conditions.walls)
