"""The tabulated mobility (rbc_fem.ib.mobility_table): exact where it is taken, close elsewhere,
and a preconditioner that the Krylov route converges with in a few iterations, restored exactly
from a checkpoint."""

import numpy as np
import pytest

from rbc_fem.domain import box, rectangle
from rbc_fem.fluid import FlowConditions, FluidSystem, Wall
from rbc_fem.fluid.monolithic import MonolithicStokes
from rbc_fem.ib.coupling import LatticeCoupling
from rbc_fem.ib.implicit import SemiImplicitIB
from rbc_fem.ib.mobility import Mobility
from rbc_fem.ib.mobility_table import TabulatedMobility, half_lattice_filter, node_filter
from rbc_fem.membrane import Ring2DParameters, SpringRing2D, get_rest_shape
from rbc_fem.params import FluidParameters


def _channel(h=0.5, size=(8.0, 8.0)):
    return FluidSystem(rectangle(*size, h, origin_um=(-size[0] / 2, -size[1] / 2)), FluidParameters(),
                       FlowConditions(periodic=(0,), walls=[Wall(("ymin", "ymax"))]))


def _grid_field(cp: LatticeCoupling, u):
    """The reduced velocity u on the lattice grid, (d, *grid)."""
    flat = np.empty(cp.n_local_nodes, dtype=np.int64)
    have = cp.lookup >= 0
    flat[cp.lookup[have]] = np.nonzero(have)[0]
    full = np.zeros((int(np.prod(cp.grid)), cp.d))
    full[flat] = u.getArray(readonly=True).reshape(-1, cp.d)
    return np.moveaxis(full.reshape(*cp.grid, cp.d), -1, 0)


@pytest.mark.parametrize("dim", [2, 3])
def test_the_lattice_filters_are_the_kernels_interpolation(dim):
    """Interpolation (2.69) of a random field at every node and half-lattice point equals the
    filters' values (periodic axes wrapped, the taps beyond the walls dropped), to round-off."""
    if dim == 2:
        s = _channel(0.5, (4.0, 3.0))
    else:
        s = FluidSystem(box((3.0, 2.0, 2.0), 0.5), FluidParameters(),
                        FlowConditions(periodic=(0, 2), walls=[Wall(("ymin", "ymax"))]))
    cp = LatticeCoupling(s)
    u = s.new_velocity()
    u.array[:] = np.random.default_rng(1).standard_normal(u.array.size)
    f = _grid_field(cp, u)
    half, node = f, f
    for a in range(dim):
        half = half_lattice_filter(half, a + 1, bool(cp.periodic[a]))
        node = node_filter(node, a + 1, bool(cp.periodic[a]))
    idx = np.stack(np.meshgrid(*[np.arange(n) for n in half.shape[1:]], indexing="ij"), -1).reshape(-1, dim)
    X = cp.origin + 0.5 * idx * cp.h
    U = cp.interpolate(u, X)  # (points, d)
    assert np.abs(U - half.reshape(dim, -1).T).max() < 1e-13 * np.abs(U).max()
    nodes = idx[np.all(idx % 2 == 0, axis=1)] // 2
    assert np.abs(node.reshape(dim, -1).T - U[np.all(idx % 2 == 0, axis=1)]).max() < 1e-13 * np.abs(U).max()
    assert nodes.shape[0] == np.prod(cp.grid)


def _ring_mobility(dt=1e-5, stride=1):
    s = _channel()
    fl = MonolithicStokes(s, dt)
    cp = LatticeCoupling(s)
    th = np.linspace(0, 2 * np.pi, 24, endpoint=False)
    X = np.stack([1.6e-6 * np.cos(th) + 0.13e-6, 1.0e-6 * np.sin(th) - 0.07e-6], axis=1)
    op = Mobility(fl, cp, X.shape[0], 2, {"preconditioner": 0.0, "membrane_solve": 0.0})
    op.stencil = cp.stencil(X)
    return op, X, TabulatedMobility(op, stride=stride)


def test_the_table_is_exact_for_near_pairs_and_close_for_far_ones():
    """An ellipse of 24 points in the 8 µm channel (h = 1/2 µm, Δt = 1e-5 s): M̃ symmetric; every
    pair whose stencil bases are within ``near`` nodes (the diagonal blocks included) equal to
    M's to round-off (the near field is summed from the source classes' raw responses: parity
    along x, index along y); the far pairs within 1 % (Frobenius, measured 0.26 %); 2 solves per
    source class, fewer in all than M's 48 columns."""
    op, X, tab = _ring_mobility()
    M = op.columns()
    Mt = tab.matrix(X)
    assert np.array_equal(Mt, Mt.T)
    err = np.linalg.norm(Mt - M) / np.linalg.norm(M)
    base = np.floor((X - op.coupling.origin) / op.coupling.h).astype(int)
    near = np.all(np.abs(base[:, None, :] - base[None, :, :]) <= tab.near, axis=2)
    near2 = np.repeat(np.repeat(near, 2, axis=0), 2, axis=1)
    near_err = np.abs(Mt - M)[near2].max() / np.abs(M).max()
    print(f"table: {tab.builds} source classes, {near.sum()} near pairs, error {near_err:.1e}; "
          f"Frobenius error {err:.3e}")
    assert near_err < 1e-12 and err < 0.01
    assert tab.builds * 2 < M.shape[0]


def test_the_table_preconditions_the_krylov_route_and_is_restored_from_a_checkpoint():
    """The α = 0.5 rest shape stretched by 5 % relaxing in the 8 µm channel (h = 1/4 µm,
    Δt = 1e-5 s, GMRES rtol 1e-6): with the table the positions after 6 steps are those with the
    exact columns (to 2e-5 R0: measured 2.3e-6) at fewer fluid solves in all (measured 229 against
    468: the columns' rebuilds cost 152 solves each, and their lag one step later costs 70 GMRES
    iterations too); a coupling restored from state() takes the same tables again and steps on
    bit for bit."""
    s = _channel(0.25)
    rest = get_rest_shape(Ring2DParameters(alpha=0.5), 0.5)
    m = rest.model()
    X0 = rest.X * np.array([1.05, 1 / 1.05])
    out = {}
    for pc in ("columns", "table"):
        ib = SemiImplicitIB(MonolithicStokes(s, 1e-5), m, X0, solve="krylov", preconditioner=pc,
                            rtol=1e-6, rtol_velocity=1e-6)
        for _ in range(6):
            ib.step()
        out[pc] = ib
        print(pc, "fluid solves for the mobility", ib.mobility_products)
    assert np.abs(out["table"].X - out["columns"].X).max() < 2e-5 * 2.8e-6
    assert out["table"].mobility_products < out["columns"].mobility_products
    a = out["table"]
    assert a.costs()["preconditioner_from"] == "table"
    state = {k: np.array(v, copy=True) for k, v in {**a.state(), **a.fluid.state()}.items()}
    assert state["table_sources"].shape[0] == a.mobility.table.builds + 1 > 1  # (a first row: near_stride)
    fl = MonolithicStokes(s, 1e-5)
    fl.set_state(state)
    b = SemiImplicitIB(fl, m, X0, solve="krylov", preconditioner="table", rtol=1e-6, rtol_velocity=1e-6)
    b.set_state(state)
    assert b.mobility.table.builds == a.mobility.table.builds
    a.step(), b.step()
    assert np.array_equal(a.X, b.X)


def test_a_bad_preconditioner_is_refused():
    op, X, tab = _ring_mobility()
    from rbc_fem.ib.mobility import KrylovMobility

    with pytest.raises(ValueError, match="preconditioner = 'lu'; accepted: 'auto', 'columns', 'table'"):
        KrylovMobility(op, preconditioner="lu")
    with pytest.raises(ValueError, match="stride = 0"):
        TabulatedMobility(op, stride=0)


def test_the_near_field_classes_stay_within_their_budget():
    """A level-2-sized cell (8 µm across at h = 5/16 µm: 26 nodes): between walls in y only it gets
    one class per node (exact: 4 parities x 34 indices <= 160); in a duct (walls in x and y) the
    classes are taken every few nodes so that their count stays within max_classes."""
    s = FluidSystem(box((4.0, 4.0, 4.0), 0.5), FluidParameters(),
                    FlowConditions(periodic=(0, 2), walls=[Wall(("ymin", "ymax"))]))
    op = Mobility(MonolithicStokes(s, 1e-5), LatticeCoupling(s), 1, 3, {"preconditioner": 0.0, "membrane_solve": 0.0})
    pts = np.random.default_rng(3).uniform(0, 25.6, (194, 3))  # lattice coordinates
    channel = TabulatedMobility(op)
    assert channel.choose_near_stride(pts) == 1
    duct = TabulatedMobility(op, invariant_axes=np.array([False, False, True]))
    ns = duct.choose_near_stride(pts)
    ext = np.ptp(pts, axis=0)[:2] + 8
    assert ns > 1 and 2 * np.prod(np.ceil(ext / ns)) <= duct.max_classes < 2 * np.prod(np.ceil(ext / (ns - 1)))


def test_the_compiled_near_and_far_sums_are_numpys_in_3d():
    """The level-2 rest shape in a 12 µm box between walls in y (h = 1/2 µm): M̃ from the compiled
    kernels (the near sums' 7³ window terms, the far pairs' multilinear look-ups) equals numpy's
    to round-off (measured 4.6e-15 of the largest entry), with the same window terms counted and
    the same source classes taken; the rebuild's modelled cost in fluid solves of the lattice
    falls with the kernels (the §4.3 quick lattice, 65 600 nodes: 13.3 solves against 141 with
    numpy's sums; measured 11.9 and 157, docs/semi_implicit.md)."""
    from rbc_fem.ib.mobility import KrylovMobility
    from rbc_fem.ib.mobility_table import near_kernel
    from rbc_fem.membrane.network3d import Network3DParameters
    from rbc_fem.membrane.rest_shape3d import get_rest_shape_3d

    if near_kernel()[0] is None:
        pytest.skip(f"no C compiler here: {near_kernel()[1]}")
    s = FluidSystem(box((12.0, 12.0, 12.0), 0.5), FluidParameters(),
                    FlowConditions(periodic=(0, 2), walls=[Wall(("ymin", "ymax"))]))
    cp = LatticeCoupling(s)
    X = get_rest_shape_3d(2, Network3DParameters()).X + 6.13e-6
    op = Mobility(MonolithicStokes(s, 1e-4), cp, X.shape[0], 3, {"preconditioner": 0.0, "membrane_solve": 0.0})
    op.stencil = cp.stencil(X)
    tab = TabulatedMobility(op)
    assert tab.compiled
    A = tab.matrix(X)
    terms, builds = tab.terms, tab.builds
    tab.compiled = False
    B = tab.matrix(X)
    assert tab.terms == terms and tab.builds == builds
    assert np.abs(A - B).max() < 1e-13 * np.abs(B).max()
    assert np.array_equal(A, A.T)
    nodes = int(np.prod(cp.grid))
    fast = KrylovMobility.table_rebuild_cost(X.shape[0], 3 * X.shape[0], terms, nodes, True)
    slow = KrylovMobility.table_rebuild_cost(X.shape[0], 3 * X.shape[0], terms, nodes, False)
    assert slow > 5 * fast
    # the 20 µm box at h = 1/2 µm (the §4.3 quick lattice, 65 600 nodes), this cell's 45.2 M terms
    assert KrylovMobility.table_rebuild_cost(194, 582, 45_166_240, 65_600, True) == pytest.approx(13.27, abs=0.01)
    assert KrylovMobility.table_rebuild_cost(194, 582, 45_166_240, 65_600, False) == pytest.approx(141.1, abs=0.1)
