"""Unstructured domains from gmsh: the gmsh mesh is T_2h and T_h = refine(T_2h) (§2.3.2).

Every builder here returns a :class:`Domain` with ``kind == "refined"``. The gmsh model is built
and meshed with element size 2h on rank 0 of ``comm`` only (µm inside gmsh), distributed by
:func:`dolfinx.io.gmsh.model_to_mesh` (ghosted by shared facet, like the lattice meshes), scaled to
metres, and refined uniformly once. Refined cells stay on their parent's rank; the boundary tags
go from T_2h to T_h through refine's parent-facet map (:func:`core.refine_with_parents`), so they
are right in parallel too. The refined mesh's new nodes are edge midpoints of T_2h: on a curved
wall they lie on the chords of T_2h, so the geometric error is that of T_2h, O((2h)^2).

Builders
--------
* :func:`rectangle_gmsh`, :func:`box_gmsh`: boundaries ``xmin, xmax, ymin, ymax(, zmin, zmax)``
  as in :mod:`.lattice`, optional periodic axes (matched nodes by ``gmsh.model.mesh.setPeriodic``).
* :func:`rectangle_with_disc_gmsh`: a rectangle with a circular hole (boundary ``disc``), the
  body-fitted reference for the DLM disc's drag.
* :func:`constricted_channel_2d`, :func:`constricted_channel_3d`: the body-fitted constricted
  channel of the dissertation §4.5, wall profile Y1 of eq. (4.4) (:func:`channel_wall_um`).
* :func:`from_msh`: a user's ``.msh`` file with named physical groups.

The ``.geo`` files in ``meshes/`` build the rectangle and both constricted channels for the gmsh
GUI (the box and the disc have none).
"""

from __future__ import annotations

import contextlib
import math
import os
from typing import Callable

import numpy as np

from .._dolfinx import MPI, dolfinx
import dolfinx.io.gmsh  # noqa: E402,F401,I001  (after .._dolfinx; gmsh itself is imported lazily)
from .core import UM, Domain, refine_with_parents
from ..geometry.constriction import CHANNEL_UM, channel_wall_um  # eq. (4.4), one definition

__all__ = [
    "rectangle_gmsh",
    "box_gmsh",
    "constricted_channel_2d",
    "constricted_channel_3d",
    "from_msh",
    "channel_wall_um",
    "CHANNEL_UM",
    "rectangle_with_disc_gmsh",
]

AXES = "xyz"
CELLS_GROUP = 100  # physical tag of the cells in the builders' models (not a boundary)

def _channel_upper_wall_um(z_um):
    """Upper wall Y2(z) = -Y1(z) of eq. (4.4)."""
    return -channel_wall_um(z_um)


# ------------------------------------------------------------------------------------------------
# gmsh session and model helpers (rank 0 only)
# ------------------------------------------------------------------------------------------------


@contextlib.contextmanager
def _gmsh_model(name: str):
    """A fresh gmsh model; gmsh is initialised (and later finalised) only if it was not already.

    When the caller had gmsh running, their current model and the options changed here are
    restored afterwards, so builders can be called any number of times in one process.
    """
    import gmsh

    started = not gmsh.isInitialized()
    if started:
        gmsh.initialize(interruptible=False)
        previous, saved = None, {}
    else:
        previous = gmsh.model.getCurrent()
        saved = {k: gmsh.option.getNumber(k) for k in _OPTIONS}
    gmsh.option.setNumber("General.Terminal", 0)
    gmsh.model.add(name)
    try:
        yield gmsh
    finally:
        if started:
            gmsh.finalize()
        else:
            gmsh.model.remove()
            if previous:
                gmsh.model.setCurrent(previous)
            for k, v in saved.items():
                gmsh.option.setNumber(k, v)


_OPTIONS = ("General.Terminal", "Mesh.MeshSizeMin", "Mesh.MeshSizeMax", "Mesh.MeshSizeFromPoints",
            "Mesh.MeshSizeFromCurvature", "Mesh.MeshSizeExtendFromBoundary")


def _set_mesh_size(gmsh, size_um: float) -> None:
    """Uniform target element size (µm) for the gmsh mesh, i.e. 2h for T_2h."""
    gmsh.option.setNumber("Mesh.MeshSizeMin", size_um)
    gmsh.option.setNumber("Mesh.MeshSizeMax", size_um)
    gmsh.option.setNumber("Mesh.MeshSizeFromPoints", 0)
    gmsh.option.setNumber("Mesh.MeshSizeFromCurvature", 0)
    gmsh.option.setNumber("Mesh.MeshSizeExtendFromBoundary", 0)


def _translation(axis: int, shift: float) -> list[float]:
    """Row-major 4x4 affine matrix of a translation by ``shift`` along ``axis`` (for setPeriodic)."""
    t = np.eye(4)
    t[axis, 3] = shift
    return t.ravel().tolist()


def _entities_on_plane(gmsh, dim: int, axis: int, value: float, eps: float = 1e-6) -> list[int]:
    """Tags of the ``dim``-entities lying in the plane x_axis = value (µm)."""
    lo, hi = [-1e30] * 3, [1e30] * 3
    lo[axis], hi[axis] = value - eps, value + eps
    return [t for _, t in gmsh.model.getEntitiesInBoundingBox(*lo, *hi, dim)]


def _make_periodic(gmsh, dim: int, axis: int, lower: float, upper: float) -> None:
    """Match the mesh of the face x_axis = upper to that of x_axis = lower (translation)."""
    slave = _entities_on_plane(gmsh, dim, axis, upper)
    master = _entities_on_plane(gmsh, dim, axis, lower)
    if not slave or len(slave) != len(master):
        raise RuntimeError(f"cannot make axis {AXES[axis]} periodic: faces {master} vs {slave}")
    gmsh.model.mesh.setPeriodic(dim, slave, master, _translation(axis, upper - lower))


def _add_groups(gmsh, tdim: int, boundaries: dict[str, list[int]]) -> None:
    """Physical groups: the cells (``"fluid"``) and the named boundaries, tags 1, 2, ... in order."""
    cells = [t for _, t in gmsh.model.getEntities(tdim)]
    gmsh.model.addPhysicalGroup(tdim, cells, CELLS_GROUP, name="fluid")
    for value, (name, tags) in enumerate(boundaries.items(), start=1):
        if not tags:
            raise RuntimeError(f"boundary {name!r} has no gmsh entities")
        gmsh.model.addPhysicalGroup(tdim - 1, tags, value, name=name)


def _box_boundaries(gmsh, lower, upper) -> dict[str, list[int]]:
    """gmsh (d-1)-entities of the faces of an axis-aligned box, named as in :mod:`.lattice`."""
    d = len(lower)
    return {
        f"{AXES[a]}{side}": _entities_on_plane(gmsh, d - 1, a, v)
        for a in range(d)
        for side, v in (("min", lower[a]), ("max", upper[a]))
    }


# ------------------------------------------------------------------------------------------------
# From a gmsh model (rank 0) to a refined Domain (all ranks)
# ------------------------------------------------------------------------------------------------


def _coarse_from_gmsh(comm: MPI.Comm, name: str, build: Callable, gdim: int) -> tuple:
    """Run ``build(gmsh) -> gdim`` on rank 0 in a fresh model, then distribute its mesh.

    ``build`` makes the geometry, physical groups and the mesh (µm); it may return the geometric
    dimension (``None``: use ``gdim``). An exception in ``build`` is raised on every rank (its type
    if it is a ValueError, else RuntimeError), so no rank waits forever. Returns
    ``(coarse mesh, facet tags, {boundary name: tag})``.
    """
    partitioner = None
    if comm.size > 1:
        partitioner = dolfinx.mesh.create_cell_partitioner(dolfinx.mesh.GhostMode.shared_facet, 2)
    import gmsh

    if comm.rank == 0:
        with _gmsh_model(name) as g:
            try:
                gdim = build(g) or gdim
                failure = None
            except Exception as exc:  # noqa: BLE001 - re-raised below on every rank
                failure = (isinstance(exc, ValueError), str(exc))
                comm.bcast((failure, gdim), root=0)
                raise
            comm.bcast((failure, gdim), root=0)
            data = dolfinx.io.gmsh.model_to_mesh(g.model, comm, 0, gdim=gdim, partitioner=partitioner)
    else:
        failure, gdim = comm.bcast(None, root=0)
        if failure is not None:
            raise (ValueError if failure[0] else RuntimeError)(failure[1])
        data = dolfinx.io.gmsh.model_to_mesh(gmsh.model, comm, 0, gdim=gdim, partitioner=partitioner)
    tdim = data.mesh.topology.dim
    ids = {k: int(tag) for k, (dim, tag) in data.physical_groups.items() if dim == tdim - 1 and k}
    return data.mesh, data.facet_tags, ids


def _bounding_box(msh) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper corners of the mesh's bounding box, over all ranks."""
    x = msh.geometry.x[:, : msh.geometry.dim]
    lo = np.full(msh.geometry.dim, np.inf) if x.size == 0 else x.min(axis=0)
    hi = np.full(msh.geometry.dim, -np.inf) if x.size == 0 else x.max(axis=0)
    glo, ghi = np.empty_like(lo), np.empty_like(hi)
    msh.comm.Allreduce(np.ascontiguousarray(lo), glo, op=MPI.MIN)
    msh.comm.Allreduce(np.ascontiguousarray(hi), ghi, op=MPI.MAX)
    return glo, ghi


def _refined_domain(coarse, coarse_tags, ids, *, scale: float, h: float | None, description: str,
                    meta: dict, lower=None, upper=None) -> Domain:
    """Scale T_2h to metres, refine it to T_h and assemble the Domain record."""
    coarse.geometry.x[:] *= scale
    fine, f2c, tags = refine_with_parents(coarse, coarse_tags)
    if lower is None or upper is None:
        lower, upper = _bounding_box(fine)
    if h is None:  # a user's mesh: half the longest coarse edge
        h = 0.5 * _longest_edge(coarse)
    return Domain(
        coarse=coarse, fine=fine, kind="refined", facet_tags=tags, boundary_ids=ids,
        lower=np.asarray(lower, float), upper=np.asarray(upper, float), h=float(h),
        fine_to_coarse_cell=f2c, description=description, meta=meta,
    )


def _longest_edge(msh) -> float:
    """Longest edge (m) of an affine simplex mesh, over all ranks."""
    v = msh.geometry.x[msh.geometry.dofmaps[0]][:, :, : msh.geometry.dim]
    n = v.shape[1]
    i, j = np.triu_indices(n, 1)
    local = float(np.linalg.norm(v[:, i] - v[:, j], axis=-1).max()) if v.size else 0.0
    return msh.comm.allreduce(local, op=MPI.MAX)


# ------------------------------------------------------------------------------------------------
# Rectangles and boxes
# ------------------------------------------------------------------------------------------------


def _check_h(h_um: float) -> float:
    h_um = float(h_um)
    if not (math.isfinite(h_um) and h_um > 0):
        raise ValueError(f"h_um = {h_um!r}: the fine mesh size must be a positive number of µm")
    return h_um


def _check_axes(periodic_axes, d: int) -> tuple[int, ...]:
    axes = tuple(int(a) for a in periodic_axes)
    if any(a < 0 or a >= d for a in axes) or len(set(axes)) != len(axes):
        raise ValueError(f"periodic_axes = {periodic_axes!r}: distinct axes among {tuple(range(d))}")
    return axes


def _orthotope(lengths_um, h_um, origin_um, periodic_axes, comm, what: str) -> Domain:
    """Rectangle (d = 2) or box (d = 3) meshed by gmsh at 2h and refined (§2.3.2)."""
    h_um = _check_h(h_um)
    lengths = np.asarray(lengths_um, dtype=float)
    lower = np.asarray(origin_um, dtype=float)
    d = lengths.size
    if lower.size != d or not np.all(np.isfinite(lengths) & (lengths > 0)):
        raise ValueError(f"{what}: lengths {lengths_um!r} must be positive, origin {origin_um!r} of size {d}")
    axes = _check_axes(periodic_axes, d)
    upper = lower + lengths

    def build(gmsh):
        occ = gmsh.model.occ
        if d == 2:
            occ.addRectangle(lower[0], lower[1], 0.0, lengths[0], lengths[1])
        else:
            occ.addBox(*lower, *lengths)
        occ.synchronize()
        _add_groups(gmsh, d, _box_boundaries(gmsh, lower, upper))
        for a in axes:
            _make_periodic(gmsh, d - 1, a, lower[a], upper[a])
        _set_mesh_size(gmsh, 2.0 * h_um)
        gmsh.model.mesh.generate(d)
        return d

    coarse, tags, ids = _coarse_from_gmsh(comm, what, build, d)
    desc = "{} {} µm, h = {} µm (gmsh T_2h, refined){}".format(
        what, "×".join(f"{v:g}" for v in lengths), h_um,
        f", periodic in {''.join(AXES[a] for a in axes)}" if axes else "")
    return _refined_domain(coarse, tags, ids, scale=UM, h=h_um * UM, description=desc,
                           meta={"periodic_axes": axes, "source": "gmsh"}, lower=lower * UM,
                           upper=upper * UM)


def rectangle_gmsh(length_um: float, width_um: float, h_um: float, *, origin_um=(0.0, 0.0),
                   periodic_axes=(), comm: MPI.Comm = MPI.COMM_WORLD) -> Domain:
    """Unstructured rectangle ``[x0, x0+L] × [y0, y0+W]`` (µm): gmsh T_2h (size 2h), T_h = refine.

    Boundaries xmin, xmax, ymin, ymax (as :func:`.lattice.rectangle`). For each axis in
    ``periodic_axes`` the nodes of the two opposite sides match (``setPeriodic``); they still
    match after refinement. See §2.3.2 for the T_2h / T_h pair.
    """
    return _orthotope((length_um, width_um), h_um, origin_um, periodic_axes, comm, "rectangle")


def box_gmsh(lengths_um, h_um: float, *, origin_um=(0.0, 0.0, 0.0), periodic_axes=(),
             comm: MPI.Comm = MPI.COMM_WORLD) -> Domain:
    """Unstructured box with edge lengths ``lengths_um`` (µm): gmsh T_2h, T_h = refine (§2.3.2).

    Boundaries xmin, xmax, ymin, ymax, zmin, zmax; ``periodic_axes`` as in :func:`rectangle_gmsh`
    (edges and corners shared by several periodic faces match too).
    """
    lengths_um = tuple(float(v) for v in lengths_um)
    if len(lengths_um) != 3:
        raise ValueError(f"lengths_um = {lengths_um!r}: a box needs three edge lengths")
    return _orthotope(lengths_um, h_um, origin_um, periodic_axes, comm, "box")


def rectangle_with_disc_gmsh(length_um: float, width_um: float, h_um: float, center_um, radius_um: float, *,
                             origin_um=(0.0, 0.0), periodic_x: bool = True,
                             comm: MPI.Comm = MPI.COMM_WORLD) -> Domain:
    """Body-fitted rectangle minus a disc (µm): gmsh T_2h (size 2h), T_h = refine(T_2h) (§2.3.2).

    The body-fitted counterpart of a :class:`rbc_fem.fluid.obstacles.Disc` obstacle (§2.3.6).
    Boundaries ``xmin, xmax, ymin, ymax`` (as :func:`rectangle_gmsh`) and ``"disc"``; with
    ``periodic_x`` the nodes of x = x0 and x = x0 + L match. The disc must lie strictly inside
    the rectangle. Refined nodes on the circle lie on the chords of T_2h (error O((2h)^2)).
    """
    h_um = _check_h(h_um)
    lower = np.asarray(origin_um, dtype=float)
    lengths = np.array([float(length_um), float(width_um)])
    c = np.asarray(center_um, dtype=float).reshape(-1)
    r = float(radius_um)
    if lower.size != 2 or c.size != 2 or not np.all(np.isfinite(lengths) & (lengths > 0)):
        raise ValueError(f"rectangle_with_disc_gmsh: lengths ({length_um}, {width_um}) µm must be positive, "
                         f"origin {origin_um!r} and centre {center_um!r} must have 2 coordinates")
    upper = lower + lengths
    if not (math.isfinite(r) and r > 0 and np.all(c - r > lower) and np.all(c + r < upper)):
        raise ValueError(f"radius_um = {radius_um!r} at centre {tuple(c)}: the disc must be a positive radius "
                         f"strictly inside [{lower[0]}, {upper[0]}] × [{lower[1]}, {upper[1]}] µm")

    def build(gmsh):
        occ = gmsh.model.occ
        rect = occ.addRectangle(lower[0], lower[1], 0.0, lengths[0], lengths[1])
        disc = occ.addDisk(c[0], c[1], 0.0, r, r)
        occ.cut([(2, rect)], [(2, disc)])
        occ.synchronize()
        boundaries = _box_boundaries(gmsh, lower, upper)
        on_box = {t for tags in boundaries.values() for t in tags}
        boundaries["disc"] = [t for _, t in gmsh.model.getEntities(1) if t not in on_box]
        _add_groups(gmsh, 2, boundaries)
        if periodic_x:
            _make_periodic(gmsh, 1, 0, lower[0], upper[0])
        _set_mesh_size(gmsh, 2.0 * h_um)
        gmsh.model.mesh.generate(2)
        return 2

    coarse, tags, ids = _coarse_from_gmsh(comm, "rectangle_with_disc", build, 2)
    return _refined_domain(
        coarse, tags, ids, scale=UM, h=h_um * UM,
        meta={"periodic_axes": (0,) if periodic_x else (), "source": "gmsh", "disc_um": (tuple(c), r)},
        description=f"rectangle {lengths[0]:g}×{lengths[1]:g} µm minus a disc r = {r:g} µm at {tuple(c)}, "
        f"h = {h_um} µm (gmsh T_2h, refined)" + (", periodic in x" if periodic_x else ""),
        lower=lower * UM, upper=upper * UM,
    )


# ------------------------------------------------------------------------------------------------
# The constricted channel of §4.5, eq. (4.4)
# ------------------------------------------------------------------------------------------------


def _channel_section(occ, h_um: float, point: Callable) -> tuple[int, list[int], list[int], list[int]]:
    """The channel's cross-section in gmsh (µm), along-channel coordinate s in [0, 50].

    ``point(s, y)`` adds a gmsh point for the along-channel coordinate s and wall-normal y. The
    curved parts of both walls, eq. (4.4), are interpolating splines through points every
    min(h, 0.25) µm. Returns ``(surface, [inlet line], [outlet line], [wall lines])``.
    """
    s0, s1, L = CHANNEL_UM["z_start"], CHANNEL_UM["z_end"], CHANNEL_UM["length"]
    w = CHANNEL_UM["half_width"]
    n = max(int(math.ceil((s1 - s0) / min(h_um, 0.25))), 8) + 1
    s = np.linspace(s0, s1, n)
    lower = [point(si, yi) for si, yi in zip(s, channel_wall_um(s))]
    upper = [point(si, yi) for si, yi in zip(s[::-1], _channel_upper_wall_um(s[::-1]))]
    a, b = point(0.0, -w), point(L, -w)  # corners of the inlet/outlet
    c, d = point(L, w), point(0.0, w)
    step_lo, step_hi = point(s1, -w), point(s1, w)  # feet of the steps at z = 40
    inlet = occ.addLine(a, d)
    outlet = occ.addLine(b, c)
    walls = [
        occ.addLine(a, lower[0]), occ.addSpline(lower), occ.addLine(lower[-1], step_lo),
        occ.addLine(step_lo, b),
        occ.addLine(c, step_hi), occ.addLine(step_hi, upper[0]), occ.addSpline(upper),
        occ.addLine(upper[-1], d),
    ]
    loop = occ.addCurveLoop([walls[0], walls[1], walls[2], walls[3], outlet, walls[4], walls[5],
                             walls[6], walls[7], inlet])
    return occ.addPlaneSurface([loop]), [inlet], [outlet], walls


def _channel_meta(d: int, periodic: bool) -> dict:
    return {
        "Y1_um": channel_wall_um,
        "Y2_um": _channel_upper_wall_um,
        "channel_um": dict(CHANNEL_UM),
        "axis": 0 if d == 2 else 2,
        "periodic_axes": ((0,) if d == 2 else (2,)) if periodic else (),
        "source": "gmsh",
        "equation": "(4.4)",
    }


def constricted_channel_2d(h_um: float, *, periodic_x: bool = True,
                           comm: MPI.Comm = MPI.COMM_WORLD) -> Domain:
    """Body-fitted 2D constricted channel of §4.5: {0 < x < 50, Y1(x) < y < -Y1(x)} µm, eq. (4.4).

    Boundaries ``"xmin"`` (x = 0), ``"xmax"`` (x = 50), ``"wall"`` (both curved walls and the steps
    at x = 40). With ``periodic_x`` the nodes of x = 0 and x = 50 match (both are y in (-5, 5)).
    T_2h is meshed at 2h with the curved walls as splines; T_h = refine(T_2h).
    ``meta["Y1_um"]`` is the wall profile (vectorised, µm -> µm).
    """
    h_um = _check_h(h_um)
    L, w = CHANNEL_UM["length"], CHANNEL_UM["half_width"]

    def build(gmsh):
        occ = gmsh.model.occ
        _, inlet, outlet, walls = _channel_section(occ, h_um, lambda s, y: occ.addPoint(s, y, 0.0))
        occ.synchronize()
        _add_groups(gmsh, 2, {"xmin": inlet, "xmax": outlet, "wall": walls})
        if periodic_x:
            gmsh.model.mesh.setPeriodic(1, outlet, inlet, _translation(0, L))
        _set_mesh_size(gmsh, 2.0 * h_um)
        gmsh.model.mesh.generate(2)
        return 2

    coarse, tags, ids = _coarse_from_gmsh(comm, "constricted_channel_2d", build, 2)
    return _refined_domain(
        coarse, tags, ids, scale=UM, h=h_um * UM, meta=_channel_meta(2, periodic_x),
        description=f"constricted channel 2D (§4.5, eq. (4.4)), h = {h_um} µm (gmsh T_2h, refined)"
        + (", periodic in x" if periodic_x else ""),
        lower=np.array([0.0, -w]) * UM, upper=np.array([L, w]) * UM,
    )


def constricted_channel_3d(h_um: float, *, periodic_z: bool = True,
                           comm: MPI.Comm = MPI.COMM_WORLD) -> Domain:
    """Body-fitted 3D constricted channel of §4.5: (-5,5)×(-5,5)×(0,50) µm minus the blockage.

    The walls are y = Y1(z) and y = -Y1(z), eq. (4.4); the (y, z) cross-section (curves as splines)
    is extruded along x from -5 to 5. Boundaries ``"zmin"`` (z = 0), ``"zmax"`` (z = 50) and
    ``"wall"`` (the y-walls, the step faces at z = 40 and x = ±5). With ``periodic_z`` the two
    10×10 end faces have matching nodes. T_2h at 2h, T_h = refine(T_2h); ``meta["Y1_um"]`` is the
    wall profile.
    """
    h_um = _check_h(h_um)
    L, w, depth = CHANNEL_UM["length"], CHANNEL_UM["half_width"], CHANNEL_UM["depth"]

    def build(gmsh):
        occ = gmsh.model.occ
        surface, *_ = _channel_section(occ, h_um, lambda s, y: occ.addPoint(-depth / 2, y, s))
        occ.extrude([(2, surface)], depth, 0.0, 0.0)
        occ.synchronize()
        zmin, zmax = _entities_on_plane(gmsh, 2, 2, 0.0), _entities_on_plane(gmsh, 2, 2, L)
        every = [t for _, t in gmsh.model.getEntities(2)]
        walls = [t for t in every if t not in zmin + zmax]
        _add_groups(gmsh, 3, {"zmin": zmin, "zmax": zmax, "wall": walls})
        if periodic_z:
            gmsh.model.mesh.setPeriodic(2, zmax, zmin, _translation(2, L))
        _set_mesh_size(gmsh, 2.0 * h_um)
        gmsh.model.mesh.generate(3)
        return 3

    coarse, tags, ids = _coarse_from_gmsh(comm, "constricted_channel_3d", build, 3)
    return _refined_domain(
        coarse, tags, ids, scale=UM, h=h_um * UM, meta=_channel_meta(3, periodic_z),
        description=f"constricted channel 3D (§4.5, eq. (4.4)), h = {h_um} µm (gmsh T_2h, refined)"
        + (", periodic in z" if periodic_z else ""),
        lower=np.array([-depth / 2, -w, 0.0]) * UM, upper=np.array([depth / 2, w, L]) * UM,
    )


# ------------------------------------------------------------------------------------------------
# A user's .msh file
# ------------------------------------------------------------------------------------------------

_UNITS = {"um": UM, "m": 1.0}


def _read_msh(gmsh, path: str) -> int:
    """Load ``path`` into the current (empty) model and check it; returns the geometric dimension.

    Raises ValueError naming the file when it is not a .msh file, gmsh cannot read it, it has no
    cells, or it has no named physical group of facets. If no physical group of cells exists, one
    is added.
    """
    try:
        with open(path, "rb") as f:
            head = f.read(64).lstrip()
    except OSError as exc:
        raise ValueError(f"{path}: cannot be read ({exc.strerror})") from None
    if not head.startswith((b"$MeshFormat", b"$NOD")):
        # checked before gmsh sees it: gmsh would parse it as a .geo script, and a syntax error
        # there leaves gmsh's parser broken for the rest of the process
        raise ValueError(f"{path}: not a gmsh .msh file (it does not start with $MeshFormat)")
    try:
        gmsh.merge(path)
    except Exception as exc:  # gmsh raises a bare Exception
        raise ValueError(f"{path}: gmsh cannot read this file ({exc})") from None
    tdim = gmsh.model.getDimension()
    types, _, _ = gmsh.model.mesh.getElements(tdim) if tdim > 0 else ([], [], [])
    if tdim < 2 or len(types) == 0:
        raise ValueError(f"{path}: no 2D or 3D mesh in this file (dimension {tdim}, no cells)")
    named = [gmsh.model.getPhysicalName(tdim - 1, t) for _, t in gmsh.model.getPhysicalGroups(tdim - 1)]
    if not any(named):
        raise ValueError(
            f"{path}: no named physical groups of boundary {'curves' if tdim == 2 else 'surfaces'}; "
            "name them in gmsh (Physical Curve(\"wall\") = {...}; / addPhysicalGroup(..., name=...))"
        )
    if not gmsh.model.getPhysicalGroups(tdim):
        gmsh.model.addPhysicalGroup(tdim, [t for _, t in gmsh.model.getEntities(tdim)], name="domain")
    _, x, _ = gmsh.model.mesh.getNodes()
    if tdim == 2 and np.abs(np.asarray(x).reshape(-1, 3)[:, 2]).max(initial=0.0) > 0:
        raise ValueError(f"{path}: a 2D mesh must lie in the plane z = 0")
    return tdim


def from_msh(path, *, unit: str = "um", comm: MPI.Comm = MPI.COMM_WORLD) -> Domain:
    """A user's gmsh ``.msh`` file as T_2h, refined once to T_h (§2.3.2).

    The named facet physical groups become ``boundary_ids`` (name -> physical tag); unnamed groups
    keep their facet tags but get no name. ``unit`` is the length unit of the file's coordinates,
    ``"um"`` or ``"m"``. ``Domain.h`` is half the longest edge of the file's mesh. Affine simplex
    (triangle / tetrahedron) meshes only. Raises ValueError naming the file if it is missing,
    unreadable or has no named boundary groups.
    """
    if unit not in _UNITS:
        raise ValueError(f"unit = {unit!r}: accepted values are {sorted(_UNITS)}")
    path = os.fspath(path)
    if comm.rank == 0 and not os.path.isfile(path):
        missing = f"{path}: no such file (from_msh needs a gmsh .msh file)"
    else:
        missing = None
    missing = comm.bcast(missing, root=0)
    if missing:
        raise ValueError(missing)
    coarse, tags, ids = _coarse_from_gmsh(comm, "from_msh", lambda g: _read_msh(g, path), 3)
    cmap = coarse.geometry.cmaps[0]
    if cmap.degree != 1 or coarse.topology.cell_type not in (dolfinx.mesh.CellType.triangle,
                                                             dolfinx.mesh.CellType.tetrahedron):
        raise ValueError(f"{path}: only first-order triangle/tetrahedron meshes can be refined")
    if tags is None:
        raise ValueError(f"{path}: no boundary facets were tagged")
    return _refined_domain(coarse, tags, ids, scale=_UNITS[unit], h=None,
                           description=f"{os.path.basename(path)} (gmsh file as T_2h, refined)",
                           meta={"source": path, "unit": unit, "periodic_axes": ()})
