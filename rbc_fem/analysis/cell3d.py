"""Shape and orientation measures of a 3D cell (a closed triangulated membrane), §4.2-§4.3.

The principal axes are those of the membrane's area-weighted second moment (the inertia of a
uniform shell, lumped on the nodes by a third of each triangle's area): L ≥ W ≥ B the extents of
the nodes along them. The inclination is the angle of the long axis in the shear plane (x, y)
against the flow (x); D_A and D_T the axial and transverse diameters of §4.2.1; the Taylor
deformation (L - B)/(L + B) from the inertia ellipsoid's semi-axes.
"""

from __future__ import annotations

import numpy as np

__all__ = ["node_areas", "principal_axes", "cell_shape", "body_frame"]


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


def cell_shape(X: np.ndarray, triangles: np.ndarray) -> dict[str, float]:
    """Centre (m), inclination θ of the long axis in the x–y plane (rad, in (-π/2, π/2]), the
    extents along the principal axes (L ≥ W ≥ B, m), the Taylor deformation (a_1 - a_3)/(a_1 + a_3)
    of the inertia ellipsoid."""
    c, a, V = principal_axes(X, triangles)
    ext = np.ptp((X - c) @ V, axis=0)
    e1 = V[:, 0]
    theta = float(np.arctan2(e1[1], e1[0]))
    if theta > np.pi / 2:
        theta -= np.pi
    elif theta <= -np.pi / 2:
        theta += np.pi
    return {"center": c, "theta": theta, "L": float(ext[0]), "W": float(ext[1]), "B": float(ext[2]),
            "taylor": float((a[0] - a[2]) / (a[0] + a[2]))}


def body_frame(X: np.ndarray, triangles: np.ndarray, node: int) -> np.ndarray:
    """The position of ``node`` in the cell's principal frame (m): its coordinates along the
    long, middle and short axes from the centre (signs of the axes fixed as in :func:`principal_axes`)."""
    c, _, V = principal_axes(X, triangles)
    return (X[node] - c) @ V
