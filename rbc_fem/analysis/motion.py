"""The type of the cell motion in shear flow from the histories θ(t), φ(t), following §3.2-§3.4.

§3.2 reads the motion off the jumps of the two wrapped angles, both restricted to [-90°, 90°]:

* tumbling (TB): θ decreases monotonously to -90° and jumps to 90° (the cell turns by 180°),
  while φ only has local maxima and minima inside (-90°, 90°);
* swinging: the opposite, θ has its extrema inside (-90°, 90°) while φ increases monotonously to
  90° and jumps to -90° (the marked particle passes the rim: the membrane tank-treads, TT);
  pure tank-treading is the special case of a negligible oscillation of θ (§3.2, Figure 3.6);
* intermittent (§3.4): both kinds of jump, in cycles of n_TB tumblings and n_TT tank-treadings.

Here a *jump* of an angle of period p is a passage of the unwrapped angle through a level
(k + ½) p, the wrapped value jumping between ±p/2. Jumps are counted on the ratchet
max_{t' ≤ t} of the unwrapped angle taken in its direction of net drift, so that a history which
dithers about a level (noise, or a swing back) counts once, and a full turn only after the angle
has gone past the previous one. With p = π this gives the TB events (θ) and the TT events (φ);
with p = 2π, :func:`rotation_events` also reads the tumbling of η in Poiseuille flow (§3.5).

Periods. A tumbling period is the time between two successive TB events (θ turns by π, as
:func:`.angles.rotation_periods`); a tank-treading period the time between two successive TT
events, i.e. the marked particle advances by half the membrane relative to the cell, φ by π:
§3.3's swing cycle, after which the cell has the same shape and θ and φ has shifted by 180°
(the marked particle's full trip round the membrane is two such periods). Periods are only taken
between two events of the same kind with no event of the other kind between them.

Thresholds (module constants, each overridable in :func:`classify_motion`):

* :data:`MIN_EVENTS` = 2: a pure motion needs at least two jumps of its angle after the
  transient (one full period observed); fewer is "undetermined".
* :data:`TANK_TREADING_AMPLITUDE` = 1°: a swinging motion whose θ amplitude (half the peak-to-peak
  range over whole TT periods) is below it is "tank-treading". §3.2 only says "so small that it
  can be neglected"; 1° is our choice, well below the swing amplitudes of Figure 3.8.
* :data:`MIN_RUNS_INTERMITTENT` = 3: "intermittent" needs both kinds of event in at least three
  runs (e.g. TB…TB, TT…TT, TB…TB) so that the alternation is seen to recur; a single switch from
  one kind to the other (a transient) is "undetermined".
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["MotionResult", "SwingExtrema", "classify_motion", "classify_records", "rotation_events", "swing_extrema",
           "MOTION_KINDS", "MIN_EVENTS", "TANK_TREADING_AMPLITUDE", "MIN_RUNS_INTERMITTENT"]

MOTION_KINDS = ("tumbling", "swinging", "tank-treading", "intermittent", "undetermined")
MIN_EVENTS = 2
TANK_TREADING_AMPLITUDE = float(np.radians(1.0))
MIN_RUNS_INTERMITTENT = 3

_NONE = np.zeros(0)


@dataclass(frozen=True)
class MotionResult:
    """The motion found by :func:`classify_motion`. Times in s, angles in rad.

    kind:                  one of :data:`MOTION_KINDS`.
    tumbling_periods:      times between successive TB events (θ turns by π).
    tank_treading_periods: times between successive TT events (φ advances by π).
    theta_mean:            time average of θ over whole TT periods (swinging, tank-treading;
                           else nan), in (-π/2, π/2].
    theta_amplitude:       half the peak-to-peak range of θ over the same interval (else nan).
    swing_periods:         times between successive upward passages of θ through theta_mean
                           (swinging only; a swing cycle, §3.3).
    swing:                 the extrema of θ over the analysed history (after the transient)
                           and the upward and downward swing times between them
                           (:func:`swing_extrema`; swinging only).
    tb_per_cycle:          mean number of TB events per intermittent cycle (intermittent; else
                           nan), over the complete runs (the first and last runs, possibly cut
                           by the window, are left out when there are three or more runs).
    tt_per_cycle:          the same for the TT events.
    tb_runs, tt_runs:      the run lengths those means are taken over.
    events:                the event sequence after the transient, 'B' for TB and 'T' for TT.
    event_times:           the times of those events.
    window:                (start, end) of the analysed history.
    """

    kind: str
    tumbling_periods: np.ndarray = field(default_factory=lambda: _NONE)
    tank_treading_periods: np.ndarray = field(default_factory=lambda: _NONE)
    theta_mean: float = float("nan")
    theta_amplitude: float = float("nan")
    swing_periods: np.ndarray = field(default_factory=lambda: _NONE)
    swing: "SwingExtrema | None" = None
    tb_per_cycle: float = float("nan")
    tt_per_cycle: float = float("nan")
    tb_runs: tuple = ()
    tt_runs: tuple = ()
    events: str = ""
    event_times: np.ndarray = field(default_factory=lambda: _NONE)
    window: tuple = (float("nan"), float("nan"))


def _histories(t, *angles, names=("theta", "phi")):
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or t.size < 2 or not np.all(np.diff(t) > 0):
        raise ValueError(f"t has shape {t.shape}: expected at least 2 increasing times")
    out = [t]
    for name, a in zip(names, angles):
        a = np.asarray(a, dtype=float)
        if a.shape != t.shape or not np.all(np.isfinite(a)):
            raise ValueError(f"{name} has shape {a.shape}: expected {t.shape}, finite (rad)")
        out.append(a)
    return out


def _after_transient(t, theta, phi, transient: float):
    """The checked histories without their first ``transient`` seconds (at least 2 samples left)."""
    t, theta, phi = _histories(t, theta, phi)
    keep = t >= t[0] + transient
    if keep.sum() < 2:
        raise ValueError(f"transient = {transient!r} s leaves fewer than 2 samples of the "
                         f"history [{t[0]:.6g}, {t[-1]:.6g}] s")
    return t[keep], theta[keep], phi[keep]


def rotation_events(t, angle, period: float = np.pi) -> np.ndarray:
    """Times at which the angle (wrapped or not, rad) jumps: its unwrapped value, taken in its
    direction of net drift, passes a new level (k + ½)·period (the wrapped value jumps between
    ±period/2), by linear interpolation between samples. A passage only counts if it goes beyond
    all earlier ones (ratchet), so a bounded oscillation gives none and noise about a level one.
    ``period`` = π for θ and φ (§3.2), 2π for η (§3.5)."""
    t, a = _histories(t, angle, names=("angle",))
    u = np.unwrap(a, period=period)
    s = u if u[-1] >= u[0] else -u       # drift direction: the levels are symmetric about 0
    r = np.maximum.accumulate(s)
    k0 = np.floor(s[0] / period - 0.5) + 1.0
    levels = (np.arange(k0, np.floor(r[-1] / period - 0.5) + 1.0) + 0.5) * period
    j = np.searchsorted(r, levels, side="left")   # first sample with r ≥ level: s[j-1] < level
    levels, j = levels[j >= 1], j[j >= 1]
    w = (levels - s[j - 1]) / (s[j] - s[j - 1])
    return t[j - 1] + w * (t[j] - t[j - 1])


def _runs(labels: str):
    """[(label, length), ...] of the runs of equal labels."""
    if not labels:
        return []
    a = np.frombuffer(labels.encode(), dtype=np.uint8)
    starts = np.flatnonzero(np.r_[True, a[1:] != a[:-1]])
    lengths = np.diff(np.r_[starts, a.size])
    return [(labels[i], int(n)) for i, n in zip(starts, lengths)]


def _same_kind_periods(times, labels, kind):
    lab = np.frombuffer(labels.encode(), dtype=np.uint8) if labels else np.zeros(0, np.uint8)
    k = ord(kind)
    both = (lab[1:] == k) & (lab[:-1] == k)
    return np.diff(times)[both]


def _time_average(t, a, t0, t1):
    """(1/(t1-t0)) ∫ a dt over [t0, t1] (trapezoid, the ends interpolated), and min, max there."""
    inside = (t > t0) & (t < t1)
    tt = np.r_[t0, t[inside], t1]
    aa = np.r_[np.interp(t0, t, a), a[inside], np.interp(t1, t, a)]
    return float(np.trapezoid(aa, tt) / (t1 - t0)), float(aa.min()), float(aa.max())


def _upward_passages(t, a, level, hysteresis):
    """Times at which a passes upwards through ``level`` after having been below
    level - hysteresis, once above level + hysteresis again (a Schmitt trigger)."""
    state = np.where(a > level + hysteresis, 1, np.where(a < level - hysteresis, -1, 0))
    idx = np.flatnonzero(state)
    if idx.size < 2:
        return _NONE
    rises = np.flatnonzero((state[idx[:-1]] == -1) & (state[idx[1:]] == 1))
    times = []
    for lo, hi in zip(idx[rises], idx[rises + 1]):   # one per swing: a few, not per sample
        seg = a[lo:hi + 1]
        c = lo + np.flatnonzero((seg[:-1] < level) & (seg[1:] >= level))[-1]
        times.append(t[c] + (level - a[c]) / (a[c + 1] - a[c]) * (t[c + 1] - t[c]))
    return np.asarray(times)


@dataclass(frozen=True)
class SwingExtrema:
    """The alternating extrema of a swinging θ(t) (:func:`swing_extrema`). Times in s, angles in rad.

    t_min, theta_min: the local minima (the cell at its lowest inclination);
    t_max, theta_max: the local maxima;
    rise:             each upward swing, from a minimum to the next maximum (Figure 3.11);
    fall:             each downward swing, from a maximum to the next minimum (Figure 3.12).
    """

    t_min: np.ndarray
    theta_min: np.ndarray
    t_max: np.ndarray
    theta_max: np.ndarray
    rise: np.ndarray
    fall: np.ndarray


def swing_extrema(t, theta, level: float, hysteresis: float) -> SwingExtrema:
    """The local minima and maxima of a swinging θ(t) (rad, unwrapped about its mean) and the
    upward and downward swing times between them, §3.3 (Figures 3.11 and 3.12: "swinging
    downwards takes much more effort than swinging upwards").

    θ is split into excursions above ``level`` + ``hysteresis`` and below ``level`` -
    ``hysteresis`` (a Schmitt trigger, so noise about the level makes no extra extrema); the
    extremum of each excursion is its largest (smallest) sample, so the times are good to one
    sample spacing (a parabola through three samples is no better: the two sides of an extremum
    of a swing have different curvatures). An excursion at an end of the history counts only if
    θ is back inside the band before that end (else its extremum may lie beyond it). ``rise``
    pairs each minimum with the next maximum, ``fall`` each maximum with the next minimum."""
    t, theta = _histories(t, theta, names=("theta",))
    if not hysteresis > 0:
        raise ValueError(f"hysteresis = {hysteresis!r}: expected a positive angle (rad)")
    state = np.where(theta > level + hysteresis, 1, np.where(theta < level - hysteresis, -1, 0))
    idx = np.flatnonzero(state)
    empty = SwingExtrema(*(_NONE,) * 6)
    if idx.size == 0:
        return empty
    st = state[idx]
    starts = np.flatnonzero(np.r_[True, st[1:] != st[:-1]])   # excursions: runs of one sign
    first, last = idx[starts], np.r_[idx[starts[1:] - 1], idx[-1]]
    sign = st[starts]
    # whole excursions only: one that touches an end of the history may be cut by it
    keep = np.arange(int(first[0] == 0), starts.size - int(last[-1] == theta.size - 1))
    ext = np.array([lo + (np.argmax if sign[k] > 0 else np.argmin)(theta[lo:hi + 1])
                    for k, lo, hi in zip(keep, first[keep], last[keep])])   # one per swing
    if ext.size == 0:
        return empty
    tv, av = t[ext], theta[ext]
    up = sign[keep] > 0
    kind = np.where(up, 1, -1)
    dt = np.diff(tv)
    rise = dt[(kind[:-1] == -1) & (kind[1:] == 1)]
    fall = dt[(kind[:-1] == 1) & (kind[1:] == -1)]
    return SwingExtrema(tv[~up], av[~up], tv[up], av[up], rise, fall)


def classify_motion(t, theta, phi, transient: float = 0.0, *, min_events: int = MIN_EVENTS,
                    tank_treading_amplitude: float = TANK_TREADING_AMPLITUDE,
                    min_runs_intermittent: int = MIN_RUNS_INTERMITTENT) -> MotionResult:
    """Classify the motion of a cell in shear flow from the histories t (s), θ(t), φ(t) (rad,
    wrapped as recorded or unwrapped), §3.2-§3.4; see the module docstring for the criteria and
    thresholds. The first ``transient`` seconds (from t[0]) are left out. The samples must be
    close enough that neither angle moves by π/2 between two."""
    t, theta, phi = _after_transient(t, theta, phi, transient)
    window = (float(t[0]), float(t[-1]))
    t_tb = rotation_events(t, theta, np.pi)
    t_tt = rotation_events(t, phi, np.pi)
    times = np.r_[t_tb, t_tt]
    order = np.argsort(times, kind="stable")
    times = times[order]
    labels = "".join(np.array(["B"] * t_tb.size + ["T"] * t_tt.size, dtype="<U1")[order])
    common = dict(events=labels, event_times=times, window=window,
                  tumbling_periods=_same_kind_periods(times, labels, "B"),
                  tank_treading_periods=_same_kind_periods(times, labels, "T"))
    n_tb, n_tt = t_tb.size, t_tt.size

    if n_tb >= min_events and n_tt == 0:
        return MotionResult("tumbling", **common)

    if n_tt >= min_events and n_tb == 0:
        th = np.unwrap(theta, period=np.pi)
        mean, lo, hi = _time_average(t, th, t_tt[0], t_tt[-1])
        amplitude = 0.5 * (hi - lo)
        mean_wrapped = float(np.pi / 2 - np.mod(np.pi / 2 - mean, np.pi))
        if amplitude < tank_treading_amplitude:
            return MotionResult("tank-treading", theta_mean=mean_wrapped,
                                theta_amplitude=amplitude, **common)
        inside = (t >= t_tt[0]) & (t <= t_tt[-1])
        up = _upward_passages(t[inside], th[inside], mean, 0.5 * amplitude)
        return MotionResult("swinging", theta_mean=mean_wrapped, theta_amplitude=amplitude,
                            swing_periods=np.diff(up),
                            swing=swing_extrema(t, th, mean, 0.5 * amplitude), **common)

    runs = _runs(labels)
    if n_tb and n_tt and len(runs) >= min_runs_intermittent:
        complete = runs[1:-1] if len(runs) >= 3 else runs

        def lengths(kind):
            inner = [n for k, n in complete if k == kind]
            return tuple(inner or [n for k, n in runs if k == kind])

        tb_runs, tt_runs = lengths("B"), lengths("T")
        return MotionResult("intermittent", tb_per_cycle=float(np.mean(tb_runs)),
                            tt_per_cycle=float(np.mean(tt_runs)), tb_runs=tb_runs,
                            tt_runs=tt_runs, **common)

    return MotionResult("undetermined", **common)


def classify_records(rows, transient: float = 0.0, **thresholds) -> MotionResult:
    """:func:`classify_motion` of a cell history given as the rows of
    :func:`.diagnostics.record_cell` (a sequence of dicts) or as a mapping of columns
    (``t_s``, ``theta_deg``, ``phi_deg``, e.g. read back from the CSV)."""
    if isinstance(rows, dict):
        cols = rows
    else:
        cols = {k: [r[k] for r in rows] for k in ("t_s", "theta_deg", "phi_deg")}
    return classify_motion(np.asarray(cols["t_s"], float), np.radians(cols["theta_deg"]),
                           np.radians(cols["phi_deg"]), transient, **thresholds)
