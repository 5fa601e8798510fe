"""The membrane as its own moving mesh: an XDMF temporal collection with one geometry per step.

DOLFINx's XDMFFile writes one mesh per file; a membrane moves every step, so this writer produces
the XDMF XML itself: each time is a grid with its own geometry (HDF5 dataset ``/X/<k>``), the
fixed connectivity (polyline segments of the 2D ring, or the triangles of a 3D membrane: topology
"Triangle", geometry "XYZ") and point data (vectors such as forces and velocities, or scalars).
Each write appends its grid in
place of the closing tags and writes them again (one short write at the end of the file; the
frames already written are never rewritten), so the file is valid (ParaView opens it) even if a
run stops early. Written by rank 0 only (the membrane is replicated on every rank).
:func:`read_membrane` reads such a file back (times, positions, point data) for the analyses.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

__all__ = ["MembraneWriter", "MembraneHistory", "read_membrane"]

_HEADER = ('<?xml version="1.0"?>\n<Xdmf Version="3.0"><Domain>'
           '<Grid Name="membrane" GridType="Collection" CollectionType="Temporal">')
_FOOTER = "</Grid></Domain></Xdmf>\n"


class MembraneWriter:
    """Write membrane positions (and point data) at chosen times.

    cells: (m, 2) segments (XDMF "Polyline", the 2D ring: :meth:`ring_cells`) or (m, 3) triangles
        (XDMF "Triangle", a 3D membrane such as :func:`rbc_fem.membrane.sphere.sphere_mesh`'s), node
        indices into the rows of every ``X`` written.
    """

    def __init__(self, path: str | Path, cells: np.ndarray, comm=None):
        self.path = Path(path)
        self.h5path = self.path.with_suffix(".h5")
        c = np.asarray(cells)
        if (c.ndim != 2 or c.shape[1] not in (2, 3) or c.shape[0] == 0
                or not np.issubdtype(c.dtype, np.integer) or c.min() < 0):
            raise ValueError(f"MembraneWriter: cells of shape {c.shape}, dtype {c.dtype}: accepted a "
                             "non-empty (m, 2) (segments) or (m, 3) (triangles) array of node "
                             "indices >= 0")
        self.cells = c.astype(np.int64)
        self.rank = 0 if comm is None else comm.rank
        self.steps: list[tuple[float, int, int, list[str]]] = []
        if self.rank == 0:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            with h5py.File(self.h5path, "w") as h5:
                h5["cells"] = self.cells

    def write(self, t: float, X: np.ndarray, **point_data: np.ndarray) -> None:
        """Append the frame at time ``t``: positions ``X`` (n, 2) or (n, 3) and point data, each
        (n, d) (a vector) or (n,) (a scalar)."""
        if self.rank != 0:
            return
        k = len(self.steps)
        X = np.asarray(X, dtype=float)
        if X.ndim != 2 or X.shape[1] not in (2, 3) or X.shape[0] <= self.cells.max():
            raise ValueError(f"MembraneWriter.write: X of shape {X.shape}: accepted (n, 2) or (n, 3) "
                             f"with n > {self.cells.max()} (the largest node index of the cells)")
        for name, v in point_data.items():
            shape = np.shape(v)
            if not (shape[:1] == (X.shape[0],) and len(shape) in (1, 2)):
                raise ValueError(f"MembraneWriter.write: point data {name!r} of shape {shape}: "
                                 f"accepted ({X.shape[0]},) (a scalar) or ({X.shape[0]}, d) (a vector)")
        with h5py.File(self.h5path, "a") as h5:
            h5[f"X/{k}"] = X
            for name, v in point_data.items():
                h5[f"{name}/{k}"] = np.asarray(v, dtype=float)
        self.steps.append((t, k, X.shape[0], list(point_data)))
        grid = self._grid_xml(t, k, X.shape[0], {nm: np.shape(v) for nm, v in point_data.items()},
                              X.shape[1])
        if k == 0:  # a new file, whole (written to a temporary file, then renamed)
            tmp = self.path.with_suffix(".xdmf.tmp")
            tmp.write_text(_HEADER + grid + _FOOTER)
            tmp.replace(self.path)
        else:  # the new grid over the closing tags, and the closing tags after it
            footer = _FOOTER.encode()
            with open(self.path, "r+b") as f:
                f.seek(-len(footer), 2)
                f.write(("\n" + grid).encode() + footer)

    def _grid_xml(self, t: float, k: int, n: int, shapes: dict[str, tuple], gdim: int) -> str:
        h5 = self.h5path.name
        ncell, nv = self.cells.shape
        topo = {2: "Polyline", 3: "Triangle"}[nv]
        extra = ' NodesPerElement="2"' if nv == 2 else ""
        attrs = "".join(
            f'<Attribute Name="{nm}" AttributeType="{"Vector" if len(sh) == 2 else "Scalar"}" Center="Node">'
            f'<DataItem Dimensions="{" ".join(map(str, sh))}" Format="HDF" NumberType="Float" Precision="8">{h5}:/{nm}/{k}</DataItem>'
            f"</Attribute>" for nm, sh in shapes.items())
        return (f'<Grid Name="membrane_{k}" GridType="Uniform"><Time Value="{t!r}"/>'
                f'<Topology TopologyType="{topo}" NumberOfElements="{ncell}"{extra}>'
                f'<DataItem Dimensions="{ncell} {nv}" Format="HDF" NumberType="Int" Precision="8">{h5}:/cells</DataItem></Topology>'
                f'<Geometry GeometryType="{"XY" if gdim == 2 else "XYZ"}">'
                f'<DataItem Dimensions="{n} {gdim}" Format="HDF" NumberType="Float" Precision="8">{h5}:/X/{k}</DataItem></Geometry>'
                f"{attrs}</Grid>")

    @staticmethod
    def ring_cells(n: int) -> np.ndarray:
        """Segments (i, i+1) of a closed 2D ring of n particles."""
        i = np.arange(n)
        return np.stack([i, (i + 1) % n], axis=1)


@dataclass(frozen=True)
class MembraneHistory:
    """The frames of a membrane XDMF file: times t (T,) in s, positions X (T, N, d) in m, and the
    point data by name (T, N, d) (``force`` in N, ``velocity`` in m/s as the simulation writes
    them)."""

    t: np.ndarray
    X: np.ndarray
    data: dict = field(default_factory=dict)


def read_membrane(path: str | Path, names: tuple[str, ...] = ()) -> MembraneHistory:
    """Read the frames written by :class:`MembraneWriter` to ``path`` (the ``.xdmf`` file or its
    ``.h5``), with the point data ``names``. The times come from the XDMF file, the arrays from the
    HDF5 file; a frame whose grid the XDMF file does not list yet (a run stopped between the two
    writes) is left out."""
    path = Path(path)
    xdmf, h5path = path.with_suffix(".xdmf"), path.with_suffix(".h5")
    for p in (xdmf, h5path):
        if not p.is_file():
            raise FileNotFoundError(f"{p}: no such file (a membrane XDMF output is membrane.xdmf + membrane.h5)")
    t = np.array([float(v) for v in re.findall(r'<Time Value="([^"]+)"/>', xdmf.read_text())])
    with h5py.File(h5path, "r") as h5:
        missing = [nm for nm in names if nm not in h5]
        if missing:
            raise KeyError(f"{h5path}: no point data {missing}; it holds "
                           f"{sorted(k for k in h5 if k not in ('X', 'cells'))}")
        X = np.array([h5[f"X/{k}"][()] for k in range(t.size)])
        data = {nm: np.array([h5[f"{nm}/{k}"][()] for k in range(t.size)]) for nm in names}
    return MembraneHistory(t, X, data)
