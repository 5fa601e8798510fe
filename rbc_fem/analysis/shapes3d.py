"""The §4.4 shape classes of a cell in a duct or channel (parachute / 2D parachute / slipper / disc).

One rule set, shared by the §4.4 and §4.5 demos (``demos/ch4_4_duct_poiseuille.py`` documents the
measures): a **slipper** is mirror-asymmetric (mirror distance ``s_yz`` or ``s_xz`` above 0.1 a) or
off the axis (centre offset above 0.25 µm); else a **disc** while both bend depths ``D_x``, ``D_y``
are below 0.25 µm; else a **parachute** if the smaller depth is at least half the larger, a
**2D parachute** otherwise. Lengths in µm.
"""

from __future__ import annotations

import math

__all__ = ["MIRROR_SLIPPER_UM", "OFFSET_SLIPPER_UM", "DEPTH_MIN_UM", "DEPTH_RATIO_2D", "classify_shape"]

MIRROR_SLIPPER_UM = 0.28     # 0.1 a, a = 2.8 µm
OFFSET_SLIPPER_UM = 0.25
DEPTH_MIN_UM = 0.25
DEPTH_RATIO_2D = 0.5


def classify_shape(m: dict) -> str:
    """The class of shape measures ``m`` (keys s_yz, s_xz, d_x, d_y, D_x, D_y; µm)."""
    if max(m["s_yz"], m["s_xz"]) > MIRROR_SLIPPER_UM or math.hypot(m["d_x"], m["d_y"]) > OFFSET_SLIPPER_UM:
        return "slipper"
    big, small = max(m["D_x"], m["D_y"]), min(m["D_x"], m["D_y"])
    if big < DEPTH_MIN_UM:
        return "disc"
    return "parachute" if small >= DEPTH_RATIO_2D * big else "2D parachute"
