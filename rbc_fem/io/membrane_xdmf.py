"""The membrane as its own moving mesh: an XDMF temporal collection with one geometry per step.

DOLFINx's XDMFFile writes one mesh per file; a membrane moves every step, so this writer produces
the XDMF XML itself: each time is a grid with its own geometry (HDF5 dataset ``/X/<k>``), the
fixed connectivity (polyline segments in 2D, triangles in 3D) and point data (forces, velocities).
Each write appends its grid in
place of the closing tags and writes them again (one short write at the end of the file; the
frames already written are never rewritten), so the file is valid (ParaView opens it) even if a
run stops early. Written by rank 0 only (the membrane is replicated on every rank).
"""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np

__all__ = ["MembraneWriter"]

_HEADER = ('<?xml version="1.0"?>\n<Xdmf Version="3.0"><Domain>'
           '<Grid Name="membrane" GridType="Collection" CollectionType="Temporal">')
_FOOTER = "</Grid></Domain></Xdmf>\n"


class MembraneWriter:
    """Write membrane positions (and point data) at chosen times."""

    def __init__(self, path: str | Path, cells: np.ndarray, comm=None):
        self.path = Path(path)
        self.h5path = self.path.with_suffix(".h5")
        self.cells = np.asarray(cells, dtype=np.int64)
        self.rank = 0 if comm is None else comm.rank
        self.steps: list[tuple[float, int, int, list[str]]] = []
        if self.rank == 0:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            with h5py.File(self.h5path, "w") as h5:
                h5["cells"] = self.cells

    def write(self, t: float, X: np.ndarray, **point_data: np.ndarray) -> None:
        if self.rank != 0:
            return
        k = len(self.steps)
        X = np.asarray(X, dtype=float)
        with h5py.File(self.h5path, "a") as h5:
            h5[f"X/{k}"] = X
            for name, v in point_data.items():
                h5[f"{name}/{k}"] = np.asarray(v, dtype=float)
        self.steps.append((t, k, X.shape[0], list(point_data)))
        grid = self._grid_xml(t, k, X.shape[0], list(point_data), X.shape[1])
        if k == 0:  # a new file, whole (written to a temporary file, then renamed)
            tmp = self.path.with_suffix(".xdmf.tmp")
            tmp.write_text(_HEADER + grid + _FOOTER)
            tmp.replace(self.path)
        else:  # the new grid over the closing tags, and the closing tags after it
            footer = _FOOTER.encode()
            with open(self.path, "r+b") as f:
                f.seek(-len(footer), 2)
                f.write(("\n" + grid).encode() + footer)

    def _grid_xml(self, t: float, k: int, n: int, names: list[str], gdim: int) -> str:
        h5 = self.h5path.name
        ncell, nv = self.cells.shape
        topo = {2: "Polyline", 3: "Triangle"}[nv]
        extra = ' NodesPerElement="2"' if nv == 2 else ""
        attrs = "".join(
            f'<Attribute Name="{nm}" AttributeType="Vector" Center="Node">'
            f'<DataItem Dimensions="{n} {gdim}" Format="HDF" NumberType="Float" Precision="8">{h5}:/{nm}/{k}</DataItem>'
            f"</Attribute>" for nm in names)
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
