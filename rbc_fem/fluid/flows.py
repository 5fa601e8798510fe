"""Imposed flows by geometry: the plane channel and the rectangular duct of §2.2.

A flow geometry is read from the domain's bounding box and gives what a scene needs of its imposed
flow: the walls, periodic axes and body force (:class:`~rbc_fem.fluid.bcs.FlowConditions`), the
steady velocity (a scene's initial state), the exact or series solution (steady, from rest, or
with walls that stop: the reference of fluid-only scenes), the widths, and the mapping between
the centre-line speed u_max and the pressure gradient G. Flow kinds are the scene's
``flow.kind``: ``"rest"``, ``"shear"`` (moving walls) and ``"poiseuille"`` (a body force G = -dp/dx).
A new geometry is a new class behind :class:`FlowGeometry`, not a branch in the simulation.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Callable, ClassVar, Protocol, runtime_checkable

import numpy as np

from .bcs import Always, BodyForce, FlowConditions, GoAndStop, Wall
from .exact import (couette, couette_startup, duct_poiseuille, duct_poiseuille_mean, duct_poiseuille_startup,
                    poiseuille, poiseuille_startup)

__all__ = ["FlowGeometry", "PlaneChannel", "RectangularDuct", "GEOMETRIES", "flow_geometry"]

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
                        mu: float | None = None) -> Velocity: ...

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
