"""The cell-model interface: what a ``[cell]`` model offers the scene, the simulation and the guard.

Each entry of :data:`CELL_MODELS` (keyed by the scene's ``cell.model``) owns its scene keys and
defaults, its consistency checks, the membrane it builds with the initial positions, its
diagnostics (one history row, the run summary) and the invariants the guard bounds. The keys of the
immersed-boundary coupling (:data:`COUPLING_KEYS`) are common to every model. A new model is a new
entry; the simulation, the guard and the summary have no branch on the model.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from ..membrane.base import Membrane

__all__ = ["CellModel", "BuiltCell", "CELL_MODELS", "COUPLING_KEYS", "register", "cell_model", "cell_schema",
           "check_placement"]

_num = (int, float)

#: the coupling's keys, shared by every model: key -> (types, default, check, accepted text)
COUPLING_KEYS: dict[str, tuple] = {
    "coupling": ((str,), "semi-implicit", lambda v: v in ("explicit", "semi-implicit"),
                 "'explicit' (the dissertation's scheme) or 'semi-implicit'"),
    "midpoint": ((bool,), True, None, "true or false (kinematics at the predicted midpoint)"),
    "rtol": ((_num,), 1e-2, lambda v: 0 < v < 1,
             "a GMRES tolerance in (0, 1) (semi-implicit coupling: the reduction of the residual of "
             "the previous step's node velocity)"),
    "implicit_solve": ((str,), "direct", lambda v: v in ("krylov", "direct"),
                       "'direct' (the exact mobility from a held block of the saddle inverse, on one "
                       "rank with the monolithic fluid step; elsewhere it falls back to 'krylov' and "
                       "says so) or 'krylov' (GMRES on the mobility products, the lagged dense "
                       "preconditioner; see rbc_fem.ib.implicit)"),
    "implicit_preconditioner": ((str,), "auto", lambda v: v in ("auto", "columns", "table"),
                                "'auto' (the exact block where the direct solve can take one, else "
                                "'columns' in 2D and 'table' in 3D), 'columns' (the exact mobility, one "
                                "fluid solve per membrane dof) or 'table' (the tabulated lattice Green's "
                                "function, d solves per table; rbc_fem.ib.mobility_table): the Krylov "
                                "route's lagged preconditioner"),
    "implicit_start": ((str,), "auto", lambda v: v in ("auto", "lagged", "previous", "zero", "preconditioned"),
                       "'auto' (= 'lagged'), 'lagged' (GMRES starts from the previous node velocity, "
                       "its residual merged into the explicit step: one fluid solve fewer per step on the "
                       "monolithic step; 'previous' on the Lie splitting), "
                       "'previous' (the same start, its residual by a mobility product), 'zero' or "
                       "'preconditioned': the Krylov route's start (rbc_fem.ib.mobility.INITIAL_GUESSES)"),
    "block_margin": ((_num,), 1.0, lambda v: 0 < v <= 4,
                     "a margin in (0, 4] lattice spacings around the kernels' footprint "
                     "(cell.implicit_solve = 'direct')"),
    "implicit_terms": ((str,), "stiff", lambda v: v in ("stiff", "all"),
                       "'stiff' (the membrane's stiff terms in the semi-implicit coupling's K: 3D stretching, "
                       "bending, local area; 2D every term) or 'all' (3D: the global area (2.20) and volume "
                       "(2.21) too, their rank-one Gauss–Newton parts kept factored; they then need no "
                       "explicit time-step bound of their own)"),
    "implicit_max_block": ((int,), 6000, lambda v: v >= 1,
                           "a positive number of velocity dofs: the largest kernels' footprint whose exact "
                           "block of the saddle inverse the semi-implicit coupling takes (the direct solve, "
                           "and the Krylov route's 'auto' preconditioner; beyond it 'table' in 3D)"),
}


@dataclass(frozen=True)
class BuiltCell:
    """A cell ready for the coupling: its membrane, initial positions X0 (n, dim) in m, and the
    marked particle."""

    membrane: Membrane
    X0: np.ndarray
    marked: int


class CellModel(Protocol):
    """One ``cell.model``: its keys, checks, construction, diagnostics and guard invariants."""

    #: the scene's ``cell.model`` value
    name: str
    #: spatial dimension of the cell (the domain's must match)
    dim: int
    #: model keys of ``[cell]``: key -> (types, default, check, accepted text)
    schema: dict[str, tuple]
    #: guard: invariant name (``Membrane.invariants``) -> the ``[guard]`` key bounding its relative drift
    guard_invariants: dict[str, str]

    def check(self, name: str, cell: dict, values: dict) -> list[str]:
        """Raise SceneError for a cell that does not fit the scene ``values`` (domain, obstacles);
        return warnings (judgements, not errors)."""

    def capillary_time(self, cell: dict, mu: float) -> float:
        """Ca / γ̇ = μ R³ / B of this cell (s)."""

    def size(self, cell: dict) -> tuple[int, float]:
        """The membrane's node count and the cell's radius (µm), from the keys alone (the memory
        estimate, before anything is built)."""

    def effects(self, cell: dict) -> list:
        """The cell's effects (:class:`rbc_fem.effects.Effect`): the membrane and its optional terms."""

    def build(self, cell: dict, effects: dict) -> BuiltCell:
        """The membrane (only the terms ``effects`` switch on), the placed initial positions, the marked particle."""

    def reference(self, built: BuiltCell) -> Any:
        """What the history is measured against (reference invariants, the marked particle)."""

    def record(self, membrane: Membrane, X: np.ndarray, t: float, reference: Any) -> dict[str, float]:
        """One history row at time t."""

    def summary(self, rows: list[dict]) -> dict:
        """The cell's part of the run summary from its history rows (motion, extreme drifts)."""


#: cell.model -> its entry
CELL_MODELS: dict[str, CellModel] = {}


def register(model: CellModel) -> CellModel:
    """Add a model to :data:`CELL_MODELS` (a new ``cell.model`` value for scenes)."""
    CELL_MODELS[model.name] = model
    return model


def cell_model(name: str) -> CellModel:
    """The entry of ``cell.model = name`` (ValueError naming the accepted models)."""
    from . import network3d, ring2d  # noqa: F401  (the bundled entries register themselves)

    if name not in CELL_MODELS:
        raise ValueError(f"cell.model = {name!r}; accepted: {', '.join(repr(k) for k in CELL_MODELS)}")
    return CELL_MODELS[name]


def cell_schema(name: str) -> dict[str, tuple]:
    """The keys of ``[cell]`` for model ``name``: ``model``, the model's own, then the coupling's."""
    from . import network3d, ring2d  # noqa: F401

    model = ((str,), "ring2d", lambda v: v in CELL_MODELS,
             " or ".join(f"'{k}'" for k in CELL_MODELS) + " (the cell model)")
    return {"model": model, **cell_model(name).schema, **COUPLING_KEYS}


def check_placement(name: str, model: str, domain_kind: str, c: dict, d: dict, n_nodes: int) -> tuple[list, list]:
    """The checks every model shares: the domain's kind, the centre (default: the domain's middle)
    inside the domain, the marked node an index of the membrane. Returns the domain's (lower, upper) µm."""
    from ..scene import SceneError, domain_bounds

    if d["kind"] != domain_kind:
        raise SceneError(f"{name}: a [cell] of model {model!r} needs domain.kind = {domain_kind!r}; "
                         f"got domain.kind = {d['kind']!r}")
    lo, hi = domain_bounds(d)
    if c["center_um"] is None:
        c["center_um"] = [0.5 * (a + b) for a, b in zip(lo, hi)]
    if not all(a < x < b for x, a, b in zip(c["center_um"], lo, hi)):
        raise SceneError(f"{name}: cell.center_um = {c['center_um']!r} lies outside the domain "
                         f"{' × '.join(f'[{a:g}, {b:g}]' for a, b in zip(lo, hi))} µm")
    if isinstance(c["marked"], int) and c["marked"] >= n_nodes:
        raise SceneError(f"{name}: cell.marked = {c['marked']!r}; accepted: 'dimple' or an index in [0, {n_nodes - 1}]")
    return lo, hi
