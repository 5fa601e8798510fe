"""Membrane models. 2D: the spring ring of §2.1 (eqs. (2.6)-(2.10)) and its rest shape."""

from .ring2d import (TERMS, Ring2DParameters, SpringRing2D, circle,  # noqa: F401
                     polygon_spring_length, signed_area, turning_angles)
from .rest_shape import (RestShape, RestShapeSolver, get_rest_shape,  # noqa: F401
                         rest_shape_cache_dir)
from .sphere import (R_SPHERE, SphereMesh, edge_length_stats, hinges,  # noqa: F401
                     sphere_cache_dir, sphere_mesh)
from .network3d import (STIFF_TERMS_3D, TERMS_3D, Network3DParameters,  # noqa: F401
                        SpringNetwork3D)
from .rest_shape3d import (EquilibriumSolver, RestShape3D, RestShapeSolver3D,  # noqa: F401
                           get_rest_shape_3d, minimise_energy, shape_measures)
from .stretching import (CONVENTIONS, FORCES_PN, StretchPoint, stretch,  # noqa: F401
                         stretch_dynamic, stretching_curve)

__all__ = ["TERMS", "Ring2DParameters", "SpringRing2D", "circle", "polygon_spring_length",
           "signed_area", "turning_angles", "RestShape", "RestShapeSolver", "get_rest_shape",
           "rest_shape_cache_dir", "R_SPHERE", "SphereMesh", "edge_length_stats", "hinges",
           "sphere_cache_dir", "sphere_mesh",
           "STIFF_TERMS_3D", "TERMS_3D", "Network3DParameters", "SpringNetwork3D",
           "EquilibriumSolver", "RestShape3D", "RestShapeSolver3D", "get_rest_shape_3d",
           "minimise_energy", "shape_measures", "CONVENTIONS", "FORCES_PN", "StretchPoint",
           "stretch", "stretch_dynamic", "stretching_curve"]
