"""Computational domains: a coarse mesh T_2h (pressure) and a fine mesh T_h (velocity), §2.3.2.

Two constructions, one object (:class:`Domain`):

* ``kind == "lattice"``: rectangles and boxes as uniform structured meshes (right-diagonal
  triangles, Kuhn tetrahedra). T_h and T_2h are built directly at spacings h and 2h; T_2h is a
  union of T_h cells (the hyperplanes x_i = k·2h, x_i - x_j = k·2h are a subset of those at h), so
  P1(T_2h) ⊂ P1(T_h) and every T_h node is a lattice node, which the immersed boundary's discrete
  delta needs. Each triangle of T_2h is split into 4 similar ones by joining edge midpoints,
  exactly as the dissertation describes.
* ``kind == "refined"``: any gmsh mesh (builders, a user's ``.msh`` or ``.geo``:
  :mod:`.user_mesh`) is T_2h and T_h is its uniform refinement by :func:`dolfinx.mesh.refine`,
  with the parent-cell map.
"""

from .core import Domain, Lattice, boundary_measure  # noqa: F401
from .gmsh_builders import (  # noqa: F401
    box_gmsh,
    channel_wall_um,
    constricted_channel_2d,
    constricted_channel_3d,
    from_msh,
    rectangle_gmsh,
    rectangle_with_disc_gmsh,
)
from .lattice import box, rectangle  # noqa: F401
from .user_mesh import inspect_mesh_file, mesh_file_domain  # noqa: F401

__all__ = [
    "Domain", "Lattice", "rectangle", "box", "boundary_measure",
    "rectangle_gmsh", "box_gmsh", "constricted_channel_2d", "constricted_channel_3d", "from_msh",
    "channel_wall_um", "rectangle_with_disc_gmsh", "inspect_mesh_file", "mesh_file_domain",
]
