"""The inclination angle θ of a 2D cell (Figure 2.1b) and the tumbling period.

θ is the angle between the flow direction (x) and the cell's long axis, the principal axis of
largest second moment of the membrane points about their centroid, in (-90°, 90°]. As an axis it
is defined modulo 180°: :func:`unwrap_axis_angle` removes the jumps, and a tumbling cell's
unwrapped angle then decreases by 180° per period (clockwise in the shear u = γ̇ y).
"""

from __future__ import annotations

import numpy as np

__all__ = ["inclination_angle", "unwrap_axis_angle", "rotation_periods", "time_to_turn"]


def inclination_angle(X: np.ndarray) -> float:
    """θ in radians, in (-π/2, π/2], of the long axis of the points X (n, 2)."""
    Y = X - X.mean(axis=0)
    w, v = np.linalg.eigh(Y.T @ Y)
    a = v[:, -1]
    th = np.arctan2(a[1], a[0])
    if th <= -np.pi / 2:
        th += np.pi
    elif th > np.pi / 2:
        th -= np.pi
    return float(th)


def unwrap_axis_angle(theta: np.ndarray) -> np.ndarray:
    """Unwrap an axis angle (period π)."""
    return np.unwrap(2.0 * np.asarray(theta)) / 2.0


def _turned(theta) -> np.ndarray:
    """The rotation of the axis so far, |θ(t) - θ(t₀)| unwrapped, as a running maximum (monotone)."""
    u = unwrap_axis_angle(theta)
    sign = -1.0 if u[-1] < u[0] else 1.0
    return np.maximum.accumulate(sign * (u - u[0]))


def time_to_turn(t: np.ndarray, theta: np.ndarray, angle: float) -> float:
    """The first time at which the axis has turned by ``angle`` (rad) from θ(t₀), by linear
    interpolation between records; nan if it has not turned that far."""
    s = _turned(theta)
    return float(np.interp(angle, s, np.asarray(t))) if s[-1] >= angle else float("nan")


def rotation_periods(t: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Times taken by each successive rotation of the axis by π (tumbling periods), by linear
    interpolation of the unwrapped angle at the levels θ₀ - kπ."""
    t = np.asarray(t)
    s = _turned(theta)
    levels = np.arange(np.pi, s.max(), np.pi)
    crossings = np.interp(levels, s, t) if levels.size else np.zeros(0)
    times = np.concatenate([[t[0]], crossings])
    return np.diff(times)
