"""Fictitious-domain obstacles by distributed Lagrange multipliers on points: §2.3.6, (2.79)-(2.82).

A non-rectangular fluid domain is handled as Ω \\ ω̄, Ω the box of the lattice (or any mesh) and ω
the blockage (one or several obstacles). The flow (2.74)-(2.78) is computed on all of Ω and the
fluid in ω is held at rest by a Lagrange multiplier λ ∈ Λ: the momentum equation (2.79) gains the
load ⟨λ, v⟩ and the velocity satisfies (2.82) ⟨μ, u⟩ = 0 for all μ ∈ Λ.

Discrete multipliers (§2.3.6)
-----------------------------
Λ_h = {Σ_i μ_i δ(x - x_i)} and ⟨μ_h, v_h⟩ = Σ_i μ_i · v_h(x_i), with the points x_i

* the velocity-mesh (T_h) nodes inside ω whose distance to ∂ω exceeds a margin (default h/2),
* completed by selected points of ∂ω (default spacing ~h along ∂ω, found from the obstacle's
  geometry: parametric curves or bisection on its level set),
* excluding the points on ∂Ω: Dirichlet (wall) nodes are never points, and a point of ∂ω is
  dropped when less than ``min_free_weight`` (default 1/2) of its P1 weight lies on free nodes.

Here ∂ω means the part of the obstacle's boundary inside Ω (the fluid interface); the parts of
∂ω that lie on walls of Ω are walls already. The points of ∂ω are *selected*: at most one per
free node of T_h (``one_per_node``, see :meth:`PointConstraints._one_per_node`); all candidates
at spacing h make C A⁻¹ Cᵀ nearly singular (an alternating mode along ∂ω).

Accuracy (measured, tests/test_dlm.py): the method is first order in h — the zero level of the P1
velocity sits up to ~h/2 from ∂ω (where a node inside ω is held, a point of ∂ω in its cell also
pins the fluid node), and the multiplier of a point of ∂ω acts on the fluid nodes of its cell.
Against body-fitted meshes at the same h: flux through the 2D constricted channel 7.8e-2, 4.3e-2,
2.4e-2 at h = 0.5, 0.25, 0.125 µm; drag on a disc 5.5 %, 2.6 %, 1.3 %.

The constraint matrix C has one row per point and one column per *reduced* scalar velocity node
(periodic restriction R of :mod:`.periodic`): row i holds the P1 basis values of T_h at x_i, a unit
row at a node. It is built once: the points of ∂ω are located once (bounding-box tree of the
owned cells), each point's row is owned by the rank whose owned cell holds it, its columns are
mapped through R (full node -> reduced node), so C applies to reduced vectors directly. With C the
constraint (2.82) reads C u_c = 0 for each component c.

Diffusion step with multipliers
-------------------------------
The text after (2.82) adds ⟨λ, v_h⟩ to the right-hand sides of (2.33) and (2.40). For the
diffusion step (2.40) (per scalar component c, A = αM + K with Dirichlet rows eliminated,
C_f = C on free columns, C_D on Dirichlet columns, g the wall data):

    ⎡  A    -C_fᵀ ⎤ ⎡u_c⎤   ⎡  b_c   ⎤
    ⎣ -C_f    0   ⎦ ⎣λ_c⎦ = ⎣ C_D g_c ⎦          (C u_c = 0 at every point, moving walls included)

solved through PETSc by one of two routes (:class:`PointConstraints` ``route``):

* ``"saddle"``: the saddle-point matrix assembled once and factored once (MUMPS; options prefix
  ``rbc_dlm_``), one pair of triangular solves per component and step; the unit rows (nodes) are
  eliminated first and their multipliers recovered from their rows (:class:`SaddlePointSolve`);
* ``"uzawa"``: conjugate gradients on λ for S λ = -C_D g - C_f A⁻¹ b, S = C_f A⁻¹ C_fᵀ (a PETSc
  KSP, prefix ``rbc_dlm_uzawa_``, on a shell matrix), with the diffusion step's scalar solver as
  the inner solve A⁻¹ (prefix ``rbc_dlm_inner_``), preconditioned by C_f diag(A)⁻¹ C_fᵀ
  (factored once), warm started from the previous step's λ.

In the Lie scheme the projection step (2.38) does not see ω: it leaves a slip O(Δt ∇p/ρ) at the
points that the next diffusion step removes in a layer of width √(νΔt), so the scheme's steady
state approaches the constrained Stokes solution ((2.33) with ⟨λ, v⟩, :class:`.stokes.StokesSolver`
with ``constraints``) only like Δt^(1/2) (measured: 0.87, 0.36, 0.17 max-norm relative at Δt = 4,
1, 0.25 µs, h = 0.5 µm). The constraint itself holds after every step to round-off.

Forces
------
λ_i is the point force that obstacle exerts on the fluid at x_i (in N in 3D, N/m per unit
thickness in 2D: ⟨λ, v⟩ has the units of ∫ f·v). Per obstacle k the recorder keeps

* ``force_on_fluid`` F_k = Σ_{i ∈ k} λ_i, ``torque_on_fluid`` T_k = Σ_{i ∈ k} (x_i - x_0k) × λ_i
  (N·m in 3D, N in 2D — a scalar, the z component);
* ``hydrodynamic_force`` -F_k - ∫_{ω_k} f, the force of the fluid on the obstacle: the body force f
  also acts on the fictitious fluid at rest inside ω_k and is held by λ there; ∫_{ω_k} f is taken
  as Σ_j F_j over the nodes inside ω_k (F the assembled body-force load), and likewise for the
  torque.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np
from scipy.spatial import cKDTree

from .._dolfinx import MPI, PETSc, dolfinx
from ..domain.core import UM, barycentric
from ..domain.gmsh_builders import CHANNEL_UM, channel_wall_um
from .linalg import make_ksp, matrix_from_triplets
from .projection import DIRECT

__all__ = [
    "Obstacle", "Disc", "Ball", "Cylinder", "ConstrictedChannel", "FunctionObstacle",
    "PointConstraints", "PointEvaluator", "ObstacleForceHistory", "SaddlePointSolve", "UzawaSolve",
]

AXES = "xyz"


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


class Obstacle:
    """A blockage ω ⊂ Ω (§2.3.6), described by its signed distance (negative inside).

    Subclasses implement :meth:`signed_distance` (points (n, d) in m -> (n,) in m, negative in ω;
    ``|φ|`` the distance to the fluid interface ∂ω ∩ Ω) and :meth:`boundary_points` (points of
    ∂ω spaced ~``spacing`` m). :meth:`prepare` receives the domain's box and mesh size once,
    before either is called. ``reference_point`` (m) is the default centre of the torque.
    """

    name: str = "obstacle"
    dim: int | None = None
    reference_point: np.ndarray | None = None

    def prepare(self, lower: np.ndarray, upper: np.ndarray, h: float) -> None:
        """Receive the domain's bounding box (m) and fine mesh size h (m)."""

    def signed_distance(self, x: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def boundary_points(self, spacing: float) -> np.ndarray:
        raise NotImplementedError

    def inside(self, x: np.ndarray) -> np.ndarray:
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
    next to ∂ω, less further away; measured 0.11 h at q = 4). Boundary points: the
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
# Point location and P1 weights on T_h
# ------------------------------------------------------------------------------------------------


def _locate(system, X: np.ndarray):
    """Owned cells of T_h holding the points X (n, d), replicated on every rank.

    Returns ``(mine, cells, lam, found)``: indices of the points this rank owns (the lowest rank
    whose owned cells hold it), their local cells, P1 weights (barycentric coordinates of the
    cell's dofs, ``V.dofmap.list[cells]`` order) and a global mask of located points.
    """
    dom, V, comm = system.domain, system.V, system.comm
    d = dom.gdim
    msh = dom.fine
    n = X.shape[0]
    owner = np.full(n, comm.size, dtype=np.int64)
    cell = np.full(n, -1, dtype=np.int32)
    if n:
        # candidates from the bounding boxes, then the cell by barycentric coordinates (DOLFINx's
        # compute_colliding_cells has an absolute tolerance, about 1e-6, which is 1 µm here)
        ncell = msh.topology.index_map(d).size_local
        tree = dolfinx.geometry.bb_tree(msh, d, entities=np.arange(ncell, dtype=np.int32))
        X3 = np.zeros((n, 3))
        X3[:, :d] = X
        cand = dolfinx.geometry.compute_collisions_points(tree, X3)
        offs = np.asarray(cand.offsets)
        cc = np.asarray(cand.array, dtype=np.int32)
        pt = np.repeat(np.arange(n), np.diff(offs))
        if cc.size:
            xyz = V.tabulate_dof_coordinates()[:, :d]
            lam_c = barycentric(xyz[V.dofmap.list[cc]], X[pt])
            worst = lam_c.min(axis=1)
            tol = -1e-10
            best = np.full(n, -np.inf)
            np.maximum.at(best, pt, worst)
            ok = (worst >= tol) & (worst == best[pt])
            first = np.full(n, -1, dtype=np.int64)
            idx = np.flatnonzero(ok)
            first[pt[idx[::-1]]] = idx[::-1]  # the first candidate with the best coordinate
            hit = first >= 0
            cell[hit] = cc[first[hit]]
            owner[hit] = comm.rank
    glob = np.empty_like(owner)
    comm.Allreduce(owner, glob, op=MPI.MIN)
    mine = np.flatnonzero(glob == comm.rank)
    cells = cell[mine]
    dofs = V.dofmap.list[cells]
    xyz = V.tabulate_dof_coordinates()[:, :d]
    lam = barycentric(xyz[dofs], X[mine]) if mine.size else np.zeros((0, d + 1))
    if lam.size and lam.min() < -1e-8:
        raise RuntimeError(f"point location: a point lies outside its cell (barycentric {lam.min():.3e})")
    lam = np.clip(lam, 0.0, None)
    if lam.size:
        lam /= lam.sum(axis=1, keepdims=True)
        lam[lam < 1e-14] = 0.0
    return mine, dofs, lam, glob < comm.size


def _reduced_node_index(system) -> np.ndarray:
    """Global reduced (periodic) scalar node index of every local node of T_h, owned and ghost."""
    V, d = system.V, system.d
    im = V.dofmap.index_map
    n_own = im.size_local
    indptr, indices, _ = system.Ru.R.getValuesCSR()
    red = indices[indptr[np.arange(n_own) * d]] // d  # the component-0 row of each owned node
    vec = dolfinx.la.vector(im, 1, dtype=np.float64)
    vec.array[:n_own] = red
    vec.scatter_forward()
    return np.rint(vec.array).astype(np.int64)


def _ghosted_node_values(system, reduced: PETSc.Vec) -> np.ndarray:
    """A reduced blocked vector's values at all local nodes (owned and ghost), shape (n, d)."""
    fn = dolfinx.fem.Function(system.V)
    system.to_function(reduced, fn)
    return fn.x.array.reshape(-1, system.d).copy()


class PointEvaluator:
    """u(x_k) for fixed points x_k (m), located once: ``values(u_red)`` -> (n, d), on every rank.

    Points outside the mesh get NaN (``found`` is False there). A diagnostic (profiles, fluxes);
    the constraint matrix of :class:`PointConstraints` uses the same location and weights.
    """

    def __init__(self, system, points: np.ndarray):
        self.sys = system
        X = np.asarray(points, dtype=float).reshape(-1, system.d)
        self.n = X.shape[0]
        self.mine, self.dofs, self.lam, self.found = _locate(system, X)
        self._fn = dolfinx.fem.Function(system.V)

    def values(self, u: PETSc.Vec) -> np.ndarray:
        d = self.sys.d
        self.sys.to_function(u, self._fn)
        U = self._fn.x.array.reshape(-1, d)
        local = np.zeros((self.n, d))
        local[self.mine] = np.einsum("kj,kjc->kc", self.lam, U[self.dofs])
        out = np.empty_like(local)
        self.sys.comm.Allreduce(local, out, op=MPI.SUM)
        out[~self.found] = np.nan
        return out


# ------------------------------------------------------------------------------------------------
# The multiplier space Λ_h and the constraint matrix C
# ------------------------------------------------------------------------------------------------


class PointConstraints:
    """The points of Λ_h (§2.3.6) on a :class:`~.system.FluidSystem`, C, multipliers and forces.

    Parameters
    ----------
    system:
        The fluid system (its periodic axes, walls and fine mesh T_h).
    obstacles:
        One :class:`Obstacle` or a sequence of them (their union is ω).
    margin:
        Nodes of T_h inside ω are points when their distance to ∂ω exceeds ``margin`` (m);
        default h/2, as the dissertation suggests.
    boundary_spacing:
        Spacing (m) of the points on ∂ω; default h. ``boundary_points=False`` uses nodes only.
    min_free_weight:
        A point of ∂ω is kept when at least this fraction of its P1 weight lies on free
        (non-Dirichlet) nodes: points on or next to ∂Ω are excluded (§2.3.6). In (0, 1].
    route:
        ``"saddle"`` or ``"uzawa"``: how the diffusion step solves for (u, λ) (module docstring).
    torque_about_um:
        Torque centre per obstacle (µm), a (d,) point for all or an (n_obstacles, d) array;
        default each obstacle's ``reference_point`` or the centre of the domain box.
    one_per_node:
        Select at most one point of ∂ω per free node of T_h (default True; False keeps every
        candidate, which is worse conditioned).

    Attributes
    ----------
    C:
        PETSc Mat (points × reduced scalar velocity nodes), rows of P1 basis values.
    points, kind, obstacle_index:
        The points this rank owns (m), 0 = node / 1 = boundary point, and their obstacle.
    lam:
        The multipliers of the last time step (diffusion step or monolithic solve), (n_local, d),
        in N (3D) or N/m (2D).
    n_global, n_nodes_global, n_boundary_global:
        Numbers of points (all ranks): in total, nodes, points of ∂ω.

    In parallel the point set is the same for any number of ranks (rows are ordered by rank,
    then nodes before points of ∂ω; :meth:`gather` returns them with coordinates).
    """

    ROUTES = ("saddle", "uzawa")

    def __init__(self, system, obstacles, *, margin: float | None = None, boundary_spacing: float | None = None,
                 boundary_points: bool = True, min_free_weight: float = 0.5, route: str = "saddle",
                 torque_about_um=None, one_per_node: bool = True):
        if isinstance(obstacles, Obstacle):
            obstacles = [obstacles]
        obstacles = list(obstacles) if obstacles is not None else []
        if not obstacles:
            raise ValueError("obstacles = []: give at least one Obstacle "
                             "(Disc, Ball, Cylinder, ConstrictedChannel, FunctionObstacle)")
        d = system.d
        for ob in obstacles:
            if not isinstance(ob, Obstacle):
                raise ValueError(f"obstacles: {ob!r} is not an Obstacle (accepted: Disc, Ball, Cylinder, "
                                 "ConstrictedChannel, FunctionObstacle or a subclass of Obstacle)")
            if ob.dim is not None and ob.dim != d:
                raise ValueError(f"obstacle {ob.name!r} is {ob.dim}D but the domain is {d}D")
        h = system.domain.h
        self.margin = 0.5 * h if margin is None else _positive(margin, "margin")
        self.spacing = h if boundary_spacing is None else _positive(boundary_spacing, "boundary_spacing")
        try:
            mfw = float(min_free_weight)
        except (TypeError, ValueError):
            mfw = float("nan")
        if not (0.0 < mfw <= 1.0):
            raise ValueError(f"min_free_weight = {min_free_weight!r}: accepted values are in (0, 1]")
        if route not in self.ROUTES:
            raise ValueError(f"route = {route!r}: accepted are {self.ROUTES}")
        self.sys, self.d, self.comm = system, d, system.comm
        self.obstacles, self.route, self.min_free_weight = obstacles, route, mfw
        self.use_boundary_points = bool(boundary_points)
        self.one_per_node = bool(one_per_node)
        self.n_boundary_merged = 0
        dom = system.domain
        self.lower, self.upper = np.asarray(dom.lower, float), np.asarray(dom.upper, float)
        self.periodic = tuple(system.flow.periodic)
        for ob in obstacles:
            ob.prepare(self.lower, self.upper, h)
        self._set_torque_centres(torque_about_um)
        self._build()

    # -- geometry -------------------------------------------------------------------------------
    def _set_torque_centres(self, torque_about_um) -> None:
        d, n = self.d, len(self.obstacles)
        if torque_about_um is None:
            centre = 0.5 * (self.lower + self.upper)
            ref = [ob.reference_point if ob.reference_point is not None else centre for ob in self.obstacles]
            self.torque_about = np.array([np.asarray(r, float)[:d] for r in ref])
        else:
            t = np.asarray(torque_about_um, dtype=float)
            if t.shape == (d,):
                t = np.repeat(t[None, :], n, axis=0)
            if t.shape != (n, d) or not np.all(np.isfinite(t)):
                raise ValueError(f"torque_about_um = {torque_about_um!r}: expected a ({d},) point "
                                 f"or an ({n}, {d}) array")
            self.torque_about = t * UM

    def signed_distances(self, x: np.ndarray) -> np.ndarray:
        """φ_k(x) for every obstacle, (n_obstacles, n), the minimum over periodic images."""
        x = np.asarray(x, dtype=float).reshape(-1, self.d)
        L = self.upper - self.lower
        shifts = [np.zeros(self.d)]
        for a in self.periodic:
            e = np.zeros(self.d)
            e[a] = L[a]
            shifts = [s + k * e for s in shifts for k in (0.0, 1.0, -1.0)]
        phi = np.empty((len(self.obstacles), x.shape[0]))
        for k, ob in enumerate(self.obstacles):
            phi[k] = np.min([ob.signed_distance(x + s) for s in shifts], axis=0)
        return phi

    def _boundary_candidates(self) -> tuple[np.ndarray, np.ndarray]:
        """Points of ∂ω (all obstacles), wrapped into the periodic box, on rank 0, then broadcast."""
        d = self.d
        if self.comm.rank == 0 and self.use_boundary_points:
            tol = 1e-6 * self.sys.domain.h
            lo, hi, L = self.lower, self.upper, self.upper - self.lower
            pts, ids = [], []
            for k, ob in enumerate(self.obstacles):
                P = np.asarray(ob.boundary_points(self.spacing), dtype=float).reshape(-1, d).copy()
                for a in self.periodic:
                    P[:, a] = lo[a] + np.mod(P[:, a] - lo[a], L[a])
                    P[np.abs(P[:, a] - hi[a]) < tol, a] = lo[a]
                keep = np.all((P >= lo - tol) & (P <= hi + tol), axis=1)
                P = np.clip(P[keep], lo, hi)
                if len(self.obstacles) > 1 and len(P):  # not on ∂ω where inside another obstacle
                    phi = self.signed_distances(P)
                    others = np.delete(phi, k, axis=0)
                    P = P[~np.any(others < -tol, axis=0)]
                pts.append(P)
                ids.append(np.full(len(P), k, dtype=np.int64))
            P, ids = np.vstack(pts), np.concatenate(ids)
            key = np.round(P / tol).astype(np.int64)
            _, first = np.unique(key, axis=0, return_index=True)
            first = np.sort(first)
            data = (P[first], ids[first])
        else:
            data = None
        data = self.comm.bcast(data, root=0)
        return data if data is not None else (np.zeros((0, d)), np.zeros(0, dtype=np.int64))

    # -- set-up -----------------------------------------------------------------------------------
    def _build(self) -> None:
        s, d, comm = self.sys, self.d, self.comm
        node_x = s.node_coordinates()
        n_nodes = node_x.shape[0]
        red_lo = s.Ru.R.getOwnershipRangeColumn()[0] // d
        free_node = s.free_mask.reshape(-1, d).all(axis=1)
        phi = self.signed_distances(node_x)
        depth = phi.min(axis=0)
        deep = np.flatnonzero((depth < -self.margin) & free_node)
        node_obstacle = np.where(depth < 0.0, np.argmin(phi, axis=0), -1)
        self._inside_nodes = np.flatnonzero(node_obstacle >= 0)  # ∫_ω f ≈ Σ_{nodes in ω} F_j
        self._inside_obstacle = node_obstacle[self._inside_nodes]
        self._inside_lever = self._lever(node_x[self._inside_nodes], self._inside_obstacle)
        int_obst = np.argmin(phi[:, deep], axis=0) if deep.size else np.zeros(0, dtype=np.int64)

        Xb, idb = self._boundary_candidates()
        self.n_boundary_candidates = len(Xb)
        mine, dofs, lam, found = _locate(s, Xb)
        self.n_unlocated = int((~found).sum())
        free_vec = s.new_velocity()
        free_vec.array[:] = s.free_mask.astype(float)
        free_full = _ghosted_node_values(s, free_vec)[:, 0]
        free_w = (lam * free_full[dofs]).sum(axis=1) if mine.size else np.zeros(0)
        keep = free_w >= self.min_free_weight - 1e-12
        mine, dofs, lam = mine[keep], dofs[keep], lam[keep]
        self.n_boundary_dropped = comm.allreduce(int((~keep).sum()))
        red = _reduced_node_index(s)
        if self.one_per_node and comm.allreduce(mine.size):
            mine, dofs, lam = self._one_per_node(mine, dofs, lam, deep, red)

        n_int, n_bnd = deep.size, mine.size
        self.node_local, self.n_node_rows = deep.astype(np.int64), n_int  # unit rows: local nodes
        self.n_local = n_int + n_bnd
        self.offset = comm.exscan(self.n_local) or 0
        self.n_global = comm.allreduce(self.n_local)
        self.n_nodes_global = comm.allreduce(n_int)
        self.n_boundary_global = comm.allreduce(n_bnd)
        if self.n_global == 0:
            raise ValueError(
                f"obstacles {[ob.name for ob in self.obstacles]}: no constraint point (no free node deeper than "
                f"margin = {self.margin:.3g} m and no boundary point inside the domain)")
        self.points = np.vstack([node_x[deep], Xb[mine]]) if self.n_local else np.zeros((0, d))
        self.kind = np.concatenate([np.zeros(n_int, dtype=np.int8), np.ones(n_bnd, dtype=np.int8)])
        self.obstacle_index = np.concatenate([int_obst, idb[mine]]).astype(np.int64)

        rows = np.concatenate([self.offset + np.arange(n_int),
                               np.repeat(self.offset + n_int + np.arange(n_bnd), d + 1)])
        cols = np.concatenate([red_lo + deep, red[dofs].reshape(-1)])
        vals = np.concatenate([np.ones(n_int), lam.reshape(-1)])
        nz = vals != 0.0
        rows, cols, vals = rows[nz], cols[nz], vals[nz]
        # sum duplicates (a cell whose vertices map to one reduced node across a periodic seam)
        key = rows * (s.Ru.n_reduced_global // d + 1) + cols
        ukey, inv = np.unique(key, return_inverse=True)
        vals = np.bincount(inv, weights=vals)
        first = np.zeros(ukey.size, dtype=np.int64)
        first[inv[::-1]] = np.arange(key.size)[::-1]
        rows, cols = rows[first], cols[first]
        self._triplets = (rows, cols, vals)
        n_red_local = n_nodes
        n_red_global = s.Ru.n_reduced_global // d
        self.C = matrix_from_triplets(comm, rows, cols, vals, (self.n_local, n_red_local),
                                      (self.n_global, n_red_global))
        # free / Dirichlet columns
        fv = self.C.createVecRight()
        fv.array[:] = free_node.astype(float)
        self.C_free = self.C.copy()
        self.C_free.diagonalScale(None, fv)
        dv = fv.copy()
        dv.array[:] = 1.0 - fv.array
        self.C_dir = self.C.copy()
        self.C_dir.diagonalScale(None, dv)
        self.couples_walls = self.C_dir.norm(PETSc.NormType.FROBENIUS) > 0.0
        self.lam = np.zeros((self.n_local, d))
        self._sv, self._sw = self.C.createVecRight(), self.C.createVecLeft()
        self._point_lever = self._lever(self.points, self.obstacle_index)
        self._body_terms = self._body_force_terms()

    def _one_per_node(self, mine, dofs, lam, deep, red):
        """Keep at most one point of ∂ω per *unheld* node (free: not a point node, not a wall).

        Each point of ∂ω is assigned the unheld node of its cell with the largest P1 weight; of
        the points assigned to one node, the one with the largest weight stays (ties: the lower
        candidate index). Consecutive points of ∂ω that share their unheld nodes make
        C A⁻¹ Cᵀ nearly singular (an alternating mode along ∂ω): with all candidates at spacing
        h, Jacobi-scaled condition numbers of 10^2-10^4 were measured, ~10-90 with this rule.
        """
        s, comm, d = self.sys, self.comm, self.d
        held = s.new_velocity()
        ha = held.array.reshape(-1, d)
        ha[:] = (~s.free_mask.reshape(-1, d)).astype(float)
        ha[deep] = 1.0
        unheld = _ghosted_node_values(s, held)[:, 0] < 0.5
        w = lam * unheld[dofs]
        rng = np.arange(mine.size)
        j = np.argmax(w, axis=1) if mine.size else np.zeros(0, dtype=np.int64)
        node = red[dofs[rng, j]] if mine.size else np.zeros(0, dtype=np.int64)
        wmax = w[rng, j] if mine.size else np.zeros(0)
        allv = comm.allgather((node, wmax, mine))
        N = np.concatenate([a[0] for a in allv])
        Wt = np.concatenate([a[1] for a in allv])
        I = np.concatenate([a[2] for a in allv])
        order = np.lexsort((I, -Wt, N))  # by node, then largest weight, then lowest index
        first = np.ones(order.size, dtype=bool)
        first[1:] = N[order][1:] != N[order][:-1]
        winners = np.zeros(self.n_boundary_candidates, dtype=bool)
        winners[I[order][first]] = True
        keep = winners[mine]
        self.n_boundary_merged = comm.allreduce(int((~keep).sum()))
        return mine[keep], dofs[keep], lam[keep]

    # -- C and the velocity ----------------------------------------------------------------------
    def blocked_matrix(self) -> PETSc.Mat:
        """C ⊗ I_d: rows point*d + c, columns reduced velocity dofs node*d + c (for monolithic solves)."""
        d, s = self.d, self.sys
        rows, cols, vals = self._triplets
        R = (rows[:, None] * d + np.arange(d)).reshape(-1)
        Cc = (cols[:, None] * d + np.arange(d)).reshape(-1)
        V = np.repeat(vals, d)
        return matrix_from_triplets(self.comm, R, Cc, V, (self.n_local * d, s.Ru.n_reduced_local),
                                    (self.n_global * d, s.Ru.n_reduced_global))

    def evaluate(self, u: PETSc.Vec) -> np.ndarray:
        """u(x_i) at the owned points, (n_local, d): the constraint (2.82) is evaluate(u) = 0."""
        d = self.d
        ua = u.getArray(readonly=True)
        out = np.empty((self.n_local, d))
        for c in range(d):
            self._sv.array[:] = ua[c::d]
            self.C.mult(self._sv, self._sw)
            out[:, c] = self._sw.getArray(readonly=True)
        return out

    def max_violation(self, u: PETSc.Vec) -> float:
        """max_i |u(x_i)| over all points and components (all ranks)."""
        v = self.evaluate(u)
        return self.comm.allreduce(float(np.abs(v).max()) if v.size else 0.0, op=MPI.MAX)

    def wall_rhs(self, g_component: PETSc.Vec, out: PETSc.Vec) -> PETSc.Vec:
        """C_D g_c: the constraint right-hand side of a component with wall data g."""
        self.C_dir.mult(g_component, out)
        return out

    # -- forces ----------------------------------------------------------------------------------
    def _per_obstacle(self, values: np.ndarray, index: np.ndarray) -> np.ndarray:
        n = len(self.obstacles)
        cols = values.shape[1]
        local = np.zeros((n, cols))
        ok = index >= 0
        for c in range(cols):
            local[:, c] = np.bincount(index[ok], weights=values[ok, c], minlength=n)
        out = np.empty_like(local)
        self.comm.Allreduce(local, out, op=MPI.SUM)
        return out

    def _lever(self, x: np.ndarray, index: np.ndarray) -> np.ndarray:
        """x - x_0k with the minimum-image convention along periodic axes."""
        r = x - self.torque_about[np.maximum(index, 0)]
        L = self.upper - self.lower
        for a in self.periodic:
            r[:, a] -= L[a] * np.round(r[:, a] / L[a])
        return r

    def _moment(self, r: np.ndarray, F: np.ndarray) -> np.ndarray:
        if self.d == 2:
            return (r[:, 0] * F[:, 1] - r[:, 1] * F[:, 0])[:, None]
        return np.cross(r, F)

    def force_on_fluid(self) -> np.ndarray:
        """Σ_{i ∈ k} λ_i per obstacle k, (n_obstacles, d): N (3D) or N/m (2D)."""
        return self._per_obstacle(self.lam, self.obstacle_index)

    def torque_on_fluid(self) -> np.ndarray:
        """Σ_{i ∈ k} (x_i - x_0k) × λ_i, (n_obstacles, 1) in 2D (N, per unit thickness), (n, 3) in 3D (N·m)."""
        return self._per_obstacle(self._moment(self._point_lever, self.lam), self.obstacle_index)

    def _body_force_terms(self) -> list:
        """Per body-force term (schedule, ∫_{ω_k} F, ∫_{ω_k} r × F): summed once, rescaled per step."""
        terms = []
        for schedule, F in self.sys.body_force_terms:
            Fa = F.getArray(readonly=True).reshape(-1, self.d)[self._inside_nodes]
            terms.append((schedule, self._per_obstacle(Fa, self._inside_obstacle),
                          self._per_obstacle(self._moment(self._inside_lever, Fa), self._inside_obstacle)))
        return terms

    def body_force_inside(self, t: float | None) -> tuple[np.ndarray, np.ndarray]:
        """(∫_{ω_k} f, ∫_{ω_k} (x - x_0k) × f) per obstacle at time t, from the nodal body-force load."""
        n = len(self.obstacles)
        force, torque = np.zeros((n, self.d)), np.zeros((n, 1 if self.d == 2 else 3))
        if t is None:
            return force, torque
        for schedule, f, tq in self._body_terms:
            c = schedule(t)
            if c != 0.0:
                force += c * f
                torque += c * tq
        return force, torque

    def hydrodynamic(self, t: float | None) -> tuple[np.ndarray, np.ndarray]:
        """Force and torque of the fluid on each obstacle: -Σλ - ∫_ω f (see the module docstring)."""
        fb, tb = self.body_force_inside(t)
        return -self.force_on_fluid() - fb, -self.torque_on_fluid() - tb

    # -- output ----------------------------------------------------------------------------------
    def gather(self):
        """(points (M, d), kind, obstacle index, λ (M, d)) on rank 0 in the global order; None elsewhere."""
        comm = self.comm
        parts = comm.gather((self.points, self.kind, self.obstacle_index, self.lam), root=0)
        if comm.rank != 0:
            return None
        return tuple(np.concatenate([p[k] for p in parts]) for k in range(4))

    def write_csv(self, path) -> None:
        """The point set as CSV (rank 0 writes): coordinates (m), kind (0 node, 1 ∂ω), obstacle, λ."""
        data = self.gather()
        if data is None:
            return
        X, kind, ob, lam = data
        names = [f"{a}_m" for a in AXES[: self.d]] + ["kind", "obstacle"] + [f"lambda_{a}" for a in AXES[: self.d]]
        table = np.column_stack([X, kind, ob, lam])
        fmt = ["%.12e"] * self.d + ["%d", "%d"] + ["%.12e"] * self.d
        np.savetxt(path, table, delimiter=",", header=",".join(names), comments="", fmt=fmt)

    def write_vtk(self, path) -> None:
        """The point set as a legacy-VTK polydata file (vertices; kind, obstacle and λ as point data)."""
        data = self.gather()
        if data is None:
            return
        X, kind, ob, lam = data
        M = X.shape[0]
        X3 = np.zeros((M, 3))
        X3[:, : self.d] = X
        L3 = np.zeros((M, 3))
        L3[:, : self.d] = lam
        with open(path, "w") as f:
            f.write("# vtk DataFile Version 3.0\nDLM constraint points (rbc_fem)\nASCII\nDATASET POLYDATA\n")
            f.write(f"POINTS {M} double\n")
            np.savetxt(f, X3, fmt="%.12e")
            f.write(f"VERTICES {M} {2 * M}\n")
            np.savetxt(f, np.column_stack([np.ones(M, dtype=np.int64), np.arange(M)]), fmt="%d")
            f.write(f"POINT_DATA {M}\nSCALARS kind int 1\nLOOKUP_TABLE default\n")
            np.savetxt(f, kind.astype(np.int64), fmt="%d")
            f.write("SCALARS obstacle int 1\nLOOKUP_TABLE default\n")
            np.savetxt(f, ob.astype(np.int64), fmt="%d")
            f.write("VECTORS lambda double\n")
            np.savetxt(f, L3, fmt="%.12e")

    def summary(self) -> str:
        return (f"{self.n_global} DLM points ({self.n_nodes_global} nodes deeper than {self.margin:.3g} m, "
                f"{self.n_boundary_global} on ∂ω spaced {self.spacing:.3g} m; {self.n_boundary_dropped} "
                f"boundary points dropped at walls, {self.n_unlocated} outside the mesh)")


# ------------------------------------------------------------------------------------------------
# Solvers for one scalar component: saddle point (a) and Uzawa/CG on λ (b)
# ------------------------------------------------------------------------------------------------


class SaddlePointSolve:
    """Route (a): ⎡A -C_fᵀ; -C_f 0⎤ assembled and factored once (default MUMPS, prefix ``rbc_dlm_``).

    The unit rows of C (the nodes deeper than the margin, ``held``, the first ``n_node_rows``
    points of this rank) are eliminated first, like Dirichlet rows with value 0, so that the
    factored matrix ⎡A_h -C_bᵀ; -C_b 0⎤ carries only the points of ∂ω (C_b: their rows with the
    held columns removed); the nodes' multipliers then follow from their own rows of (2.40),
    λ_j = (A u - C_bᵀ λ_b - b)_j. The zero block is ~10x smaller than with every point in it,
    which MUMPS needs: with all points it ran out of workspace (INFOG(1) = -9) on 2 ranks in 3D.
    """

    def __init__(self, A: PETSc.Mat, Cf: PETSc.Mat, held: np.ndarray | None = None, n_node_rows: int = 0,
                 prefix: str = "rbc_dlm_"):
        comm = A.getComm()
        self.A = A
        self.held = np.zeros(0, dtype=np.int64) if held is None else np.asarray(held, dtype=np.int64)
        self.n_nodes = int(n_node_rows)
        if self.held.size != self.n_nodes:
            raise ValueError(f"held: {self.held.size} nodes for {self.n_nodes} node rows of C")
        rlo, rhi = Cf.getOwnershipRange()
        clo, chi = Cf.getOwnershipRangeColumn()
        rows = PETSc.IS().createStride(rhi - rlo - self.n_nodes, first=rlo + self.n_nodes, step=1, comm=comm)
        cols = PETSc.IS().createStride(chi - clo, first=clo, step=1, comm=comm)
        self.Cb_full = Cf.createSubMatrix(rows, cols)  # the points of ∂ω, every column
        keep = self.Cb_full.createVecRight()
        keep.set(1.0)
        keep.array[self.held] = 0.0
        Cb = self.Cb_full.copy()
        Cb.diagonalScale(None, keep)
        Ah = A.copy()
        Ah.zeroRowsColumns((self.held + A.getOwnershipRange()[0]).astype(PETSc.IntType), diag=1.0)
        self.n_boundary = Cb.getSize()[0]
        if self.n_boundary:
            CbT = Cb.copy()
            CbT.transpose()
            CbT.scale(-1.0)
            Cb.scale(-1.0)
            nest = PETSc.Mat().createNest([[Ah, CbT], [Cb, None]], comm=comm)
            isu, isl = nest.getNestISs()[0]
            self.K = nest.convert("aij")
            CbT.destroy()
            Ah.destroy()
        else:  # nodes only: A with the held rows eliminated
            self.K = Ah
            isu = isl = None
        Cb.destroy()
        self.ksp = make_ksp(comm.tompi4py(), self.K, prefix, DIRECT)
        self.x, self.b = self.K.createVecRight(), self.K.createVecLeft()
        lo = self.x.getOwnershipRange()[0]
        n = A.getLocalSize()[0]
        self.iu = np.arange(n, dtype=np.int64) if isu is None else (isu.getIndices() - lo).astype(np.int64)
        self.il = np.zeros(0, dtype=np.int64) if isl is None else (isl.getIndices() - lo).astype(np.int64)
        self._au, self._ct = A.createVecLeft(), A.createVecLeft()
        self._lb = self.Cb_full.createVecLeft()
        self.iterations = 0

    def solve(self, b: PETSc.Vec, r: np.ndarray | None, x: PETSc.Vec, lam: np.ndarray) -> None:
        """x, λ from A x - C_fᵀ λ = b, -C_f x = r (r = C_D g_c or None for 0); λ written into ``lam``."""
        ba = self.b.array
        bl = b.getArray(readonly=True)
        ba[self.iu] = bl
        ba[self.iu[self.held]] = 0.0  # held nodes: u = 0
        ba[self.il] = 0.0 if r is None else r[self.n_nodes:]
        self.ksp.solve(self.b, self.x)
        if self.ksp.getConvergedReason() < 0:
            raise RuntimeError(f"DLM saddle-point KSP failed (reason {self.ksp.getConvergedReason()})")
        xa = self.x.getArray(readonly=True)
        x.array[:] = xa[self.iu]
        lam[self.n_nodes:] = xa[self.il]
        # the held nodes' multipliers from their rows: λ_j = (A u - C_bᵀ λ_b - b)_j
        self.A.mult(x, self._au)
        self._lb.array[:] = xa[self.il]
        self.Cb_full.multTranspose(self._lb, self._ct)
        lam[: self.n_nodes] = (self._au.getArray(readonly=True)[self.held] - self._ct.getArray(readonly=True)[self.held]
                               - bl[self.held])
        self.iterations = self.ksp.getIterationNumber()


class _Schur:
    """PETSc python-Mat context: S λ = C_f A⁻¹ C_fᵀ λ with the inner KSP."""

    def __init__(self, Cf: PETSc.Mat, inner: PETSc.KSP):
        self.Cf, self.inner = Cf, inner
        self.t, self.z = Cf.createVecRight(), Cf.createVecRight()
        self.inner_iterations = 0

    def mult(self, mat, x, y):
        self.Cf.multTranspose(x, self.t)
        self.inner.solve(self.t, self.z)
        if self.inner.getConvergedReason() < 0:
            raise RuntimeError(f"DLM inner diffusion KSP failed (reason {self.inner.getConvergedReason()})")
        self.inner_iterations += self.inner.getIterationNumber()
        self.Cf.mult(self.z, y)


class UzawaSolve:
    """Route (b): CG on λ for S λ = -r - C_f A⁻¹ b, S = C_f A⁻¹ C_fᵀ, then x = A⁻¹ (b + C_fᵀ λ).

    S is a shell matrix (prefix ``rbc_dlm_uzawa_``, default CG, residual = the constraint
    violation C_f x + r in the unpreconditioned norm, rtol 1e-12); the preconditioner is the
    sparse P = C_f diag(A)⁻¹ C_fᵀ, factored once (MUMPS Cholesky; measured cond(P⁻¹S) = 2.5 at
    ν Δt/h² = 0.2, 14 at 2, 77 at 20, against 90, 380, 2300 for Jacobi on S). λ starts from the
    previous step's value.
    """

    def __init__(self, A: PETSc.Mat, Cf: PETSc.Mat, inner: PETSc.KSP, prefix: str = "rbc_dlm_uzawa_"):
        comm = A.getComm()
        self.Cf, self.inner = Cf, inner
        self.ctx = _Schur(Cf, inner)
        sizes = Cf.getSizes()[0]
        self.S = PETSc.Mat().createPython([sizes, sizes], self.ctx, comm=comm)
        self.S.setUp()
        dinv = A.getDiagonal()
        dinv.reciprocal()
        Cd = Cf.copy()
        Cd.diagonalScale(None, dinv)
        P = Cd.matTransposeMult(Cf)
        self.P = P.copy()
        P.destroy()
        Cd.destroy()
        defaults = {"ksp_type": "cg", "pc_type": "cholesky", "pc_factor_mat_solver_type": "mumps",
                    "ksp_rtol": 1e-12, "ksp_atol": 1e-300, "ksp_max_it": 5000,
                    "ksp_norm_type": "unpreconditioned"}
        self.ksp = make_ksp(comm.tompi4py(), self.S, prefix, defaults, P=self.P)
        self.ksp.setInitialGuessNonzero(True)
        self.rhs, self.lamv = self.P.createVecLeft(), self.P.createVecRight()
        self.z, self.t = Cf.createVecRight(), Cf.createVecRight()
        self.iterations = 0

    def solve(self, b: PETSc.Vec, r: np.ndarray | None, x: PETSc.Vec, lam: np.ndarray) -> None:
        inner = self.inner
        inner.solve(b, self.z)  # A⁻¹ b
        self.Cf.mult(self.z, self.rhs)
        self.rhs.scale(-1.0)
        if r is not None:
            self.rhs.array[:] -= r
        self.lamv.array[:] = lam  # warm start
        self.ksp.solve(self.rhs, self.lamv)
        if self.ksp.getConvergedReason() < 0:
            raise RuntimeError(f"DLM Uzawa/CG did not converge (reason {self.ksp.getConvergedReason()}, "
                               f"{self.ksp.getIterationNumber()} iterations)")
        self.iterations = self.ksp.getIterationNumber()
        self.Cf.multTranspose(self.lamv, self.t)
        self.t.axpy(1.0, b)
        inner.solve(self.t, x)
        lam[:] = self.lamv.getArray(readonly=True)


# ------------------------------------------------------------------------------------------------
# Force history
# ------------------------------------------------------------------------------------------------


@dataclass
class ObstacleForceHistory:
    """Forces and torques on every obstacle over time (see the module docstring for conventions).

    Arrays after :meth:`arrays`: ``t`` (n,), ``force_on_fluid`` (n, n_obstacles, d),
    ``torque_on_fluid`` (n, n_obstacles, 1 | 3), ``hydrodynamic_force``, ``hydrodynamic_torque``.
    Units: N and N·m in 3D; N/m and N (per unit thickness) in 2D.
    """

    constraints: PointConstraints
    t: list = field(default_factory=list)
    force_on_fluid: list = field(default_factory=list)
    torque_on_fluid: list = field(default_factory=list)
    hydrodynamic_force: list = field(default_factory=list)
    hydrodynamic_torque: list = field(default_factory=list)

    def record(self, t: float) -> None:
        c = self.constraints
        F, T = c.force_on_fluid(), c.torque_on_fluid()
        fb, tb = c.body_force_inside(t)
        self.t.append(float(t))
        self.force_on_fluid.append(F)
        self.torque_on_fluid.append(T)
        self.hydrodynamic_force.append(-F - fb)
        self.hydrodynamic_torque.append(-T - tb)

    def arrays(self) -> dict[str, np.ndarray]:
        return {k: np.asarray(getattr(self, k)) for k in
                ("t", "force_on_fluid", "torque_on_fluid", "hydrodynamic_force", "hydrodynamic_torque")}

    def write_csv(self, path) -> None:
        """One row per recorded time: t, then per obstacle the hydrodynamic force and torque (rank 0)."""
        if self.constraints.comm.rank != 0:
            return
        a = self.arrays()
        d = self.constraints.d
        cols, names = [a["t"][:, None]], ["t_s"]
        for k, ob in enumerate(self.constraints.obstacles):
            cols += [a["hydrodynamic_force"][:, k, :], a["hydrodynamic_torque"][:, k, :]]
            names += [f"{ob.name}_F{AXES[c]}" for c in range(d)]
            names += [f"{ob.name}_T{'z' if d == 2 else AXES[c]}" for c in range(1 if d == 2 else 3)]
        np.savetxt(path, np.hstack(cols), delimiter=",", header=",".join(names), comments="", fmt="%.12e")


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
