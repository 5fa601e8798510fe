"""The run loop (rbc_fem.run): the guard's references across restarts, a restart from the guard's
last good state with its advice, a run without the guard that blows up, signals during set-up."""

import json
import os
import signal

import numpy as np
import pytest

from rbc_fem.run import run_scene
from rbc_fem.scene import validate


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
    from rbc_fem.scene import SceneError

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
