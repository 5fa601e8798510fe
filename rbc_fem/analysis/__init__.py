"""Diagnostics of the cell motion (§3.2, §3.5)."""

from .angles import inclination_angle, rotation_periods, unwrap_axis_angle  # noqa: F401

__all__ = ["inclination_angle", "unwrap_axis_angle", "rotation_periods"]
