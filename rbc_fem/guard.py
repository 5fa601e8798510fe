"""The run-time guard: stop a run that is going wrong, say why, keep what was written.

Checked every ``guard.every`` steps (:meth:`Guard.check`), in this order:

1. non-finite values in the fluid velocity or the membrane positions;
2. a membrane node beyond a wall (every axis that is not periodic) — the IB kernel would lose force;
3. membrane CFL: a node moving more than one mesh cell h in a step (the kernel weights of the
   step no longer describe where it is);
4. membrane energy above ``guard.energy_growth`` × max(E(0), the model's ``energy_scale()``, the
   energy of a 1 % uniform stretch: a floor for cells that start at rest);
5. fluid speed above sqrt(``energy_growth``) × the reference speed (the imposed speed, or the
   initial largest speed) — kinetic-energy growth by that factor;
6. the drift of each invariant the cell model names (``guard_invariants``: area and perimeter of
   the ring, volume and global area of a 3D cell, by default §4.2.2's ±0.4 % and ±0.7 %) beyond its
   ``[guard]`` tolerance;
7. a triangulated (3D) membrane: inverted triangles — a triangle whose normal turns by more than
   90° against an edge neighbour's (:func:`inverted_triangles`; measured against the neighbours,
   not the rest orientation, so neither a tumbling turn nor tank-treading trips it) — and the
   largest element-area change beyond ``local_area_tolerance`` ("auto": §4.2.2's figure for the
   mesh, :func:`local_area_bound`);

and a solver failing inside the step (the semi-implicit GMRES diverging) is turned into a stop
('solver') the same way. The references (invariants, energy, speed) are part of the checkpoint, so
a restarted run is measured against the run's start. A run with the guard off gets checks 1, 4, 5
once at its end (:meth:`Guard.final_check`), so a blow-up is never reported as a success.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from ._dolfinx import MPI
from .units import UM

__all__ = ["Guard", "GuardStop", "local_area_bound", "triangle_neighbours", "inverted_triangles"]

#: §4.2.2: the largest element-area change seen in shear up to Ca = 2.8, by sphere-mesh nodes
#: (levels 2, 3, 4: 1 %, 2 %, 5 %; level 1, not in the text, is given level 2's)
_LOCAL_AREA_BOUNDS = ((194, 0.01), (770, 0.02), (3074, 0.05))


def local_area_bound(n_nodes: int) -> float:
    """``guard.local_area_tolerance = "auto"``: §4.2.2's largest local-area change for a membrane
    of ``n_nodes`` nodes: the figure of the finest sphere level whose node count it reaches (1 %
    below 770 nodes)."""
    bound = _LOCAL_AREA_BOUNDS[0][1]
    for n, b in _LOCAL_AREA_BOUNDS:
        if n_nodes >= n:
            bound = b
    return bound


def triangle_neighbours(triangles: np.ndarray) -> np.ndarray:
    """(m, 3) the triangle across each edge (opposite to vertex 0, 1, 2) of a closed triangulation
    (every edge shared by two triangles; ValueError otherwise)."""
    T = np.asarray(triangles)
    m = T.shape[0]
    e = np.stack([T[:, [1, 2]], T[:, [2, 0]], T[:, [0, 1]]], axis=1).reshape(-1, 2)
    key = np.sort(e, axis=1)
    _, inv, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    if np.any(counts != 2):
        raise ValueError("triangle_neighbours: the triangulation is not closed (an edge is not shared by "
                         "exactly two triangles)")
    order = np.argsort(inv.ravel(), kind="stable")
    a, b = order[0::2], order[1::2]
    nb = np.empty(3 * m, dtype=np.int64)
    nb[a], nb[b] = b // 3, a // 3
    return nb.reshape(m, 3)


def inverted_triangles(X: np.ndarray, triangles: np.ndarray, neighbours: np.ndarray) -> np.ndarray:
    """Indices of the triangles whose normal n_i has n_i · n_j < 0 with an edge neighbour j: the
    surface folds by more than 90° across that edge (a triangle turned over, or a node pushed
    through the surface; the rest shapes' sharpest folds are 63°, 38°, 18° at levels 1, 2, 3)."""
    P = X[triangles]
    n = np.cross(P[:, 1] - P[:, 0], P[:, 2] - P[:, 0])
    return np.flatnonzero((np.einsum("ij,ikj->ik", n, n[neighbours]) < 0).any(axis=1))


@dataclass
class GuardStop:
    step: int
    t: float
    check: str
    message: str
    suggested_dt: float

    def as_dict(self) -> dict:
        return asdict(self)


class Guard:
    """The checks of the module docstring on a :class:`~rbc_fem.simulation.Simulation`.

    ``every_step``: check (and keep the last good state) every ``guard.every`` steps; False: only
    :meth:`final_check` (``guard.enabled = false``).
    """

    def __init__(self, sim, options: dict, every_step: bool = True):
        self.sim, self.opt, self.every_step = sim, options, every_step
        self.comm = sim.comm
        self._good = sim.state() if every_step else None
        self._good_step = sim.n
        self.walled = [a for a in range(sim.domain.gdim) if a not in sim.conditions.periodic]
        m = sim.membrane
        self.estimate = None
        self.invariants0: dict[str, float] = {}
        self.energy_ref = 0.0
        self.areas0 = self.neighbours = None
        if m is not None:
            X0 = sim.cell.X
            self.invariants0 = m.invariants(X0)
            if m.cells.shape[1] == 3:  # a triangulated membrane: local areas and inverted triangles
                self.areas0 = self._areas(X0)
                self.neighbours = triangle_neighbours(m.cells)
                tol = options.get("local_area_tolerance", "auto")
                self.local_area_tolerance = local_area_bound(m.n_nodes) if tol == "auto" else float(tol)
            self.energy_ref = max(m.energy(X0), m.energy_scale())
            if sim.scene["cell"]["coupling"] == "explicit":
                from .ib.stability import explicit_dt_estimate, membrane_stiffness

                fp = sim.fluid_params
                self.estimate = explicit_dt_estimate(membrane_stiffness(m, X0), sim.domain.h, fp.rho, fp.mu,
                                                     sim.domain.gdim)
        self.speed_ref = max(sim.flow.speed, sim.max_speed())

    # -- state: the references survive a restart -------------------------------------------------
    def state(self) -> dict[str, np.ndarray]:
        s = {"guard_energy_ref": np.array(self.energy_ref), "guard_speed_ref": np.array(self.speed_ref)}
        s.update({f"guard_ref_{k}": np.array(v) for k, v in self.invariants0.items()})
        if self.areas0 is not None:
            s["guard_local_areas"] = self.areas0.copy()
        return s

    def set_state(self, s: dict[str, np.ndarray]) -> None:
        """Take the references of the run that wrote a checkpoint (keys absent in older ones are kept)."""
        if "guard_energy_ref" in s:
            self.energy_ref = float(s["guard_energy_ref"])
            self.speed_ref = float(s["guard_speed_ref"])
        for k in self.invariants0:
            if f"guard_ref_{k}" in s:
                self.invariants0[k] = float(s[f"guard_ref_{k}"])
        if self.areas0 is not None and "guard_local_areas" in s:
            self.areas0 = np.array(s["guard_local_areas"], dtype=float)

    # -------------------------------------------------------------------------------------------
    def _fail(self, check: str, what: str) -> GuardStop:
        sim = self.sim
        dt = sim.dt
        drift = sim.cell is not None and (check in sim.cell_model.guard_invariants or check == "local_area")
        if drift and self.estimate is not None and dt <= self.estimate:
            # measured (benchmarks/stable_dt.py --3d): the 3D cell's volume drift under the explicit
            # coupling grows with time at the same rate at every Δt below the limit
            cause = (f"likely cause: the cell's conservation drifting with time at a stable dt = {dt:.3g} s (<= the "
                     f"estimated stable dt {self.estimate:.3g} s), which a smaller dt does not cure")
            suggested = dt
            hint = ("; suggested: a finer lattice (domain.h_um) or membrane (cell.level), cell.coupling = "
                    f"'semi-implicit', or a wider [guard] bound if the drift is acceptable (dt unchanged: {dt:.3g} s)")
        elif sim.cell is not None and self.estimate is not None and dt > self.estimate:
            cause = (f"likely cause: the explicit immersed-boundary stiffness limit — dt = {dt:.3g} s exceeds the "
                     f"estimated stable dt = {self.estimate:.3g} s (ib.stability.explicit_dt_estimate)")
            suggested = 0.8 * self.estimate
            hint = f"; suggested dt = {suggested:.3g} s, or cell.coupling = 'semi-implicit'"
        elif sim.cell is not None and sim.scene["cell"]["coupling"] == "explicit":
            cause = "likely cause: dt too large for the explicit coupling in this flow"
            suggested = dt / 4
            hint = f"; suggested dt = {suggested:.3g} s, or cell.coupling = 'semi-implicit'"
        else:
            cause = "likely cause: dt too large for the membrane's deformation rate (or an unresolved cell)"
            suggested = dt / 4
            hint = f"; suggested dt = {suggested:.3g} s (or a finer mesh)"
        return GuardStop(sim.n, sim.t, check, f"{what}; {cause}{hint}", suggested)

    def _finite(self) -> GuardStop | None:
        sim = self.sim
        finite = self.comm.allreduce(bool(np.all(np.isfinite(sim.fluid.u.getArray(readonly=True)))), op=MPI.LAND)
        if sim.cell is not None:
            finite = finite and bool(np.all(np.isfinite(sim.cell.X)))
        if not finite:
            return self._fail("non-finite", "non-finite values (NaN or Inf) in the velocity or the membrane")
        return None

    def _energy(self) -> GuardStop | None:
        sim = self.sim
        if sim.cell is not None:
            E = sim.membrane.energy(sim.cell.X)
            if E > self.opt["energy_growth"] * self.energy_ref:
                return self._fail("energy", f"membrane energy grew to {E / self.energy_ref:.3g} × its reference "
                                            f"(bound {self.opt['energy_growth']:g})")
        speed = sim.max_speed()
        if self.speed_ref > 0 and speed > np.sqrt(self.opt["energy_growth"]) * self.speed_ref:
            return self._fail("energy", f"fluid speed {speed:.3g} m/s is {speed / self.speed_ref:.3g} × the reference "
                                        f"(kinetic energy × {(speed / self.speed_ref) ** 2:.3g}, bound "
                                        f"{self.opt['energy_growth']:g})")
        return None

    def _walls(self, X) -> GuardStop | None:
        lo, hi = self.sim.domain.lower, self.sim.domain.upper
        for a in self.walled:
            if X[:, a].min() <= lo[a] or X[:, a].max() >= hi[a]:
                ax = "xyz"[a]
                return self._fail("wall", f"a membrane particle crossed a wall ({ax} range of the membrane "
                                          f"[{X[:, a].min() / UM:.4g}, {X[:, a].max() / UM:.4g}] µm, channel "
                                          f"[{lo[a] / UM:.4g}, {hi[a] / UM:.4g}] µm)")
        return None

    def _drift(self, X) -> GuardStop | None:
        inv = self.sim.membrane.invariants(X)
        for name, key in self.sim.cell_model.guard_invariants.items():
            d = inv[name] / self.invariants0[name] - 1
            if abs(d) > self.opt[key]:
                return self._fail(name, f"{name} drift {d:+.3%} beyond ±{self.opt[key]:.3%}")
        return None

    def _areas(self, X) -> np.ndarray:
        P = X[self.sim.membrane.cells]
        return 0.5 * np.linalg.norm(np.cross(P[:, 1] - P[:, 0], P[:, 2] - P[:, 0]), axis=1)

    def _surface(self, X) -> GuardStop | None:
        """Check 7: the local areas and inverted triangles of a triangulated membrane."""
        if self.areas0 is None:
            return None
        flipped = inverted_triangles(X, self.sim.membrane.cells, self.neighbours)
        if flipped.size:
            return self._fail("inverted", f"{flipped.size} inverted triangle(s) (the membrane folds by more than 90° "
                                          f"against an edge neighbour; first: triangle {int(flipped[0])})")
        change = np.abs(self._areas(X) / self.areas0 - 1.0)
        i = int(np.argmax(change))
        if change[i] > self.local_area_tolerance:
            return self._fail("local_area", f"local area change {change[i]:.3%} (triangle {i}) beyond "
                                            f"±{self.local_area_tolerance:.3%}")
        return None

    def check(self) -> GuardStop | None:
        sim = self.sim
        if sim.n % self.opt["every"]:
            return None
        stop = self._finite()
        cell = sim.cell
        if stop is None and cell is not None:
            stop = self._walls(cell.X)
            if stop is None:
                step = float(np.abs(cell.U).max()) * sim.dt
                if step > sim.domain.h:
                    stop = self._fail("cfl", f"membrane CFL violated: a particle moved {step / sim.domain.h:.3g} "
                                             "mesh cells in one step (max |U| dt / h > 1)")
        stop = stop or self._energy()
        if stop is None and cell is not None:
            stop = self._drift(cell.X) or self._surface(cell.X)
        if stop is None:
            self._good = sim.state()
            self._good_step = sim.n
        return stop

    def final_check(self) -> GuardStop | None:
        """Non-finite values and blow-up (energy, speed) at the end of a run without the guard."""
        return self._finite() or self._energy()

    def solver_failure(self, error: Exception) -> GuardStop:
        """A stop for a solver that failed inside the step (its message kept)."""
        return self._fail("solver", f"a solver failed in step {self.sim.n + 1}: {error}")

    def restore_last_good(self) -> bool:
        """Put the last state that passed the checks back into the simulation (False: none kept)."""
        if self._good is None:
            return False
        self.sim.set_state(self._good)
        return True
