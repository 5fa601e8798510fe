"""The accuracy-versus-time study runner: runs, tables, Pareto front."""

import csv

import numpy as np

from rbc_fem.study import Study, nested, pareto_front, run_study


def test_pareto_front_and_nested_keys():
    cost = np.array([1.0, 2.0, 3.0, 4.0, 0.5])
    err = np.array([1e-2, 1e-3, 5e-3, 1e-4, 1e-1])
    assert pareto_front(cost, err).tolist() == [4, 0, 1, 3]
    assert nested({"a.b": 1, "a.c": 2, "d": 3}) == {"a": {"b": 1, "c": 2}, "d": 3}


def test_fluid_study_measures_first_order_time_error(tmp_path):
    st = Study("t", "poiseuille_startup_2d", "exact_error",
               base={"domain.h_um": 0.25, "domain.size_um": [2.0, 10.0], "time.dt": 1e-7, "time.t_end": 2e-5,
                     "output.xdmf": False, "output.plots": False, "output.every": 10000},
               knobs={"dt": [{"time.dt": v} for v in (2.5e-8, 5e-8, 1e-7)],
                      "projection": [{"numerics.projection": v} for v in ("schur", "uzawa")]})
    rows = run_study(st, tmp_path, log=lambda *a: None)
    assert [r["knob"] for r in rows] == ["reference", "dt", "dt", "dt", "projection", "projection"]
    e = {r["setting"]: r["error"] for r in rows if r["knob"] == "dt"}
    rate = np.log2(e["dt=1e-07"] / e["dt=5e-08"])
    assert 0.8 < rate < 1.2, e                      # the Lie scheme is first order in time
    assert rows[1]["wall_s"] == rows[0]["wall_s"]  # dt=2.5e-8 is the reference setting: run once
    with open(tmp_path / "study.csv") as f:
        assert len(list(csv.DictReader(f))) == 6
    assert (tmp_path / "pareto.png").stat().st_size > 10_000
    assert "| dt | dt=5e-08 |" in (tmp_path / "study.md").read_text()


def test_bad_studies_fail_before_anything_runs(tmp_path):
    """An unknown metric, an empty knob or a setting the scene refuses fail with the key, the value
    and what is accepted, before the first run and without a study folder."""
    import pytest

    from rbc_fem.scene import SceneError

    base = {"domain.h_um": 0.25, "domain.size_um": [2.0, 10.0], "time.dt": 1e-7, "time.t_end": 1e-6}
    with pytest.raises(ValueError, match=r"metric = 'exact_eror' is not a metric; accepted: exact_error, "):
        Study("t", "poiseuille_startup_2d", "exact_eror", knobs={"dt": [{"time.dt": 1e-7}]}, base=base)
    with pytest.raises(ValueError, match=r"extra_metrics = 'period' is not a metric"):
        Study("t", "poiseuille_startup_2d", "exact_error", knobs={"dt": [{"time.dt": 1e-7}]}, extra_metrics=("period",))
    with pytest.raises(ValueError, match=r"knobs\['dt'\] = \[\]; accepted: a non-empty list"):
        Study("t", "poiseuille_startup_2d", "exact_error", knobs={"dt": []})
    st = Study("t", "poiseuille_startup_2d", "exact_error", base=base,
               knobs={"dt": [{"time.dt": 1e-7}, {"time.dt": -1e-7}]})
    with pytest.raises(SceneError, match=r"time.dt = -1e-07 is not accepted"):
        run_study(st, tmp_path / "study", log=lambda *a: None)
    assert not (tmp_path / "study").exists()
