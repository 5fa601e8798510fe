"""The motion of a 3D cell in shear flow (§4.3): tumbling or tank-treading, by half cycles.

§4.3 tells the two motions apart over a half cycle: a tumbling half cycle makes a 180°
*orientation shift* (the cell's axis turns) and a 0° *phase shift* (the marked particle keeps its
place on the membrane); a tank-treading one a 0° orientation shift (the axis only swings) and a
180° phase shift (the marked dimple particle travels to the other dimple). The orientation is the
inclination θ in the shear plane and the phase the marked particle's φ in the cell's frame
(:mod:`rbc_fem.analysis.cell3d`), both of period π, as in 2D (§3.2). A half cycle ends where one of
the two angles passes its next level (k + ½)π (:func:`rbc_fem.analysis.motion.rotation_events`): it
is the interval between two successive such events of the same angle with none of the other's
between them, over which the shifts are read. A half cycle is tumbling if |Δθ| > 90° and
|Δφ| < 90°, tank-treading if the reverse (by construction one shift is 180°; the other lies in
(-180°, 180°)); a run is "tumbling" or "tank-treading" when its half cycles all are and there are
at least :data:`MIN_HALF_CYCLES`, "intermittent" when both kinds occur, else "undetermined".

The tank-treading frequency f is the rate of the marked particle's trips round the membrane
(one trip: φ advances by 2π, two half cycles): 1 / (2 × the mean tank-treading half-cycle time)
when there are such half cycles, else |dφ/dt| / 2π from a least-squares line through the
unwrapped φ (Figure 4.7 plots f / K).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .motion import _after_transient, _histories, rotation_events

__all__ = ["HalfCycle", "Motion3D", "MIN_HALF_CYCLES", "half_cycles", "tank_treading_frequency",
           "classify_motion_3d", "classify_records_3d"]

#: a pure motion needs at least this many half cycles of its kind (one: two events of its angle,
#: as the 2D classifier's MIN_EVENTS; §4.3 reads the motion off one half cycle)
MIN_HALF_CYCLES = 1


@dataclass(frozen=True)
class HalfCycle:
    """One half cycle: its start and end (s), the orientation shift Δθ and the phase shift Δφ over
    it (rad, unwrapped), and its kind ('tumbling', 'tank-treading' or 'mixed')."""

    t0: float
    t1: float
    orientation_shift: float
    phase_shift: float
    kind: str


@dataclass(frozen=True)
class Motion3D:
    """The motion found by :func:`classify_motion_3d`.

    kind:               'tumbling', 'tank-treading', 'intermittent' or 'undetermined'.
    half_cycles:        the half cycles (:class:`HalfCycle`) of the analysed history.
    frequency:          the tank-treading frequency f (Hz; see the module docstring).
    theta_amplitude:    half the peak-to-peak range of the unwrapped θ over the tank-treading half
                        cycles (the swing, rad; nan without them).
    window:             (start, end) of the analysed history (s).
    """

    kind: str
    half_cycles: tuple[HalfCycle, ...] = field(default_factory=tuple)
    frequency: float = float("nan")
    theta_amplitude: float = float("nan")
    window: tuple[float, float] = (float("nan"), float("nan"))

    def as_dict(self, shear_rate: float = 0.0) -> dict:
        """A JSON-able summary (angles in degrees; f / K when ``shear_rate`` > 0), with the 2D
        summary's ``tumbling_periods`` and ``tank_treading_periods`` (s): the times of the tumbling
        and tank-treading half cycles (θ, resp. φ, advancing by π, as 2D's periods)."""
        d = {"kind": self.kind, "half_cycles": len(self.half_cycles),
             "tumbling_periods": [h.t1 - h.t0 for h in self.half_cycles if h.kind == "tumbling"],
             "tank_treading_periods": [h.t1 - h.t0 for h in self.half_cycles if h.kind == "tank-treading"],
             "orientation_shifts_deg": [float(np.degrees(h.orientation_shift)) for h in self.half_cycles],
             "phase_shifts_deg": [float(np.degrees(h.phase_shift)) for h in self.half_cycles],
             "half_cycle_times_s": [h.t1 - h.t0 for h in self.half_cycles],
             "tank_treading_frequency_hz": _finite(self.frequency),
             "theta_swing_amplitude_deg": _finite(np.degrees(self.theta_amplitude)),
             "window_s": [_finite(w) for w in self.window]}
        if shear_rate > 0:
            d["tank_treading_frequency_over_K"] = _finite(self.frequency / shear_rate)
        return d


def _finite(v) -> float | None:
    """v as a float, None where it is not finite (strict JSON has no NaN)."""
    v = float(v)
    return v if np.isfinite(v) else None


def _at(t, u, times):
    return np.interp(times, t, u)


def half_cycles(t, theta, phi) -> list[HalfCycle]:
    """The half cycles of the histories t (s), θ(t), φ(t) (rad, wrapped or not; samples close
    enough that neither moves by π/2 between two), see the module docstring."""
    t, theta, phi = _histories(t, theta, phi)
    th, ph = np.unwrap(theta, period=np.pi), np.unwrap(phi, period=np.pi)
    ev = sorted([(s, "B") for s in rotation_events(t, theta, np.pi)] +
                [(s, "T") for s in rotation_events(t, phi, np.pi)])
    out = []
    for (s0, k0), (s1, k1) in zip(ev, ev[1:]):
        if k0 != k1:
            continue
        dth, dph = _at(t, th, s1) - _at(t, th, s0), _at(t, ph, s1) - _at(t, ph, s0)
        kind = ("tumbling" if abs(dth) > np.pi / 2 > abs(dph) else
                "tank-treading" if abs(dph) > np.pi / 2 > abs(dth) else "mixed")
        out.append(HalfCycle(float(s0), float(s1), float(dth), float(dph), kind))
    return out


def tank_treading_frequency(t, phi, cycles: list[HalfCycle] | None = None) -> float:
    """f (Hz): from the tank-treading half cycles if any (``cycles``, default
    :func:`half_cycles` of φ alone), else the slope of the unwrapped φ (see the module docstring)."""
    t, phi = _histories(t, phi, names=("phi",))
    if cycles is None:
        ev = rotation_events(t, phi, np.pi)
        tt = np.diff(ev)
    else:
        tt = np.array([h.t1 - h.t0 for h in cycles if h.kind == "tank-treading"])
    if tt.size:
        return float(1.0 / (2.0 * tt.mean()))
    slope = np.polyfit(t - t[0], np.unwrap(phi, period=np.pi), 1)[0]
    return float(abs(slope) / (2.0 * np.pi))


def classify_motion_3d(t, theta, phi, transient: float = 0.0, *,
                       min_half_cycles: int = MIN_HALF_CYCLES) -> Motion3D:
    """Classify a 3D cell's motion from t (s), θ(t), φ(t) (rad) after the first ``transient``
    seconds, by the §4.3 half-cycle shifts (module docstring)."""
    t, theta, phi = _after_transient(t, theta, phi, transient)
    cycles = half_cycles(t, theta, phi)
    kinds = {h.kind for h in cycles}
    n = {k: sum(h.kind == k for h in cycles) for k in ("tumbling", "tank-treading")}
    if kinds == {"tumbling"} and n["tumbling"] >= min_half_cycles:
        kind = "tumbling"
    elif kinds == {"tank-treading"} and n["tank-treading"] >= min_half_cycles:
        kind = "tank-treading"
    elif n["tumbling"] and n["tank-treading"]:
        kind = "intermittent"
    else:
        kind = "undetermined"
    amplitude = float("nan")
    tt = [h for h in cycles if h.kind == "tank-treading"]
    if tt:
        inside = (t >= tt[0].t0) & (t <= tt[-1].t1)
        th = np.unwrap(theta, period=np.pi)[inside]
        if th.size:
            amplitude = 0.5 * float(np.ptp(th))
    return Motion3D(kind, tuple(cycles), tank_treading_frequency(t, phi, cycles), amplitude,
                    (float(t[0]), float(t[-1])))


def classify_records_3d(rows, transient: float = 0.0, **thresholds) -> Motion3D:
    """:func:`classify_motion_3d` of the history rows of a 3D cell (dicts with ``t_s``,
    ``theta_deg``, ``phi_deg``, as :meth:`rbc_fem.cells.network3d.Network3DCell.record` writes)
    or a mapping of those columns."""
    cols = rows if isinstance(rows, dict) else {k: [r[k] for r in rows] for k in ("t_s", "theta_deg", "phi_deg")}
    return classify_motion_3d(np.asarray(cols["t_s"], float), np.radians(cols["theta_deg"]),
                              np.radians(cols["phi_deg"]), transient, **thresholds)
