"""Shape and orientation measures of a 3D cell (a closed triangulated membrane), §4.2-§4.3.

The principal axes are those of the membrane's area-weighted second moment (the inertia of a
uniform shell, lumped on the nodes by a third of each triangle's area): L ≥ W ≥ B the extents of
the nodes along them. The inclination θ is the angle of the cell's long direction in the shear
plane (x, y) against the flow (x): the major axis of the x-y block of the second moment, which is
the long principal axis when that lies in the plane and stays defined for a disc whose two long
axes are equal (its symmetry axis in the plane). D_A and D_T are the axial and transverse diameters
of §4.2.1 (the extent along the long axis, the largest extent across it); the Taylor deformation
(L - B)/(L + B) comes from the inertia ellipsoid's semi-axes. The phase φ of the marked particle is
the 2D one (§3.2, :func:`rbc_fem.analysis.diagnostics.phase_angle`) in the shear plane: the
clockwise angle from the in-plane short direction to the particle, modulo π, so a rigid turn of
the cell leaves it unchanged and the membrane's tank-treading advances it.
"""

from __future__ import annotations

import numpy as np

__all__ = ["node_areas", "principal_axes", "shear_plane_inclination", "diameters", "phase_angle_3d",
           "cell_shape", "body_frame"]


def node_areas(X: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """A third of the area of each triangle, lumped on its nodes, (n,) m²."""
    P = X[triangles]
    A = 0.5 * np.linalg.norm(np.cross(P[:, 1] - P[:, 0], P[:, 2] - P[:, 0]), axis=1)
    out = np.zeros(X.shape[0])
    np.add.at(out, triangles.ravel(), np.repeat(A / 3.0, 3))
    return out


def principal_axes(X: np.ndarray, triangles: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(centre, semi-axes (3,) descending, axes (3, 3) as columns): the shell's area centroid and the
    ellipsoid with the same second moment (a uniform shell ellipsoid of semi-axes a has
    ⟨x_i²⟩ ≈ a_i²/3, exact for a sphere)."""
    w = node_areas(X, triangles)
    c = w @ X / w.sum()
    Y = X - c
    M = (Y * w[:, None]).T @ Y / w.sum()
    lam, V = np.linalg.eigh(M)
    order = np.argsort(lam)[::-1]
    V = V[:, order]
    V = V * np.sign(V[np.argmax(np.abs(V), axis=0), range(3)])  # each axis' largest component positive
    return c, np.sqrt(3.0 * np.maximum(lam[order], 0.0)), V


def _wrap_half_turn(a: float) -> float:
    """a modulo π in (-π/2, π/2]."""
    return float(np.pi / 2 - np.mod(np.pi / 2 - a, np.pi))


def shear_plane_inclination(X: np.ndarray, triangles: np.ndarray) -> float:
    """θ (rad, in (-π/2, π/2]): the angle from x to the major axis of the x-y block of the shell's
    second moment (see the module docstring), counter-clockwise like the 2D inclination."""
    w = node_areas(X, triangles)
    Y = X[:, :2] - w @ X[:, :2] / w.sum()
    M = (Y * w[:, None]).T @ Y
    return _wrap_half_turn(0.5 * np.arctan2(2.0 * M[0, 1], M[0, 0] - M[1, 1]))


def diameters(X: np.ndarray, triangles: np.ndarray, directions: int = 180) -> tuple[float, float]:
    """(D_A, D_T) of §4.2.1 in the cell's own frame (m): the extent along the long principal axis,
    and the largest extent along the ``directions`` directions across it (as
    :func:`rbc_fem.membrane.stretching.diameters` does across x)."""
    c, _, V = principal_axes(X, triangles)
    Y = (X - c) @ V
    phi = np.arange(directions) * (np.pi / directions)
    proj = Y[:, 1:] @ np.array([np.cos(phi), np.sin(phi)])
    return float(np.ptp(Y[:, 0])), float(np.max(np.ptp(proj, axis=0)))


def phase_angle_3d(X: np.ndarray, triangles: np.ndarray, node: int, theta: float | None = None) -> float:
    """φ (rad, in (-π/2, π/2]) of the marked ``node`` in the shear plane: (θ + π/2) - atan2(d_y, d_x)
    modulo π, d the particle's offset from the area centroid, θ :func:`shear_plane_inclination`
    (the 2D convention of :func:`rbc_fem.analysis.diagnostics.phase_angle`: φ = 0 on the in-plane
    short direction, measured clockwise)."""
    if theta is None:
        theta = shear_plane_inclination(X, triangles)
    w = node_areas(X, triangles)
    d = X[node] - w @ X / w.sum()
    return _wrap_half_turn(theta + np.pi / 2 - np.arctan2(d[1], d[0]))


def cell_shape(X: np.ndarray, triangles: np.ndarray) -> dict:
    """Centre (m), the inclination θ in the shear plane (rad, :func:`shear_plane_inclination`), the
    principal semi-axes a (3,) and axes (3, 3) (columns, :func:`principal_axes`), the extents along
    the principal axes (L ≥ W ≥ B, m), D_A and D_T (:func:`diameters`, m), the Taylor deformation
    (a_1 - a_3)/(a_1 + a_3) of the inertia ellipsoid."""
    c, a, V = principal_axes(X, triangles)
    Y = (X - c) @ V
    ext = np.ptp(Y, axis=0)
    phi = np.arange(180) * (np.pi / 180)
    D_T = float(np.max(np.ptp(Y[:, 1:] @ np.array([np.cos(phi), np.sin(phi)]), axis=0)))
    return {"center": c, "theta": shear_plane_inclination(X, triangles), "semi_axes": a, "axes": V,
            "L": float(ext[0]), "W": float(ext[1]), "B": float(ext[2]), "D_A": float(ext[0]), "D_T": D_T,
            "taylor": float((a[0] - a[2]) / (a[0] + a[2]))}


def body_frame(X: np.ndarray, triangles: np.ndarray, node: int) -> np.ndarray:
    """The position of ``node`` in the cell's principal frame (m): its coordinates along the
    long, middle and short axes from the centre (signs of the axes fixed as in :func:`principal_axes`)."""
    c, _, V = principal_axes(X, triangles)
    return (X[node] - c) @ V
