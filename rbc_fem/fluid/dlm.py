"""The constraint operator of the fictitious domain, §2.3.6 (2.79)-(2.82): points, C, multipliers, forces.

A blockage ω (:mod:`.obstacles`) is held at rest inside the box Ω by a multiplier λ on the points
of Λ_h = {Σ_i μ_i δ(x - x_i)}: the nodes of T_h deeper in ω than a margin (default h/2), completed
by selected points of ∂ω ∩ Ω (at most one per free node: every candidate at spacing h makes
C A⁻¹ Cᵀ nearly singular), never a point on ∂Ω; a point of ∂ω's row holds its P1 weights or, on the
lattice, the bi-/trilinear hat weights of its lattice cell (``boundary_weights``). The constraint matrix C (points × reduced scalar
velocity nodes: P1 weights, unit rows at nodes) is built once; (2.82) reads C u_c = 0 per
component, and the diffusion step (2.40) gains ⟨λ, v⟩ (the text after (2.82)), solved by
:mod:`.dlm_solvers`. First order in h; measured accuracy: ``docs/dlm.md``.

Forces: λ_i is the point force of the obstacles on the fluid at x_i (N in 3D, N/m per unit
thickness in 2D). Per obstacle k: ``force_on_fluid`` F_k = Σ_{i ∈ k} λ_i, ``torque_on_fluid``
T_k = Σ_{i ∈ k} (x_i - x_0k) × λ_i (N·m in 3D; in 2D N, a scalar, the z component), and
``hydrodynamic_force`` -F_k - ∫_{ω_k} f, the force of the fluid on the obstacle (the body force f
also acts on the fluid at rest in ω_k and is held by λ there; ∫_{ω_k} f is the nodal body-force
load summed over the nodes in ω_k), likewise the torque.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .._dolfinx import MPI, PETSc
from ..units import UM
from .linalg import matrix_from_triplets
from .obstacles import Obstacle, _positive
from .points import _ghosted_node_values, _locate, _reduced_node_index

__all__ = ["PointConstraints", "ObstacleForceHistory"]

AXES = "xyz"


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
        default by ``layout`` (h/2, as the dissertation suggests; h for ``"hat-inset"``).
    boundary_spacing:
        Spacing (m) of the points on ∂ω; default h. ``boundary_points=False`` uses nodes only.
    min_free_weight:
        A point of ∂ω is kept when at least this fraction of its P1 weight lies on free
        (non-Dirichlet) nodes: points on or next to ∂Ω are excluded (§2.3.6). In (0, 1].
    route:
        ``"saddle"`` or ``"uzawa"``: how the diffusion step solves for (u, λ) (:mod:`.dlm_solvers`).
    torque_about_um:
        Torque centre per obstacle (µm), a (d,) point for all or an (n_obstacles, d) array;
        default each obstacle's ``reference_point`` or the centre of the domain box.
    one_per_node:
        Select at most one point of ∂ω per free node of T_h (default True; False keeps every
        candidate, which is worse conditioned).
    layout:
        ``"dissertation"`` (default: P1 rows, margin h/2, no inset) or ``"hat-inset"`` (uniform
        lattices: ``boundary_weights="tensor"``, margin h, inset h/2; the steady cylinder's drag
        within 0.8 % of the body-fitted answer at D/h = 20 and 40 and the lift of the right sign at
        D/h = 40, against +4.5 % / +1.8 % and the wrong sign; but it over-corrects thin passages: the 2D
        constriction's flux +4.7 % against -4.3 % at h = 0.25 µm: ``docs/dlm.md``). Explicit ``margin``,
        ``boundary_weights``, ``boundary_inset`` override its values.
    boundary_weights:
        The row of a point of ∂ω: ``"p1"`` (the dissertation layout) the P1 basis values of its triangle or
        tetrahedron, u_h(x_i); ``"tensor"`` (uniform lattices only) the bi-/trilinear hat weights of
        its lattice square or cube, the immersed boundary method's linear kernel, symmetric under
        the lattice's reflections where the right-diagonal triangles are not. The P1 rows give a
        spurious lift (the cylinder of ``docs/dlm.md`` on the channel's mid-line: c_L = -0.16 at
        D/h = 20; with ``"tensor"`` 8e-5 at D/h = 40); measurements in ``docs/dlm.md``.
    boundary_inset:
        Move the points of ∂ω this far (m) into ω along -∇φ, in [0, h) (default by ``layout``):
        an effective-radius correction (``docs/dlm.md``: it lowers the drag; its effect on the
        lift is not monotone).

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
    BOUNDARY_WEIGHTS = ("p1", "tensor")
    #: the choices of Λ_h by name (margin and inset in units of h; explicit keywords override them):
    #: "dissertation" §2.3.6 as written (P1 rows, nodes deeper than h/2); "hat-inset" the lattice
    #: choice measured in docs/dlm.md (hat rows, nodes deeper than h, points of ∂ω h/2 inside ω)
    LAYOUTS = {"dissertation": {"boundary_weights": "p1", "margin": 0.5, "inset": 0.0},
               "hat-inset": {"boundary_weights": "tensor", "margin": 1.0, "inset": 0.5}}

    def __init__(self, system, obstacles, *, margin: float | None = None, boundary_spacing: float | None = None,
                 boundary_points: bool = True, min_free_weight: float = 0.5, route: str = "saddle",
                 torque_about_um=None, one_per_node: bool = True, layout: str = "dissertation",
                 boundary_weights: str | None = None, boundary_inset: float | None = None):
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
        if layout not in self.LAYOUTS:
            raise ValueError(f"layout = {layout!r}: accepted are {tuple(self.LAYOUTS)}")
        preset = self.LAYOUTS[layout]
        margin = preset["margin"] * h if margin is None else margin
        boundary_weights = preset["boundary_weights"] if boundary_weights is None else boundary_weights
        boundary_inset = preset["inset"] * h if boundary_inset is None else boundary_inset
        self.layout = layout
        self.margin = _positive(margin, "margin")
        self.spacing = h if boundary_spacing is None else _positive(boundary_spacing, "boundary_spacing")
        try:
            mfw = float(min_free_weight)
        except (TypeError, ValueError):
            mfw = float("nan")
        if not (0.0 < mfw <= 1.0):
            raise ValueError(f"min_free_weight = {min_free_weight!r}: accepted values are in (0, 1]")
        if route not in self.ROUTES:
            raise ValueError(f"route = {route!r}: accepted are {self.ROUTES}")
        if boundary_weights not in self.BOUNDARY_WEIGHTS:
            raise ValueError(f"boundary_weights = {boundary_weights!r}: accepted are {self.BOUNDARY_WEIGHTS}")
        if boundary_weights == "tensor" and getattr(system.domain, "lattice", None) is None:
            raise ValueError("boundary_weights = 'tensor' needs a uniform lattice (rbc_fem.domain.rectangle / box); "
                             f"the domain is {system.domain.kind!r}: use 'p1'")
        try:
            inset = float(boundary_inset)
        except (TypeError, ValueError):
            inset = float("nan")
        if not (np.isfinite(inset) and 0.0 <= inset < h):
            raise ValueError(f"boundary_inset = {boundary_inset!r} m: accepted values are in [0, h) = [0, {h:.3g})")
        self.boundary_weights, self.inset = boundary_weights, inset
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
        if self.inset > 0.0 and len(Xb):
            Xb = self._inset(Xb, idb)
        self.n_boundary_candidates = len(Xb)
        mine, dofs, lam, found = _locate(s, Xb)
        self.n_unlocated = int((~found).sum())
        red = _reduced_node_index(s)
        free_vec = s.new_velocity()
        free_vec.array[:] = s.free_mask.astype(float)
        free_full = _ghosted_node_values(s, free_vec)[:, 0] > 0.5
        held = s.new_velocity()
        ha = held.array.reshape(-1, d)
        ha[:] = (~s.free_mask.reshape(-1, d)).astype(float)
        ha[deep] = 1.0
        unheld_full = _ghosted_node_values(s, held)[:, 0] < 0.5
        if self.boundary_weights == "tensor":
            cols, lam, free_c, unheld_c = self._tensor_rows(Xb[mine], red, free_full, unheld_full)
        else:
            cols, free_c, unheld_c = red[dofs], free_full[dofs], unheld_full[dofs]
        free_w = (lam * free_c).sum(axis=1) if mine.size else np.zeros(0)
        keep = free_w >= self.min_free_weight - 1e-12
        mine, cols, lam, unheld_c = mine[keep], cols[keep], lam[keep], unheld_c[keep]
        self.n_boundary_dropped = comm.allreduce(int((~keep).sum()))
        if self.one_per_node and comm.allreduce(mine.size):
            keep = self._one_per_node(mine, cols, lam, unheld_c)
            mine, cols, lam = mine[keep], cols[keep], lam[keep]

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
                               np.repeat(self.offset + n_int + np.arange(n_bnd), lam.shape[1])])
        cols = np.concatenate([red_lo + deep, cols.reshape(-1)])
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

    def _one_per_node(self, mine, cols, lam, unheld) -> np.ndarray:
        """Keep at most one point of ∂ω per *unheld* node (free: not a point node, not a wall).

        Each point of ∂ω is assigned the unheld node of its weights (``cols``: global reduced
        nodes, ``lam`` the weights, ``unheld`` their mask) with the largest weight; of the points
        assigned to one node, the one with the largest weight stays (ties: the lower candidate
        index). Consecutive points of ∂ω that share their unheld nodes make C A⁻¹ Cᵀ nearly
        singular (an alternating mode along ∂ω); the condition numbers with and without this
        rule: ``docs/dlm.md``. Returns the mask of the kept points among ``mine``.
        """
        comm = self.comm
        w = lam * unheld
        rng = np.arange(mine.size)
        j = np.argmax(w, axis=1) if mine.size else np.zeros(0, dtype=np.int64)
        node = cols[rng, j] if mine.size else np.zeros(0, dtype=np.int64)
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
        return keep

    def _inset(self, X: np.ndarray, index: np.ndarray) -> np.ndarray:
        """The points X of ∂ω moved by ``boundary_inset`` into their obstacle along -∇φ_k
        (central differences of the signed distance, step 1e-3 h)."""
        eps = 1e-3 * self.sys.domain.h
        grad = np.empty_like(X)
        rows = np.arange(len(X))
        for a in range(self.d):
            e = np.zeros(self.d)
            e[a] = eps
            grad[:, a] = (self.signed_distances(X + e)[index, rows] - self.signed_distances(X - e)[index, rows]) / (2 * eps)
        n = grad / np.maximum(np.linalg.norm(grad, axis=1, keepdims=True), 1e-300)
        return X - self.inset * n

    def _tensor_rows(self, X: np.ndarray, red: np.ndarray, free_full: np.ndarray, unheld_full: np.ndarray):
        """Tensor-product (bi-/trilinear) hat weights of the lattice cell (square / cube of T_h's
        nodes) holding each point of X: the rows of ``boundary_weights = "tensor"``.

        ⟨μ_i, v⟩ = Σ_j Π_a (1 - |x_i,a - x_j,a| / h) v_j over the 2^d corners j: the linear kernel
        of the immersed boundary method, symmetric under the lattice's reflections (the P1
        weights are not: a right-diagonal triangle reflects to a left-diagonal one). The corners'
        global reduced node index, free and unheld flags come from the ranks that hold them
        (an allgather of the nodes within (√d + 1) h of ∂ω). Returns (cols, weights, free,
        unheld), each (n, 2^d).
        """
        import itertools

        s, d, comm = self.sys, self.d, self.comm
        lat = s.domain.lattice
        shape = np.asarray(lat.shape, dtype=np.int64)
        h, origin = float(lat.spacing), np.asarray(lat.origin, dtype=float)

        def keys(idx):
            idx = idx.copy()
            for a in self.periodic:
                idx[..., a] = np.mod(idx[..., a], shape[a])
            return np.ravel_multi_index(np.moveaxis(idx, -1, 0), tuple(shape + 1))

        xyz = s.V.tabulate_dof_coordinates()[:, :d]
        near = np.abs(self.signed_distances(xyz).min(axis=0)) < (np.sqrt(d) + 1.0) * h
        k_local = keys(np.rint((xyz[near] - origin) / h).astype(np.int64))
        parts = comm.allgather((k_local, red[near], free_full[near], unheld_full[near]))
        K = np.concatenate([p[0] for p in parts])
        uk, first = np.unique(K, return_index=True)
        Rg = np.concatenate([p[1] for p in parts])[first]
        Fg = np.concatenate([p[2] for p in parts])[first]
        Ug = np.concatenate([p[3] for p in parts])[first]
        corners = np.array(list(itertools.product((0, 1), repeat=d)), dtype=np.int64)  # (2^d, d)
        t = (X - origin) / h
        i0 = np.clip(np.floor(t).astype(np.int64), 0, shape - 1)
        f = t - i0
        w = np.prod(np.where(corners[None] == 1, f[:, None, :], 1.0 - f[:, None, :]), axis=2)
        kc = keys(i0[:, None, :] + corners[None])
        pos = np.searchsorted(uk, kc)
        ok = (pos < uk.size) & (uk[np.minimum(pos, uk.size - 1)] == kc)
        if not np.all(ok):
            raise RuntimeError(f"boundary_weights = 'tensor': {int((~ok).sum())} lattice corners of points of ∂ω "
                               "were found on no rank (is the mesh the uniform lattice of the domain?)")
        return Rg[pos], w, Fg[pos], Ug[pos]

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

    # -- state -----------------------------------------------------------------------------------
    def state(self) -> dict[str, np.ndarray]:
        """The multipliers of the last step, ``{"lam": (n_local, d)}`` (a copy): the forces of the
        last step and the Uzawa route's warm start. This rank's part; restore with :meth:`set_state`."""
        return {"lam": self.lam.copy()}

    def set_state(self, state: dict) -> None:
        """Restore :meth:`state` (in place: the fluid steps read and write ``lam``). Raises
        ValueError without the key ``"lam"`` or with another shape (another scene, mesh or number
        of ranks). Other keys (a whole checkpoint's state) are ignored."""
        if "lam" not in state:
            raise ValueError(f"PointConstraints.set_state: key 'lam' missing (keys {sorted(state)})")
        lam = np.asarray(state["lam"])
        if lam.shape != self.lam.shape:
            raise ValueError(f"PointConstraints.set_state: lam of shape {lam.shape}; this rank has "
                             f"{self.lam.shape} (the same obstacles, mesh and number of ranks are needed)")
        self.lam[...] = lam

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
# Force history
# ------------------------------------------------------------------------------------------------


@dataclass
class ObstacleForceHistory:
    """Forces and torques on every obstacle over time (conventions: the module docstring).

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
