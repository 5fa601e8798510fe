"""A user's gmsh file (``.geo`` or ``.msh``) as a scene's domain: inspected, then built (§2.3.2).

:func:`inspect_mesh_file` reads what a scene is validated against — the file's dimension, its
named physical groups of boundary facets with their bounding boxes, the model's bounding box —
without building anything in this process; :func:`mesh_file_domain` builds the :class:`Domain`
(the file's mesh is T_2h, T_h = refine(T_2h), as :func:`.gmsh_builders.from_msh`) and checks that
every boundary facet belongs to a named group.

gmsh reads and meshes a ``.geo`` in a child process: a syntax error in a ``.geo`` leaves gmsh's
parser broken for the rest of the process that read it (checked: a later, valid file then fails
with "syntax error" even after ``gmsh.finalize``). A ``.geo`` is given the fine mesh size as the
parser variable ``h`` (in the file's unit; ``DefineConstant[h = {...}]`` takes it) and should size
its mesh at 2h; one that sets no mesh size is meshed uniformly at 2h.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .._dolfinx import MPI, dolfinx
from .core import UM, Domain

__all__ = ["MeshGroup", "MeshFileInfo", "UNITS", "inspect_mesh_file", "mesh_file_domain", "lattice_equivalent"]

#: the length units a gmsh file's coordinates may be in (metres per unit)
UNITS = {"um": UM, "m": 1.0}
SUFFIXES = (".geo", ".msh")
_TIMEOUT_S = 600  # a child's time limit (meshing a large .geo)

# The child: reads (and for a .geo with "mesh": meshes and writes) one file, prints one JSON line.
_CHILD = r'''
import json, sys
import numpy as np
args = json.loads(sys.argv[1])
def report(**kw):
    print("RBC_FEM_GMSH " + json.dumps(kw), flush=True)
try:
    import gmsh
except Exception as exc:
    report(error=f"gmsh cannot be imported ({exc})"); sys.exit(0)
gmsh.initialize(interruptible=False)
gmsh.option.setNumber("General.Terminal", 0)
gmsh.logger.start()
path = args["path"]
try:
    if args["h"] is not None:
        gmsh.parser.setNumber("h", [args["h"]])
    gmsh.merge(path)
except Exception as exc:
    report(error=f"gmsh cannot read this file: {exc}"); sys.exit(0)
m = gmsh.model
tdim = m.getDimension()
out = dict(dim=tdim, groups=[], lower=[0.0] * 3, upper=[0.0] * 3, longest_edge=None, cells=0, errors=[])
if args["mesh"] is not None:
    try:
        try:
            fields = list(m.mesh.field.list())
        except Exception:
            fields = []
        if gmsh.option.getNumber("Mesh.MeshSizeMax") >= 1e21 and args["h"] is not None and not fields:
            for k, v in (("Mesh.MeshSizeMin", 2 * args["h"]), ("Mesh.MeshSizeMax", 2 * args["h"]),
                         ("Mesh.MeshSizeFromPoints", 0), ("Mesh.MeshSizeFromCurvature", 0),
                         ("Mesh.MeshSizeExtendFromBoundary", 0)):
                gmsh.option.setNumber(k, v)
        if path.endswith(".geo"):
            m.mesh.generate(tdim)
            out["errors"] = [ln for ln in gmsh.logger.get() if ln.startswith("Error")][-2:]
        if not m.getPhysicalGroups(tdim):
            m.addPhysicalGroup(tdim, [t for _, t in m.getEntities(tdim)], name="domain")
        gmsh.option.setNumber("Mesh.MshFileVersion", 4.1)
        gmsh.write(args["mesh"])
    except Exception as exc:
        report(error=f"gmsh cannot mesh this file: {exc}"); sys.exit(0)
if tdim > 0:
    types, _, nodes = m.mesh.getElements(tdim)
    if len(types):
        tags, x, _ = m.mesh.getNodes()
        x = np.asarray(x).reshape(-1, 3)
        pos = np.zeros(int(np.max(tags)) + 1, dtype=np.int64)
        pos[np.asarray(tags, dtype=np.int64)] = np.arange(len(tags))
        longest, cells = 0.0, 0
        for t, n in zip(types, nodes):
            k = m.mesh.getElementProperties(t)[3]
            v = x[pos[np.asarray(n, dtype=np.int64)]].reshape(-1, k, 3)[:, : tdim + 1]
            cells += v.shape[0]
            for i in range(v.shape[1]):
                for j in range(i + 1, v.shape[1]):
                    longest = max(longest, float(np.linalg.norm(v[:, i] - v[:, j], axis=1).max()))
        out.update(longest_edge=longest, cells=cells, lower=x.min(axis=0).tolist(), upper=x.max(axis=0).tolist())
for dim, tag in m.getPhysicalGroups():  # bounding boxes of the groups' mesh nodes
    try:
        _, xg = m.mesh.getNodesForPhysicalGroup(dim, tag)
    except Exception:
        xg = []
    xg = np.asarray(xg, dtype=float).reshape(-1, 3) if len(xg) else np.zeros((1, 3))
    out["groups"].append(dict(dim=dim, tag=tag, name=m.getPhysicalName(dim, tag), lower=xg.min(axis=0).tolist(),
                              upper=xg.max(axis=0).tolist()))
report(**out)
'''


@dataclass(frozen=True)
class MeshGroup:
    """A named physical group of a gmsh file (coordinates in the file's unit)."""

    name: str
    dim: int
    tag: int
    lower: tuple[float, float, float]
    upper: tuple[float, float, float]


@dataclass(frozen=True)
class MeshFileInfo:
    """What a gmsh file holds (coordinates in the file's unit)."""

    path: str
    dim: int  # the model's (topological) dimension
    boundary_groups: dict[str, MeshGroup]  # the named groups of dimension dim - 1
    other_groups: tuple[str, ...]  # the named groups of other dimensions (the cells': "fluid", ...)
    lower: tuple[float, ...]  # the model's bounding box, dim coordinates
    upper: tuple[float, ...]
    longest_edge: float  # of the mesh (T_2h)
    cells: int  # the mesh's cells
    msh: str  # T_2h as a .msh file: the file itself, or the mesh gmsh made of a .geo

    @property
    def group_names(self) -> list[str]:
        return sorted(self.boundary_groups)


def _run_child(path: str, h: float | None, mesh_out: str | None) -> dict:
    """Run the gmsh child on ``path``; its report, or ValueError naming the file."""
    try:
        done = subprocess.run([sys.executable, "-c", _CHILD, json.dumps({"path": path, "h": h, "mesh": mesh_out})],
                              capture_output=True, text=True, timeout=_TIMEOUT_S,
                              env={k: v for k, v in os.environ.items() if not k.startswith(("PMI_", "PMIX_", "MPI"))})
    except subprocess.TimeoutExpired:
        raise ValueError(f"{path}: gmsh did not finish within {_TIMEOUT_S} s") from None
    lines = [ln for ln in done.stdout.splitlines() if ln.startswith("RBC_FEM_GMSH ")]
    if not lines:
        tail = (done.stderr or done.stdout).strip().splitlines()[-3:]
        raise ValueError(f"{path}: gmsh failed on this file (exit status {done.returncode}: {' / '.join(tail)})")
    report = json.loads(lines[-1][len("RBC_FEM_GMSH "):])
    if "error" in report:
        raise ValueError(f"{path}: {report['error']}")
    return report


def _check_path(path: str) -> str:
    path = os.fspath(path)
    if not path.endswith(SUFFIXES):
        raise ValueError(f"{path}: not a gmsh file; accepted: a .geo or .msh file")
    if not os.path.isfile(path):
        raise ValueError(f"{path}: no such file")
    if path.endswith(".msh"):
        with open(path, "rb") as f:
            if not f.read(64).lstrip().startswith((b"$MeshFormat", b"$NOD")):
                raise ValueError(f"{path}: not a gmsh .msh file (it does not start with $MeshFormat)")
    return path


_CACHE_DIR: list[str] = []  # this process's folder of meshed .geo files (removed at exit)


def _cache_dir() -> str:
    if not _CACHE_DIR:
        import atexit
        import shutil

        _CACHE_DIR.append(tempfile.mkdtemp(prefix="rbc_fem_meshes_"))
        atexit.register(shutil.rmtree, _CACHE_DIR[0], True)
    return _CACHE_DIR[0]


@lru_cache(maxsize=32)
def _inspect(path: str, mtime: float, h: float | None) -> MeshFileInfo:
    is_geo = path.endswith(".geo")
    if is_geo and h is None:
        raise ValueError(f"{path}: a .geo file is meshed here and needs the mesh size h")
    out = os.path.join(_cache_dir(), f"{len(os.listdir(_cache_dir()))}.msh") if is_geo else None
    r = _run_child(path, h, out)
    d = int(r["dim"])
    if d not in (2, 3):
        raise ValueError(f"{path}: a {d}D model; accepted: a 2D (surfaces) or 3D (volumes) gmsh model")
    if not r["cells"]:
        raise ValueError(f"{path}: " + (f"gmsh cannot mesh this file: it made no {d}D cells"
                                        + (f" ({'; '.join(r['errors'])})" if r["errors"] else "")
                                        if is_geo else f"no {d}D cells in this mesh"))
    lo, hi = tuple(r["lower"][:d]), tuple(r["upper"][:d])
    if d == 2 and max(abs(r["lower"][2]), abs(r["upper"][2])) > 1e-6 * max(np.subtract(hi, lo)):
        raise ValueError(f"{path}: a 2D model must lie in the plane z = 0 (its z spans "
                         f"[{r['lower'][2]:g}, {r['upper'][2]:g}])")
    boundary, other = {}, []
    for g in r["groups"]:
        if not g["name"]:
            continue
        if g["dim"] == d - 1:
            boundary[g["name"]] = MeshGroup(g["name"], d - 1, int(g["tag"]), tuple(g["lower"]), tuple(g["upper"]))
        else:
            other.append(g["name"])
    if not boundary:
        raise ValueError(f"{path}: no named physical groups of boundary {'curves' if d == 2 else 'surfaces'}; name "
                         "them in gmsh (Physical Curve(\"wall\") = {...}; / addPhysicalGroup(..., name=...))")
    return MeshFileInfo(path, d, boundary, tuple(other), lo, hi, r["longest_edge"], int(r["cells"]), out or path)


def inspect_mesh_file(path, h: float | None = None) -> MeshFileInfo:
    """The dimension, named boundary groups and bounding box of the gmsh file ``path``, read by
    gmsh in a child process (cached while the file is unchanged). A ``.geo`` is meshed there too,
    with the fine mesh size ``h`` (the file's unit, required): its T_2h is kept for
    :func:`mesh_file_domain` (``MeshFileInfo.msh``). Raises ValueError naming the file when it is
    missing, not a gmsh file, unreadable or unmeshable, not 2D/3D, or has no named boundary groups."""
    path = _check_path(path)
    return _inspect(os.path.abspath(path), os.path.getmtime(path), None if h is None else float(h))


def _untagged_boundary(domain: Domain) -> int:
    """The number of boundary facets of T_h in no named group (over all ranks)."""
    fine = domain.fine
    fdim = fine.topology.dim - 1
    fine.topology.create_connectivity(fdim, fdim + 1)
    ext = dolfinx.mesh.exterior_facet_indices(fine.topology)
    n_own = fine.topology.index_map(fdim).size_local
    ext = ext[ext < n_own]
    tags = domain.facet_tags
    named = tags.indices[np.isin(tags.values, np.fromiter(domain.boundary_ids.values(), dtype=np.int64))]
    return domain.comm.allreduce(int(np.setdiff1d(ext, named).size), op=MPI.SUM)


def mesh_file_domain(path, *, h_um: float | None = None, unit: str = "um",
                     comm: MPI.Comm = MPI.COMM_WORLD) -> Domain:
    """The gmsh file ``path`` as T_2h, refined once to T_h (§2.3.2); lengths in ``unit``.

    A ``.geo`` is meshed by gmsh (:func:`inspect_mesh_file`: a child process of rank 0) with the
    parser variable h = ``h_um`` in the file's unit (required); a ``.msh`` is read as it is
    (``h_um`` None: Domain.h is half its longest edge). Raises ValueError naming the file when gmsh cannot mesh it or a boundary facet
    belongs to no named group.
    """
    from .gmsh_builders import from_msh

    if unit not in UNITS:
        raise ValueError(f"unit = {unit!r}: accepted are {sorted(UNITS)}")
    path = os.fspath(path)
    is_geo = path.endswith(".geo")
    if is_geo and h_um is None:
        raise ValueError(f"{path}: a .geo file needs the mesh size h_um")
    if not is_geo and h_um is not None:
        raise ValueError(f"{path}: h_um = {h_um!r} does not apply to a .msh file (its mesh is fixed)")
    msh, failure = None, None
    if comm.rank == 0:
        try:
            msh = inspect_mesh_file(path, None if h_um is None else h_um * UM / UNITS[unit]).msh
        except ValueError as exc:
            failure = str(exc)
    failure, msh = comm.bcast((failure, msh), root=0)
    if failure:
        raise ValueError(failure)
    domain = from_msh(msh, unit=unit, comm=comm)
    if is_geo:
        domain.h = float(h_um) * UM
    domain.description = f"{os.path.basename(path)} (gmsh {'.geo meshed' if is_geo else '.msh'} as T_2h, refined), " \
                         f"h = {domain.h / UM:.4g} µm"
    domain.meta.update(source=os.path.abspath(path), unit=unit)
    missing = _untagged_boundary(domain)
    if missing:
        raise ValueError(f"{path}: {missing} boundary facets of the refined mesh belong to no named physical group; "
                         f"the file names {sorted(domain.boundary_ids)}: every boundary needs a group")
    return domain



def lattice_equivalent(domain_values: dict) -> list[int]:
    """Coarse cells per axis of a lattice with as many cells as the mesh of a validated
    ``[domain]`` of kind "mesh" (2 triangles per square, 6 tetrahedra per cube, the bounding box's
    proportions): what :func:`rbc_fem.resources.count_unknowns` counts a lattice's unknowns from."""
    d = domain_values
    h = None if d["mesh"].endswith(".msh") else d["h_um"] * UM / UNITS[d["unit"]]
    info = inspect_mesh_file(d["mesh"], h)
    L = np.asarray(d["size_um"], dtype=float)
    per_box = {2: 2, 3: 6}[len(L)]
    m = L / (2.0 * d["h_um"])
    m *= (info.cells / (per_box * np.prod(m))) ** (1.0 / len(L))
    return [max(int(round(v)), 1) for v in m]
