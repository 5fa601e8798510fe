"""Membrane models. 2D: the spring ring of §2.1 (eqs. (2.6)-(2.10)) and its rest shape."""

from .ring2d import (TERMS, Ring2DParameters, SpringRing2D, circle,  # noqa: F401
                     polygon_spring_length, signed_area, turning_angles)
from .rest_shape import (RestShape, RestShapeSolver, get_rest_shape,  # noqa: F401
                         rest_shape_cache_dir)
from .sphere import (R_SPHERE, SphereMesh, edge_length_stats, hinges,  # noqa: F401
                     sphere_cache_dir, sphere_mesh)

__all__ = ["TERMS", "Ring2DParameters", "SpringRing2D", "circle", "polygon_spring_length",
           "signed_area", "turning_angles", "RestShape", "RestShapeSolver", "get_rest_shape",
           "rest_shape_cache_dir", "R_SPHERE", "SphereMesh", "edge_length_stats", "hinges",
           "sphere_cache_dir", "sphere_mesh"]
