"""P1-iso-P2 spaces: the prolongation reproduces coarse P1 functions; periodic restriction."""

import numpy as np
import pytest

from rbc_fem._dolfinx import dolfinx
from rbc_fem.domain import box, rectangle
from rbc_fem.fluid.periodic import periodic_map
from rbc_fem.fluid.spaces import P1isoP2

fem = dolfinx.fem


def _check_prolongation(dom):
    sp = P1isoP2.build(dom)
    qc = fem.Function(sp.Q)
    rng = np.random.default_rng(1)
    qc.x.array[:] = rng.standard_normal(qc.x.array.size)  # an arbitrary coarse P1 function
    qc.x.scatter_forward()
    qf = fem.Function(sp.Vh_scalar)
    sp.P.mult(qc.x.petsc_vec, qf.x.petsc_vec)
    qf.x.scatter_forward()
    # independent route: DOLFINx's non-matching interpolation, evaluated at fine nodes
    ref = fem.Function(sp.Vh_scalar)
    fine = dom.fine
    cmap = fine.topology.index_map(fine.topology.dim)
    cells = np.arange(cmap.size_local + cmap.num_ghosts, dtype=np.int32)
    data = fem.create_interpolation_data(sp.Vh_scalar, sp.Q, cells, padding=1e-12)
    ref.interpolate_nonmatching(qc, cells, data)
    ref.x.scatter_forward()
    n = sp.Vh_scalar.dofmap.index_map.size_local
    err = np.abs(qf.x.array[:n] - ref.x.array[:n]).max()
    assert err < 1e-12 * np.abs(qc.x.array).max()
    # every row of P sums to one (partition of unity of the coarse basis)
    ones = sp.P.createVecRight()
    ones.set(1.0)
    s = sp.P.createVecLeft()
    sp.P.mult(ones, s)
    assert np.allclose(s.array, 1.0, atol=1e-14)


@pytest.mark.parametrize("build", [lambda: rectangle(3, 2, 0.25), lambda: box((2, 1, 1.5), 0.25)])
def test_prolongation_lattice_reproduces_coarse_p1(build):
    _check_prolongation(build())


def test_lattice_fine_mesh_has_uniform_lumped_mass():
    """Every interior T_h node carries the lumped mass h^d: the IB delta's quadrature weight."""
    import ufl

    for dom in (rectangle(2, 1, 0.125), box((1, 1, 1), 0.125)):
        V = fem.functionspace(dom.fine, ("Lagrange", 1))
        m = fem.assemble_vector(fem.form(ufl.TestFunction(V) * ufl.dx))
        x = V.tabulate_dof_coordinates()
        d = dom.gdim
        inside = np.all((x[:, :d] > dom.lower + 1e-3 * dom.h) & (x[:, :d] < dom.upper - 1e-3 * dom.h), axis=1)
        assert np.allclose(m.array[inside], dom.h**d, rtol=1e-12)


def test_prolongation_refined_mesh():
    gb = pytest.importorskip("rbc_fem.domain.gmsh_builders")
    _check_prolongation(gb.rectangle_gmsh(3, 2, 0.25))


def test_periodic_restriction_corners_and_edges():
    """A box periodic in all axes: R maps every face/edge/corner node to its single master."""
    dom = box((1.0, 1.5, 2.0), 0.25)
    V = fem.functionspace(dom.fine, ("Lagrange", 1, (3,)))
    L = dom.lengths
    pm = periodic_map(V, dom, (0, 1, 2))
    nx = [int(round(L[a] / dom.h)) for a in range(3)]
    assert pm.n_reduced_global == 3 * np.prod(nx)  # (n+1)^3 nodes, one per periodic class
    # a smooth periodic field with non-zero normal derivative on every seam
    f = lambda x: np.vstack([np.sin(2 * np.pi * (x[0] / L[0] + x[1] / L[1]) + 0.3),
                             np.cos(2 * np.pi * x[2] / L[2] + 0.7), np.sin(2 * np.pi * x[1] / L[1] + 1.1)])
    full = fem.Function(V)
    full.interpolate(f)
    # reduced values = the masters' values; R must reproduce the field at every node
    red = pm.create_reduced_vec()
    cnt = pm.create_reduced_vec()
    ones = pm.create_full_vec()
    ones.set(1.0)
    pm.R.multTranspose(ones, cnt)
    pm.R.multTranspose(full.x.petsc_vec, red)
    red.pointwiseDivide(red, cnt)
    back = pm.create_full_vec()
    pm.R.mult(red, back)
    n = V.dofmap.index_map.size_local * 3
    assert np.abs(back.array - full.x.array[:n]).max() < 1e-13
    # the corner class has 8 members, an edge class 4, a face class 2
    counts = np.sort(np.unique(cnt.array / 1.0))
    assert set(np.round(counts).astype(int)) == {1, 2, 4, 8}


def test_non_periodic_mesh_is_refused():
    dom = rectangle(2, 1, 0.25)
    V = fem.functionspace(dom.fine, ("Lagrange", 1))
    with pytest.raises(ValueError, match="axis 2 does not exist"):
        periodic_map(V, dom, (2,))
