"""A run's memory, estimated from its unknown counts before anything is built, and the limit it must fit.

The peak resident memory of a run is dominated by the fluid step's factorisations and transform
solvers, which grow with the velocity unknowns n_u (2D/3D, the Lie splitting or the monolithic
saddle point), plus the fictitious domain's saddle system (its points) and, under the semi-implicit
coupling's direct solve, the held dense block of the saddle inverse on the membrane's footprint.
:func:`estimate_memory` adds a power law per (dimension, fluid step) fitted to measured peaks
(``docs/memory.md``: the runs, the fit and its error) to the interpreter's own share per rank.
:func:`check_memory` refuses (a :class:`ResourceError`, exit status 2 from the CLI) a run whose
estimate exceeds the limit: ``--max-memory`` / ``RBC_FEM_MAX_MEMORY`` (``8G``, ``512M``; ``0`` turns the
check off), else the memory available on rank 0's node (``MemAvailable`` of ``/proc/meminfo``).
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

from .scene import Scene, SceneError

__all__ = ["ResourceError", "UnknownCounts", "MemoryEstimate", "count_unknowns", "estimate_memory",
           "available_memory_mib", "parse_size_mib", "memory_limit_mib", "check_memory", "CALIBRATION"]

#: MiB per rank before any unknown: Python, DOLFINx, PETSc, MPI loaded (measured 161-163 MiB at 1 k unknowns)
BASE_MIB = 165.0

#: (dim, fluid step) -> (a MiB, p): the fluid's share a·(n_u / 1e5)^p of the peak, fitted to the
#: runs of docs/memory.md (serial, periodic lattices: the Lie step's transform solvers, the
#: monolithic step's Fourier Schur solver)
CALIBRATION: dict[tuple[int, str], tuple[float, float]] = {
    (2, "lie"): (94.9, 1.117),
    (2, "monolithic"): (223.3, 1.086),
    (3, "lie"): (203.7, 1.092),
    (3, "monolithic"): (358.1, 1.022),
}
#: the Lie step's DLM saddle systems (one per velocity component, factored): dim -> (a MiB, p) on
#: m = (scalar velocity unknowns + DLM points) / 1e5; measured in 2D +19 and +65 MiB at 26 k and
#: 103 k velocity unknowns, in 3D +324 MiB at 101 k (exponent 4/3: nested dissection's fill in 3D)
DLM_LIE: dict[int, tuple[float, float]] = {2: (140.0, 1.0), 3: (1232.0, 4.0 / 3.0)}
#: the monolithic step's sparse (MUMPS) factorisation of the saddle point, taken instead of or beside
#: the Fourier solver with obstacles, the direct semi-implicit solve, or several ranks off the lattice solvers domain:
#: dim -> (a MiB, p) on n_u / 1e5; measured in 2D +58 to +81 MiB at 26 k, +206 to +238 MiB at 103 k,
#: in 3D +3390 MiB at 101 k (a ball in the 8 µm box; exponent 4/3 assumed)
SADDLE_FACTOR: dict[int, tuple[float, float]] = {2: (230.0, 1.0), 3: (3330.0, 4.0 / 3.0)}
#: the estimate is the fit times this margin (the fits' largest under-estimate was 17 %)
MARGIN = 1.25
#: the membrane's kernel footprint: Peskin's 4-point kernel spans 4h, the direct block adds
#: ``cell.block_margin`` lattice spacings on each side
KERNEL_WIDTH = 4.0


class ResourceError(SceneError):
    """A run too large for the memory it may use; the message gives the estimate and the limit."""


@dataclass(frozen=True)
class UnknownCounts:
    """What sets a run's memory, counted from the scene alone."""

    dim: int                 # 2 or 3
    velocity: int            # velocity unknowns, periodic seams reduced, wall nodes included
    pressure: int            # pressure unknowns on T_2h
    fluid_step: str          # "lie" or "monolithic" (numerics.fluid_step, "auto" resolved)
    dlm_points: int          # the obstacles' constraint points (nodes inside, points on the surface)
    membrane_dofs: int       # the membrane's unknowns (nodes × dim)
    footprint_dofs: int      # velocity unknowns under the membrane's kernels (the direct solve's block)
    saddle_factor: bool      # the monolithic step factors its saddle point (obstacles, direct solve, ranks > 1 off lattices)
    ranks: int = 1           # MPI ranks sharing the unknowns
    ranks_on_node: int = 1   # of them on rank 0's node (whose memory is the limit)
    table_entries: int = 0   # the 3D tabulated mobility's far tables (entries, every rank)


@dataclass(frozen=True)
class MemoryEstimate:
    """The estimated peak of the run on rank 0's node, its parts, and the limit checked against."""

    counts: UnknownCounts
    parts_mib: dict[str, float] = field(default_factory=dict)
    limit_mib: float | None = None
    limit_source: str = ""

    @property
    def total_mib(self) -> float:
        return sum(self.parts_mib.values())

    def describe(self) -> str:
        c = self.counts
        parts = ", ".join(f"{k} {v:.0f}" for k, v in self.parts_mib.items() if v >= 0.5)
        limit = f" of {_gib(self.limit_mib)} ({self.limit_source})" if self.limit_mib else ""
        return (f"{_gib(self.total_mib)}{limit}: {c.velocity} velocity, {c.pressure} pressure unknowns, "
                f"{c.dim}D {c.fluid_step} step" + (f", {c.dlm_points} DLM points" if c.dlm_points else "")
                + (f", {c.membrane_dofs} membrane dofs" if c.membrane_dofs else "")
                + f", {c.ranks_on_node} of {c.ranks} rank(s) on this node ({parts} MiB)")


def _gib(mib: float) -> str:
    return f"{mib / 1024:.2f} GiB" if mib >= 1024 else f"{mib:.0f} MiB"


def count_unknowns(scene: Scene, ranks: int = 1, ranks_on_node: int = 1) -> UnknownCounts:
    """The unknown counts of ``scene`` on the lattice of ``[domain]`` (periodic along x, and z in
    3D; walls at y = 0, W), without building it: velocity d·n_x·(n_y + 1)·n_z, pressure the same on
    T_2h (as ``summary.json``'s ``velocity_unknowns`` / ``pressure_unknowns``); in a duct
    (``domain.geometry = "duct"``: walls normal to x and y, periodic along z) 3·(n_x + 1)(n_y + 1)·n_z."""
    from .domain.lattice import cells_per_axis
    from .effects import plan_effects

    d = scene["domain"]
    h = d["h_um"]
    if d["kind"] == "mesh":  # a user's mesh: as a lattice with as many cells
        from .domain.user_mesh import lattice_equivalent

        coarse = lattice_equivalent(d)
    else:
        coarse = cells_per_axis(d["size_um"], h)
    dim = len(coarse)
    fine = [2 * m for m in coarse]

    walled = (0, 1) if d.get("geometry") == "duct" else (1,)

    def nodes(cells):
        n = 1
        for a, m in enumerate(cells):
            n *= m + 1 if a in walled else m  # walls: both ends; periodic: one
        return n

    effects = plan_effects(scene)
    step = "monolithic" if effects["monolithic"].on else "lie"
    points = 0.0
    for o in scene["obstacles"]:  # nodes inside ω and points on ∂ω spaced h (rbc_fem.fluid.dlm)
        kind, r = o.get("kind", "disc"), (o.get("radius_um") or 0.0) / h
        if kind == "disc":
            points += math.pi * r**2 + 2 * math.pi * r
        elif kind == "ball":
            points += 4 / 3 * math.pi * r**3 + 4 * math.pi * r**2
        elif kind == "cylinder":  # through the domain along its axis
            axis = o.get("axis")
            points += (math.pi * r**2 + 2 * math.pi * r) * fine[2 if axis is None else axis]
        else:  # a blockage such as the constriction (4.4): taken as half the domain's nodes
            points += 0.5 * math.prod(m + 1 for m in fine)
    membrane = footprint = tables = 0
    direct = False
    c = scene["cell"]
    if c is not None:
        from .cells import cell_model

        n_nodes, radius = cell_model(c["model"]).size(c)
        membrane = dim * n_nodes
        direct = c.get("coupling") == "semi-implicit" and c.get("implicit_solve") == "direct" and dim == 2
        if direct:
            # the footprint: a band of KERNEL_WIDTH + 2 margins around the membrane (a ring of R0)
            R0 = radius / h
            width = KERNEL_WIDTH + 2.0 * float(c.get("block_margin", 1.0))
            footprint = int(min(dim * 2 * math.pi * R0 * width, 1e18))
        elif dim == 3 and c.get("coupling") == "semi-implicit":
            # the tabulated mobility's far tables: d² fields, sources every 2 nodes across the cell
            # along each wall axis (rbc_fem.ib.mobility_table)
            tables = int(min(dim * dim * nodes(fine) * (radius / h + 2) ** len(walled), 1e18))
    # several ranks: the lattice transforms in slabs (rbc_fem.fluid.lattice_mpi) where the serial
    # solvers apply (a lattice, periodic, lumped mass, no obstacles); elsewhere MUMPS factors
    lattice = d["kind"] != "mesh" and scene["flow"]["kind"] != "inflow" and scene["numerics"]["mass"] == "lumped"
    factor = step == "monolithic" and (bool(scene["obstacles"]) or direct or (ranks > 1 and not lattice))
    return UnknownCounts(dim, dim * nodes(fine), nodes(coarse), step, int(min(points, 1e18)), membrane, footprint,
                         factor, ranks, ranks_on_node, tables)


def estimate_memory(counts: UnknownCounts) -> MemoryEstimate:
    """The peak memory on rank 0's node: :data:`BASE_MIB` per rank there, and the node's share
    (ranks_on_node / ranks) of the fluid's fit (:data:`CALIBRATION`), the saddle factorisation
    (:data:`SADDLE_FACTOR`) or the Lie step's DLM systems, and the direct solve's block (8 bytes per
    entry, twice: the block and its LU factors), all times :data:`MARGIN`."""
    a, p = CALIBRATION[(counts.dim, counts.fluid_step)]
    share = counts.ranks_on_node / counts.ranks
    try:
        n = counts.velocity / 1e5
    except OverflowError:  # beyond floating point: a domain no machine holds
        n = math.inf
    fluid = a * n**p
    if counts.saddle_factor:
        fa, fp = SADDLE_FACTOR[counts.dim]
        factor = fa * n**fp
    elif counts.dlm_points:
        da, dp = DLM_LIE[counts.dim]
        factor = da * ((counts.velocity / counts.dim + counts.dlm_points) / 1e5) ** dp
    else:
        factor = 0.0
    block = 2 * 8.0 * counts.footprint_dofs**2 / 2**20
    # the Krylov route's dense matrices on the membrane dofs (M_lag, M_lag K, the inverse; every rank)
    dense = 3 * 8.0 * counts.membrane_dofs**2 / 2**20 if counts.dim == 3 or counts.footprint_dofs == 0 else 0.0
    tables = 8.0 * counts.table_entries / 2**20
    parts = {"interpreter": BASE_MIB * counts.ranks_on_node, "fluid": MARGIN * share * fluid,
             "factorisations": MARGIN * share * factor,
             "membrane": MARGIN * (share * block + counts.ranks_on_node * (dense + tables))}
    return MemoryEstimate(counts, parts)


def available_memory_mib(meminfo: Path = Path("/proc/meminfo")) -> float | None:
    """``MemAvailable`` of this machine in MiB (None where there is no /proc/meminfo)."""
    try:
        text = meminfo.read_text()
    except OSError:
        return None
    m = re.search(r"^MemAvailable:\s+(\d+)\s*kB", text, re.MULTILINE)
    return int(m.group(1)) / 1024.0 if m else None


_UNITS = {"": 1.0, "k": 1 / 1024, "m": 1.0, "g": 1024.0, "t": 1024.0**2}


def parse_size_mib(text: str, where: str = "--max-memory") -> float:
    """``"8G"``, ``"8GiB"``, ``"512M"``, ``"2.5g"``, ``"1T"`` or a number of MiB, as MiB (0: no limit)."""
    m = re.fullmatch(r"\s*([0-9]*\.?[0-9]+(?:[eE][+-]?[0-9]+)?)\s*([kKmMgGtT]?)(?:i?[bB])?\s*", str(text))
    value = float(m.group(1)) if m else math.nan
    if not (m and math.isfinite(value) and value >= 0):
        raise ResourceError(f"{where} = {text!r} is not accepted; accepted: a size such as 8G, 512M, 2.5GiB, "
                            "or a number of MiB; 0 turns the memory check off")
    return value * _UNITS[m.group(2).lower()]


def memory_limit_mib(max_memory: str | None = None) -> tuple[float | None, str]:
    """(limit in MiB or None for no check, where it came from): ``max_memory`` (the CLI's
    ``--max-memory``), else ``RBC_FEM_MAX_MEMORY``, else MemAvailable."""
    for text, where in ((max_memory, "--max-memory"), (os.environ.get("RBC_FEM_MAX_MEMORY"), "RBC_FEM_MAX_MEMORY")):
        if text is not None and str(text).strip() != "":
            v = parse_size_mib(text, where)
            return (v or None), f"{where} = {text}"
    avail = available_memory_mib()
    return avail, "MemAvailable of this machine"


def check_memory(scene: Scene, comm, max_memory: str | None = None) -> MemoryEstimate | None:
    """The run's :class:`MemoryEstimate` against its limit; :class:`ResourceError` when it does not
    fit (the same on every rank: rank 0 decides). None when the check is off or no limit is known."""
    error = estimate = None
    on_node = 1
    if comm.size > 1:  # the ranks sharing rank 0's node (collective)
        from mpi4py import MPI

        node = comm.Split_type(MPI.COMM_TYPE_SHARED, key=comm.rank)
        on_node = node.size
        node.Free()
    if comm.rank == 0:
        limit, source = memory_limit_mib(max_memory)
        if limit is not None:
            estimate = estimate_memory(count_unknowns(scene, comm.size, on_node))
            estimate = MemoryEstimate(estimate.counts, estimate.parts_mib, limit, source)
            if estimate.total_mib > limit:
                error = (f"{scene.name}: the run needs about {estimate.describe()}; it does not fit. Accepted: a "
                         "coarser domain.h_um or a smaller domain.size_um, more machines (mpiexec across nodes), "
                         "or --max-memory SIZE (RBC_FEM_MAX_MEMORY) if the estimate is wrong for this machine "
                         "(0: no check; docs/memory.md)")
    error, estimate = comm.bcast((error, estimate), root=0)
    if error is not None:
        raise ResourceError(error)
    return estimate

