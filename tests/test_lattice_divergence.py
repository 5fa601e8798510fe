"""B's lattice stencil (rbc_fem.fluid.lattice_divergence) and the monolithic step's Schur solve on
it (fastsolve.LatticeStokesSchur.solve_into): equal to the sparse products and to the
solve through them to round-off; the stencil's declines."""

import numpy as np
import pytest
import scipy.sparse as sp

from rbc_fem.domain import box, rectangle
from rbc_fem.fluid import FlowConditions, FluidSystem, Wall
from rbc_fem.fluid.fastsolve import LatticeStokesSchur
from rbc_fem.fluid.lattice_divergence import lattice_divergence
from rbc_fem.fluid.monolithic import MonolithicStokes
from rbc_fem.params import FluidParameters


def _system(case):
    if case == "2d":
        return FluidSystem(rectangle(6, 4, 0.25), FluidParameters(), FlowConditions(
            periodic=(0,), walls=[Wall(("ymin",), (-1e-3, 0)), Wall(("ymax",), (1e-3, 0))]))
    if case == "3d":
        return FluidSystem(box((4, 2, 3), 0.25), FluidParameters(), FlowConditions(
            periodic=(0, 2), walls=[Wall(("ymin",), (-1e-3, 0, 0)), Wall(("ymax",), (1e-3, 0, 0))]))
    # the §4.4 duct: periodic along z only
    return FluidSystem(box((2, 3, 4), 0.5), FluidParameters(), FlowConditions(
        periodic=(2,), walls=[Wall(("xmin", "xmax", "ymin", "ymax"))]))


@pytest.fixture(scope="module", params=["2d", "3d", "duct"])
def schur(request):
    s = _system(request.param)
    fast = MonolithicStokes(s, 4e-5).stokes.fast
    assert isinstance(fast, LatticeStokesSchur)
    return request.param, s, fast


def test_stencil_products_equal_the_sparse_ones(schur):
    """B u and Bᵀ p by the stencil equal scipy's CSR products (walls' columns dropped) to 1e-13,
    with one stencil class per pressure node across the wall-bounded axes."""
    case, s, fast = schur
    S = fast.stencil
    assert S is not None and fast.stencil_route.startswith("lattice stencil"), fast.stencil_route
    n = s.domain.lattice.shape
    classes = {"2d": n[1] // 2 + 1, "3d": n[1] // 2 + 1, "duct": (n[0] // 2 + 1) * (n[1] // 2 + 1)}[case]
    assert S.tap_start.size - 1 == classes
    rng = np.random.default_rng(3)
    for _ in range(3):
        u, p = rng.standard_normal(fast.B.shape[1]), rng.standard_normal(fast.B.shape[0])
        for got, ref in ((S.mult(u), fast.B @ u), (S.mult_transpose(p), fast.BT @ p)):
            assert np.abs(got - ref).max() <= 1e-13 * np.abs(ref).max()
    # Bᵀ is the adjoint of B in the stencil too: p·(B u) = (Bᵀ p)·u
    assert abs(p @ S.mult(u) - S.mult_transpose(p) @ u) <= 1e-12 * abs(p @ S.mult(u))


def test_solve_on_the_lattice_equals_the_solve_through_sparse_products(schur):
    """The saddle solve with the velocity kept in the stencil's padded layout equals the solve by
    the reduced vectors and the CSR products: u to 1e-12, p to 1e-10 of their largest values."""
    case, s, fast = schur
    b = np.random.default_rng(4).standard_normal(fast.iu.size + fast.ip.size)
    got = fast.solve_array(b)
    stencil = fast.stencil
    try:
        fast.stencil = None
        ref = fast.solve_array(b)
    finally:
        fast.stencil = stencil
    for part, tol in ((fast.iu, 1e-12), (fast.ip, 1e-10)):
        assert np.abs(got[part] - ref[part]).max() <= tol * np.abs(ref[part]).max()


def test_the_step_names_the_route():
    ms = MonolithicStokes(_system("2d"), 4e-5)
    names = ms.linear_solvers()
    assert names["saddle"] == "LatticeStokesSchur"
    assert names["saddle_divergence"].startswith("lattice stencil (")


def test_stencil_declines_a_matrix_that_is_not_shift_invariant():
    """One entry changed by 1e-6 relative, or one entry removed: the stencil (read off one row per
    class) no longer gives B's products, and is declined with the reason; a vector of the wrong
    length: a clear error."""
    s = _system("3d")
    fast = MonolithicStokes(s, 4e-5).stokes.fast
    lat = s.domain.lattice
    per = tuple(s.flow.periodic)
    vidx, pidx = lat.index_of(s.node_coordinates()), lat.index_of(s.node_coordinates("pressure"))
    for a in per:
        vidx[:, a] %= lat.shape[a]
        pidx[:, a] %= lat.shape[a]
    B = fast.B.copy()
    big = int(np.argmax(np.abs(B.data)))
    B.data[big] *= 1 + 1e-6
    stencil, why = lattice_divergence(B, vidx, pidx, lat.shape, per)
    assert stencil is None and "differs from the sparse product by" in why, why
    B = sp.csr_matrix(fast.B.copy())
    B.data[big] = 0.0
    B.eliminate_zeros()
    stencil, why = lattice_divergence(B, vidx, pidx, lat.shape, per)
    assert stencil is None and "differs from the sparse product by" in why, why
    with pytest.raises(ValueError, match="u: a vector of"):
        fast.stencil.mult(np.zeros(3))


def test_without_the_compiled_kernel_the_sparse_products_run(monkeypatch):
    """No C compiler (the kernel's build fails): the Schur route applies B by scipy, says so in its
    route, and gives the stencil route's velocity to round-off."""
    from rbc_fem.fluid import lattice_divergence as ld

    def no_compiler():
        raise RuntimeError("no C compiler")

    monkeypatch.setattr(ld, "kernel_module", no_compiler)
    ms = MonolithicStokes(_system("2d"), 4e-5)
    fast = ms.stokes.fast
    assert isinstance(fast, LatticeStokesSchur) and fast.stencil is None
    assert ms.linear_solvers()["saddle_divergence"] == (
        "sparse products (scipy CSR; the stencil kernel is not available (RuntimeError: no C compiler))")
    b = np.random.default_rng(6).standard_normal(fast.iu.size + fast.ip.size)
    x = fast.solve_array(b)
    monkeypatch.undo()
    with_stencil = MonolithicStokes(_system("2d"), 4e-5).stokes.fast
    assert with_stencil.stencil is not None
    ref = with_stencil.solve_array(b)
    assert np.abs(x[fast.iu] - ref[fast.iu]).max() <= 1e-12 * np.abs(ref[fast.iu]).max()
