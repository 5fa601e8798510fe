"""Scene files: profiles, flow specifications, the capillary-number mapping, effects, restart, guard."""

import json
import math

import numpy as np
import pytest

from conftest import run_script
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


# -- run: outputs, restart, guard ----------------------------------------------------------------

CELL_RUN = """
import json, sys
from pathlib import Path
from rbc_fem.scene import validate
from rbc_fem.run import run_scene
doc = {"domain": {"size_um": [12.0, 8.0], "h_um": 0.5}, "flow": {"kind": "shear", "shear_rate": 500.0},
       "cell": {"center_um": [6.0, 4.0], "angle_deg": 30.0, "coupling": sys.argv[1],
                "implicit_solve": sys.argv[7] if len(sys.argv) > 7 else "krylov"},
       "time": {"dt": float(sys.argv[2]), "t_end": 1.0}, "output": {"every": 2, "plots": False},
       "numerics": {"fluid_step": sys.argv[6] if len(sys.argv) > 6 else "auto"}}
steps = int(sys.argv[3])
restart = Path(sys.argv[4]) if sys.argv[4] else None
s = run_scene(validate(doc, "cell"), Path(sys.argv[5] if len(sys.argv) > 5 else "out"), steps=steps,
              progress=False, restart=restart, log=lambda *a: None)
print("OUTPUT", s["output"])
"""


@pytest.mark.parametrize("coupling,dt,ranks,fluid,solve", [("semi-implicit", 2e-5, 1, "auto", "krylov"),
                                                           ("semi-implicit", 2e-5, 1, "auto", "direct"),
                                                           ("explicit", 2e-8, 1, "auto", "krylov"),
                                                           ("semi-implicit", 2e-5, 2, "lie", "krylov"),
                                                           ("semi-implicit", 2e-5, 2, "monolithic", "krylov")])
def test_restart_continues_bit_for_bit(tmp_path, coupling, dt, ranks, fluid, solve):
    """A run restarted from a checkpoint equals the straight run bit for bit — except the
    monolithic step on several ranks, whose parallel MUMPS factorisation is not reproducible from
    run to run (two straight runs differ by ~1e-14 relative in u and X, 1e-10 in p): there to round-off."""
    args = (coupling, str(dt))
    run_script(CELL_RUN, tmp_path, ranks=ranks, args=(*args, "8", "", "straight", fluid, solve))
    run_script(CELL_RUN, tmp_path, ranks=ranks, args=(*args, "3", "", "first", fluid, solve))
    run_script(CELL_RUN, tmp_path, ranks=ranks, args=(*args, "5", "first/checkpoint.npz", "second", fluid, solve))
    a, b = np.load(tmp_path / "straight" / "checkpoint.npz"), np.load(tmp_path / "second" / "checkpoint.npz")
    assert sorted(a.files) == sorted(b.files) and int(a["ranks"]) == ranks
    exact = not (ranks > 1 and fluid == "monolithic")
    for k in a.files:
        if exact or a[k].dtype.kind == "U":  # the scene that wrote it, as text
            assert np.array_equal(a[k], b[k]), k
        else:
            assert np.abs(a[k] - b[k]).max() <= 1e-8 * max(np.abs(a[k]).max(), 1e-300), k  # p: 1e-10 seen
    assert int(b["r0/n"]) == 8
    # the restarted leg records on the straight run's grid (every 2 steps of the whole run), plus its
    # first state; with a bit-for-bit restart the rows are the same to the digits written
    straight, second = ([r.split(",") for r in (tmp_path / f / "diagnostics.csv").read_text().splitlines()[1:]]
                        for f in ("straight", "second"))
    assert [r[0] for r in second] == ["3", "4", "6", "8"]
    summary = json.loads((tmp_path / "second" / "summary.json").read_text())
    assert (summary["steps"], summary["step"]) == (5, 8)  # steps of this leg, step of the run
    if exact:
        assert [r for r in straight if int(r[0]) >= 4] == second[1:]
    assert ("r0/held_block" in a.files) == (solve == "direct")  # the direct solve's block is restart state
    with pytest.raises(AssertionError):  # a different run is not equal (the check can fail)
        run_script(CELL_RUN, tmp_path, ranks=ranks, args=(*args, "4", "", "short", fluid, solve))
        c = np.load(tmp_path / "short" / "checkpoint.npz")
        assert np.abs(a["r0/X"] - c["r0/X"]).max() <= 1e-10 * np.abs(a["r0/X"]).max()


def test_guard_stops_an_unstable_explicit_run_and_keeps_the_outputs(tmp_path):
    import xml.etree.ElementTree as ET

    from rbc_fem.analysis.diagnostics import CELL_RECORD_COLUMNS

    code = "import sys\nfrom rbc_fem.cli import main\nraise SystemExit(main(sys.argv[1:]))\n"
    (tmp_path / "s.toml").write_text(
        'description = "unstable"\n[domain]\nsize_um = [12.0, 8.0]\nh_um = 0.5\n[flow]\nkind = "shear"\n'
        'shear_rate = 500.0\n[cell]\ncenter_um = [6.0, 4.0]\nangle_deg = 30.0\ncoupling = "explicit"\n'
        '[time]\ndt = 2e-6\nt_end = 2e-3\n[output]\nevery = 5\nplots = false\n')
    res = run_script(code, tmp_path, args=("run", "s.toml", "--out", "o", "--quiet"), check=False)
    assert res.returncode == 3, res.stdout + res.stderr
    assert "explicit immersed-boundary stiffness limit" in res.stderr and "suggested dt" in res.stderr
    s = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert s["status"] == "stopped by guard" and s["guard"]["suggested_dt"] < 2e-6
    assert s["steps"] < 1000
    rows = (tmp_path / "o" / "diagnostics.csv").read_text().splitlines()
    assert len(rows) >= 2 and all(c in rows[0] for c in CELL_RECORD_COLUMNS)
    ET.parse(tmp_path / "o" / "membrane.xdmf")
    ET.parse(tmp_path / "o" / "velocity.xdmf")
    good = np.load(tmp_path / "o" / "checkpoint_last_good.npz")
    assert np.all(np.isfinite(good["r0/X"])) and int(good["r0/n"]) < s["steps"] + 1


def test_a_solver_failure_becomes_a_guard_stop(tmp_path, monkeypatch):
    from rbc_fem.run import run_scene
    from rbc_fem.simulation import Simulation

    real = Simulation.step

    def failing(self):
        if self.n == 3:
            raise RuntimeError("semi-implicit GMRES diverged (reason -3)")
        real(self)

    monkeypatch.setattr(Simulation, "step", failing)
    sc = scene(flow={"kind": "shear", "shear_rate": 500.0}, cell={"center_um": [4.0, 2.0]},
               time={"dt": 1e-6, "t_end": 1e-5}, output={"plots": False})
    s = run_scene(sc, tmp_path / "o", progress=False, log=lambda *a: None)
    assert s["status"] == "stopped by guard" and s["guard"]["check"] == "solver"
    assert "GMRES diverged" in s["guard"]["message"] and s["guard"]["step"] == 3
    good = np.load(tmp_path / "o" / "checkpoint_last_good.npz")
    assert int(good["r0/n"]) == 3 and np.all(np.isfinite(good["r0/X"]))


@pytest.mark.parametrize("initial, bound", [("rest", 2e-2), ("steady", 1e-10)])
def test_fluid_only_shear_reports_its_error_against_the_matching_exact_flow(tmp_path, initial, bound):
    """The summary's exact-solution error: start-up Couette for walls set going at t = 0 (the steady
    profile, which it reported before, is 0.46 U off at t = 0.01 W²/ν), plain Couette when it starts steady."""
    from rbc_fem.fluid.exact import couette, couette_startup
    from rbc_fem.run import run_scene

    sc = scene(domain={"size_um": [2.0, 8.0], "h_um": 0.25}, flow={"kind": "shear", "shear_rate": 500.0, "initial": initial},
               time={"dt": 1e-8, "t_end": 5e-7}, output={"plots": False, "xdmf": False})
    s = run_scene(sc, tmp_path / "o", progress=False, log=lambda *a: None)
    print(initial, "error vs exact", s["reference_max_error_relative"])
    assert s["reference_max_error_relative"] < bound
    W, U, nu = 8e-6, s["flow"]["wall_speed_m_per_s"], 1.2e-3 / 1e3
    y = np.linspace(0, W, 81)
    gap = np.abs(couette_startup(y, 5e-7, 0, W, -U, U, nu) - couette(y, 0, W, -U, U)).max() / U
    assert gap > 0.4


def test_restart_refuses_a_checkpoint_of_another_scene(tmp_path):
    """--restart continues the run that wrote the checkpoint: another cell (α), a fluid-only scene
    or a scene with a cell where the checkpoint has none are refused by name; t_end may change."""
    from rbc_fem.run import run_scene

    quiet = {"progress": False, "log": lambda *a: None}
    cell = {"center_um": [4.0, 2.0]}
    base = dict(flow={"kind": "shear", "shear_rate": 500.0}, time={"dt": 1e-6, "t_end": 1e-5},
                output={"plots": False, "xdmf": False})
    run_scene(scene(cell=cell, **base), tmp_path / "a", steps=2, **quiet)
    ck = tmp_path / "a" / "checkpoint.npz"
    longer = dict(base, time={"dt": 1e-6, "t_end": 2e-5})
    s = run_scene(scene(cell=cell, **longer), tmp_path / "b", steps=1, restart=ck, **quiet)
    assert s["step"] == 3
    with pytest.raises(SceneError, match=r"written by another scene: cell.alpha = 1.0 there, 0.5 here"):
        run_scene(scene(cell={**cell, "alpha": 0.5}, **base), tmp_path / "c", steps=1, restart=ck, **quiet)
    with pytest.raises(SceneError, match=r"written by another scene: cell = '\[table\]' there, None here"):
        run_scene(scene(**base), tmp_path / "d", steps=1, restart=ck, **quiet)
    run_scene(scene(**base), tmp_path / "e", steps=1, **quiet)
    with pytest.raises(SceneError, match=r"written by another scene: cell = None there, '\[table\]' here"):
        run_scene(scene(cell=cell, **base), tmp_path / "f", steps=1, restart=tmp_path / "e" / "checkpoint.npz", **quiet)
    assert not (tmp_path / "c").exists() and not (tmp_path / "f").exists()  # refused before writing
    # a checkpoint of an older version: a key it lacks is taken at its default, one it has and
    # this version lacks is ignored
    with np.load(ck) as z:
        old = {k: z[k] for k in z.files}
    doc = json.loads(str(old["scene"]))
    del doc["numerics"]["dt_safety"]
    doc["numerics"]["retired_key"] = 1
    old["scene"] = np.array(json.dumps(doc))
    np.savez(tmp_path / "old.npz", **old)
    assert run_scene(scene(cell=cell, **base), tmp_path / "g", steps=1, restart=tmp_path / "old.npz", **quiet)["step"] == 3
    with pytest.raises(SceneError, match=r"numerics.dt_safety = '\(absent\)' there, 0.25 here"):
        run_scene(scene(cell=cell, numerics={"dt_safety": 0.25}, **base), tmp_path / "h", steps=1,
                  restart=tmp_path / "old.npz", **quiet)


def test_an_interrupted_restarted_leg_records_its_last_step_once(tmp_path, monkeypatch):
    """A leg restarted off the record grid (step 3, records every 2 steps) and stopped by a signal
    at step 5: rows 3 (its start), 4 (the grid), 5 (the stopped step) — each once."""
    import rbc_fem.interrupt as interrupt
    from rbc_fem.interrupt import RunInterrupted
    from rbc_fem.run import run_scene

    quiet = {"progress": False, "log": lambda *a: None}
    sc = scene(flow={"kind": "shear", "shear_rate": 500.0}, cell={"center_um": [4.0, 2.0]},
               time={"dt": 1e-6, "t_end": 1e-5}, output={"plots": False, "xdmf": False, "every": 2})
    run_scene(sc, tmp_path / "a", steps=3, **quiet)
    calls = []

    def requested(self, step):
        calls.append(step)
        self.name = "SIGTERM" if step == 2 else None
        return self.name is not None

    monkeypatch.setattr(interrupt.Interrupt, "requested", requested)
    with pytest.raises(RunInterrupted):
        run_scene(sc, tmp_path / "b", steps=6, restart=tmp_path / "a" / "checkpoint.npz", **quiet)
    steps = [r.split(",")[0] for r in (tmp_path / "b" / "diagnostics.csv").read_text().splitlines()[1:]]
    assert steps == ["3", "4", "5"] and calls == [0, 1, 2]  # 0: the check after set-up


def test_state_is_a_snapshot_though_the_dense_blocks_are_shared():
    """Simulation.state() shares the semi-implicit direct solve's held block and lagged
    preconditioner (the coupling replaces them, never writes into them): a state taken earlier is
    unchanged after steps that extend or retake the block, and every other array is a copy."""
    import copy

    from rbc_fem.simulation import Simulation

    sim = Simulation(scene(domain={"size_um": [12.0, 10.0], "h_um": 0.25}, flow={"kind": "shear", "shear_rate": 500.0},
                           cell={"center_um": [6.0, 5.0], "angle_deg": 45.0}, time={"dt": 2e-5, "t_end": 1e-2}))
    for _ in range(2):
        sim.step()
    s = sim.state()
    assert "held_block" in s and s["held_block"] is sim.cell.mobility.held_block
    before = copy.deepcopy(s)
    changes = sim.cell.blocks_extended + sim.cell.blocks_held
    for _ in range(300):  # until the cell, turning, leaves the held footprint
        sim.step()
        if sim.cell.blocks_extended + sim.cell.blocks_held > changes:
            break
    assert sim.cell.blocks_extended + sim.cell.blocks_held > changes  # the block was replaced meanwhile
    print("block replaced at step", sim.n)
    assert sim.cell.mobility.held_block is not s["held_block"]
    for k in before:
        assert np.array_equal(before[k], s[k]), k
