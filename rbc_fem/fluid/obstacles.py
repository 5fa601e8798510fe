"""Obstacle geometry for the fictitious domain of §2.3.6: a blockage ω ⊂ Ω by its signed distance.

Each obstacle gives the signed distance to its fluid interface ∂ω ∩ Ω and points on it, from which
:class:`.dlm.PointConstraints` builds the multiplier points: discs, balls, cylinders, the constricted
channel of §4.5 (eq. (4.4)), a user's function or a gmsh mesh of ω. :func:`obstacle_from_spec`
builds the scene kinds (:data:`OBSTACLE_KINDS`) with checked parameters. Lengths in µm at the API,
SI inside; no fluid system here, so the geometry is tested on its own.
"""

from __future__ import annotations

import abc
import math
from collections.abc import Callable, Sequence
from numbers import Integral, Real

import numpy as np
from scipy.spatial import cKDTree

from ..geometry.constriction import CHANNEL_UM, channel_wall_um
from ..units import UM

__all__ = [
    "Obstacle", "Disc", "Ball", "Cylinder", "ConstrictedChannel", "FunctionObstacle",
    "mesh_indicator", "mesh_obstacle", "OBSTACLE_KINDS", "obstacle_from_spec",
]

# ------------------------------------------------------------------------------------------------
# Parameter checks
# ------------------------------------------------------------------------------------------------


def _vector(value, name: str, size: int | None = None) -> np.ndarray:
    try:
        v = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ValueError(f"{name} = {value!r}: expected a sequence of numbers") from None
    if size is not None and v.size != size:
        raise ValueError(f"{name} = {value!r}: expected {size} coordinates, got {v.size}")
    if not np.all(np.isfinite(v)):
        raise ValueError(f"{name} = {value!r}: coordinates must be finite numbers")
    return v


def _positive(value, name: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} = {value!r}: expected a positive number") from None
    if not (math.isfinite(v) and v > 0):
        raise ValueError(f"{name} = {value!r}: expected a positive (finite) number")
    return v


# ------------------------------------------------------------------------------------------------
# Geometry helpers: polylines, interface sampling, thinning
# ------------------------------------------------------------------------------------------------


def _subdivide(poly: np.ndarray, delta: float) -> np.ndarray:
    """The polyline ``poly`` (n, 2) with every segment split into pieces no longer than ``delta``."""
    seg = np.diff(poly, axis=0)
    length = np.linalg.norm(seg, axis=1)
    n = np.maximum(1, np.ceil(length / delta).astype(np.int64))
    t = np.concatenate([np.arange(k) / k for k in n])  # setup only, one entry per sub-segment
    start = np.repeat(poly[:-1], n, axis=0) + np.repeat(seg, n, axis=0) * t[:, None]
    return np.vstack([start, poly[-1:]])


class _Segments:
    """Exact distance to a set of short segments (a densely subdivided polyline)."""

    def __init__(self, a: np.ndarray, b: np.ndarray):
        self.a, self.b = a, b
        self.tree = cKDTree(0.5 * (a + b))
        self.k = min(8, len(a))

    def distance(self, x: np.ndarray) -> np.ndarray:
        _, j = self.tree.query(x, k=self.k)
        j = j.reshape(len(x), -1)
        a, b = self.a[j], self.b[j]  # (n, k, 2)
        ab = b - a
        t = np.einsum("nkd,nkd->nk", x[:, None, :] - a, ab) / np.maximum(np.einsum("nkd,nkd->nk", ab, ab), 1e-300)
        p = a + np.clip(t, 0.0, 1.0)[..., None] * ab
        return np.linalg.norm(x[:, None, :] - p, axis=2).min(axis=1)


def _resample(poly: np.ndarray, spacing: float) -> np.ndarray:
    """Points along the polyline ``poly`` spaced ~``spacing`` by arc length, both ends included."""
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(poly, axis=0), axis=1))])
    n = max(1, int(round(s[-1] / spacing)))
    t = np.linspace(0.0, s[-1], n + 1)
    return np.stack([np.interp(t, s, poly[:, k]) for k in range(poly.shape[1])], axis=1)


def _split_at_corners(poly: np.ndarray, angle_deg: float = 20.0) -> list[np.ndarray]:
    """Split a polyline where it turns by more than ``angle_deg`` (corners stay points of Λ_h)."""
    seg = np.diff(poly, axis=0)
    u = seg / np.maximum(np.linalg.norm(seg, axis=1, keepdims=True), 1e-300)
    cosang = np.einsum("ij,ij->i", u[:-1], u[1:])
    corners = np.flatnonzero(cosang < math.cos(math.radians(angle_deg))) + 1
    cuts = [0, *corners.tolist(), len(poly) - 1]
    return [poly[a : b + 1] for a, b in zip(cuts[:-1], cuts[1:]) if b > a]


def _thin(points: np.ndarray, radius: float) -> np.ndarray:
    """Indices of a subset of ``points`` with mutual distances >= ``radius`` (greedy, deterministic).

    Set-up only; the loop runs over the candidate points of ∂ω, not over mesh nodes.
    """
    if len(points) == 0:
        return np.zeros(0, dtype=np.int64)
    order = np.lexsort(points.T[::-1])
    tree = cKDTree(points)
    taken = np.zeros(len(points), dtype=bool)
    keep = []
    for i in order:
        if taken[i]:
            continue
        keep.append(i)
        taken[tree.query_ball_point(points[i], 0.999 * radius)] = True
    return np.sort(np.asarray(keep, dtype=np.int64))


def _sample_interface(inside: Callable, lower: np.ndarray, upper: np.ndarray, h: float,
                      q: int = 4) -> np.ndarray:
    """Points of the interface {inside changes} found by bisection on the edges of a sub-lattice.

    A lattice of spacing ~h over the box marks the cells whose corners disagree (and their
    neighbours); inside those only, a sub-lattice of spacing h/q is bisected along its edges where
    ``inside`` changes (to 1e-10 h). Returns the crossing points (n, d), duplicates removed.
    """
    from scipy.ndimage import binary_dilation

    d = len(lower)
    n = np.maximum(1, np.ceil((upper - lower) / h - 1e-9).astype(np.int64))
    step = (upper - lower) / n
    axes = [lower[a] + step[a] * np.arange(n[a] + 1) for a in range(d)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, d)
    ins = np.asarray(inside(grid), dtype=bool).reshape(tuple(n + 1))
    corners = np.stack(np.meshgrid(*([[0, 1]] * d), indexing="ij"), axis=-1).reshape(-1, d)
    vals = np.stack([ins[tuple(slice(c, c + n[a]) for a, c in enumerate(off))] for off in corners])
    mixed = vals.any(axis=0) & ~vals.all(axis=0)
    mixed = binary_dilation(mixed, structure=np.ones((3,) * d, dtype=bool))
    cells = np.argwhere(mixed)
    if cells.size == 0:
        return np.zeros((0, d))
    sub = np.stack(np.meshgrid(*([np.arange(q + 1)] * d), indexing="ij"), axis=-1).reshape(-1, d)
    pts = lower + (cells[:, None, :] + sub[None, :, :] / q) * step  # (nc, (q+1)^d, d)
    flat = pts.reshape(-1, d)
    sins = np.asarray(inside(flat), dtype=bool).reshape(pts.shape[:2])
    shape = (q + 1,) * d  # sub is in C order: its row index is the flat index of its position
    a_list, b_list = [], []
    for a in range(d):
        src = sub[sub[:, a] < q]
        e = np.zeros(d, dtype=np.int64)
        e[a] = 1
        pos0, pos1 = np.ravel_multi_index(src.T, shape), np.ravel_multi_index((src + e).T, shape)
        change = sins[:, pos0] != sins[:, pos1]
        c_idx, e_idx = np.nonzero(change)
        p0, p1 = pts[c_idx, pos0[e_idx]], pts[c_idx, pos1[e_idx]]
        in0 = sins[c_idx, pos0[e_idx]]
        a_list.append(np.where(in0[:, None], p0, p1))  # inside end
        b_list.append(np.where(in0[:, None], p1, p0))  # outside end
    pa, pb = np.vstack(a_list), np.vstack(b_list)
    if len(pa) == 0:
        return np.zeros((0, d))
    n_iter = int(math.ceil(math.log2(max(step.max() / q, 1e-300) / (1e-10 * h)))) + 1
    for _ in range(n_iter):
        m = 0.5 * (pa + pb)
        im = np.asarray(inside(m), dtype=bool)
        pa = np.where(im[:, None], m, pa)
        pb = np.where(im[:, None], pb, m)
    x = 0.5 * (pa + pb)
    key = np.round(x / (1e-7 * h)).astype(np.int64)
    _, first = np.unique(key, axis=0, return_index=True)
    return x[np.sort(first)]


# ------------------------------------------------------------------------------------------------
# Obstacles
# ------------------------------------------------------------------------------------------------


class Obstacle(abc.ABC):
    """A blockage ω ⊂ Ω (§2.3.6), described by its signed distance (negative inside).

    The declared interface of every obstacle. Subclasses implement :meth:`signed_distance`
    (points (n, d) in m -> (n,) in m, negative in ω; ``|φ|`` the distance to the fluid interface
    ∂ω ∩ Ω) and :meth:`boundary_points` (points of ∂ω spaced ~``spacing`` m); they may override
    :meth:`prepare` (the domain's box and mesh size, received once before either is called) and
    :meth:`inside`.
    """

    name: str = "obstacle"  #: label in summaries and output columns
    dim: int | None = None  #: 2 or 3; None: fits either
    reference_point: np.ndarray | None = None  #: default torque centre (m); None: the box centre

    def prepare(self, lower: np.ndarray, upper: np.ndarray, h: float) -> None:
        """Receive the domain's bounding box (m) and fine mesh size h (m)."""

    @abc.abstractmethod
    def signed_distance(self, x: np.ndarray) -> np.ndarray:
        """φ(x) (m) at points x (n, d) in m: negative in ω, |φ| the distance to ∂ω ∩ Ω."""

    @abc.abstractmethod
    def boundary_points(self, spacing: float) -> np.ndarray:
        """Points of ∂ω ∩ Ω (n, d) in m, spaced ~``spacing`` (m)."""

    def inside(self, x: np.ndarray) -> np.ndarray:
        """Mask (n,) of the points x (n, d) in ω."""
        return self.signed_distance(x) < 0.0

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name!r})"


class _Round(Obstacle):
    """|x - c| < r in ``dim`` dimensions, centre and radius in µm (the torque centre is c)."""

    def __init__(self, center_um, radius_um, name: str):
        self.center = _vector(center_um, "center_um", self.dim) * UM
        self.radius = _positive(radius_um, "radius_um") * UM
        self.name = name
        self.reference_point = self.center.copy()

    def signed_distance(self, x):
        return np.linalg.norm(x[:, : self.dim] - self.center, axis=1) - self.radius


class Disc(_Round):
    """A disc (2D) ``|x - c| < r``, centre and radius in µm; boundary points evenly on the circle."""

    dim = 2

    def __init__(self, center_um, radius_um, name: str = "disc"):
        super().__init__(center_um, radius_um, name)

    def boundary_points(self, spacing):
        n = max(8, int(math.ceil(2 * math.pi * self.radius / spacing)))
        th = 2 * np.pi * np.arange(n) / n
        return self.center + self.radius * np.stack([np.cos(th), np.sin(th)], axis=1)


class Ball(_Round):
    """A ball (3D) ``|x - c| < r`` (µm); boundary points on a Fibonacci lattice of the sphere."""

    dim = 3

    def __init__(self, center_um, radius_um, name: str = "ball"):
        super().__init__(center_um, radius_um, name)

    def boundary_points(self, spacing):
        n = max(12, int(math.ceil(4 * math.pi * self.radius**2 / spacing**2)))
        i = np.arange(n) + 0.5
        z = 1.0 - 2.0 * i / n
        r = np.sqrt(1.0 - z**2)
        phi = math.pi * (1.0 + math.sqrt(5.0)) * i
        return self.center + self.radius * np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


class Cylinder(Obstacle):
    """A circular cylinder (3D) along ``axis`` through ``center_um`` with ``radius_um``.

    It spans the whole domain along its axis; boundary points form a (circle × axis) grid spaced
    ~``spacing`` (points on walls of Ω are removed by :class:`PointConstraints`).
    """

    dim = 3

    def __init__(self, center_um, radius_um, axis: int = 2, name: str = "cylinder"):
        if axis not in (0, 1, 2):
            raise ValueError(f"axis = {axis!r}: the cylinder axis must be 0 (x), 1 (y) or 2 (z)")
        self.center = _vector(center_um, "center_um", 3) * UM
        self.radius = _positive(radius_um, "radius_um") * UM
        self.axis, self.name = axis, name
        self.reference_point = self.center.copy()
        self._extent = None

    def prepare(self, lower, upper, h):
        self._extent = (float(lower[self.axis]), float(upper[self.axis]))

    def signed_distance(self, x):
        other = [a for a in range(3) if a != self.axis]
        return np.linalg.norm(x[:, other] - self.center[other], axis=1) - self.radius

    def boundary_points(self, spacing):
        if self._extent is None:
            raise RuntimeError("Cylinder.boundary_points needs prepare() (done by PointConstraints)")
        lo, hi = self._extent
        n_ax = max(1, int(round((hi - lo) / spacing)))
        t = lo + (hi - lo) * np.arange(n_ax + 1) / n_ax
        n_th = max(8, int(math.ceil(2 * math.pi * self.radius / spacing)))
        th = 2 * np.pi * np.arange(n_th) / n_th
        other = [a for a in range(3) if a != self.axis]
        P = np.empty((t.size * n_th, 3))
        P[:, self.axis] = np.repeat(t, n_th)
        P[:, other[0]] = self.center[other[0]] + self.radius * np.tile(np.cos(th), t.size)
        P[:, other[1]] = self.center[other[1]] + self.radius * np.tile(np.sin(th), t.size)
        return P


class ConstrictedChannel(Obstacle):
    """The blockage of the §4.5 micro-channel: ω = {y < Y1(s)} ∪ {y > Y2(s)}, Y2 = -Y1, eq. (4.4).

    3D (``dim=3``): the box (-5,5)×(-5,5)×(0,50) µm, channel along z (s = z), walls Y1(z), the
    blockage extruded along x. 2D (``dim=2``): the analogue (0,50)×(-5,5) µm along x (s = x).
    ``profile_um`` (vectorised, µm -> µm) is Y1, by default :func:`channel_wall_um` (eq. (4.4));
    ``breaks_um`` are the s values where Y1 is discontinuous or kinked: there the interface
    contains the vertical step between the one-sided values (the step at s = 40 µm).

    The signed distance is the exact distance to the interface polylines (the graph of Y1 and its
    steps, subdivided to ≤ min(h/32, 0.01 µm)); the parts of the graph on the walls y = ∓5 are not
    interface. Boundary points: the interface resampled every ~``spacing`` by arc length (corners
    kept), in 3D times x positions spaced ~``spacing``.
    """

    def __init__(self, dim: int = 3, *, profile_um: Callable = channel_wall_um,
                 breaks_um: Sequence[float] = (CHANNEL_UM["z_start"], CHANNEL_UM["z_end"]),
                 length_um: float = CHANNEL_UM["length"], half_width_um: float = CHANNEL_UM["half_width"],
                 depth_um: float = CHANNEL_UM["depth"], name: str = "constriction"):
        if dim not in (2, 3):
            raise ValueError(f"dim = {dim!r}: the constricted channel exists in 2D (along x) and 3D (along z)")
        self.dim, self.name = dim, name
        self.profile = profile_um
        self.length = _positive(length_um, "length_um")
        self.half_width = _positive(half_width_um, "half_width_um")
        self.depth = _positive(depth_um, "depth_um")
        br = _vector(breaks_um, "breaks_um")
        if np.any((br <= 0) | (br >= self.length)) or np.any(np.diff(br) <= 0):
            raise ValueError(f"breaks_um = {tuple(breaks_um)}: increasing values strictly inside (0, {self.length})")
        self.breaks = br
        self.s_axis = 0 if dim == 2 else 2
        self.reference_point = (np.array([0.5 * self.length, 0.0]) if dim == 2
                                else np.array([0.0, 0.0, 0.5 * self.length])) * UM
        self._span = (-0.5 * self.depth * UM, 0.5 * self.depth * UM)
        self._build(0.01)

    # -- the interface in the (s, y) plane (µm) -----------------------------------------------
    def _wall_polyline(self, delta: float) -> np.ndarray:
        """Y1's graph from s = 0 to L (µm) with vertical steps at the breaks, segments ≤ delta."""
        knots = np.concatenate([[0.0], self.breaks, [self.length]])
        eps = 1e-9 * self.length
        parts = []
        for a, b in zip(knots[:-1], knots[1:]):
            s = np.linspace(a, b, max(2, int(math.ceil((b - a) / delta)) + 1))
            y = np.asarray(self.profile(np.clip(s, a + eps, b - eps)), dtype=float)
            parts.append(np.stack([s, y], axis=1))
        return _subdivide(np.vstack(parts), delta)

    def _build(self, delta_um: float) -> None:
        lower = self._wall_polyline(delta_um)
        W = self.half_width
        self.pieces = []  # interface polylines (µm), lower then upper wall
        for poly in (lower, lower * np.array([1.0, -1.0])):
            on_wall = np.abs(np.abs(poly[:, 1]) - W) < 1e-9 * W
            inner = ~(on_wall[:-1] & on_wall[1:])  # segments that are interface
            idx = np.flatnonzero(inner)
            if idx.size == 0:
                continue
            runs = np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1)
            for r in runs:
                self.pieces.append(poly[r[0] : r[-1] + 2])
        if not self.pieces:
            raise ValueError("ConstrictedChannel: the profile never leaves the walls (no blockage)")
        a = np.vstack([p[:-1] for p in self.pieces]) * UM
        b = np.vstack([p[1:] for p in self.pieces]) * UM
        self._segments = _Segments(a, b)

    def prepare(self, lower, upper, h):
        self._build(min(h / UM / 32.0, 0.01))
        if self.dim == 3:
            self._span = (float(lower[0]), float(upper[0]))

    def _sy(self, x: np.ndarray) -> np.ndarray:
        return np.stack([x[:, self.s_axis], x[:, 1]], axis=1)

    def inside(self, x):
        sy = self._sy(x) / UM
        y1 = np.asarray(self.profile(sy[:, 0]), dtype=float)
        tol = 1e-9 * self.half_width  # nodes on the walls y = ∓5 are not inside where Y1 = -5
        return (sy[:, 1] < y1 - tol) | (sy[:, 1] > -y1 + tol)

    def signed_distance(self, x):
        dist = self._segments.distance(self._sy(x))
        return np.where(self.inside(x), -dist, dist)

    def boundary_points(self, spacing):
        sp = spacing / UM
        pts = [_resample(c, sp) for piece in self.pieces for c in _split_at_corners(piece)]
        P2 = np.vstack(pts)
        key = np.round(P2 / (1e-6 * sp)).astype(np.int64)
        _, first = np.unique(key, axis=0, return_index=True)
        P2 = P2[np.sort(first)] * UM  # (s, y) in m
        if self.dim == 2:
            return P2
        lo, hi = self._span
        n = max(1, int(round((hi - lo) / spacing)))
        xs = lo + (hi - lo) * np.arange(n + 1) / n
        P = np.empty((P2.shape[0] * xs.size, 3))
        P[:, 0] = np.repeat(xs, P2.shape[0])
        P[:, 1] = np.tile(P2[:, 1], xs.size)
        P[:, 2] = np.tile(P2[:, 0], xs.size)
        return P


class FunctionObstacle(Obstacle):
    """A user's obstacle from a function ``f(x)`` of points ``x`` (3, n) in m (DOLFINx layout).

    ``kind``:

    * ``"signed_distance"``: f < 0 in ω and |f| the distance (m) to ∂ω;
    * ``"levelset"``: f < 0 in ω, any continuous function (|f| is not a distance);
    * ``"indicator"``: f truthy in ω.

    :meth:`prepare` samples ∂ω by bisection on a sub-lattice of spacing h/``subdivisions`` in the
    cells of an h-lattice where ``inside`` changes; for ``levelset``/``indicator`` the distance is
    the distance to those samples (samples ≤ ~1.3 h/q apart along ∂ω: distance error ≲ 0.6 h/q
    next to ∂ω, less further away; measured: ``docs/dlm.md``). Boundary points: the
    samples thinned to spacing ~``spacing``. ``reference_point_um`` is the torque centre.
    """

    KINDS = ("signed_distance", "levelset", "indicator")

    def __init__(self, function: Callable, *, kind: str = "signed_distance", dim: int | None = None,
                 name: str = "user", reference_point_um=None, subdivisions: int = 8):
        if not callable(function):
            raise ValueError(f"function = {function!r}: expected a callable f(x) with x of shape (3, n)")
        if kind not in self.KINDS:
            raise ValueError(f"kind = {kind!r}: accepted are {self.KINDS}")
        if dim not in (None, 2, 3):
            raise ValueError(f"dim = {dim!r}: accepted are None (any), 2 and 3")
        if not (isinstance(subdivisions, (int, np.integer)) and subdivisions >= 1):
            raise ValueError(f"subdivisions = {subdivisions!r}: expected an integer >= 1")
        self.f, self.kind, self.dim, self.name, self.q = function, kind, dim, name, int(subdivisions)
        self.reference_point = (None if reference_point_um is None
                                else _vector(reference_point_um, "reference_point_um") * UM)
        self._samples = None
        self._tree = None

    def _values(self, x: np.ndarray) -> np.ndarray:
        x3 = np.zeros((3, x.shape[0]))
        x3[: x.shape[1]] = x.T
        v = np.asarray(self.f(x3))
        if v.shape != (x.shape[0],):
            raise ValueError(f"obstacle {self.name!r}: the function returned shape {v.shape}; expected ({x.shape[0]},)")
        return v

    def inside(self, x):
        v = self._values(x)
        return v.astype(bool) if self.kind == "indicator" else v < 0

    def prepare(self, lower, upper, h):
        self._samples = _sample_interface(self.inside, np.asarray(lower, float), np.asarray(upper, float), h, self.q)
        self._tree = cKDTree(self._samples) if len(self._samples) else None

    def signed_distance(self, x):
        if self.kind == "signed_distance":
            return np.asarray(self._values(x), dtype=float)
        if self._samples is None:
            raise RuntimeError(f"obstacle {self.name!r}: prepare() must run first (done by PointConstraints)")
        if self._tree is None:
            dist = np.full(x.shape[0], np.inf)
        else:
            dist, _ = self._tree.query(x)
        return np.where(self.inside(x), -dist, dist)

    def boundary_points(self, spacing):
        if self._samples is None:
            raise RuntimeError(f"obstacle {self.name!r}: prepare() must run first (done by PointConstraints)")
        return self._samples[_thin(self._samples, spacing)]


# ------------------------------------------------------------------------------------------------
# An obstacle given as a gmsh (or any meshio-readable) mesh of ω
# ------------------------------------------------------------------------------------------------


def mesh_indicator(points: np.ndarray, cells: np.ndarray, candidates: int = 16) -> Callable:
    """Indicator ``f(x)`` (x of shape (3, n), m) of the union of the simplices ``cells`` of a mesh.

    Point location is vectorised: the ``candidates`` simplices with the nearest centroids are
    tested by barycentric coordinates (>= -1e-12). Enough for shape-regular meshes, whose
    containing simplex is always among the nearest few centroids.
    """
    d = cells.shape[1] - 1
    P = np.asarray(points, dtype=float)[:, :d]
    V = P[cells]  # (nc, d+1, d)
    T = np.transpose(V[:, 1:, :] - V[:, :1, :], (0, 2, 1))  # (nc, d, d)
    Tinv = np.linalg.inv(T)
    tree = cKDTree(V.mean(axis=1))
    k = min(candidates, cells.shape[0])

    def indicator(x):
        q = np.asarray(x, dtype=float)[:d].T  # (n, d)
        _, j = tree.query(q, k=k)
        j = j.reshape(q.shape[0], k)
        lam = np.einsum("nkij,nkj->nki", Tinv[j], q[:, None, :] - V[j, 0, :])
        lam0 = 1.0 - lam.sum(axis=2)
        inside = (lam.min(axis=2) >= -1e-12) & (lam0 >= -1e-12)
        return inside.any(axis=1)

    return indicator


def mesh_obstacle(path, *, unit: str = "um", name: str | None = None, **kw) -> FunctionObstacle:
    """An obstacle ω meshed by gmsh (a ``.msh`` of ω's volume/area, triangles or tetrahedra).

    ``unit`` is the file's length unit, ``"um"`` or ``"m"``; further keywords go to
    :class:`FunctionObstacle` (kind ``"indicator"``).
    """
    import meshio

    scale = {"um": UM, "m": 1.0}
    if unit not in scale:
        raise ValueError(f"unit = {unit!r}: accepted are 'um' and 'm'")
    try:
        m = meshio.read(path)
    except Exception as e:  # noqa: BLE001 - report any reader failure with the file name
        raise ValueError(f"obstacle mesh {str(path)!r} could not be read: {e}") from None
    kinds = {"tetra": 3, "triangle": 2}
    blocks = [(c.type, c.data) for c in m.cells if c.type in kinds]
    if not blocks:
        raise ValueError(f"obstacle mesh {str(path)!r} has no triangles or tetrahedra")
    top = max(kinds[t] for t, _ in blocks)
    cells = np.concatenate([c for t, c in blocks if kinds[t] == top])
    return FunctionObstacle(mesh_indicator(m.points * scale[unit], cells), kind="indicator", dim=top,
                            name=name or str(path), **kw)


# ------------------------------------------------------------------------------------------------
# Scene kinds: a registry and a checked constructor
# ------------------------------------------------------------------------------------------------

#: The obstacle kinds a scene names, by ``kind``; :func:`obstacle_from_spec` checks their parameters.
OBSTACLE_KINDS: dict[str, type[Obstacle]] = {
    "disc": Disc,
    "ball": Ball,
    "cylinder": Cylinder,
    "constriction": ConstrictedChannel,
}

# per kind: the dimensions it exists in, its required and its optional parameters
_SPECS: dict[str, tuple[tuple[int, ...], tuple[str, ...], tuple[str, ...]]] = {
    "disc": ((2,), ("center_um", "radius_um"), ("name",)),
    "ball": ((3,), ("center_um", "radius_um"), ("name",)),
    "cylinder": ((3,), ("center_um", "radius_um"), ("axis", "name")),
    "constriction": ((2, 3), (), ("length_um", "half_width_um", "depth_um", "breaks_um", "name")),
}
_SCALARS = ("radius_um", "length_um", "half_width_um", "depth_um")
_VECTORS = ("center_um", "breaks_um")


def _is_number(v) -> bool:
    return isinstance(v, Real) and not isinstance(v, bool)


def obstacle_from_spec(kind: str, dim: int, **params) -> Obstacle:
    """The obstacle of scene kind ``kind`` in a ``dim``-dimensional domain, parameters checked.

    Kinds and parameters (lengths in µm):

    * ``"disc"`` (2D): ``center_um`` (2 numbers), ``radius_um`` (> 0), ``name`` (default "disc");
    * ``"ball"`` (3D): ``center_um`` (3 numbers), ``radius_um`` (> 0), ``name`` (default "ball");
    * ``"cylinder"`` (3D, spans the domain along its axis): ``center_um`` (3 numbers; the coordinate
      along the axis is ignored), ``radius_um`` (> 0), ``axis`` (0, 1 or 2; default 2 = z),
      ``name`` (default "cylinder");
    * ``"constriction"`` (2D along x in (0, L) × (-W, W), 3D along z in (-D/2, D/2) × (-W, W) ×
      (0, L)): the blockage of §4.5 with the wall profile Y1 of eq. (4.4); optional ``length_um``
      L (default 50), ``half_width_um`` W (5), ``depth_um`` D (10, 3D), ``breaks_um`` (where Y1
      kinks or jumps, increasing inside (0, L); default (10, 40)), ``name`` (default "constriction").

    Raises ValueError naming the parameter, its value and what is accepted: an unknown kind, a kind
    that does not exist in ``dim`` dimensions, an unknown or missing parameter, a value of the
    wrong type or out of range.
    """
    if not isinstance(kind, str) or kind not in OBSTACLE_KINDS:
        raise ValueError(f"kind = {kind!r}: accepted are {tuple(OBSTACLE_KINDS)}")
    dims, required, optional = _SPECS[kind]
    if isinstance(dim, bool) or dim not in dims:
        raise ValueError(f"dim = {dim!r}: a {kind} obstacle exists in "
                         f"{' and '.join(f'{d}D' for d in dims)}; accepted are {dims}")
    accepted = required + optional
    for key in params:
        if key not in accepted:
            raise ValueError(f"{kind} obstacle: unknown parameter {key!r} = {params[key]!r}; accepted are {accepted}")
    for key in required:
        if key not in params:
            raise ValueError(f"{kind} obstacle: parameter {key!r} is required (accepted are {accepted})")
    for key, v in params.items():
        if key in _SCALARS and not _is_number(v):
            raise ValueError(f"{kind} obstacle: {key} = {v!r}: expected a positive number (µm)")
        if key in _VECTORS and (isinstance(v, (str, bytes)) or not isinstance(v, (Sequence, np.ndarray))
                                or not all(_is_number(c) for c in v)):
            raise ValueError(f"{kind} obstacle: {key} = {v!r}: expected a sequence of numbers (µm)")
        if key == "axis" and not (isinstance(v, Integral) and not isinstance(v, bool) and v in (0, 1, 2)):
            raise ValueError(f"{kind} obstacle: axis = {v!r}: accepted are 0 (x), 1 (y) and 2 (z)")
        if key == "name" and not (isinstance(v, str) and v):
            raise ValueError(f"{kind} obstacle: name = {v!r}: expected a non-empty string")
    cls = OBSTACLE_KINDS[kind]
    try:
        return cls(dim, **params) if kind == "constriction" else cls(**params)
    except ValueError as e:  # the constructors name the parameter and the value; add the kind
        raise ValueError(f"{kind} obstacle: {e}") from None
