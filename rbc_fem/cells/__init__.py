"""Cell models for scenes, one entry per ``cell.model`` (:mod:`.base`): ``ring2d`` (§2.1) and
``network3d`` (§2.2)."""

from .base import BuiltCell, CELL_MODELS, COUPLING_KEYS, CellModel, cell_model, cell_schema, register  # noqa: F401
from . import network3d, ring2d  # noqa: F401,E402  (they register themselves)

__all__ = ["BuiltCell", "CELL_MODELS", "COUPLING_KEYS", "CellModel", "cell_model", "cell_schema", "register"]
