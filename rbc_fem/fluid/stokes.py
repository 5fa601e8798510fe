"""The (unsteady) Stokes saddle-point problem on P1-iso-P2 / P1, factored once.

    ⎡ αM + K   -Bᵀ ⎤ ⎡u⎤   ⎡ αM u_old + F ⎤
    ⎣  -B       0  ⎦ ⎣p⎦ = ⎣      0       ⎦ ,        u = g on Dirichlet boundaries,

(2.33)-(2.34) with backward Euler (α = ρ/Δt) or steady (α = 0). Used to verify the spaces against
manufactured solutions (no splitting error) and as the monolithic black box of a semi-implicit
membrane coupling. One MUMPS factorisation (options prefix ``rbc_stokes_``), then one pair of
triangular solves per call; on a periodic lattice without obstacles the calls use an exact
Fourier solver instead (:func:`.fastsolve.lattice_saddle`: the pressure Schur complement route
:class:`.fastsolve.LatticeStokesSchur`, in slabs on several ranks, else :class:`.fastsolve.LatticeSaddle`; the
factorisation stays for the selected inverse entries and the many-right-hand-side solves).

Obstacles (§2.3.6, (2.79)-(2.82)): with ``constraints`` (a :class:`.dlm.PointConstraints`) the
multipliers join as a third block row, C ⊗ I_d the blocked point-evaluation matrix:

    ⎡ αM + K   -Bᵀ   -Cᵀ ⎤ ⎡u⎤   ⎡ αM u_old + F ⎤
    ⎢  -B       0     0  ⎥ ⎢p⎥ = ⎢      0       ⎥
    ⎣  -C       0     0  ⎦ ⎣λ⎦   ⎣      0       ⎦

Inside ω, p and λ are not separately determined: a pressure supported in ω whose load Bᵀp lies in
the range of Cᵀ is balanced by multipliers (u is unique, (p, λ) are not). The pressure block gets
-(δ/μ) m_p at the coarse nodes inside ω (φ < 0; δ = ``pressure_regularisation``, 1e-10 by default,
relative to the scale h^d/μ of B A⁻¹ Bᵀ), which selects the solution of least pressure in ω and
relaxes the divergence there by O(δ). Measured (2D constricted channel, h = 0.25 µm, against
δ = 1e-12): δ = 1e-10 changes the flux by 2.5e-7 and u by 3e-5 (max norm, next to ∂ω), δ = 1e-8
by 2e-5 and 2.6e-3. (The Lie scheme has no such ambiguity: its pressure comes from the projection
step, which does not see the obstacles.)
"""

from __future__ import annotations

import numpy as np

from .._dolfinx import PETSc
from .linalg import make_ksp, solver_chosen_by_user
from .mumps_inverse import selected_inverse
from .projection import DIRECT
from .system import FluidSystem

__all__ = ["StokesSolver", "coupling_blocks"]


def coupling_blocks(s: FluidSystem, constraints=None, delta: float = 1e-10):
    """The off-diagonal blocks -Bᵀ, -B of the velocity-pressure saddle point and its pressure
    block Z: structural zeros on the diagonal (zeroRowsColumns needs one in every row) or, with
    obstacles, -(δ/μ) m_p at the coarse nodes inside ω (φ < 0). Returns (-Bᵀ, -B, Z, the number of
    regularised pressure nodes)."""
    Bt = s.B.copy()
    Bt.transpose()
    Bt.scale(-1.0)
    mB = s.B.copy()
    mB.scale(-1.0)
    np_loc, np_glob = s.B.getSizes()[0]
    Z = PETSc.Mat().createAIJ([(np_loc, np_glob), (np_loc, np_glob)], nnz=1, comm=s.comm)
    diag = s.new_pressure()
    diag.zeroEntries()
    n_reg = 0
    if constraints is not None:
        inside = constraints.signed_distances(s.node_coordinates("pressure")).min(axis=0) < 0.0
        diag = s.mp.copy()
        diag.scale(-delta / s.fluid.mu)
        diag.array[~inside] = 0.0
        n_reg = s.comm.allreduce(int(inside.sum()))
    Z.setDiagonal(diag)
    Z.assemble()
    return Bt, mB, Z, n_reg


def _as_slice(idx: np.ndarray) -> slice | np.ndarray:
    """``idx`` as the slice it equals where it is a contiguous ascending range, else itself."""
    if idx.size and np.array_equal(idx, np.arange(idx[0], idx[0] + idx.size)):
        return slice(int(idx[0]), int(idx[0]) + idx.size)
    return idx


class StokesSolver:
    """Monolithic Stokes solver; ``solve(F, t)`` returns reduced (u, p)."""

    def __init__(self, system: FluidSystem, dt: float | None = None, prefix: str = "rbc_stokes_",
                 constraints=None, pressure_regularisation: float = 1e-10, fast: bool = True):
        s = system
        self.sys = s
        self.alpha = 0.0 if dt is None else s.fluid.rho / dt
        A = s.K.copy()
        if self.alpha:
            if s.M is not None:
                A.axpy(self.alpha, s.M)
            else:
                diag = s.m.copy()
                diag.scale(self.alpha)
                A.setDiagonal(diag, addv=PETSc.InsertMode.ADD_VALUES)
        Bt, mB, Z, n_reg = coupling_blocks(s, constraints, pressure_regularisation)
        self.constraints = constraints
        if constraints is not None:
            self.n_regularised_pressure = n_reg
        if constraints is None:
            nest = PETSc.Mat().createNest([[A, Bt], [mB, Z]], comm=s.comm)
            self.isu, self.isp = nest.getNestISs()[0]
        else:
            Cb = constraints.blocked_matrix()
            CbT = Cb.copy()
            CbT.transpose()
            CbT.scale(-1.0)
            Cb.scale(-1.0)
            nl_loc, nl_glob = Cb.getSizes()[0]
            Zl = PETSc.Mat().createAIJ([(nl_loc, nl_glob), (nl_loc, nl_glob)], nnz=1, comm=s.comm)
            zl = Cb.createVecLeft()
            zl.zeroEntries()
            Zl.setDiagonal(zl)  # structural zeros, as for Z
            Zl.assemble()
            nest = PETSc.Mat().createNest([[A, Bt, CbT], [mB, Z, None], [Cb, None, Zl]], comm=s.comm)
            self.isu, self.isp, self.isl = nest.getNestISs()[0]
        self.K0 = nest.convert("aij")  # unconstrained, for the lifting
        K = self.K0.copy()
        rows = [self.isu.getIndices()[s.dirichlet_local]]
        # the pinned pressure row (2.32): the first pressure unknown of rank 0 (global index)
        self.pin = int(self.isp.getIndices()[0]) if s.pressure_has_nullspace and s.comm.rank == 0 else None
        if self.pin is not None:
            rows.append(np.array([self.pin]))
        self._fixed = np.concatenate(rows).astype(PETSc.IntType)
        K.zeroRowsColumns(self._fixed, diag=1.0)
        self.K = K
        # the multipliers' zero block and the weakly regularised pressures in ω need pivoting:
        # MUMPS's default workspace estimate is then too small (INFOG(1) = -9 was seen)
        opts = DIRECT if constraints is None else {**DIRECT, "mat_mumps_icntl_14": 200}
        # periodic lattices without obstacles: an exact Fourier solver for the solves
        # (:func:`.fastsolve.lattice_saddle`, 17 ms against MUMPS's 71-90 ms triangular solves on
        # the 2D dissertation grid; in slabs on several ranks); MUMPS then factors only when its selected inverse entries or its
        # many-right-hand-side solves are asked for (:meth:`_factored`) — in 3D it may not fit
        self.fast = None
        if fast and not solver_chosen_by_user(prefix):
            from .fastsolve import lattice_saddle

            self.fast = lattice_saddle(self)
        self.ksp = make_ksp(s.comm, K, prefix, opts, setup=self.fast is None)
        self._factor_ok, self.factor_note = None, ""
        self.block_note = ""  # why homogeneous_block returned None
        #: the largest dense block (entries) homogeneous_block takes (selected_inverse's cap; the
        #: scene's cell.implicit_max_block raises it to max_block² where that is larger)
        self.block_entries = 2.5e7
        self.x, self.b, self.xg = K.createVecRight(), K.createVecLeft(), K.createVecRight()
        self._lo = self.x.getOwnershipRange()[0]
        self._iu = self.isu.getIndices() - self._lo  # local positions of the velocity block
        self._ip = self.isp.getIndices() - self._lo  # and of the pressure block
        # the same as slices where the block is contiguous (one rank: u then p): views, no gathers
        self._iu_s, self._ip_s = _as_slice(self._iu), _as_slice(self._ip)
        self._lift_version = None  # the FluidSystem.dirichlet_version of the lifting in self._lift
        self._fixed_local = self._fixed - self._lo

    def _factored(self) -> bool:
        """Whether the KSP holds a MUMPS factorisation of K (with the lattice solver made here, on
        first need). False, with the reason in ``factor_note``, for another solver chosen by
        options or where MUMPS could not factor (e.g. INFOG(1) = -13: no memory for the 3D saddle
        point of 830 k unknowns)."""
        if self._factor_ok is None:
            pc = self.ksp.getPC()
            if pc.getType() not in ("lu", "cholesky") or pc.getFactorSolverType() != "mumps":
                self.factor_note = f"the Stokes solver is {self.ksp.getType()}/{pc.getType()}, not a MUMPS factorisation"
                self._factor_ok = False
                return False
            try:
                self.ksp.setUp()  # a failed factorisation is recorded in the PC, not raised
            except PETSc.Error as e:  # before any factor exists: nothing to ask MUMPS
                self._factor_ok = False
                self.factor_note = f"the MUMPS set-up failed ({e})"
                return False
            info = pc.getFactorMatrix().getMumpsInfog(1)
            self._factor_ok = pc.getFailedReason() == 0 and info >= 0
            if not self._factor_ok:
                self.factor_note = f"MUMPS could not factor the saddle point ({self.K.getSize()[0]} unknowns, INFOG(1) = {info})"
        return self._factor_ok

    def _solve_system(self) -> None:
        """x = K⁻¹ b: by the lattice solver where there is one, else by the KSP."""
        if self.fast is not None:
            self.fast.solve_into(self.b.getArray(readonly=True), self.x.array)
            return
        self.ksp.solve(self.b, self.x)
        if self.ksp.getConvergedReason() < 0:
            raise RuntimeError(f"Stokes KSP failed (reason {self.ksp.getConvergedReason()})")

    def solve(self, F: PETSc.Vec | None, t: float = 0.0, u_old: PETSc.Vec | None = None,
              out: tuple[PETSc.Vec, PETSc.Vec] | None = None):
        """Solve for (u, p) with load F (reduced), data g(t) and, if unsteady, the old velocity
        (``out``: reduced (u, p) to write into; ``u_old`` may be ``out[0]``)."""
        s = self.sys
        if not hasattr(self, "_bu"):
            self._bu, self._w, self._lift = s.new_velocity(), s.new_velocity(), self.b.duplicate()
        bu = self._bu
        bu.zeroEntries()
        if F is not None:
            F.copy(bu)
        s.body_force(t, bu)
        if self.alpha and u_old is not None:
            w = self._w
            if s.M is not None:
                s.M.mult(u_old, w)
            else:
                w.pointwiseMult(u_old, s.m)
            bu.axpy(self.alpha, w)
        g = s.dirichlet_values(t)
        iu, ip = self._iu_s, self._ip_s
        lift = self._lift
        if self._lift_version != s.dirichlet_version:  # the lifting K0 x_g, kept while g is unchanged
            self.xg.zeroEntries()
            self.xg.array[iu] = g.getArray(readonly=True)
            self.K0.mult(self.xg, lift)
            self._lift_version = s.dirichlet_version
        self.b.zeroEntries()
        self.b.array[iu] = bu.getArray(readonly=True)
        self.b.axpy(-1.0, lift)
        fixed_local = self._fixed_local
        self.b.array[fixed_local] = self.xg.getArray(readonly=True)[fixed_local]
        self._solve_system()
        u, p = out if out is not None else (s.new_velocity(), s.new_pressure())
        u.array[:] = self.x.getArray(readonly=True)[iu]
        p.array[:] = self.x.getArray(readonly=True)[ip]
        if self.constraints is not None:
            il = self.isl.getIndices() - self._lo
            self.constraints.lam[:] = self.x.getArray(readonly=True)[il].reshape(-1, s.d)
        s.remove_pressure_mean(p)
        return u, p

    # -- the linear map load -> velocity (the mobility's black box) ------------------------------
    def homogeneous(self, load: PETSc.Vec, out: PETSc.Vec) -> PETSc.Vec:
        """The velocity block of the saddle inverse applied to a load: u solving (2.33)-(2.34)
        with F = ``load``, no body force, homogeneous data and zero old velocity (symmetric
        positive semi-definite in ``load``). Obstacles' multipliers (``constraints.lam``) are
        left untouched."""
        iu = self._iu_s
        self.b.zeroEntries()
        self.b.array[iu] = load.getArray(readonly=True)
        self.b.array[self._fixed_local] = 0.0
        self._solve_system()
        out.array[:] = self.x.getArray(readonly=True)[iu]
        return out

    def homogeneous_block(self, dofs: np.ndarray, cols: np.ndarray | None = None) -> np.ndarray | None:
        """The map of :meth:`homogeneous` restricted to the local reduced velocity ``dofs``
        (velocity read at them) and ``cols`` (load on them; default ``dofs``): the block
        (A⁻¹)[dofs, cols] of the saddle inverse, zero at Dirichlet dofs, from MUMPS's selected
        inverse entries (:func:`.mumps_inverse.selected_inverse`); None where that route is not
        available."""
        if not self._factored():
            self.block_note = self.factor_note
            return None
        dofs = np.asarray(dofs, dtype=np.int64)
        cols = dofs if cols is None else np.asarray(cols, dtype=np.int64)
        idx = self.isu.getIndices()
        block = selected_inverse(self.ksp, idx[dofs], None if cols is dofs else idx[cols],
                                 max_entries=self.block_entries)
        if block is None:
            self.block_note = "MUMPS's selected inverse entries are not available (mumps_inverse.selected_inverse)"
            return None
        block[np.isin(dofs, self.sys.dirichlet_local), :] = 0.0
        block[:, np.isin(cols, self.sys.dirichlet_local)] = 0.0
        return block

    def homogeneous_many(self, loads: np.ndarray, max_bytes: float = 128e6) -> np.ndarray:
        """:meth:`homogeneous` for the columns of ``loads`` (local reduced velocity x m), by one
        MUMPS solve with many right-hand sides per chunk of columns (``max_bytes`` for the dense
        right-hand side; several times cheaper per column than one solve: ``docs/measurements.md``). Without a factorisation (:meth:`_factored`), and in 3D
        with the Schur-route lattice solver (:meth:`lattice_columns_preferred`), by
        :meth:`_homogeneous_unfactored`."""
        iu, fixed = self._iu, self._fixed_local
        n_loc, n_glob = self.b.getLocalSize(), self.b.getSize()
        m = loads.shape[1]
        if self.lattice_columns_preferred or not self._factored():
            return self._homogeneous_unfactored(loads)
        chunk = max(1, min(m, int(max_bytes // (8 * n_glob))))
        out = np.empty_like(loads)
        for c0 in range(0, m, chunk):
            k = min(chunk, m - c0)
            Bm = PETSc.Mat().createDense([(n_loc, n_glob), (PETSc.DECIDE, k)], comm=self.sys.comm)
            Bm.setUp()
            arr = Bm.getDenseArray()
            arr[:] = 0.0
            arr[iu, :] = loads[:, c0:c0 + k]
            arr[fixed, :] = 0.0
            Bm.assemble()
            Xm = Bm.duplicate()
            self.ksp.matSolve(Bm, Xm)
            out[:, c0:c0 + k] = Xm.getDenseArray(readonly=True)[iu, :]
            Bm.destroy()
            Xm.destroy()
        return out

    @property
    def lattice_columns_preferred(self) -> bool:
        """Whether many-right-hand-side solves go through the lattice solver even where MUMPS
        could factor: in 3D with :class:`.fastsolve.LatticeStokesSchur`, whose chunked columns are
        cheaper than MUMPS's many right-hand sides and need no factorisation; in 2D MUMPS's are
        cheaper and its factorisation is kept for the selected inverse entries anyway
        (``docs/measurements.md``).
        """
        from .fastsolve import LatticeStokesSchur

        return self.sys.d == 3 and isinstance(self.fast, LatticeStokesSchur)

    #: columns per lattice solve in :meth:`_homogeneous_unfactored`: 13 ms per column at 8 against
    #: 27 ms for one and 32 ms at 16 (the block solves leave the cache; 2D dissertation grid)
    LATTICE_CHUNK = 8

    def _homogeneous_unfactored(self, loads: np.ndarray) -> np.ndarray:
        """:meth:`homogeneous_many` without MUMPS's many right-hand sides: the lattice solver on
        chunks of columns, else (another solver chosen by options) column by column through the KSP."""
        iu, fixed = self._iu, self._fixed_local
        out = np.empty_like(loads)
        if self.fast is None:
            load, resp = self.sys.new_velocity(), self.sys.new_velocity()
            for j in range(loads.shape[1]):
                load.array[:] = loads[:, j]
                out[:, j] = self.homogeneous(load, resp).getArray(readonly=True)
            return out
        from .fastsolve import LatticeStokesSchur

        if isinstance(self.fast, LatticeStokesSchur) and self.fast.stencil is not None:
            # one column at a time in the stencil's lattice layout: 49-54 ms per column on the
            # 64³ box against 77-79 ms in chunks of 8 through the sparse products (docs/measurements.md)
            rhs, x = np.zeros(self.b.getLocalSize()), np.empty(self.b.getLocalSize())
            iu = self._iu_s
            for j in range(loads.shape[1]):
                rhs[iu] = loads[:, j]
                rhs[fixed] = 0.0
                out[:, j] = self.fast.solve_into(rhs, x)[iu]
            return out
        for c0 in range(0, loads.shape[1], self.LATTICE_CHUNK):
            cols = slice(c0, c0 + self.LATTICE_CHUNK)
            rhs = np.zeros((self.b.getLocalSize(), loads[:, cols].shape[1]))
            rhs[iu] = loads[:, cols]
            rhs[fixed] = 0.0
            out[:, cols] = self.fast.solve_array(rhs)[iu]
        return out
