"""XDMF/HDF5 time series of the fluid fields for ParaView.

Velocity lives on T_h and pressure on T_2h, so they go to two files, ``velocity.xdmf`` and
``pressure.xdmf`` (each with its ``.h5``), each a temporal collection ParaView opens directly.
"""

from __future__ import annotations

from pathlib import Path

from .._dolfinx import PETSc, dolfinx

__all__ = ["FluidWriter"]


class FluidWriter:
    """Write (u, p) of a :class:`~rbc_fem.fluid.FluidSystem` at chosen times."""

    def __init__(self, system, folder: str | Path):
        self.sys = system
        self.folder = Path(folder)
        if system.comm.rank == 0:
            self.folder.mkdir(parents=True, exist_ok=True)
        system.comm.Barrier()
        comm = system.comm
        self._u = dolfinx.io.XDMFFile(comm, str(self.folder / "velocity.xdmf"), "w")
        self._p = dolfinx.io.XDMFFile(comm, str(self.folder / "pressure.xdmf"), "w")
        self._u.write_mesh(system.domain.fine)
        self._p.write_mesh(system.domain.coarse)
        self.times: list[float] = []

    def write(self, t: float, u: PETSc.Vec, p: PETSc.Vec) -> None:
        self._u.write_function(self.sys.to_function(u), t)
        self._p.write_function(self.sys.pressure_function(p), t)
        self.times.append(t)

    def close(self) -> None:
        self._u.close()
        self._p.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
