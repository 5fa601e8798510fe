"""The run loop (rbc_fem.run): the guard's references across restarts, a restart from the guard's
last good state with its advice, a run without the guard that blows up, signals during set-up."""

import json
import os
import signal

import numpy as np
import pytest

from conftest import run_script
from rbc_fem.run import run_scene
from rbc_fem.scene import SceneError, validate
from test_scenes import scene


def unstable(**over):
    """The explicit coupling at 2e-6 s, ~100× its stable Δt: the guard stops it within a few hundred steps."""
    doc = {"description": "unstable", "domain": {"size_um": [12.0, 8.0], "h_um": 0.5},
           "flow": {"kind": "shear", "shear_rate": 500.0},
           "cell": {"center_um": [6.0, 4.0], "angle_deg": 30.0, "coupling": "explicit"},
           "time": {"dt": 2e-6, "t_end": 2e-3}, "output": {"every": 5, "plots": False, "xdmf": False}}
    for k, v in over.items():
        doc[k] = {**doc.get(k, {}), **v}
    return validate(doc, "unstable")


def quiet(**kw):
    return dict(progress=False, log=lambda *a: None, **kw)


def test_a_restarted_run_is_stopped_at_the_same_step(tmp_path):
    """The guard measures drift against the run's start, also after a restart: here the area drift
    (-1.0e-5 at step 5, -1.4e-5 at step 10 of this cell) crosses a tolerance of 1.2e-5 at the same
    step in the straight and the restarted run (measured from the restart, it would not cross it)."""
    sc = unstable(cell={"coupling": "semi-implicit"}, time={"dt": 2e-5, "t_end": 1e-3},
                  guard={"area_tolerance": 1.2e-5})
    straight = run_scene(sc, tmp_path / "a", **quiet())
    assert straight["status"] == "stopped by guard" and straight["guard"]["check"] == "area"
    stop = straight["guard"]["step"]
    assert 5 < stop < 15
    first = run_scene(sc, tmp_path / "b", steps=4, **quiet())
    with np.load(tmp_path / "b" / "checkpoint.npz") as z:  # the references are restart state
        refs = sorted(k for k in z.files if k.startswith("r0/guard_"))
    assert first["status"] == "completed"
    assert refs == ["r0/guard_energy_ref", "r0/guard_ref_area", "r0/guard_ref_perimeter", "r0/guard_speed_ref"]
    again = run_scene(sc, tmp_path / "c", restart=tmp_path / "b" / "checkpoint.npz", **quiet())
    assert again["status"] == "stopped by guard"
    assert again["guard"]["step"] == stop and again["guard"]["message"] == straight["guard"]["message"]


def test_a_restart_from_the_last_good_state_may_take_the_guards_advice(tmp_path):
    s = run_scene(unstable(), tmp_path / "a", **quiet())
    good = tmp_path / "a" / "checkpoint_last_good.npz"
    dt = s["guard"]["suggested_dt"]
    with np.load(good) as z:
        n0 = int(z["r0/n"])
    # the advice: a smaller Δt (explicit), or the semi-implicit coupling at the old Δt
    for name, over in (("dt", {"time": {"dt": dt}}), ("coupling", {"cell": {"coupling": "semi-implicit"}})):
        r = run_scene(unstable(**over), tmp_path / name, restart=good, steps=20, **quiet())
        assert r["status"] == "completed" and r["step"] == n0 + 20, name
        assert abs(r["dt_s"] - (dt if name == "dt" else 2e-6)) < 1e-18
    # from an ordinary checkpoint Δt may not change
    assert run_scene(unstable(), tmp_path / "short", steps=1, **quiet())["status"] == "completed"
    with pytest.raises(SceneError, match="time.dt"):
        run_scene(unstable(time={"dt": dt}), tmp_path / "x", restart=tmp_path / "short" / "checkpoint.npz", **quiet())


def test_a_run_without_the_guard_still_reports_a_blow_up(tmp_path):
    s = run_scene(unstable(guard={"enabled": False}, time={"dt": 2e-6, "t_end": 1.2e-3}), tmp_path / "o", **quiet())
    assert s["status"] == "failed at the end of the run (guard off)"
    assert s["guard"]["check"] in ("non-finite", "energy")
    written = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert written["status"] == s["status"]


def test_a_signal_during_set_up_stops_before_the_first_step(tmp_path, monkeypatch):
    from rbc_fem.interrupt import RunInterrupted
    from rbc_fem.simulation import Simulation

    real = Simulation.__init__

    def setup_then_signal(self, *a, **k):
        real(self, *a, **k)
        os.kill(os.getpid(), signal.SIGTERM)  # arrives while the run is still being set up

    monkeypatch.setattr(Simulation, "__init__", setup_then_signal)
    with pytest.raises(RunInterrupted) as e:
        run_scene(unstable(), tmp_path / "o", **quiet())
    assert e.value.exit_code == 128 + signal.SIGTERM and "during set-up" in e.value.summary["status"]
    assert not (tmp_path / "o").exists()  # nothing written, nothing to clean up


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


@pytest.mark.parametrize("coupling,dt,ranks,fluid,solve", [pytest.param("semi-implicit", 2e-5, 1, "auto", "krylov",
                                                                        marks=pytest.mark.heavy),  # 11 s
                                                           ("semi-implicit", 2e-5, 1, "auto", "direct"),
                                                           ("explicit", 2e-8, 1, "auto", "krylov"),
                                                           pytest.param("semi-implicit", 2e-5, 2, "lie", "krylov",
                                                                        marks=pytest.mark.heavy),  # 16 s
                                                           pytest.param("semi-implicit", 2e-5, 2, "monolithic", "krylov",
                                                                        marks=pytest.mark.heavy)])  # 11 s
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
    # a leg restarted before the blow-up counts its own steps to the stop ("step": the run's last good one)
    res = run_script(code, tmp_path, args=("run", "s.toml", "--out", "a", "--steps", "1", "--quiet"), check=False)
    assert res.returncode == 0 and s["guard"]["step"] > 1, res.stderr
    res = run_script(code, tmp_path, args=("run", "s.toml", "--out", "b", "--restart", "a/checkpoint.npz", "--quiet"),
                     check=False)
    b = json.loads((tmp_path / "b" / "summary.json").read_text())
    assert res.returncode == 3 and b["guard"]["step"] == s["guard"]["step"]
    assert (b["steps"], b["step"]) == (s["guard"]["step"] - 1, s["step"]), (b["steps"], b["step"])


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
