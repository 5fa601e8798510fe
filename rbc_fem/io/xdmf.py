"""XDMF/HDF5 time series of the fluid fields for ParaView.

Velocity lives on T_h and pressure on T_2h, so they go to two files, ``velocity.xdmf`` and
``pressure.xdmf`` (each with its ``.h5``), each a temporal collection ParaView opens directly.
Each frame is appended with the files opened and closed again, so that a run that is killed
leaves both readable up to its last frame (an HDF5 file held open is not, after a SIGKILL).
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
        self._paths = (str(self.folder / "velocity.xdmf"), str(self.folder / "pressure.xdmf"))
        for path, msh in zip(self._paths, (system.domain.fine, system.domain.coarse)):
            with dolfinx.io.XDMFFile(system.comm, path, "w") as f:
                f.write_mesh(msh)
        self.times: list[float] = []

    def write(self, t: float, u: PETSc.Vec, p: PETSc.Vec) -> None:
        for path, field in zip(self._paths, (self.sys.to_function(u), self.sys.pressure_function(p))):
            with dolfinx.io.XDMFFile(self.sys.comm, path, "a") as f:
                f.write_function(field, t)
        self.times.append(t)

    def close(self) -> None:
        """Nothing is held open (kept for the context-manager use)."""

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
