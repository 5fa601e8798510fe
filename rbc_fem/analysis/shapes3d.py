"""The §4.4 shape classes of a cell in a duct or channel (parachute / 2D parachute / slipper / disc).

One rule set, shared by the §4.4 and §4.5 demos (``demos/ch4_4_duct_poiseuille.py`` documents the
measures): a **slipper** is mirror-asymmetric (mirror distance ``s_yz`` or ``s_xz`` above 0.1 a) or
off the axis (centre offset above 0.25 µm); else a **disc** while both bend depths ``D_x``, ``D_y``
are below 0.25 µm; else a **parachute** if the smaller depth is at least half the larger, a
**2D parachute** otherwise. Lengths in µm.

The measures are taken in one of two frames. :func:`channel_frame_measures` uses the channel's axes
(the flow along z): the frame of §4.4's figures, where the cell keeps its disc across the flow.
:func:`cell_frame_measures` uses the cell's principal axes (:func:`rbc_fem.analysis.cell3d.principal_axes`,
the bend along the short axis): for a cell that has turned its disc, as §4.5's cell after the gap,
whose axis turns from z to y, so that the channel frame's mirror planes cut a cup across its axis.
"""

from __future__ import annotations

import math

import numpy as np

from rbc_fem.analysis.cell3d import principal_axes

__all__ = ["MIRROR_SLIPPER_UM", "OFFSET_SLIPPER_UM", "DEPTH_MIN_UM", "DEPTH_RATIO_2D", "classify_shape",
           "mirror_distance", "bend_depths", "channel_frame_measures", "cell_frame_measures",
           "biconcave_measures", "is_biconcave_disc"]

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


def mirror_distance(X: np.ndarray, triangles: np.ndarray, axis: int) -> float:
    """s = the rms distance (in X's unit) from the nodes reflected in the plane through the node
    mean normal to coordinate ``axis`` to the triangulated surface itself (VTK's implicit distance)."""
    import pyvista as pv

    c = X.mean(axis=0)
    M = X.copy()
    M[:, axis] = 2 * c[axis] - X[:, axis]
    surface = pv.PolyData(X, np.column_stack([np.full(len(triangles), 3), triangles]).ravel())
    d = np.asarray(pv.PolyData(M).compute_implicit_distance(surface)["implicit_distance"])
    return float(np.sqrt(np.mean(d * d)))


def bend_depths(Y: np.ndarray) -> tuple[float, float]:
    """(D_x, D_y) of nodes Y (about their mean): the least-squares fit
    y_3 = z_0 + p y_1² + q y_2² and D_x = −p (L_1/2)², D_y = −q (L_2/2)², L the extents
    (> 0: the rim lags behind the centre along −y_3)."""
    Y = Y - Y.mean(axis=0)
    ext = np.ptp(Y, axis=0)
    coef, *_ = np.linalg.lstsq(np.column_stack([np.ones(len(Y)), Y[:, 0] ** 2, Y[:, 1] ** 2]), Y[:, 2], rcond=None)
    return float(-coef[1] * (ext[0] / 2) ** 2), float(-coef[2] * (ext[1] / 2) ** 2)


def channel_frame_measures(X: np.ndarray, triangles: np.ndarray, axis_xy: tuple[float, float]) -> dict:
    """The classifier's measures in the channel's frame (X in µm, the flow along z, the channel's
    axis at (x, y) = ``axis_xy``): mirror distances about x = c_x (s_yz) and y = c_y (s_xz), the
    offset d of the node mean c from the axis, the extents L_x, L_y, L_z, the bend depths of the
    fit z(x, y) (:func:`bend_depths`)."""
    c = X.mean(axis=0)
    ext = np.ptp(X, axis=0)
    D_x, D_y = bend_depths(X)
    return {"s_yz": mirror_distance(X, triangles, 0), "s_xz": mirror_distance(X, triangles, 1),
            "d_x": float(c[0] - axis_xy[0]), "d_y": float(c[1] - axis_xy[1]),
            "L_x": float(ext[0]), "L_y": float(ext[1]), "L_z": float(ext[2]), "D_x": D_x, "D_y": D_y}


def cell_frame_measures(X: np.ndarray, triangles: np.ndarray, axis_xy: tuple[float, float]) -> dict:
    """The same measures in the cell's principal frame (long, middle, short axis; X in µm): s_yz
    and s_xz about the planes through the centre normal to the long and the middle axis (both
    contain the short axis: a cup across its axis is symmetric about them), D_x and D_y the bend
    depths along the long and the middle axis of the fit of the short coordinate, the short axis'
    sign chosen so that D_x + D_y ≥ 0 (a bowl opening either way is the same bowl); L_x, L_y, L_z
    the extents along the long, middle and short axes; the offset d from the channel's axis as in
    :func:`channel_frame_measures`; ``n`` the short axis (unit, in the channel's frame)."""
    c0 = X.mean(axis=0)
    _, _, V = principal_axes(X, triangles)
    Y = (X - c0) @ V
    D_x, D_y = bend_depths(Y)
    if D_x + D_y < 0:
        Y[:, 2] *= -1.0
        V = V * np.array([1.0, 1.0, -1.0])
        D_x, D_y = -D_x, -D_y
    ext = np.ptp(Y, axis=0)
    return {"s_yz": mirror_distance(Y, triangles, 0), "s_xz": mirror_distance(Y, triangles, 1),
            "d_x": float(c0[0] - axis_xy[0]), "d_y": float(c0[1] - axis_xy[1]),
            "L_x": float(ext[0]), "L_y": float(ext[1]), "L_z": float(ext[2]), "D_x": D_x, "D_y": D_y,
            "n": V[:, 2].copy()}


def biconcave_measures(X: np.ndarray, triangles: np.ndarray, sectors: int = 8) -> dict:
    """Thickness measures of a disc-like cell (X's units), its short axis turned to z
    (:func:`rbc_fem.membrane.rest_shape3d.align_axis`): from the thickness profile across the disc
    averaged over azimuths (:func:`rbc_fem.membrane.rest_shape3d.shape_measures`, Fig. 4.4's
    profile) its largest thickness ``max_thickness`` and the ``dimple_thickness`` at the centre;
    and the rim's thickness per azimuthal sector (``sectors`` of them: the highest node above
    minus the lowest below), ``rim_min`` and ``rim_max``. The rest shape's rim is uniform; a cell
    thicker on one side of its rim has a wide range where the averaged profile does not show it."""
    from rbc_fem.membrane.rest_shape3d import align_axis, shape_measures

    m = shape_measures(X, triangles)
    Y = align_axis(X)
    sector = np.floor((np.arctan2(Y[:, 1], Y[:, 0]) + np.pi) / (2 * np.pi / sectors)).astype(int) % sectors
    top = np.array([Y[(sector == k) & (Y[:, 2] > 0), 2].max(initial=0.0) for k in range(sectors)])
    bottom = np.array([Y[(sector == k) & (Y[:, 2] <= 0), 2].min(initial=0.0) for k in range(sectors)])
    rim = top - bottom
    return {"max_thickness": m["max_thickness"], "dimple_thickness": m["dimple_thickness"],
            "diameter": m["diameter"], "rim_min": float(rim.min()), "rim_max": float(rim.max())}


def is_biconcave_disc(m: dict, rest: dict, thickness_tol: float, dimple_ratio: float = 0.6) -> bool:
    """The biconcave disc of §4.2.3/§4.5's "back to a biconcave disc": measures ``m`` of
    :func:`biconcave_measures` whose largest thickness is within ``thickness_tol`` (relative) of the
    rest shape's ``rest`` and whose dimple is thinner than ``dimple_ratio`` of it (rest shape: 0.40)."""
    return bool(abs(m["max_thickness"] / rest["max_thickness"] - 1.0) < thickness_tol
                and m["dimple_thickness"] < dimple_ratio * m["max_thickness"])
