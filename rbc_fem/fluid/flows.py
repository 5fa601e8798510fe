"""Imposed flows by geometry: the plane channel and the rectangular duct of §2.2, and a user's mesh.

A flow geometry is read from the domain's bounding box and gives what a scene needs of its imposed
flow: the walls, periodic axes and body force (:class:`~rbc_fem.fluid.bcs.FlowConditions`), the
steady velocity (a scene's initial state), the exact or series solution (steady, from rest, or
with walls that stop: the reference of fluid-only scenes), the widths, and the mapping between
the centre-line speed u_max and the pressure gradient G. Flow kinds are the scene's
``flow.kind``: ``"rest"``, ``"shear"`` (moving walls) and ``"poiseuille"`` (a body force G = -dp/dx);
on a user's gmsh mesh (:class:`MeshFlow`) ``"rest"`` and ``"inflow"`` (a velocity profile on the
inflow groups, walls, traction-free outflows, periodic pairs), which has no closed-form steady flow
(``steady_velocity`` returns None: the simulation then solves for it, :mod:`.steady`).
A new geometry is a new class behind :class:`FlowGeometry`, not a branch in the simulation.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Callable, ClassVar, Protocol, runtime_checkable

import numpy as np

from .bcs import Always, BodyForce, FlowConditions, GoAndStop, Inflow, Outflow, Wall
from .exact import (couette, couette_startup, duct_poiseuille, duct_poiseuille_mean, duct_poiseuille_startup,
                    poiseuille, poiseuille_startup)

__all__ = ["FlowGeometry", "PlaneChannel", "RectangularDuct", "MeshFlow", "PROFILES", "GEOMETRIES", "flow_geometry"]

AXES = "xyz"
Velocity = Callable[[np.ndarray], np.ndarray]           # x (>= d, n) -> (d, n), m/s
Reference = Callable[[np.ndarray, float], np.ndarray]   # (x (>= d, n), t) -> (n,): the flow component


@runtime_checkable
class FlowGeometry(Protocol):
    """What the simulation asks of an imposed flow's geometry (SI units throughout)."""

    kinds: ClassVar[tuple[str, ...]]  # the flow kinds it carries ("rest", "shear", "poiseuille")

    @property
    def dim(self) -> int: ...

    @property
    def flow_axis(self) -> int:
        """The axis the imposed flow runs along (a periodic axis)."""

    @property
    def wall_axes(self) -> tuple[int, ...]:
        """The axes normal to the walls."""

    @property
    def periodic(self) -> tuple[int, ...]:
        """The periodic axes (every axis that is not a wall axis)."""

    @property
    def widths(self) -> tuple[float, ...]:
        """Wall-to-wall distance along each of :attr:`wall_axes` (m)."""

    def conditions(self, kind: str, *, shear_rate: float | None = None, wall_speed: float | None = None,
                   pressure_gradient: float | None = None, schedule=None) -> FlowConditions: ...

    def steady_velocity(self, kind: str, *, shear_rate: float | None = None, wall_speed: float | None = None,
                        u_max: float | None = None, pressure_gradient: float | None = None,
                        mu: float | None = None) -> Velocity | None:
        """The steady flow x -> (d, n) in closed form, or None where there is none (:class:`MeshFlow`)."""

    def exact(self, kind: str, from_rest: bool, *, mu: float, rho: float, shear_rate: float | None = None,
              wall_speed: float | None = None, u_max: float | None = None,
              pressure_gradient: float | None = None, schedule=None) -> Reference | None: ...

    def u_max_of(self, pressure_gradient: float, mu: float) -> float: ...

    def pressure_gradient_of(self, u_max: float, mu: float) -> float: ...

    def mean_velocity_of(self, pressure_gradient: float, mu: float) -> float: ...


# -- shared checks ------------------------------------------------------------------------------------
def _box(dim: int, lower, upper) -> tuple[tuple[float, ...], tuple[float, ...]]:
    lo, hi = tuple(float(v) for v in np.ravel(lower)), tuple(float(v) for v in np.ravel(upper))
    if len(lo) != dim or len(hi) != dim:
        raise ValueError(f"lower = {lo!r}, upper = {hi!r}: a {dim}D flow geometry needs {dim} coordinates each")
    if not all(np.isfinite(lo + hi)) or any(h <= l for l, h in zip(lo, hi)):
        raise ValueError(f"lower = {lo!r}, upper = {hi!r}: need finite bounds with lower < upper on every axis")
    return lo, hi


def _axis(name: str, value, dim: int) -> int:
    if not (isinstance(value, (int, np.integer)) and 0 <= value < dim):
        raise ValueError(f"{name} = {value!r}: must be an axis 0..{dim - 1} of the {dim}D domain")
    return int(value)


def _drive_args(geometry: str, kind: str, kinds: tuple[str, ...], given: dict, applies: tuple[str, ...]) -> None:
    """``kind`` is one of ``kinds``, every value is finite, and none that does not apply to ``kind`` is
    given (None or 0 pass)."""
    if kind not in kinds:
        raise ValueError(f"flow kind {kind!r} is not a flow of the {geometry}; accepted: "
                         + ", ".join(repr(k) for k in kinds))
    bad = {k: v for k, v in given.items() if v is not None and not np.isfinite(v)}
    if bad:
        raise ValueError(f"{', '.join(f'{k} = {v!r}' for k, v in bad.items())}: must be a finite number (SI units)")
    stray = {k: v for k, v in given.items() if k not in applies and v is not None and v != 0}
    if stray:
        raise ValueError(f"{', '.join(f'{k} = {v!r}' for k, v in stray.items())} does not apply to "
                         f"{kind!r} flow in the {geometry} (it takes {', '.join(applies) or 'no drive values'})")


def _one_of(kind: str, **given) -> tuple[str, float]:
    named = {k: v for k, v in given.items() if v is not None}
    if len(named) != 1:
        raise ValueError(f"{kind!r} flow needs exactly one of {', '.join(given)}; got "
                         + (", ".join(f"{k} = {v!r}" for k, v in named.items()) or "none"))
    return next(iter(named.items()))


def _vector(dim: int, axis: int, value: float) -> list[float]:
    v = [0.0] * dim
    v[axis] = value
    return v


def _schedule_kw(schedule) -> dict:
    return {} if schedule is None else {"schedule": schedule}


def _with_schedule(steady: Callable, startup: Callable, from_rest: bool, schedule) -> Callable | None:
    """(y, t) -> u of a drive on ``schedule``: always on, or on until ``t_stop`` (go-and-stop; then the
    start-up solution shifted to t_stop is subtracted: the problem is linear, u·∇u = 0 for these
    unidirectional flows). None for any other schedule."""
    on = startup if from_rest else (lambda y, t: steady(y))
    if schedule is None or isinstance(schedule, Always):
        return on
    if isinstance(schedule, GoAndStop):
        ts = schedule.t_stop
        return lambda y, t: on(y, t) if t < ts else on(y, t) - startup(y, t - ts)
    return None


# -- the plane channel --------------------------------------------------------------------------------
@dataclass(frozen=True)
class PlaneChannel:
    """The plane channel: walls normal to ``wall_axis`` (y), periodic along every other axis
    (2D: x; 3D: x and z), the flow along ``flow_axis`` (x). Shear by walls moving at ±U
    ((2.3)-(2.5), (2.11)-(2.13)), Poiseuille flow by the body force G e_flow.

    ``lower``, ``upper``: the domain's bounding box (m), e.g. ``Domain.lower`` / ``Domain.upper``.
    """

    dim: int
    lower: tuple[float, ...]
    upper: tuple[float, ...]
    wall_axis: int = 1
    flow_axis: int = 0

    kinds: ClassVar[tuple[str, ...]] = ("rest", "shear", "poiseuille")
    name: ClassVar[str] = "plane channel"

    def __post_init__(self):
        if self.dim not in (2, 3):
            raise ValueError(f"dim = {self.dim!r}: a plane channel is 2D or 3D")
        lo, hi = _box(self.dim, self.lower, self.upper)
        object.__setattr__(self, "lower", lo)
        object.__setattr__(self, "upper", hi)
        _axis("wall_axis", self.wall_axis, self.dim)
        _axis("flow_axis", self.flow_axis, self.dim)
        if self.flow_axis == self.wall_axis:
            raise ValueError(f"flow_axis = wall_axis = {self.wall_axis}: the flow runs along the walls")

    # geometry
    @property
    def wall_axes(self) -> tuple[int, ...]:
        return (self.wall_axis,)

    @property
    def periodic(self) -> tuple[int, ...]:
        return tuple(a for a in range(self.dim) if a != self.wall_axis)

    @property
    def width(self) -> float:
        """W: the distance between the walls (m)."""
        return self.upper[self.wall_axis] - self.lower[self.wall_axis]

    @property
    def widths(self) -> tuple[float, ...]:
        return (self.width,)

    @property
    def walls(self) -> tuple[str, str]:
        """The wall boundaries' names (lower, upper)."""
        return f"{AXES[self.wall_axis]}min", f"{AXES[self.wall_axis]}max"

    # u_max <-> G: u_max = G W² / (8μ) (the order of effects.imposed_flow's expressions)
    def u_max_of(self, pressure_gradient: float, mu: float) -> float:
        return pressure_gradient * self.width**2 / (8.0 * mu)

    def pressure_gradient_of(self, u_max: float, mu: float) -> float:
        return 8.0 * mu * u_max / self.width**2

    def mean_velocity_of(self, pressure_gradient: float, mu: float) -> float:
        """U_ave = G W² / (12 μ) = 2/3 u_max."""
        return pressure_gradient * self.width**2 / (12.0 * mu)

    def wall_speed_of(self, shear_rate: float) -> float:
        """U = γ̇ W / 2: the walls move at ±U."""
        return shear_rate * self.width / 2.0

    def shear_rate_of(self, wall_speed: float) -> float:
        """γ̇ = 2U / W."""
        return 2.0 * wall_speed / self.width

    def _wall_speed(self, shear_rate, wall_speed) -> float:
        key, value = _one_of("shear", shear_rate=shear_rate, wall_speed=wall_speed)
        return float(value) if key == "wall_speed" else self.wall_speed_of(value)

    def _shear_rate(self, shear_rate, wall_speed) -> float:
        key, value = _one_of("shear", shear_rate=shear_rate, wall_speed=wall_speed)
        return float(value) if key == "shear_rate" else self.shear_rate_of(value)

    # the flow
    def conditions(self, kind: str, *, shear_rate: float | None = None, wall_speed: float | None = None,
                   pressure_gradient: float | None = None, schedule=None) -> FlowConditions:
        """Periodic axes, walls and body force: moving-wall data only for shear (upper wall at +U,
        lower at -U, on ``schedule`` if given), a body force only for a non-zero G (on ``schedule``)."""
        given = dict(shear_rate=shear_rate, wall_speed=wall_speed, pressure_gradient=pressure_gradient)
        applies = {"rest": (), "shear": ("shear_rate", "wall_speed"), "poiseuille": ("pressure_gradient",)}
        _drive_args(self.name, kind, self.kinds, given, applies.get(kind, ()))
        if kind == "rest" and schedule is not None:
            raise ValueError(f"schedule = {schedule!r} does not apply to a fluid at rest")
        lo, hi = self.walls
        walls, forces = [Wall((lo, hi))], []
        if kind == "shear":
            U = self._wall_speed(shear_rate, wall_speed)
            if U != 0:
                kw = _schedule_kw(schedule)
                walls = [Wall((hi,), _vector(self.dim, self.flow_axis, U), **kw),
                         Wall((lo,), _vector(self.dim, self.flow_axis, -U), **kw)]
        elif kind == "poiseuille":
            G = _one_of(kind, pressure_gradient=pressure_gradient)[1]
            if G != 0:
                forces = [BodyForce(_vector(self.dim, self.flow_axis, G), **_schedule_kw(schedule))]
        return FlowConditions(periodic=self.periodic, walls=walls, body_forces=forces)

    def steady_velocity(self, kind: str, *, shear_rate: float | None = None, wall_speed: float | None = None,
                        u_max: float | None = None, pressure_gradient: float | None = None,
                        mu: float | None = None) -> Velocity:
        """The steady flow x -> (d, n): u = γ̇ (y - y_c) (shear; y_c the mid-plane), the parabola of
        :func:`~rbc_fem.fluid.exact.poiseuille` from u_max (or from G and μ), zero at rest."""
        given = dict(shear_rate=shear_rate, wall_speed=wall_speed, u_max=u_max,
                     pressure_gradient=pressure_gradient, mu=mu)
        applies = {"rest": (), "shear": ("shear_rate", "wall_speed"),
                   "poiseuille": ("u_max", "pressure_gradient", "mu")}
        _drive_args(self.name, kind, self.kinds, given, applies.get(kind, ()))
        d, a, w = self.dim, self.flow_axis, self.wall_axis
        lo, hi = self.lower[w], self.upper[w]
        if kind == "shear":
            g, yc = self._shear_rate(shear_rate, wall_speed), (lo + hi) / 2
            profile = lambda y: g * (y - yc)  # noqa: E731
        elif kind == "poiseuille":
            profile = self._parabola(u_max, pressure_gradient, mu)
        else:
            profile = None

        def velocity(x):
            v = np.zeros((d, x.shape[1]))
            if profile is not None:
                v[a] = profile(x[w])
            return v

        return velocity

    def _parabola(self, u_max, G, mu) -> Callable:
        w = self.wall_axis
        lo, hi = self.lower[w], self.upper[w]
        if u_max is not None:
            if G is not None:
                raise ValueError(f"Poiseuille flow: give u_max = {u_max!r} or pressure_gradient = {G!r}, not both")
            return lambda y: poiseuille(y, lo, hi, u_max=u_max)
        if G is None or mu is None:
            raise ValueError(f"Poiseuille flow needs u_max, or pressure_gradient and mu (got "
                             f"pressure_gradient = {G!r}, mu = {mu!r})")
        return lambda y: poiseuille(y, lo, hi, G, mu)

    def exact(self, kind: str, from_rest: bool, *, mu: float, rho: float, shear_rate: float | None = None,
              wall_speed: float | None = None, u_max: float | None = None,
              pressure_gradient: float | None = None, schedule=None) -> Reference | None:
        """The exact flow component along the flow axis, (x, t) -> (n,), or None where there is none
        (rest; a schedule other than always-on and go-and-stop).

        Shear: Couette flow, or its start-up from rest (:func:`~rbc_fem.fluid.exact.couette_startup`).
        Poiseuille: the parabola (from u_max where given, else from G), or its start-up series
        (from G where given, else G = 8μ u_max / W²). Go-and-stop: the drive's start-up shifted to
        t_stop is subtracted after it.
        """
        given = dict(shear_rate=shear_rate, wall_speed=wall_speed, u_max=u_max, pressure_gradient=pressure_gradient)
        applies = {"rest": (), "shear": ("shear_rate", "wall_speed"), "poiseuille": ("u_max", "pressure_gradient")}
        _drive_args(self.name, kind, self.kinds, given, applies.get(kind, ()))
        w = self.wall_axis
        lo, hi = self.lower[w], self.upper[w]
        if kind == "shear":
            U, nu = self._wall_speed(shear_rate, wall_speed), mu / rho
            steady = lambda y: couette(y, lo, hi, -U, U)  # noqa: E731
            startup = lambda y, t: couette_startup(y, t, lo, hi, -U, U, nu)  # noqa: E731
        elif kind == "poiseuille":
            if u_max is None and pressure_gradient is None:
                raise ValueError("Poiseuille flow needs u_max or pressure_gradient")
            parabola = self._parabola(u_max, None, None) if u_max is not None else \
                self._parabola(None, pressure_gradient, mu)
            G = pressure_gradient if pressure_gradient is not None else self.pressure_gradient_of(u_max, mu)
            steady = parabola
            startup = lambda y, t: poiseuille_startup(y, t, lo, hi, G, mu, rho)  # noqa: E731
        else:
            return None
        f = _with_schedule(steady, startup, from_rest, schedule)
        return None if f is None else (lambda x, t: f(np.asarray(x)[w], t))


# -- the rectangular duct -----------------------------------------------------------------------------
@dataclass(frozen=True)
class RectangularDuct:
    """The rectangular duct (§4.4, (2.14)-(2.16)): periodic along ``axis`` (z), no-slip walls on
    the four other faces, Poiseuille flow along the axis by the body force G e_axis (the series
    :func:`~rbc_fem.fluid.exact.duct_poiseuille`; its start-up from rest, the double series
    :func:`~rbc_fem.fluid.exact.duct_poiseuille_startup`).

    ``terms``: odd modes of the steady series (its truncation error is below 1/(2 terms)³ of u_max).
    """

    lower: tuple[float, ...]
    upper: tuple[float, ...]
    axis: int = 2
    terms: int = 2000

    dim: ClassVar[int] = 3
    kinds: ClassVar[tuple[str, ...]] = ("rest", "poiseuille")
    name: ClassVar[str] = "rectangular duct"

    def __post_init__(self):
        lo, hi = _box(3, self.lower, self.upper)
        object.__setattr__(self, "lower", lo)
        object.__setattr__(self, "upper", hi)
        _axis("axis", self.axis, 3)
        if not (isinstance(self.terms, int) and self.terms >= 1):
            raise ValueError(f"terms = {self.terms!r}: must be a positive integer")

    @property
    def flow_axis(self) -> int:
        return self.axis

    @property
    def wall_axes(self) -> tuple[int, ...]:
        return tuple(a for a in range(3) if a != self.axis)

    @property
    def periodic(self) -> tuple[int, ...]:
        return (self.axis,)

    @property
    def widths(self) -> tuple[float, ...]:
        """The side lengths of the cross-section, along :attr:`wall_axes` (m)."""
        return tuple(self.upper[a] - self.lower[a] for a in self.wall_axes)

    @property
    def width(self) -> tuple[float, ...]:
        """Both side lengths of the cross-section (= :attr:`widths`)."""
        return self.widths

    @property
    def walls(self) -> tuple[str, ...]:
        return tuple(f"{AXES[a]}{end}" for a in self.wall_axes for end in ("min", "max"))

    @property
    def _half(self) -> tuple[float, float]:
        return self.widths[0] / 2, self.widths[1] / 2

    def _cross(self, x) -> tuple[np.ndarray, np.ndarray]:
        """Cross-section coordinates about its centre."""
        i, j = self.wall_axes
        x = np.asarray(x)
        return (x[i] - (self.lower[i] + self.upper[i]) / 2, x[j] - (self.lower[j] + self.upper[j]) / 2)

    # u_max <-> G: u_max = k G / μ with k the series' centre value at G = μ = 1
    @cached_property
    def centre_factor(self) -> float:
        """k = u_max μ / G (m²): the centre value of :func:`duct_poiseuille` at G = μ = 1 (the maximum)."""
        a, b = self._half
        return float(duct_poiseuille(np.zeros(1), np.zeros(1), a, b, 1.0, 1.0, terms=max(self.terms, 100_000))[0])

    def u_max_of(self, pressure_gradient: float, mu: float) -> float:
        return pressure_gradient * self.centre_factor / mu

    def pressure_gradient_of(self, u_max: float, mu: float) -> float:
        return u_max * mu / self.centre_factor

    def mean_velocity_of(self, pressure_gradient: float, mu: float) -> float:
        a, b = self._half
        return duct_poiseuille_mean(a, b, pressure_gradient, mu, terms=self.terms)

    def _G_over_mu(self, u_max, G, mu) -> float:
        if u_max is not None:
            if G is not None:
                raise ValueError(f"Poiseuille flow: give u_max = {u_max!r} or pressure_gradient = {G!r}, not both")
            return u_max / self.centre_factor
        if G is None or mu is None:
            raise ValueError(f"Poiseuille flow needs u_max, or pressure_gradient and mu (got "
                             f"pressure_gradient = {G!r}, mu = {mu!r})")
        return G / mu

    def _series(self, g_over_mu: float) -> Callable:
        """Steady profile on the cross-section, (x', y') about its centre -> u."""
        a, b = self._half
        return lambda p, q: duct_poiseuille(p, q, a, b, g_over_mu, 1.0, terms=self.terms)

    def conditions(self, kind: str, *, shear_rate: float | None = None, wall_speed: float | None = None,
                   pressure_gradient: float | None = None, schedule=None) -> FlowConditions:
        """Periodic along the axis, one no-slip wall of the four faces, a body force for a non-zero G."""
        given = dict(shear_rate=shear_rate, wall_speed=wall_speed, pressure_gradient=pressure_gradient)
        applies = {"rest": (), "poiseuille": ("pressure_gradient",)}
        _drive_args(self.name, kind, self.kinds, given, applies.get(kind, ()))
        if kind == "rest" and schedule is not None:
            raise ValueError(f"schedule = {schedule!r} does not apply to a fluid at rest")
        forces = []
        if kind == "poiseuille":
            G = _one_of(kind, pressure_gradient=pressure_gradient)[1]
            if G != 0:
                forces = [BodyForce(_vector(3, self.axis, G), **_schedule_kw(schedule))]
        return FlowConditions(periodic=self.periodic, walls=[Wall(self.walls)], body_forces=forces)

    def steady_velocity(self, kind: str, *, shear_rate: float | None = None, wall_speed: float | None = None,
                        u_max: float | None = None, pressure_gradient: float | None = None,
                        mu: float | None = None) -> Velocity:
        """The steady flow x -> (3, n): the duct series along the axis from u_max (or from G and μ)."""
        given = dict(shear_rate=shear_rate, wall_speed=wall_speed, u_max=u_max,
                     pressure_gradient=pressure_gradient, mu=mu)
        applies = {"rest": (), "poiseuille": ("u_max", "pressure_gradient", "mu")}
        _drive_args(self.name, kind, self.kinds, given, applies.get(kind, ()))
        profile = self._series(self._G_over_mu(u_max, pressure_gradient, mu)) if kind == "poiseuille" else None

        def velocity(x):
            v = np.zeros((3, x.shape[1]))
            if profile is not None:
                v[self.axis] = profile(*self._cross(x))
            return v

        return velocity

    def exact(self, kind: str, from_rest: bool, *, mu: float, rho: float, shear_rate: float | None = None,
              wall_speed: float | None = None, u_max: float | None = None,
              pressure_gradient: float | None = None, schedule=None) -> Reference | None:
        """The flow component along the axis, (x, t) -> (n,): the steady series, or its start-up from
        rest (G where given, else from u_max); go-and-stop as for the channel; None at rest."""
        given = dict(shear_rate=shear_rate, wall_speed=wall_speed, u_max=u_max, pressure_gradient=pressure_gradient)
        applies = {"rest": (), "poiseuille": ("u_max", "pressure_gradient")}
        _drive_args(self.name, kind, self.kinds, given, applies.get(kind, ()))
        if kind != "poiseuille":
            return None
        if u_max is None and pressure_gradient is None:
            raise ValueError("Poiseuille flow needs u_max or pressure_gradient")
        a, b = self._half
        G = pressure_gradient if pressure_gradient is not None else self.pressure_gradient_of(u_max, mu)
        series = self._series(self._G_over_mu(u_max, None, None) if u_max is not None else G / mu)
        steady = lambda pq: series(*pq)  # noqa: E731
        startup = lambda pq, t: duct_poiseuille_startup(*pq, t, a, b, G, mu, rho, steady_terms=self.terms)  # noqa: E731
        f = _with_schedule(steady, startup, from_rest, schedule)
        return None if f is None else (lambda x, t: f(self._cross(x), t))


# -- a user's mesh ------------------------------------------------------------------------------------
#: inflow profiles: the peak speed's ratio to the mean speed (per non-periodic in-plane axis)
PROFILES: dict[str, float] = {"parabolic": 2.0 / 3.0, "uniform": 1.0}


def _fmt(x) -> str:
    return "(" + ", ".join(f"{float(v):.6g}" for v in x) + ")"


def _flat_axis(name: str, lower, upper, tol: float) -> int:
    """The axis a flat, axis-normal face's bounding box is thin along; ValueError otherwise."""
    thin = [a for a in range(len(lower)) if upper[a] - lower[a] <= tol]
    if len(thin) != 1:
        raise ValueError(f"group {name!r} (bounding box {_fmt(lower)} - {_fmt(upper)} m) is not a flat face "
                         "normal to a coordinate axis; accepted: inflow and periodic groups in a plane x, y or z = const")
    return thin[0]


@dataclass(frozen=True)
class MeshFlow:
    """Flow in a domain whose boundaries are named (a user's gmsh mesh's groups, or a lattice's
    faces xmin, xmax, ...): no-slip ``walls``, the velocity profile of ``flow.kind =
    "inflow"`` on the ``inflow`` groups (Γ⁻ of the advection step), traction-free ``outflow``
    groups ("do nothing": μ ∂u/∂n - p n = 0) and ``periodic`` axes (pairs of groups on opposite
    faces of the bounding box, master on the lower face). Build it with :meth:`from_groups`.

    The inflow is a flat face normal to ``inflow_axis`` on a face of the bounding box; the velocity
    points into the domain (``inflow_sign``). ``"parabolic"``: u = u_max Π_t 4 s_t (1 - s_t), s_t
    the position across the inflow face along each in-plane axis t that is not periodic (2D: the
    plane-Poiseuille profile (2.11)-(2.13); 3D: the product profile of the 3D channel benchmarks);
    ``"uniform"``: u = u_max. Lengths in m.
    """

    dim: int
    lower: tuple[float, ...]
    upper: tuple[float, ...]
    walls: tuple[str, ...] = ()
    inflow: tuple[str, ...] = ()
    outflow: tuple[str, ...] = ()
    periodic: tuple[int, ...] = ()
    inflow_axis: int = 0
    inflow_sign: int = 1
    inflow_lower: tuple[float, ...] = ()
    inflow_upper: tuple[float, ...] = ()
    profile: str = "parabolic"
    walled: tuple[int, ...] = ()  # axes both of whose box faces are walls (a lattice's; a cell stays between)

    kinds: ClassVar[tuple[str, ...]] = ("rest", "inflow")
    name: ClassVar[str] = "user mesh"

    @classmethod
    def from_groups(cls, dim: int, lower, upper, groups: dict[str, tuple], *, walls=(), inflow=(), outflow=(),
                    periodic=(), profile: str = "parabolic", walled=()) -> "MeshFlow":
        """The flow of a mesh whose named boundary groups have the bounding boxes ``groups``
        (name -> (lower, upper), m; the domain's box ``lower``, ``upper``). ``periodic``: pairs of
        group names. Raises ValueError naming the group: an inflow or a periodic group that is not
        a flat axis-normal face on the box, a pair not on opposite faces or of different extents."""
        lo, hi = _box(dim, lower, upper)
        if profile not in PROFILES:
            raise ValueError(f"profile = {profile!r}: accepted are {', '.join(map(repr, PROFILES))}")
        tol = 1e-6 * max(h - l for l, h in zip(lo, hi))

        def box(name):
            g_lo, g_hi = groups[name]
            return np.asarray(g_lo, float)[:dim], np.asarray(g_hi, float)[:dim]

        axes = []
        for pair in periodic:
            (a_lo, a_hi), (b_lo, b_hi) = box(pair[0]), box(pair[1])
            a, b = _flat_axis(pair[0], a_lo, a_hi, tol), _flat_axis(pair[1], b_lo, b_hi, tol)
            ends = sorted([(a_lo[a], pair[0]), (b_lo[b], pair[1])])
            other = [k for k in range(dim) if k != a]
            if a != b or abs(ends[0][0] - lo[a]) > tol or abs(ends[1][0] - hi[a]) > tol \
                    or not (np.allclose(a_lo[other], b_lo[other], atol=tol) and np.allclose(a_hi[other], b_hi[other], atol=tol)):
                raise ValueError(f"periodic pair {list(pair)}: accepted are two faces of the same extent on opposite "
                                 f"faces of the domain's box {_fmt(lo)} - {_fmt(hi)} m (normal to one axis); got {pair[0]!r} at "
                                 f"{_fmt(a_lo)} - {_fmt(a_hi)} and {pair[1]!r} at {_fmt(b_lo)} - {_fmt(b_hi)}")
            if a in axes:
                raise ValueError(f"periodic pair {list(pair)}: axis {AXES[a]} is made periodic twice")
            axes.append(a)
        kw = {}
        if inflow:
            boxes = [box(n) for n in inflow]
            f_lo = np.min([b[0] for b in boxes], axis=0)
            f_hi = np.max([b[1] for b in boxes], axis=0)
            a = _flat_axis(" + ".join(inflow), f_lo, f_hi, tol)
            if abs(f_lo[a] - lo[a]) <= tol:
                sign = 1
            elif abs(f_lo[a] - hi[a]) <= tol:
                sign = -1
            else:
                raise ValueError(f"inflow {list(inflow)} at {AXES[a]} = {f_lo[a]:g} m is not on a face of the domain's "
                                 f"box {_fmt(lo)} - {_fmt(hi)} m; accepted: an inflow on the box's faces")
            if a in axes:
                raise ValueError(f"inflow {list(inflow)} lies on the periodic axis {AXES[a]}")
            kw = dict(inflow_axis=a, inflow_sign=sign, inflow_lower=tuple(map(float, f_lo)),
                      inflow_upper=tuple(map(float, f_hi)))
        return cls(dim, lo, hi, tuple(walls), tuple(inflow), tuple(outflow), tuple(sorted(axes)), profile=profile,
                   walled=tuple(walled), **kw)

    # geometry
    @property
    def flow_axis(self) -> int:
        return self.inflow_axis

    @property
    def wall_axes(self) -> tuple[int, ...]:
        """The axes both of whose box faces are walls (:attr:`walled`; none on a general mesh)."""
        return self.walled

    @property
    def across(self) -> tuple[int, ...]:
        """The in-plane axes of the inflow face the parabolic profile varies along (not periodic)."""
        return tuple(a for a in range(self.dim) if a != self.inflow_axis and a not in self.periodic)

    @property
    def widths(self) -> tuple[float, ...]:
        """The inflow face's extents along :attr:`across` (m); without them (no inflow, or every
        in-plane axis periodic) the domain's extents off the periodic axes."""
        if self.inflow and self.across:
            return tuple(self.inflow_upper[a] - self.inflow_lower[a] for a in self.across)
        return tuple(self.upper[a] - self.lower[a] for a in range(self.dim) if a not in self.periodic)

    def mean_factor(self) -> float:
        """Mean / peak speed of the inflow profile over the inflow face."""
        return PROFILES[self.profile] ** len(self.across) if self.profile == "parabolic" else 1.0

    def u_max_of_mean(self, u_mean: float) -> float:
        return u_mean / self.mean_factor()

    def inflow_profile(self, u_max: float) -> Velocity:
        """x -> (d, n): the inflow velocity of peak speed ``u_max`` (m/s), into the domain."""
        d, a, s = self.dim, self.inflow_axis, self.inflow_sign
        lo, hi = self.inflow_lower, self.inflow_upper

        def profile(x):
            v = np.zeros((d, x.shape[1]))
            w = np.full(x.shape[1], float(u_max))
            if self.profile == "parabolic":
                for t in self.across:
                    st = np.clip((x[t] - lo[t]) / (hi[t] - lo[t]), 0.0, 1.0)
                    w *= 4.0 * st * (1.0 - st)
            v[a] = s * w
            return v

        return profile

    def conditions(self, kind: str, *, u_max: float | None = None, shear_rate: float | None = None,
                   wall_speed: float | None = None, pressure_gradient: float | None = None,
                   schedule=None) -> FlowConditions:
        """Walls, the inflow (kind ``"inflow"``: peak speed ``u_max``, on ``schedule``), outflows, periodic axes.
        At rest the inflow groups are no-slip."""
        given = dict(u_max=u_max, shear_rate=shear_rate, wall_speed=wall_speed, pressure_gradient=pressure_gradient)
        _drive_args(self.name, kind, self.kinds, given, {"inflow": ("u_max",)}.get(kind, ()))
        walls = [Wall(self.walls)] if self.walls else []
        inflows = []
        if kind == "inflow":
            if not self.inflow:
                raise ValueError("'inflow' flow needs inflow groups (domain.inflow)")
            U = _one_of(kind, u_max=u_max)[1]
            inflows = [Inflow(self.inflow, self.inflow_profile(U), **_schedule_kw(schedule))]
        elif self.inflow:
            walls.append(Wall(self.inflow))
        outflows = [Outflow(self.outflow)] if self.outflow else []
        return FlowConditions(periodic=self.periodic, walls=walls, inflows=inflows, outflows=outflows)

    def steady_velocity(self, kind: str, **drive) -> Velocity | None:
        """None: flow in a user's mesh has no closed form (zero at rest)."""
        if kind not in self.kinds:
            raise ValueError(f"flow kind {kind!r} is not a flow of the {self.name}; accepted: {self.kinds}")
        return (lambda x: np.zeros((self.dim, x.shape[1]))) if kind == "rest" else None

    def exact(self, kind: str, from_rest: bool, **drive) -> Reference | None:
        return None

    def _no_drive(self, *_):
        raise ValueError("a user mesh's flow is driven by its inflow, not by a pressure gradient")

    u_max_of = pressure_gradient_of = mean_velocity_of = _no_drive


# -- the factory --------------------------------------------------------------------------------------
GEOMETRIES: dict[str, type] = {"channel": PlaneChannel, "duct": RectangularDuct}


def flow_geometry(domain, kind: str, **axes) -> FlowGeometry:
    """The flow geometry ``kind`` ("channel" | "duct") on ``domain``'s bounding box.

    ``domain``: anything with ``gdim``, ``lower``, ``upper`` (m) and ``boundary_ids`` (a
    :class:`~rbc_fem.domain.Domain`). ``axes``: ``wall_axis``/``flow_axis`` (channel; default walls
    normal to y, flow along x) or ``axis`` (duct; default z). The walls' boundaries must be
    boundaries of the domain.
    """
    if kind not in GEOMETRIES:
        raise ValueError(f"flow geometry {kind!r} is not known; accepted: "
                         + ", ".join(repr(k) for k in GEOMETRIES))
    d = domain.gdim
    if kind == "duct":
        if d != 3:
            raise ValueError(f"flow geometry 'duct' needs a 3D domain; this domain is {d}D (use 'channel')")
        geometry = RectangularDuct(domain.lower, domain.upper, **axes)
    else:
        geometry = PlaneChannel(d, domain.lower, domain.upper, **axes)
    names = getattr(domain, "boundary_ids", None)
    if names is not None:
        missing = [w for w in geometry.walls if w not in names]
        if missing:
            raise ValueError(f"flow geometry {kind!r} needs the wall boundaries {missing}; the domain has "
                             f"{sorted(names)}")
    return geometry
