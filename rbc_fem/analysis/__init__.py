"""Diagnostics of the cell motion (§3.2, §3.5)."""

from .angles import inclination_angle, rotation_periods, time_to_turn, unwrap_axis_angle  # noqa: F401
from .diagnostics import (CELL_RECORD_COLUMNS, CellReference, aligned_shape_distance, angle_histories,  # noqa: F401
                          center_of_mass, dimple_particle, orientation_angle, phase_angle,
                          polygon_distance, record_cell, shape_distance, unwrap_orientation_angle,
                          unwrap_phase_angle)
from .motion import (MOTION_KINDS, MotionResult, SwingExtrema, classify_motion,  # noqa: F401
                     classify_records, rotation_events, swing_extrema)

__all__ = ["inclination_angle", "unwrap_axis_angle", "rotation_periods", "time_to_turn",
           "center_of_mass", "phase_angle", "orientation_angle", "unwrap_phase_angle",
           "unwrap_orientation_angle", "dimple_particle", "angle_histories", "CellReference",
           "CELL_RECORD_COLUMNS", "record_cell", "polygon_distance", "shape_distance", "aligned_shape_distance",
           "MotionResult", "MOTION_KINDS", "classify_motion", "classify_records",
           "rotation_events", "SwingExtrema", "swing_extrema"]
