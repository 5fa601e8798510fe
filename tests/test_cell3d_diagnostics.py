"""3D cell diagnostics (issue 23 item 3): principal axes, D_A/D_T, the inclination and phase in the
shear plane, the §4.3 half-cycle classifier and the tank-treading frequency, on synthetic
trajectories with known answers (no fluid: milliseconds)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rbc_fem.analysis.cell3d import cell_shape, diameters, phase_angle_3d, principal_axes, shear_plane_inclination
from rbc_fem.analysis.motion3d import classify_motion_3d, half_cycles, tank_treading_frequency
from rbc_fem.membrane.sphere import level0, subdivide

UM = 1e-6


def unit_sphere(level: int):
    X, T = level0()
    for _ in range(level):
        X, T = subdivide(X, T)
    return X / np.linalg.norm(X, axis=1)[:, None], T


def rz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rotation(axis, angle):
    k = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def test_principal_axes_and_diameters_of_a_turned_ellipsoid():
    """The stretched icosphere keeps the reflections in the coordinate planes, so its second moment
    is diagonal there: the principal axes are the turned coordinate axes to round-off, D_A the
    nodes' extent along the long one."""
    P, T = unit_sphere(2)
    R = rotation([1.0, 2.0, 0.5], 0.7)
    X = (P * np.array([4.0, 2.0, 1.0]) * UM) @ R.T + np.array([3.0, -1.0, 2.0]) * UM
    c, a, V = principal_axes(X, T)
    assert np.allclose(c, [3e-6, -1e-6, 2e-6], atol=1e-18)
    assert np.allclose(np.abs(np.sum(V * R, axis=0)), 1.0, atol=1e-12)  # columns: ±(R e_1, R e_2, R e_3)
    assert a[0] > a[1] > a[2]
    D_A, D_T = diameters(X, T)
    Y = (X - c) @ R
    assert D_A == pytest.approx(np.ptp(Y[:, 0]), rel=1e-12, abs=0)
    assert np.ptp(Y[:, 1]) * (1 - 1e-12) <= D_T <= np.ptp(Y[:, 1]) * 1.001  # across: the middle axis
    s = cell_shape(X, T)
    assert s["D_A"] == pytest.approx(D_A, rel=1e-12, abs=0) and s["L"] >= s["W"] >= s["B"]
    assert 0.5 < s["taylor"] < 0.7  # (4 - 1)/(4 + 1) = 0.6 for the continuous ellipsoid's second moment
    assert s["taylor"] == pytest.approx((a[0] - a[2]) / (a[0] + a[2]), rel=1e-12)
    assert cell_shape(P * UM, T)["taylor"] < 4e-3  # the level-2 icosphere's own anisotropy (3.2e-3)


@pytest.mark.parametrize("angle", [-1.3, -0.4, 0.0, 0.25, 1.1])
def test_inclination_in_the_shear_plane_of_an_ellipsoid_and_of_a_disc(angle):
    """θ is the turn about z of an ellipsoid's long axis, and of a disc standing with its symmetry
    axis in the shear plane (two equal long axes: the 3D long principal axis is undefined, the
    in-plane one is not)."""
    P, T = unit_sphere(2)
    for semi in ([4.0, 2.0, 1.0], [3.9, 1.2, 3.9]):
        X = (P * np.array(semi) * UM) @ rz(angle).T
        assert shear_plane_inclination(X, T) == pytest.approx(angle, abs=1e-12)


def _disc(level=2):
    """An oblate cell (semi-axes 3.9, 1.2, 3.7 µm; symmetry axis y) and the 'dimple' node on +y."""
    P, T = unit_sphere(level)
    X = P * np.array([3.9, 1.2, 3.7]) * UM
    return P, X, T, int(np.argmax(P[:, 1]))


def test_the_dimple_particle_has_phase_zero_and_a_rigid_turn_keeps_it():
    P, X, T, m = _disc()
    assert phase_angle_3d(X, T, m) == pytest.approx(0.0, abs=1e-12)
    for a in (-2.0, -0.3, 0.9):
        Xr = X @ rz(a).T + 1e-6
        assert phase_angle_3d(Xr, T, m) == pytest.approx(0.0, abs=1e-12)


def test_a_rigid_rotation_is_tumbling_with_180_degree_orientation_and_0_phase_shifts():
    """§4.3: a tumbling half cycle turns the axis by 180° and leaves the marked particle in place."""
    P, X, T, m = _disc()
    omega = 2 * np.pi * 40.0  # rad/s, clockwise as in shear u = K y e_x
    t = np.linspace(0.0, 2.2 / 40.0, 441)
    theta = np.array([shear_plane_inclination(X @ rz(-omega * s).T, T) for s in t])
    phi = np.array([phase_angle_3d(X @ rz(-omega * s).T, T, m) for s in t])
    res = classify_motion_3d(t, theta, phi)
    assert res.kind == "tumbling" and len(res.half_cycles) == 3   # 4.4 half turns: 4 events, 3 intervals
    for h in res.half_cycles:
        assert h.orientation_shift == pytest.approx(-np.pi, abs=1e-9)
        assert h.phase_shift == pytest.approx(0.0, abs=1e-9)
        assert h.t1 - h.t0 == pytest.approx(np.pi / omega, rel=1e-6)
    assert res.frequency == pytest.approx(0.0, abs=1e-9)


def test_a_membrane_rotating_about_a_fixed_shape_is_tank_treading_at_its_frequency():
    """The material points of the unit sphere turn about z at ω while the shape (an ellipsoid turned
    by 20° in the shear plane) stays: 180° phase shifts, orientation shifts of the shape noise only,
    f = ω / 2π."""
    P, T = unit_sphere(3)
    m = int(np.argmax(P[:, 1]))  # the material point on +y (equator z = 0)
    f0 = 55.0
    omega = 2 * np.pi * f0
    S = np.diag([4.0, 1.3, 3.0]) * UM
    t = np.linspace(0.0, 1.6 / f0, 641)
    theta, phi = [], []
    for s in t:
        X = (P @ rz(-omega * s).T) @ S @ rz(np.radians(20.0)).T
        th = shear_plane_inclination(X, T)
        theta.append(th)
        phi.append(phase_angle_3d(X, T, m, th))
    res = classify_motion_3d(t, np.array(theta), np.array(phi))
    assert res.kind == "tank-treading" and len(res.half_cycles) == 2
    for h in res.half_cycles:
        assert abs(h.phase_shift) == pytest.approx(np.pi, abs=1e-12)
        assert abs(h.orientation_shift) < np.radians(1.0)
    assert np.degrees(np.mean(theta)) == pytest.approx(20.0, abs=1.0)
    assert res.frequency == pytest.approx(f0, rel=2e-3)
    assert res.theta_amplitude < np.radians(1.0)


def test_frequency_from_the_slope_within_a_half_cycle_and_undetermined_histories():
    t = np.linspace(0.0, 1e-3, 50)
    phi = -2 * np.pi * 120.0 * t + 0.1  # 0.12 of a trip: no event
    assert tank_treading_frequency(t, phi) == pytest.approx(120.0, rel=1e-10)
    res = classify_motion_3d(t, np.zeros_like(t), phi)
    assert res.kind == "undetermined" and res.half_cycles == ()


def test_tumbling_then_tank_treading_is_intermittent():
    t = np.linspace(0.0, 2.0, 2001)
    theta = np.where(t < 1, -2 * np.pi * t, -2 * np.pi)   # two half turns of the axis, then still
    phi = np.where(t < 1, 0.0, -2 * np.pi * (t - 1))      # then two half trips of the particle
    cyc = half_cycles(t, theta, phi)
    assert [h.kind for h in cyc] == ["tumbling", "tank-treading"]
    assert classify_motion_3d(t, theta, phi).kind == "intermittent"


def test_the_3d_cell_model_records_and_summarises_the_motion_of_a_rigidly_turned_rest_shape():
    """The real pipeline (Network3DCell.record rows -> summary) on the level-2 rest shape turned
    rigidly about z: tumbling, the marked dimple particle at phase 0, every drift 0."""
    from rbc_fem.cells.base import cell_model
    from rbc_fem.effects import plan_effects
    from rbc_fem.scene import validate

    sc = validate({"domain": {"kind": "box", "size_um": [12.0, 8.0, 12.0], "h_um": 0.5},
                   "flow": {"kind": "shear", "capillary_number": 0.5},
                   "cell": {"model": "network3d", "axis": [0.0, 1.0, 0.0]}, "time": {"dt": 1e-5, "t_end": 1.0}}, "s")
    model = cell_model("network3d")
    built = model.build(sc["cell"], plan_effects(sc))
    ref = model.reference(built)
    c = built.X0.mean(axis=0)
    rows = [model.record(built.membrane, (built.X0 - c) @ rz(-a).T + c, a / 100.0, ref)
            for a in np.linspace(0.0, 2.3 * np.pi, 60)]
    r0 = rows[0]
    assert r0["phi_deg"] == pytest.approx(0.0, abs=1e-6) and r0["theta_deg"] == pytest.approx(0.0, abs=1e-6)
    assert r0["D_A_um"] > 7.0 > 3.0 > r0["B_um"] and r0["D_T_um"] == pytest.approx(r0["D_A_um"], rel=0.05)
    assert abs(r0["axis3_y"]) == pytest.approx(1.0, abs=1e-9)  # the short axis on the symmetry axis y
    s = model.summary(rows)
    m = s["motion"]
    assert m["kind"] == "tumbling" and m["tank_treading_periods"] == []
    assert m["tumbling_periods"] == pytest.approx([np.pi / 100.0], rel=0.03)  # θ turns π at 1 rad per 10 ms
    assert all(abs(x) == pytest.approx(180.0, abs=1e-6) for x in m["orientation_shifts_deg"])
    assert all(abs(x) < 1e-6 for x in m["phase_shifts_deg"])
    assert s["max_volume_error"] < 1e-12 and s["max_local_area_error"] < 1e-12


def _doc3d(**kw):
    d = {"domain": {"kind": "box", "size_um": [12.0, 8.0, 12.0], "h_um": 0.5},
         "flow": {"kind": "shear", "capillary_number": 0.5},
         "cell": {"model": "network3d", "axis": [0.0, 1.0, 0.0], "coupling": "explicit"},
         "time": {"dt": 1e-7, "t_end": 1.0}}
    d.update(kw)
    return d


def test_a_3d_run_writes_its_diagnostics_plots_snapshots_and_membrane_xdmf(tmp_path):
    """2 explicit steps of the level-2 cell: the new columns in the CSV, the motion in the summary,
    the 3D plots (no 2D shapes.png), a picture every 2nd record with the marked particle, and the
    membrane XDMF ParaView opens."""
    import csv
    import json

    pytest.importorskip("pyvista")
    from rbc_fem.io.membrane_xdmf import read_membrane
    from rbc_fem.run import run_scene
    from rbc_fem.scene import validate

    sc = validate(_doc3d(output={"every": 1, "snapshots_every": 2, "xdmf": "membrane"}), "c3d")
    s = run_scene(sc, tmp_path / "o", steps=2, progress=False, log=lambda *a: None)
    out = tmp_path / "o"
    assert s["status"] == "completed" and s["cell"]["motion"]["kind"] == "undetermined"  # 0.2 µs: no half cycle
    assert s["cell"]["max_volume_error"] < 1e-4
    assert json.loads((out / "summary.json").read_text())["cell"]["motion"]["half_cycles"] == 0
    rows = list(csv.DictReader(open(out / "diagnostics.csv")))
    assert {"phi_deg", "D_A_um", "D_T_um", "a1_um", "axis3_y", "max_local_area_error"} <= set(rows[0])
    assert abs(float(rows[0]["phi_deg"])) < 1.0 and abs(float(rows[0]["axis3_y"])) > 0.99  # dimple, axis on y
    pics = sorted(p.name for p in (out / "snapshots").iterdir())
    assert pics == ["membrane_00000000.png", "membrane_00000002.png"]
    assert (out / "shape3d.png").stat().st_size > 1000 and (out / "conservation3d.png").exists()
    assert not (out / "shapes.png").exists()
    assert read_membrane(out / "membrane.xdmf").X.shape == (3, 194, 3)


def test_a_picture_that_fails_midway_leaves_the_written_ones_whole(tmp_path, monkeypatch):
    """Atomic snapshots: a render that dies after writing part of its file leaves no picture under
    the final name and the earlier pictures unchanged."""
    pytest.importorskip("pyvista")
    from rbc_fem.io import render3d

    P, X, T, m = _disc(level=1)
    snaps = render3d.MembraneSnapshots(tmp_path, T, m, views=("xy",))
    first = snaps.write(0.0, 0, X)
    before = first.read_bytes()
    assert before[:8] == b"\x89PNG\r\n\x1a\n"

    def dying(shapes, path, **kw):
        Path(path).write_bytes(b"\x89PNG half")
        raise KeyboardInterrupt

    monkeypatch.setattr(render3d, "render_membranes", dying)
    with pytest.raises(KeyboardInterrupt):
        snaps.write(1e-3, 10, X)
    assert not (tmp_path / "membrane_00000010.png").exists() and first.read_bytes() == before
