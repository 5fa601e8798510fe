"""2D cell diagnostics (§2.1 Fig. 2.1, §3.2-§3.5): mass centre, φ, η, history rows, and the motion
classifier on histories built from known kinematics. Pure numpy, no DOLFINx."""

from __future__ import annotations

import numpy as np
import pytest

from rbc_fem.analysis import (CELL_RECORD_COLUMNS, CellReference, angle_histories,
                              center_of_mass, classify_motion, classify_records, dimple_particle,
                              inclination_angle, orientation_angle, phase_angle, record_cell,
                              rotation_events, rotation_periods, swing_extrema, time_to_turn)
from rbc_fem.membrane import Ring2DParameters, SpringRing2D

N = 76
UM = 1e-6
A_AX, B_AX = 4.0 * UM, 1.5 * UM          # semi-axes of the test ellipse
S = 2.0 * np.pi * np.arange(N) / N


def rot(beta):
    c, s = np.cos(beta), np.sin(beta)
    return np.array([[c, -s], [s, c]])


def ellipse(s, a=A_AX, b=B_AX, beta=0.0, centre=(0.0, 0.0)):
    """Points at parameters s on the ellipse with semi-axes a (long), b, turned by β, centred."""
    P = np.column_stack([a * np.cos(s), b * np.sin(s)])
    return P @ rot(beta).T + np.asarray(centre)


def wrap(a, p):
    return p / 2 - np.mod(p / 2 - a, p)


def body_angle(s, a=A_AX, b=B_AX):
    return np.arctan2(b * np.sin(s), a * np.cos(s))


# ------------------------------------------------------------------------------------------
# mass centre
# ------------------------------------------------------------------------------------------

def test_center_of_mass_of_known_polygons_and_difference_from_point_mean():
    # L-shape of three unit squares centred (½,½), (3/2,½), (½,3/2): centroid (5/6, 5/6)
    L = np.array([[0, 0], [2, 0], [2, 1], [1, 1], [1, 2], [0, 2]], float)
    assert np.allclose(center_of_mass(L), [5 / 6, 5 / 6], rtol=0, atol=1e-14)
    assert np.allclose(center_of_mass(L[::-1]), [5 / 6, 5 / 6], rtol=0, atol=1e-14)  # clockwise
    # triangle with 8 extra particles on the hypotenuse: centroid is still (4/3, 1) ...
    h = np.linspace(0, 1, 10)[1:-1, None]
    T = np.vstack([[0, 0], [4, 0], (1 - h) * [4, 0] + h * [0, 3], [0, 3]]) * UM
    assert np.allclose(center_of_mass(T), [4 / 3 * UM, 1 * UM], rtol=1e-13, atol=0)
    # ... but the point mean is pulled towards the bunch of particles
    assert np.linalg.norm(T.mean(axis=0) - center_of_mass(T)) > 0.5 * UM
    # equivariant under rigid motions, in metres with the cell off the origin
    c = np.array([30.0, -7.0]) * UM
    assert np.allclose(center_of_mass(T @ rot(0.7).T + c), rot(0.7) @ [4 / 3 * UM, UM] + c,
                       rtol=0, atol=1e-12 * UM)
    with pytest.raises(ValueError, match="zero area"):
        center_of_mass(np.column_stack([np.arange(5.0), np.arange(5.0)]))


# ------------------------------------------------------------------------------------------
# phase angle φ and orientation angle η
# ------------------------------------------------------------------------------------------

def test_phase_angle_exact_values_on_an_ellipse():
    X = ellipse(S)
    q = N // 4                                # on the short axis (+y): the "dimple"
    assert phase_angle(X, q) == pytest.approx(0.0, abs=1e-13)
    assert phase_angle(X, 3 * q) == pytest.approx(0.0, abs=1e-13)   # the other dimple: mod 180°
    for i in (3, 10, 18, 20, 30, 40, 60):
        expected = wrap(np.pi / 2 - body_angle(S[i]), np.pi)
        assert phase_angle(X, i) == pytest.approx(expected, abs=1e-13), i
    # clockwise sense: the particle just clockwise of the dimple (smaller s) has φ > 0
    assert phase_angle(X, q - 1) > 0.05 and phase_angle(X, q + 1) < -0.05
    # the particle next to the rim (+x end of the long axis) is close to ±90°
    assert abs(phase_angle(X, 1)) == pytest.approx(np.pi / 2 - body_angle(S[1]), abs=1e-13)
    assert np.pi / 2 - abs(phase_angle(X, 1)) < 0.04


@pytest.mark.parametrize("beta", [0.3, -1.2, 2.9])
def test_phase_angle_is_invariant_and_eta_theta_turn_with_a_rigid_motion(beta):
    X = ellipse(S)
    Y = X @ rot(beta).T + np.array([12.0, -3.0]) * UM
    for i in (5, 19, 33, 50):
        assert phase_angle(Y, i) == pytest.approx(phase_angle(X, i), abs=1e-12)
        assert wrap(orientation_angle(Y, i) - orientation_angle(X, i) - beta, 2 * np.pi) \
            == pytest.approx(0.0, abs=1e-12)
    assert wrap(inclination_angle(Y) - beta, np.pi) == pytest.approx(0.0, abs=1e-12)


def test_orientation_angle_exact_values_and_uses_the_area_centroid():
    X = ellipse(S, beta=0.4, centre=(5 * UM, 2 * UM))
    assert orientation_angle(X, N // 4) == pytest.approx(np.pi / 2 + 0.4, abs=1e-13)
    assert orientation_angle(X, 0) == pytest.approx(0.4, abs=1e-13)
    assert orientation_angle(X, N // 2) == pytest.approx(0.4 - np.pi, abs=1e-13)  # (-π, π]
    # a shape without central symmetry (triangle with particles bunched on one side)
    h = np.linspace(0, 1, 10)[1:-1, None]
    T = np.vstack([[0, 0], [4, 0], (1 - h) * [4, 0] + h * [0, 3], [0, 3]]) * UM
    assert orientation_angle(T, 1) == pytest.approx(np.arctan2(-1.0, 4 - 4 / 3), abs=1e-13)
    with pytest.raises(ValueError, match="marked"):
        orientation_angle(T, len(T))


def test_phase_angle_is_measured_from_the_mass_centre_not_the_point_mean():
    # an ellipse whose particles bunch up at the -x end (symmetric about x, so θ = 0 exactly)
    u = S + 0.6 * np.sin(S)
    X = ellipse(u, beta=0.0, centre=(2 * UM, 1 * UM))
    assert inclination_angle(X) == pytest.approx(0.0, abs=1e-12)
    xc = center_of_mass(X)
    assert xc[0] - X.mean(axis=0)[0] > 0.1 * A_AX                   # the mean is pulled aside
    for i in (10, 20, 30, 50):
        d = X[i] - xc
        assert phase_angle(X, i) == pytest.approx(wrap(np.pi / 2 - np.arctan2(d[1], d[0]), np.pi),
                                                  abs=1e-12)
        assert orientation_angle(X, i) == pytest.approx(np.arctan2(d[1], d[0]), abs=1e-12)


def test_dimple_particle_of_a_rotated_biconcave_shape():
    # long axis x, dimples on y (y = b sin s (0.3 + cos² s) is concave at s = ±π/2)
    X = np.column_stack([A_AX * np.cos(S), B_AX * np.sin(S) * (0.3 + np.cos(S) ** 2)])
    assert dimple_particle(X) in (N // 4, 3 * N // 4)
    Y = X @ rot(0.8).T + np.array([3.0, 4.0]) * UM
    assert dimple_particle(Y) in (N // 4, 3 * N // 4)
    assert phase_angle(Y, dimple_particle(Y)) == pytest.approx(0.0, abs=1e-12)


# ------------------------------------------------------------------------------------------
# the history row
# ------------------------------------------------------------------------------------------

def test_record_cell_columns_and_values():
    X0 = ellipse(S)
    membrane = SpringRing2D(Ring2DParameters(N=N, alpha=0.5), theta0=np.zeros(N),
                            area_target=float(np.pi * A_AX * B_AX))
    ref = CellReference.from_positions(membrane, X0)
    assert ref.marked in (N // 4, 3 * N // 4)
    beta, c = np.radians(25.0), np.array([3.0, -1.0]) * UM
    X = 1.01 * X0 @ rot(beta).T + c
    row = record_cell(membrane, X, 2.5e-3, ref)
    assert tuple(row) == CELL_RECORD_COLUMNS == (
        "t_s", "theta_deg", "phi_deg", "eta_deg", "xc_um", "yc_um", "area_error",
        "perimeter_error", "E_stretch", "E_bend", "E_area", "E_total")
    assert all(isinstance(v, float) for v in row.values())
    assert row["t_s"] == 2.5e-3
    assert row["theta_deg"] == pytest.approx(25.0, abs=1e-10)
    assert row["phi_deg"] == pytest.approx(0.0, abs=1e-10)
    assert row["eta_deg"] == pytest.approx(25.0 + 90.0 if ref.marked == N // 4 else 25.0 - 90.0,
                                           abs=1e-10)
    assert (row["xc_um"], row["yc_um"]) == pytest.approx((3.0, -1.0), abs=1e-9)
    assert row["area_error"] == pytest.approx(1.01 ** 2 - 1, rel=1e-10)
    assert row["perimeter_error"] == pytest.approx(0.01, rel=1e-10)
    E = membrane.energies(X)
    assert [row["E_stretch"], row["E_bend"], row["E_area"], row["E_total"]] == \
        [E["stretch"], E["bend"], E["area"], E["total"]]
    assert row["E_stretch"] > 0 and row["E_bend"] > 0 and row["E_area"] > 0
    # the reference at the rest positions: no errors
    row0 = record_cell(membrane, X0, 0.0, ref)
    assert row0["area_error"] == 0.0 and row0["perimeter_error"] == 0.0


# ------------------------------------------------------------------------------------------
# the classifier on known kinematics
# ------------------------------------------------------------------------------------------

def jeffery_frames(n_halfturns=4.3, per_halfturn=400, gdot=500.0):
    """A rigid ellipse in the shear u = γ̇ y turning with Jeffery's rate
    θ' = -γ̇ (a² sin²θ + b² cos²θ)/(a² + b²): θ(t) = -atan2(b sin ωt, a cos ωt), ω = π/T,
    T = π (a/b + b/a)/γ̇ the time of a half turn; drifting along x."""
    T = np.pi * (A_AX / B_AX + B_AX / A_AX) / gdot
    t = np.linspace(0.0, n_halfturns * T, int(n_halfturns * per_halfturn) + 1)
    th = -np.arctan2(B_AX * np.sin(np.pi * t / T), A_AX * np.cos(np.pi * t / T))
    body = ellipse(S)
    R = np.stack([rot(a) for a in th])
    frames = np.einsum("tij,nj->tni", R, body) + np.column_stack([0.2 * UM * t / T, 0 * t])[:, None]
    return t, frames, T


def test_jeffery_tumbling_gives_the_exact_period():
    t, frames, T = jeffery_frames()
    h = angle_histories(frames, N // 4)
    assert np.max(np.abs(h["phi"])) < 1e-9                 # rigid: the dimple stays put
    res = classify_motion(t, h["theta"], h["phi"])
    assert res.kind == "tumbling"
    assert res.events == "BBBB"
    # θ = -90° (mod 180°) at t = T/2 + kT
    assert res.event_times == pytest.approx(T / 2 + T * np.arange(4), rel=1e-7)
    assert res.tumbling_periods == pytest.approx(np.full(3, T), rel=1e-7)
    assert res.tank_treading_periods.size == 0
    assert np.isnan(res.theta_mean) and np.isnan(res.tb_per_cycle)
    # the same periods by the route from the initial angle (angles.rotation_periods)
    assert rotation_periods(t, h["theta"])[1:] == pytest.approx(np.full(3, T), rel=1e-6)
    # a Jeffery orbit turns by π in one period from any angle, by 2π in two; not by 100π in the record
    assert time_to_turn(t, h["theta"], np.pi) - t[0] == pytest.approx(T, rel=1e-6)
    assert time_to_turn(t, h["theta"], 2 * np.pi) - t[0] == pytest.approx(2 * T, rel=1e-6)
    assert np.isnan(time_to_turn(t, h["theta"], 100 * np.pi))
    # η of the dimple particle starts at +90° and turns clockwise with the cell: it jumps from
    # -180° to 180° when the cell has turned by 270°, and again after each full turn
    ev = rotation_events(t, h["eta"], 2 * np.pi)
    assert ev == pytest.approx([1.5 * T, 3.5 * T], rel=1e-7)


def test_tumbling_with_noise_counts_each_turn_once():
    t, frames, T = jeffery_frames(per_halfturn=200)
    h = angle_histories(frames, N // 4)
    rng = np.random.default_rng(3)
    noisy = lambda a: a + np.radians(0.5) * rng.standard_normal(a.shape)  # noqa: E731
    res = classify_motion(t, noisy(h["theta"]), noisy(h["phi"]))
    assert res.kind == "tumbling" and res.events == "BBBB"
    assert res.tumbling_periods == pytest.approx(np.full(3, T), rel=0.01)


def tank_treading_frames(theta0=np.radians(25.0), Omega=300.0, n=2000, turns=2.3):
    """Particles moving clockwise along a fixed ellipse, s_i(t) = π/2 + 2πi/N - Ω t: particle 0
    starts in the 'dimple' (short axis); θ = θ0 for all t; φ passes ±90° at Ω t = π/2 + kπ."""
    t = np.linspace(0.0, turns * 2 * np.pi / Omega, n + 1)
    s = np.pi / 2 + S[None, :] - Omega * t[:, None]
    frames = ellipse(s.ravel(), beta=theta0).reshape(t.size, N, 2)
    frames += np.column_stack([1e-3 * t, 0 * t])[:, None]    # drifting with the flow
    return t, frames, np.pi / Omega


def test_tank_treading_polygon_gives_the_exact_period():
    t, frames, T = tank_treading_frames()
    h = angle_histories(frames, 0)
    res = classify_motion(t, h["theta"], h["phi"])
    assert res.kind == "tank-treading"
    assert res.events == "TTTTT"                           # 2.3 turns: 4.6 half turns
    assert res.event_times == pytest.approx(T / 2 + T * np.arange(5), rel=1e-7)
    assert res.tank_treading_periods == pytest.approx(np.full(4, T), rel=1e-7)
    assert res.tumbling_periods.size == 0
    assert res.theta_mean == pytest.approx(np.radians(25.0), abs=1e-10)
    assert res.theta_amplitude < 1e-10


def test_classify_records_from_the_history_rows():
    t, frames, T = tank_treading_frames(n=600)
    membrane = SpringRing2D(Ring2DParameters(N=N))
    ref = CellReference.from_positions(membrane, frames[0], marked=0)
    rows = [record_cell(membrane, X, tk, ref) for tk, X in zip(t, frames)]
    res = classify_records(rows)
    assert res.kind == "tank-treading"
    assert res.tank_treading_periods == pytest.approx(np.full(4, T), rel=1e-5)
    cols = {k: np.array([r[k] for r in rows]) for k in CELL_RECORD_COLUMNS}
    assert classify_records(cols).events == "TTTTT"
    assert np.all(np.abs(cols["area_error"]) < 1e-12)


def test_swinging_amplitude_mean_and_period():
    T, th0, A = 0.04, np.radians(10.0), np.radians(15.0)
    t = np.linspace(0.0, 5.25 * T, 2626)
    theta = th0 + A * np.sin(2 * np.pi * t / T)
    phi = wrap(np.pi * t / T - np.pi / 3, np.pi)     # φ advances by π per swing (§3.3)
    res = classify_motion(t, theta, phi)
    assert res.kind == "swinging"
    assert res.theta_mean == pytest.approx(th0, abs=1e-6)
    assert res.theta_amplitude == pytest.approx(A, abs=1e-4)
    assert res.tank_treading_periods == pytest.approx(np.full(4, T), rel=1e-9)
    # TT events at t = (5/6 + k) T, k = 0..4; θ rises through θ0 at t = T, ..., 4T in between
    assert res.event_times == pytest.approx((5 / 6 + np.arange(5)) * T, rel=1e-9)
    assert res.swing_periods == pytest.approx(np.full(3, T), rel=1e-6)
    # the same history with a 0.5° swing is tank-treading (threshold 1°), with 2° it is not
    small = th0 + np.radians(0.5) * np.sin(2 * np.pi * t / T)
    assert classify_motion(t, small, phi).kind == "tank-treading"
    assert classify_motion(t, th0 + np.radians(2.0) * np.sin(2 * np.pi * t / T), phi).kind \
        == "swinging"
    assert classify_motion(t, small, phi, tank_treading_amplitude=np.radians(0.1)).kind \
        == "swinging"


def asymmetric_swing(t, rise, fall, mean, amplitude):
    """θ(t) of a swing that rises from mean - amplitude to mean + amplitude in ``rise`` and falls
    back in ``fall`` (half cosines, smooth extrema), a minimum at t = 0."""
    s = np.mod(t, rise + fall)
    return np.where(s < rise, mean - amplitude * np.cos(np.pi * s / rise),
                    mean + amplitude * np.cos(np.pi * (s - rise) / fall))


def test_swing_extrema_read_the_upward_and_downward_swing_times():
    """§3.3: the cell swings up faster than down (27 against 164 ms in Figures 3.11, 3.12); a swing
    of known rise and fall times gives them back to one sample spacing, its extrema to the change
    of θ over one sample, and noise about the mean adds no extrema."""
    rise, fall, th0, A = 0.027, 0.164, np.radians(12.0), np.radians(6.0)
    P = rise + fall
    # starts inside the excursion of the minimum at t = 0 (cut: left out), ends back inside the
    # band after the maximum at 4 P + rise (whole: kept)
    t = np.linspace(-0.05 * P, 4.6 * P, 4000)
    h = t[1] - t[0]
    theta = asymmetric_swing(t, rise, fall, th0, A)
    sw = swing_extrema(t, theta, th0, 0.5 * A)
    assert sw.t_min == pytest.approx(np.arange(1, 5) * P, abs=h)
    assert sw.t_max == pytest.approx(np.arange(0, 5) * P + rise, abs=h)
    assert sw.theta_min == pytest.approx(np.full(4, th0 - A), abs=A * (np.pi * h / rise) ** 2)
    assert sw.theta_max == pytest.approx(np.full(5, th0 + A), abs=A * (np.pi * h / rise) ** 2)
    assert sw.rise == pytest.approx(np.full(4, rise), abs=h)
    assert sw.fall == pytest.approx(np.full(4, fall), abs=h)
    # a history that ends inside an excursion (the maximum at 4 P + rise not yet reached) drops it
    cut = t <= 4 * P + 0.5 * rise
    assert swing_extrema(t[cut], theta[cut], th0, 0.5 * A).t_max.size == 4
    # and one that starts inside the band keeps its first minimum
    t2 = np.linspace(-0.3 * P, 4.6 * P, 4000)
    assert swing_extrema(t2, asymmetric_swing(t2, rise, fall, th0, A), th0, 0.5 * A).t_min[0] \
        == pytest.approx(0.0, abs=t2[1] - t2[0])
    noisy = theta + np.radians(0.5) * np.sin(2 * np.pi * t / (P / 97))
    assert np.diff(swing_extrema(t, noisy, th0, 0.5 * A).t_max) == pytest.approx(np.full(4, P), rel=0.02)
    # the same through classify_motion: φ advances by π per swing cycle
    phi = wrap(np.pi * t / P, np.pi)
    res = classify_motion(t, theta, phi)
    assert res.kind == "swinging" and res.swing is not None
    assert np.mean(res.swing.fall) / np.mean(res.swing.rise) == pytest.approx(fall / rise, rel=0.05)
    with pytest.raises(ValueError, match="hysteresis = 0.0: expected a positive angle"):
        swing_extrema(t, theta, th0, 0.0)
    assert swing_extrema(t, np.full_like(t, th0), th0, 0.5 * A).rise.size == 0


def event_history(sequence, T_tb=0.03, T_tt=0.05, m=200):
    """One segment per letter of ``sequence``: 'B' a tumbling (θ turns by -π, smoothly; φ wobbles
    by ±0.3 rad), 'T' a tank-treading (φ advances by π; θ swings by ±0.3 rad); each event (jump of
    the wrapped angle) at mid-segment. Returns t, wrapped θ, wrapped φ."""
    tau = np.linspace(0.0, 1.0, m, endpoint=False)
    ramp = tau - np.sin(2 * np.pi * tau) / (2 * np.pi)        # 0 -> 1, symmetric about 1/2
    wob = 0.3 * np.sin(2 * np.pi * tau)
    ts, ths, phs = [], [], []
    t0, th, ph = 0.0, 0.1, 0.0
    for kind in sequence:
        T = T_tb if kind == "B" else T_tt
        ts.append(t0 + T * tau)
        if kind == "B":
            ths.append(th - np.pi * ramp)
            phs.append(ph + wob)
            th -= np.pi
        else:
            ths.append(th + wob)
            phs.append(ph + np.pi * ramp)
            ph += np.pi
        t0 += T
    return (np.concatenate(ts), wrap(np.concatenate(ths), np.pi),
            wrap(np.concatenate(phs), np.pi))


@pytest.mark.parametrize("n_tb,n_tt", [(2, 3), (1, 4), (3, 1)])
def test_intermittent_counts_per_cycle(n_tb, n_tt):
    t, theta, phi = event_history(("B" * n_tb + "T" * n_tt) * 4)
    res = classify_motion(t, theta, phi)
    assert res.kind == "intermittent"
    assert res.events == ("B" * n_tb + "T" * n_tt) * 4
    assert (res.tb_per_cycle, res.tt_per_cycle) == (n_tb, n_tt)
    assert res.tumbling_periods == pytest.approx(np.full(4 * (n_tb - 1), 0.03), rel=1e-9)
    assert res.tank_treading_periods == pytest.approx(np.full(4 * (n_tt - 1), 0.05), rel=1e-9)


def test_intermittent_runs_cut_by_the_window_are_left_out():
    # the history starts one tumbling into a TB run and ends two tank-treadings into a TT run
    t, theta, phi = event_history("B" + "TTTBB" * 3 + "TT")
    res = classify_motion(t, theta, phi)
    assert res.kind == "intermittent"
    assert res.tb_runs == (2, 2, 2) and res.tt_runs == (3, 3, 3)
    assert (res.tb_per_cycle, res.tt_per_cycle) == (2.0, 3.0)


def test_rotation_events_report_the_first_passage_of_a_dithering_angle():
    rng = np.random.default_rng(5)
    t = np.linspace(0.0, 1.0, 1001)
    phi = -0.2 + 2.5 * t + 0.03 * rng.standard_normal(t.size)   # noise >> step per sample
    ev = rotation_events(t, phi, np.pi)
    assert ev.size == 1
    j = np.argmax(phi >= np.pi / 2)                             # first sample past +90°
    assert t[j - 1] <= ev[0] <= t[j]
    # passing back and forth across -90°/+90° of the wrapped angle counts once
    assert classify_motion(t, 0 * t + 0.1, wrap(phi, np.pi)).events == "T"


def test_transient_and_undetermined():
    # at rest, or no jump at all: undetermined
    t = np.linspace(0.0, 1.0, 101)
    assert classify_motion(t, 0.2 + 0 * t, 0.1 * np.sin(5 * t)).kind == "undetermined"
    # one tumbling only: too short to call it tumbling
    assert classify_motion(t, wrap(0.1 - 1.2 * np.pi * t, np.pi), 0 * t).kind == "undetermined"
    # three tumblings, then swinging: a single switch is a transition, not intermittency ...
    t, theta, phi = event_history("BBBTTTT")
    res = classify_motion(t, theta, phi)
    assert res.kind == "undetermined" and res.events == "BBBTTTT"
    # ... and once the tumbling part is skipped as a transient, it is swinging
    res = classify_motion(t, theta, phi, transient=3 * 0.03)
    assert res.kind == "swinging" and res.events == "TTTT"
    assert res.tank_treading_periods == pytest.approx(np.full(3, 0.05), rel=1e-9)
    with pytest.raises(ValueError, match="transient"):
        classify_motion(t, theta, phi, transient=10.0)


def test_shape_distance_sees_the_shape_not_the_particles():
    """shape_distance: 0 for the same polygon translated or with its particles moved round it
    (tank-treading), ε r between concentric regular polygons scaled by 1 + ε (rms: the inner
    polygon's vertices are ε r cos(π/n) from the outer one), and
    a - b (max) between an ellipse and its quarter turn (the orientation is part of the shape in
    the mass-centre frame)."""
    from rbc_fem.analysis import polygon_distance, shape_distance

    th = np.linspace(0, 2 * np.pi, 76, endpoint=False)
    r, a, b = 2.8e-6, 3.5e-6, 1.5e-6
    ring = np.stack([r * np.cos(th), r * np.sin(th)], axis=1)
    assert shape_distance(ring, np.roll(ring, 7, axis=0) + [1e-6, -2e-6]) < 1e-20
    assert shape_distance(ring, 1.01 * ring) == pytest.approx(0.01 * r, rel=1e-9)
    # rms: the outer vertices are 0.01 r from the inner polygon, the inner ones 0.01 r cos(π/76) from the outer
    c = np.cos(np.pi / 76)
    assert shape_distance(ring, 1.01 * ring, rms=True) == pytest.approx(0.01 * r * np.sqrt((1 + c**2) / 2), rel=1e-9)
    ellipse = np.stack([a * np.cos(th), b * np.sin(th)], axis=1)
    turned = ellipse[:, ::-1]
    assert shape_distance(ellipse, turned) == pytest.approx(a - b, rel=1e-3)
    assert 0.3 * (a - b) < shape_distance(ellipse, turned, rms=True) < 0.8 * (a - b)  # rms < max
    # one-sided: a small polygon inside a big one is close to it only one way round
    assert polygon_distance(0.5 * ring, ring) == pytest.approx(0.5 * r * np.cos(np.pi / 76), rel=1e-9)
    assert polygon_distance(ring, 0.5 * ring) == pytest.approx(0.5 * r, rel=1e-9)


def test_aligned_shape_distance_takes_out_the_orientation_too():
    """aligned_shape_distance: 0 between an ellipse and itself turned by any angle (either sign
    of its axis), moved, its particles rolled round it; δ between semi-axes (a, b) and (a + δ, b)
    however each is turned; a change of shape shows where shape_distance only sees the turn."""
    from rbc_fem.analysis import aligned_shape_distance, shape_distance

    th = np.linspace(0, 2 * np.pi, 76, endpoint=False)
    a, b, d = 3.5e-6, 1.5e-6, 0.1e-6

    def ellipse(a, b, turn, shift=(0.0, 0.0), roll=0):
        E = np.stack([a * np.cos(th), b * np.sin(th)], axis=1)
        c, s = np.cos(turn), np.sin(turn)
        return np.roll(E @ np.array([[c, s], [-s, c]]) + shift, roll, axis=0)

    E = ellipse(a, b, 0.0)
    for turn in (0.3, -1.2, 2.9, np.pi / 2):
        assert aligned_shape_distance(E, ellipse(a, b, turn, (4e-6, -1e-6), 11)) < 1e-12 * a
        assert aligned_shape_distance(ellipse(a, b, -0.4), ellipse(a + d, b, turn, roll=5)) \
            == pytest.approx(d, rel=1e-3)
    assert shape_distance(E, ellipse(a, b, np.pi / 2)) == pytest.approx(a - b, rel=1e-3)
    # a shape without the half-turn symmetry (an egg): its long axis may come out either way round
    r = 2.8e-6 * (1 + 0.2 * np.cos(th))
    egg = np.stack([r * np.cos(th), 0.6 * r * np.sin(th)], axis=1)
    for turn in (2.9, -0.7, np.pi):
        c, s = np.cos(turn), np.sin(turn)
        assert aligned_shape_distance(egg, np.roll(egg @ np.array([[c, s], [-s, c]]), 9, axis=0)) < 1e-12 * a
