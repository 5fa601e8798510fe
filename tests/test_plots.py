"""PNG plots of a run's diagnostics (rbc_fem.io.plots) on synthetic rows."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from rbc_fem.io.plots import _unwrap, plot_run  # noqa: E402


def _wrap(a, period):
    return period / 2 - np.mod(period / 2 - a, period)


def _ellipse(t, n=40, a=4e-6, b=1.5e-6):
    """Rotating ellipse (m) centred at (t * 1e-3, 0), turned by 2πt/(10 ms)."""
    s = np.linspace(0, 2 * np.pi, n, endpoint=False)
    w = 2 * np.pi * t / 10e-3
    X = np.c_[a * np.cos(s), b * np.sin(s)]
    R = np.array([[np.cos(w), -np.sin(w)], [np.sin(w), np.cos(w)]])
    return X @ R.T + [t * 1e-3, 0.0]


def _cell_rows(n=60):
    rows = []
    for k, t in enumerate(np.linspace(0, 20e-3, n)):
        theta = _wrap(np.degrees(-2 * np.pi * t / 10e-3), 180.0)  # tumbling
        rows.append({
            "step": k, "t_s": float(t), "kinetic_energy": 1e-12 * (1 + k), "max_u": 1e-3 * (1 + 0.1 * np.sin(k)),
            "theta_deg": float(theta), "phi_deg": float(_wrap(3.0 * k, 180.0)),
            "eta_deg": float(_wrap(-7.0 * k, 360.0)), "xc_um": 1e-3 * k, "yc_um": 0.0,
            "area_error": 5e-4 * np.sin(0.3 * k), "perimeter_error": 2e-3 * np.cos(0.2 * k),
            "E_stretch": 1e-15 * (1 + k), "E_bend": 2e-16 * (2 + np.sin(k)), "E_area": 1e-17 * (1 + k),
            "E_total": 1.3e-15 * (1 + k),
        })
    return rows


def _fluid_rows(n=30):
    return [{"step": k, "t_s": 1e-4 * k, "kinetic_energy": 1e-9 * (1 - np.exp(-0.2 * k)), "max_u": 1e-3 * k}
            for k in range(n)]


def _check_pngs(paths, expected, out):
    import matplotlib.image as mpimg
    import matplotlib.pyplot as plt

    assert sorted(p.name for p in paths) == sorted(expected)
    assert sorted(p.name for p in out.glob("*.png")) == sorted(expected)
    for p in paths:
        assert p.parent == out and p.is_file()
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        img = mpimg.imread(p)
        assert img.ndim == 3 and img.shape[0] > 100 and img.shape[1] > 100
        assert np.ptp(img[..., :3]) > 0  # not blank
    assert plt.get_fignums() == []  # every figure closed


def test_cell_run_all_plots(tmp_path):
    rows = _cell_rows()
    shapes = [(t, _ellipse(t)) for t in np.linspace(0, 20e-3, 13)]
    out = tmp_path / "plots"
    paths = plot_run(rows, out, "tumbling test", marked=5, shapes=shapes)
    _check_pngs(paths, ["angles.png", "energy.png", "conservation.png", "shapes.png"], out)


def test_cell_run_without_shapes(tmp_path):
    paths = plot_run(_cell_rows(10), tmp_path, "cell")
    _check_pngs(paths, ["angles.png", "energy.png", "conservation.png"], tmp_path)


def test_cell_run_missing_columns(tmp_path):
    rows = _cell_rows(20)
    for k, row in enumerate(rows):
        for key in ("eta_deg", "E_stretch", "E_bend", "E_area", "E_total", "perimeter_error", "xc_um"):
            row.pop(key)
        if k % 3 == 0:
            row["phi_deg"] = None
        if k == 4:
            row["area_error"] = float("nan")
    paths = plot_run(rows, tmp_path, "sparse", marked=None, shapes=[(0.0, _ellipse(0.0))])
    _check_pngs(paths, ["angles.png", "energy.png", "conservation.png", "shapes.png"], tmp_path)


def test_cell_run_without_conservation_columns(tmp_path):
    rows = [{k: v for k, v in r.items() if k not in ("area_error", "perimeter_error")} for r in _cell_rows(8)]
    paths = plot_run(rows, tmp_path, "no conservation")
    _check_pngs(paths, ["angles.png", "energy.png"], tmp_path)


def test_fluid_only_run(tmp_path):
    paths = plot_run(_fluid_rows(), tmp_path / "fluid", "poiseuille")
    _check_pngs(paths, ["energy.png"], tmp_path / "fluid")


def test_fluid_only_missing_max_u(tmp_path):
    rows = [{k: v for k, v in r.items() if k != "max_u"} for r in _fluid_rows(5)]
    paths = plot_run(rows, tmp_path, "ke only")
    _check_pngs(paths, ["energy.png"], tmp_path)


def test_unwrap_axis_and_full_angles():
    t = np.linspace(0, 1, 200)
    theta = -400.0 * t  # axis angle turning through more than two half-turns
    np.testing.assert_allclose(_unwrap(_wrap(theta, 180.0), 180.0), theta, atol=1e-9)
    eta = 500.0 * t
    np.testing.assert_allclose(_unwrap(_wrap(eta, 360.0), 360.0), eta, atol=1e-9)
    a = _wrap(theta, 180.0)
    a[[3, 50]] = np.nan
    u = _unwrap(a, 180.0)
    assert np.isnan(u[[3, 50]]).all()
    ok = np.isfinite(u)
    np.testing.assert_allclose(u[ok], theta[ok], atol=1e-9)
