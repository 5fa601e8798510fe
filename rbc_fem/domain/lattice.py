"""Uniform structured rectangles and boxes: T_2h and T_h built directly on nested lattices.

T_h is DOLFINx's right-diagonal triangulation (2D) or Kuhn tetrahedralisation (3D, six tetrahedra
around the main diagonal of every cube) with spacing h; T_2h is the same at 2h. Both triangulations
are cut out by the hyperplanes x_i = k·s and x_i - x_j = k·s (s = h or 2h), so every T_2h cell is a
union of T_h cells — P1(T_2h) ⊂ P1(T_h), as P1-iso-P2 requires (§2.3.2) — and every T_h cell is
congruent to every other, so the lumped velocity mass is h^d at every interior node.
"""

from __future__ import annotations

import numpy as np

from .._dolfinx import MPI, dolfinx
from ..units import UM
from .core import Domain, Lattice, tag_boundary_facets

__all__ = ["rectangle", "box", "box_markers"]

AXES = "xyz"


def box_markers(lower: np.ndarray, upper: np.ndarray, tol: float) -> dict:
    """Geometric markers ``"xmin", "xmax", "ymin", ...`` of the faces of a box."""
    markers = {}
    for a in range(len(lower)):
        markers[f"{AXES[a]}min"] = lambda x, a=a: np.isclose(x[a], lower[a], atol=tol, rtol=0)
        markers[f"{AXES[a]}max"] = lambda x, a=a: np.isclose(x[a], upper[a], atol=tol, rtol=0)
    return markers


def cells_per_axis(lengths_um, h_um) -> list[int]:
    """Coarse (T_2h) cells along each axis; ValueError unless every length is a whole number of 2h."""
    if not (np.isfinite(h_um) and h_um > 0):
        raise ValueError(f"h_um = {h_um!r}: the fine mesh size must be a positive number of µm")
    n = []
    for a, L in enumerate(lengths_um):
        if not (np.isfinite(L) and L > 0):
            raise ValueError(f"length along {AXES[a]} = {L!r} µm: must be positive")
        m = L / (2.0 * h_um)
        if abs(m - round(m)) > 1e-9 * max(1.0, m) or round(m) < 1:
            raise ValueError(
                f"length along {AXES[a]} = {L} µm is not a whole number of coarse cells of 2h = "
                f"{2 * h_um} µm (T_2h must fit the box); choose h_um so that L / (2 h) is an integer"
            )
        n.append(int(round(m)))
    return n


def _lattice_domain(comm, lower_um, lengths_um, h_um, description) -> Domain:
    d = len(lengths_um)
    n = cells_per_axis(lengths_um, h_um)
    lower = np.asarray(lower_um, dtype=float) * UM
    upper = lower + np.asarray(lengths_um, dtype=float) * UM
    h = h_um * UM

    def build(cells):
        if d == 2:
            return dolfinx.mesh.create_rectangle(
                comm, [lower, upper], cells, dolfinx.mesh.CellType.triangle,
                diagonal=dolfinx.mesh.DiagonalType.right,
            )
        return dolfinx.mesh.create_box(comm, [lower, upper], cells, dolfinx.mesh.CellType.tetrahedron)

    coarse = build(n)
    fine = build([2 * m for m in n])
    tags, ids = tag_boundary_facets(fine, box_markers(lower, upper, 1e-6 * h))
    lat = Lattice(origin=lower.copy(), spacing=h, shape=tuple(2 * m for m in n))
    return Domain(
        coarse=coarse, fine=fine, kind="lattice", facet_tags=tags, boundary_ids=ids,
        lower=lower, upper=upper, h=h, lattice=lat, description=description,
    )


def rectangle(length_um: float, width_um: float, h_um: float, *, origin_um=(0.0, 0.0),
              comm: MPI.Comm = MPI.COMM_WORLD) -> Domain:
    """Uniform rectangle ``[x0, x0+L] × [y0, y0+W]`` (µm) with fine mesh size ``h_um``.

    The dissertation's 2D grid is ``rectangle(80, 20, 1/8)``. Boundaries: xmin, xmax, ymin, ymax.
    """
    return _lattice_domain(comm, origin_um, (length_um, width_um), h_um,
                           f"rectangle {length_um}×{width_um} µm, h = {h_um} µm (lattice)")


def box(lengths_um, h_um: float, *, origin_um=(0.0, 0.0, 0.0), comm: MPI.Comm = MPI.COMM_WORLD) -> Domain:
    """Uniform box with edge lengths ``lengths_um`` (µm) and fine mesh size ``h_um``.

    Boundaries: xmin, xmax, ymin, ymax, zmin, zmax.
    """
    lengths_um = tuple(float(v) for v in lengths_um)
    if len(lengths_um) != 3:
        raise ValueError(f"lengths_um = {lengths_um!r}: a box needs three edge lengths")
    return _lattice_domain(comm, origin_um, lengths_um, h_um,
                           "box {}×{}×{} µm, h = {} µm (lattice)".format(*lengths_um, h_um))
