"""The :class:`Domain` record shared by every mesh builder."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .._dolfinx import MPI, dolfinx
from ..units import UM  # noqa: F401  (re-exported for fluid/dlm.py)

__all__ = [
    "Domain", "Lattice", "UM", "tag_boundary_facets", "refine_with_parents", "check_nested",
    "barycentric", "cell_vertex_coordinates", "boundary_measure",
]


@dataclass(frozen=True)
class Lattice:
    """A uniform lattice of T_h nodes: ``x = origin + spacing * index``, index in [0, shape]."""

    origin: np.ndarray  # (d,) m
    spacing: float  # h in m (the fine mesh)
    shape: tuple[int, ...]  # number of fine cells along each axis

    @property
    def gdim(self) -> int:
        return len(self.shape)

    def index_of(self, x: np.ndarray) -> np.ndarray:
        """Integer lattice index of points ``x`` (n, >=d) that are lattice nodes (checked)."""
        d = self.gdim
        s = (x[:, :d] - self.origin[None, :]) / self.spacing
        idx = np.rint(s).astype(np.int64)
        if idx.size and np.max(np.abs(s - idx)) > 1e-6:
            raise ValueError("points are not nodes of the lattice")
        return idx


@dataclass
class Domain:
    """A computational domain: T_2h (``coarse``) and T_h (``fine``) over the same region.

    Attributes
    ----------
    coarse, fine:
        DOLFINx meshes in metres. The fine mesh is nested in the coarse one.
    kind:
        ``"lattice"`` (uniform structured, built at h and 2h) or ``"refined"`` (fine = refine(coarse)).
    facet_tags:
        Boundary facets of the *fine* mesh, values from ``boundary_ids``.
    boundary_ids:
        Boundary name -> tag value, e.g. ``{"xmin": 1, "xmax": 2, ...}`` or a gmsh physical name.
    lower, upper:
        Bounding box (m); periodic axes must be faces of this box.
    h:
        Fine mesh size in m (the lattice spacing for ``kind == "lattice"``).
    lattice:
        The node lattice of the fine mesh (``kind == "lattice"`` only).
    fine_to_coarse_cell:
        Local index of the coarse cell that contains each local fine cell (``kind == "refined"``).
    """

    coarse: dolfinx.mesh.Mesh
    fine: dolfinx.mesh.Mesh
    kind: str
    facet_tags: dolfinx.mesh.MeshTags
    boundary_ids: dict[str, int]
    lower: np.ndarray
    upper: np.ndarray
    h: float
    lattice: Lattice | None = None
    fine_to_coarse_cell: np.ndarray | None = None
    description: str = ""
    meta: dict = field(default_factory=dict)

    @property
    def gdim(self) -> int:
        return self.fine.geometry.dim

    @property
    def comm(self) -> MPI.Comm:
        return self.fine.comm

    @property
    def lengths(self) -> np.ndarray:
        return self.upper - self.lower

    def facets(self, name: str) -> np.ndarray:
        """Local indices of the fine-mesh facets on boundary ``name``."""
        if name not in self.boundary_ids:
            raise KeyError(
                f"boundary {name!r} is not a boundary of this domain; it has {sorted(self.boundary_ids)}"
            )
        return self.facet_tags.find(self.boundary_ids[name])

    def volume(self) -> float:
        """Measure of the domain (m^d), summed over ranks."""
        import ufl

        one = dolfinx.fem.form(1.0 * ufl.dx(domain=self.fine))
        return self.comm.allreduce(dolfinx.fem.assemble_scalar(one), op=MPI.SUM)


def tag_boundary_facets(msh: dolfinx.mesh.Mesh, markers: dict[str, callable]) -> tuple:
    """Tag the boundary facets of ``msh`` with geometric markers ``name -> f(x) -> bool mask``.

    Returns ``(MeshTags, {name: value})`` with values 1, 2, ... in the order of ``markers``. A facet
    claimed by two markers (an edge where two faces meet does not occur: facets are (d-1)-dim)
    keeps the first.
    """
    tdim = msh.topology.dim
    msh.topology.create_connectivity(tdim - 1, tdim)
    ids, facets, values = {}, [], []
    taken = np.zeros(0, dtype=np.int32)
    for value, (name, marker) in enumerate(markers.items(), start=1):
        f = dolfinx.mesh.locate_entities_boundary(msh, tdim - 1, marker)
        f = np.setdiff1d(f, taken)
        taken = np.union1d(taken, f)
        ids[name] = value
        facets.append(f)
        values.append(np.full(f.size, value, dtype=np.int32))
    facets = np.concatenate(facets) if facets else np.zeros(0, dtype=np.int32)
    values = np.concatenate(values) if values else np.zeros(0, dtype=np.int32)
    order = np.argsort(facets)
    tags = dolfinx.mesh.meshtags(msh, tdim - 1, facets[order].astype(np.int32), values[order])
    return tags, ids


# --------------------------------------------------------------------------------------------
# Uniform refinement T_2h -> T_h with the parent maps (kind == "refined", §2.3.2)
# --------------------------------------------------------------------------------------------


def cell_vertex_coordinates(msh: dolfinx.mesh.Mesh, cells: np.ndarray | None = None) -> np.ndarray:
    """Vertex coordinates ``(n, tdim + 1, gdim)`` of affine simplex cells (all local cells if None)."""
    dofmap = msh.geometry.dofmaps[0]
    if cells is not None:
        dofmap = dofmap[cells]
    return msh.geometry.x[dofmap][:, :, : msh.geometry.dim]


def barycentric(vertices: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Barycentric coordinates ``(n, tdim + 1)`` of ``points[i]`` in the simplex ``vertices[i]``.

    ``vertices`` is ``(n, tdim + 1, gdim)`` with gdim == tdim, ``points`` is ``(n, gdim)``.
    """
    T = np.swapaxes(vertices[:, 1:, :] - vertices[:, :1, :], 1, 2)  # (n, d, d): columns v_k - v_0
    lam = np.linalg.solve(T, (points - vertices[:, 0, :])[..., None])[..., 0]
    return np.concatenate([1.0 - lam.sum(axis=1, keepdims=True), lam], axis=1)


def _refinement_input_index(fine: dolfinx.mesh.Mesh, parent_cell: np.ndarray) -> np.ndarray:
    """Index into ``refine``'s parent arrays of each owned fine cell.

    DOLFINx 0.11 returns ``parent_cell`` (and ``parent_facet``) in the order the refined cells were
    *created* on this rank, before :func:`dolfinx.mesh.create_mesh` reordered them. That order is
    ``topology.original_cell_index`` minus this rank's offset (the exclusive sum of the numbers of
    refined cells created on lower ranks). Using ``parent_cell`` with local indices directly puts
    only a few per cent of fine cells inside their "parent" (checked on this install).
    """
    tdim = fine.topology.dim
    n_owned = fine.topology.index_map(tdim).size_local
    offset = fine.comm.exscan(len(parent_cell)) if fine.comm.size > 1 else 0
    idx = np.asarray(fine.topology.original_cell_index[:n_owned], dtype=np.int64) - (offset or 0)
    if n_owned != len(parent_cell) or (idx.size and (idx.min() < 0 or idx.max() >= len(parent_cell))):
        raise RuntimeError(
            "refine's parent map does not match the fine mesh's original cell indices "
            f"({n_owned} owned fine cells, {len(parent_cell)} parent entries): has the refined mesh "
            "been redistributed? Refine with the default (identity) partitioner."
        )
    return idx


def _fill_ghosts(imap, owned: np.ndarray) -> np.ndarray:
    """Owned values (float64, exact for integers < 2**53) -> values on owned + ghost entries."""
    vec = dolfinx.la.vector(imap, 1, dtype=np.float64)
    vec.array[: imap.size_local] = owned
    vec.scatter_forward()
    return vec.array.copy()


def _hit_count(value: np.ndarray) -> np.ndarray:
    """1.0 where ``value`` is non-zero, else 0.0."""
    return (value != 0).astype(np.float64)


def _sum_to_all(imap, local: np.ndarray) -> np.ndarray:
    """Sum the values every rank holds for an entity onto its owner, then copy to all holders."""
    vec = dolfinx.la.vector(imap, 1, dtype=np.float64)
    vec.array[:] = local
    vec.scatter_reverse(dolfinx.la.InsertMode.add)
    vec.scatter_forward()
    return vec.array.copy()


def _fine_to_coarse(coarse, fine, parent_cell: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """Local coarse cell containing each local (owned + ghost) fine cell; -1 where not on this rank."""
    tdim = fine.topology.dim
    cmap, fmap = coarse.topology.index_map(tdim), fine.topology.index_map(tdim)
    owned = np.asarray(parent_cell, dtype=np.int32)[idx]
    if fmap.num_ghosts == 0 and fine.comm.size == 1:
        return owned
    glob = _fill_ghosts(fmap, cmap.local_to_global(owned).astype(np.float64))
    ghosts = cmap.global_to_local(np.rint(glob[fmap.size_local :]).astype(np.int64))
    return np.concatenate([owned, np.asarray(ghosts, dtype=np.int32)])


def check_nested(coarse, fine, fine_to_coarse_cell: np.ndarray, tol: float = 1e-10) -> None:
    """Raise if a fine cell's centroid is outside the coarse cell ``fine_to_coarse_cell`` names.

    Checks every local fine cell with a local parent (barycentric coordinates >= -tol).
    """
    have = np.flatnonzero(fine_to_coarse_cell >= 0)
    cent = cell_vertex_coordinates(fine, have).mean(axis=1)
    lam = barycentric(cell_vertex_coordinates(coarse, fine_to_coarse_cell[have]), cent)
    worst = lam.min(axis=1) if lam.size else np.zeros(0)
    bad = np.flatnonzero(worst < -tol)
    if bad.size:
        raise AssertionError(
            f"{bad.size} of {have.size} fine cells on rank {fine.comm.rank} are not inside their "
            f"parent coarse cell (min barycentric coordinate {worst.min():.3e}): broken parent map"
        )


def _coarse_cell_facet_values(coarse, facet_tags) -> np.ndarray:
    """Tag value (0 = none) of local facet k of every local coarse cell, shape (cells, tdim + 1)."""
    tdim = coarse.topology.dim
    coarse.topology.create_connectivity(tdim, tdim - 1)
    fmap = coarse.topology.index_map(tdim - 1)
    value = np.zeros(fmap.size_local + fmap.num_ghosts, dtype=np.int32)
    value[facet_tags.indices] = facet_tags.values
    c2f = coarse.topology.connectivity(tdim, tdim - 1).array.reshape(-1, tdim + 1)
    return value[c2f]


def _transfer_facet_tags(coarse, coarse_tags, fine, parent_cell, parent_facet, idx):
    """Facet tags of ``fine`` from those of ``coarse`` through refine's parent-facet map.

    In DOLFINx 0.11 ``parent_facet`` (int8, ``tdim + 1`` entries per refined cell, same order as
    ``parent_cell``) holds, for local facet j of the fine cell, the local facet index of the parent
    cell that facet j lies in, or -1 if it lies inside the parent (checked here by experiment: the
    midpoint of every such fine facet has barycentric coordinate 0 for that parent facet). Local
    facet j of a simplex is the one opposite vertex j. Values found from owned fine cells are
    summed onto the facet owners (with a count, so a tagged interior facet seen from two ranks keeps
    its value) and sent to every rank that holds the facet, so ghost facets are tagged too.
    """
    tdim = fine.topology.dim
    nf = tdim + 1
    parent_values = _coarse_cell_facet_values(coarse, coarse_tags)
    pf = np.asarray(parent_facet, dtype=np.int64).reshape(-1, nf)[idx]  # (owned fine, nf)
    par = np.asarray(parent_cell, dtype=np.int64)[idx]
    vals = np.where(pf >= 0, parent_values[par[:, None], np.maximum(pf, 0)], 0)
    fine.topology.create_connectivity(tdim, tdim - 1)
    fine.topology.create_connectivity(tdim - 1, tdim)
    c2f = fine.topology.connectivity(tdim, tdim - 1).array.reshape(-1, nf)[: len(idx)]
    fmap = fine.topology.index_map(tdim - 1)
    value = np.zeros(fmap.size_local + fmap.num_ghosts, dtype=np.float64)
    hit = vals > 0
    value[c2f[hit]] = vals[hit]
    if fine.comm.size > 1:  # an interior tagged facet may be seen from two ranks: average
        count = _sum_to_all(fmap, _hit_count(value))
        value = np.divide(_sum_to_all(fmap, value), count, out=np.zeros_like(value), where=count > 0)
    facets = np.flatnonzero(value > 0.5).astype(np.int32)
    return dolfinx.mesh.meshtags(fine, tdim - 1, facets, np.rint(value[facets]).astype(np.int32))


def refine_with_parents(coarse: dolfinx.mesh.Mesh, coarse_facet_tags) -> tuple:
    """T_h = uniform refinement of T_2h (§2.3.2), with the parent cell map and the facet tags.

    Returns ``(fine, fine_to_coarse_cell, fine_facet_tags)``. Refined cells stay on the rank of
    their parent (default partitioner). ``fine_to_coarse_cell`` has one entry per local fine cell
    (owned, then ghosts); a ghost fine cell whose parent is not on this rank gets -1. Containment of
    every fine cell in its parent is asserted (:func:`check_nested`).
    """
    coarse.topology.create_entities(1)
    fine, parent_cell, parent_facet = dolfinx.mesh.refine(
        coarse, option=dolfinx.mesh.RefinementOption.parent_cell_and_facet
    )
    idx = _refinement_input_index(fine, parent_cell)
    f2c = _fine_to_coarse(coarse, fine, parent_cell, idx)
    check_nested(coarse, fine, f2c)
    tags = _transfer_facet_tags(coarse, coarse_facet_tags, fine, parent_cell, parent_facet, idx)
    return fine, f2c, tags


def boundary_measure(domain: "Domain", name: str) -> float:
    """Length/area (m^(d-1)) of boundary ``name`` of the fine mesh, summed over ranks."""
    import ufl

    ds = ufl.Measure("ds", domain=domain.fine, subdomain_data=domain.facet_tags)
    form = dolfinx.fem.form(1.0 * ds(domain.boundary_ids[name]))
    return domain.comm.allreduce(dolfinx.fem.assemble_scalar(form), op=MPI.SUM)
