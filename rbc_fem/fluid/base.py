"""What a fluid step offers the couplings and the simulation: the `FluidStep` protocol.

The immersed-boundary couplings (:mod:`rbc_fem.ib`) and the simulation drive a fluid step
through :class:`FluidStep` only; what some steps can do beyond it (a block of the saddle
inverse, many homogeneous responses at once) is declared by its own protocol, checked with
``isinstance``, so that a coupling asks for a capability instead of probing for attribute names.
:class:`.splitting.LieSplitting` and :class:`.monolithic.MonolithicStokes` name the protocols
they implement as base classes. :func:`state_array` checks a state entry's shape.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Callable, Mapping, Protocol, runtime_checkable

import numpy as np

if TYPE_CHECKING:
    from .._dolfinx import PETSc
    from .dlm import ObstacleForceHistory
    from .system import FluidSystem

__all__ = ["FluidStep", "HasBatchedResponses", "HasHomogeneousBlock", "NamesItsSolvers", "state_array"]


@runtime_checkable
class FluidStep(Protocol):
    """One time step of the fluid, (2.37)-(2.40) or the monolithic unsteady Stokes step.

    ``step`` advances (u, p) by Δt on its own (fluid only, or the explicit coupling (2.71)-(2.73)
    through ``between``); the semi-implicit coupling instead calls ``begin_step``,
    ``explicit_step``, :meth:`homogeneous_response` (the mobility's A⁻¹), ``correct`` and
    ``end_step`` (see :mod:`rbc_fem.ib.implicit`).
    """

    sys: FluidSystem  # spaces, operators, boundary data
    dt: float  # Δt (s)
    t: float  # time of u (s)
    n: int  # steps taken
    u: PETSc.Vec  # velocity on the reduced space (m/s)
    p: PETSc.Vec  # pressure of the last step (Pa)
    timings: dict[str, float]  # wall time per sub-step (s)
    obstacle_forces: ObstacleForceHistory | None  # forces and torques on the obstacles (None without)
    #: True where ``homogeneous_response(final=True)`` is the mobility's response itself (the
    #: semi-implicit correction may then be combined from GMRES's products, no further solve)
    final_response_is_homogeneous: bool

    def set_velocity(self, f: Callable[[np.ndarray], np.ndarray]) -> None:
        """u from a callable ``f(x) -> (d, n)`` (m/s)."""
        ...

    def step(self, extra_rhs: PETSc.Vec | None = None,
             between: Callable[[PETSc.Vec], PETSc.Vec] | None = None) -> PETSc.Vec:
        """One Δt; ``between(u)`` runs inside the step and returns the immersed boundary's load."""
        ...

    def begin_step(self, t1: float) -> PETSc.Vec:
        """What precedes the explicit solve of the step ending at t1 (Lie: projection, advection)."""
        ...

    def explicit_step(self, load: PETSc.Vec, t1: float) -> PETSc.Vec:
        """The step with the explicit load; the divergence-free u₀ that U₀ is interpolated from."""
        ...

    def homogeneous_response(self, load: PETSc.Vec, out: PETSc.Vec, final: bool = False) -> PETSc.Vec:
        """The velocity that ``load`` alone produces in one step (zero u, homogeneous data)."""
        ...

    def correct(self, response: PETSc.Vec, scale: float) -> None:
        """u += scale · response (a ``homogeneous_response(final=True)``)."""
        ...

    def end_step(self, t1: float) -> None:
        """Close the step begun by ``begin_step``: t = t1, n += 1."""
        ...

    def state(self) -> dict[str, np.ndarray]:
        """Everything the next step depends on, as arrays (this rank's part): ``t``, ``n``, ``u``,
        ``p`` and, with obstacles on the split step, ``lam_warm``."""
        ...

    def set_state(self, state: Mapping[str, np.ndarray], strict: bool = True) -> None:
        """Restore :meth:`state` (keys it does not know are ignored); ``strict=False`` takes
        t, n, u and p only (the solver history is rebuilt)."""
        ...


@runtime_checkable
class HasBatchedResponses(Protocol):
    """Many homogeneous responses at once (a dense mobility column by column)."""

    #: cost of one column of :meth:`homogeneous_responses` in single ``homogeneous_response`` solves
    batched_cost: float

    def homogeneous_responses(self, loads: np.ndarray) -> np.ndarray:
        """``homogeneous_response`` of every column of ``loads`` (local reduced velocity x m)."""
        ...


@runtime_checkable
class HasHomogeneousBlock(Protocol):
    """Entries of the homogeneous map itself (one rank: MUMPS's selected inverse entries)."""

    #: why the last :meth:`homogeneous_block` returned None ("" where it did not)
    block_note: str

    def homogeneous_block(self, dofs: np.ndarray, cols: np.ndarray | None = None) -> np.ndarray | None:
        """The homogeneous map on the velocity ``dofs`` (rows) and ``cols`` (default ``dofs``), or None."""
        ...

    def block_cost(self, n_dofs: int) -> float:
        """Cost of :meth:`homogeneous_block` on ``n_dofs`` dofs, in single solves."""
        ...


@runtime_checkable
class NamesItsSolvers(Protocol):
    """A fluid step that says which linear solvers its sub-steps run (the run summary's record)."""

    def linear_solvers(self) -> dict[str, str]:
        """Sub-step -> solver (:func:`.linalg.solver_name`), e.g. {"saddle": "DistributedStokesSchur"}."""
        ...


def state_array(state: Mapping[str, np.ndarray], key: str, shape: tuple[int, ...] | None = None,
                owner: str = "state") -> np.ndarray:
    """``state[key]`` as an array, checked against ``shape`` (None: any; -1: any extent on that
    axis). A missing key or another shape is a ValueError naming the key and both shapes."""
    if key not in state:
        raise ValueError(f"{owner}: no {key!r} in the state (it holds {', '.join(sorted(state)) or 'nothing'})")
    a = np.asarray(state[key])
    if shape is not None and (a.ndim != len(shape) or any(s not in (-1, n) for s, n in zip(shape, a.shape))):
        want = "(" + ", ".join("any" if s == -1 else str(s) for s in shape) + ("," if len(shape) == 1 else "") + ")"
        raise ValueError(f"{owner}: state[{key!r}] has shape {a.shape}, expected {want}")
    return a
