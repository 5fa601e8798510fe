"""The discrete delta (2.68) and the lattice coupling: identities, adjointness, exactness."""

import numpy as np
import pytest

from rbc_fem.domain import box, rectangle
from rbc_fem.fluid import FlowConditions, FluidSystem, Wall
from rbc_fem.ib import LatticeCoupling, peskin4
from rbc_fem.params import FluidParameters


@pytest.mark.parametrize("r", np.linspace(0.0, 1.0, 41))
def test_kernel_identities_for_every_shift(r):
    j = np.arange(-3, 5)
    phi = peskin4(r - j)
    assert abs(phi.sum() - 1) < 1e-14
    assert abs(((r - j) * phi).sum()) < 1e-14
    assert abs((phi**2).sum() - 3 / 8) < 1e-14


def _systems():
    yield FluidSystem(rectangle(6, 4, 0.25), FluidParameters(),
                      FlowConditions(walls=[Wall(("xmin", "xmax", "ymin", "ymax"))]))
    yield FluidSystem(rectangle(8, 4, 0.25), FluidParameters(),
                      FlowConditions(periodic=(0,), walls=[Wall(("ymin", "ymax"))]))
    yield FluidSystem(box((2, 2, 2), 0.25), FluidParameters(),
                      FlowConditions(periodic=(0, 2), walls=[Wall(("ymin", "ymax"))]))


@pytest.mark.parametrize("system", list(_systems()), ids=["2d-walls", "2d", "3d"])
def test_spread_is_the_transpose_of_interpolate(system):
    cpl = LatticeCoupling(system)
    rng = np.random.default_rng(2)
    d = system.d
    lo, hi = system.domain.lower, system.domain.upper
    X = lo + (hi - lo) * rng.random((60, d))  # anywhere, also across the periodic seam and near walls
    X[:5, 0] = hi[0] - 1e-3 * system.domain.h  # on the seam
    F = rng.standard_normal((60, d))
    u = system.new_velocity()
    u.array[:] = rng.standard_normal(u.getLocalSize())
    b = system.new_velocity()
    b.zeroEntries()
    cpl.spread(F, X, b)
    lhs = (cpl.interpolate(u, X) * F).sum()
    rhs = system.comm.allreduce(float(u.getArray() @ b.getArray()))
    assert abs(lhs - rhs) < 1e-13 * (abs(lhs) + abs(rhs))
    # away from walls the weights are a partition of unity: total force is conserved
    st = cpl.stencil(X)
    W = system.domain.h * 2
    walled = [a for a in range(d) if a not in system.flow.periodic]
    inside = np.all((X[:, walled] > lo[walled] + W) & (X[:, walled] < hi[walled] - W), axis=1)
    assert np.allclose(st.weight_sum[inside], 1.0, atol=1e-14)
    Fi = np.zeros_like(F)
    Fi[inside] = F[inside]
    b.zeroEntries()
    cpl.spread(Fi, X, b)
    total = system.comm.allreduce(b.getArray().reshape(-1, d).sum(axis=0))
    assert np.allclose(total, Fi.sum(axis=0), atol=1e-13 * np.abs(Fi).sum())


@pytest.mark.parametrize("system", list(_systems()), ids=["2d-walls", "2d", "3d"])
def test_linear_fields_are_interpolated_exactly(system):
    d = system.d
    A = np.arange(1, d * d + 1).reshape(d, d) * 1e3
    c = np.arange(1, d + 1) * 1e-3
    lo, hi = system.domain.lower, system.domain.upper
    # linear along the non-periodic axes, constant along periodic ones (to stay periodic)
    A[:, list(system.flow.periodic)] = 0.0
    u = system.from_callable(lambda x: (c[:, None] + A @ x[:d]))
    rng = np.random.default_rng(4)
    margin = 2.5 * system.domain.h  # the kernel's support stays off the walls
    X = lo + margin + (hi - lo - 2 * margin) * rng.random((40, d))
    U = LatticeCoupling(system).interpolate(u, X)
    exact = c[None, :] + X @ A.T
    assert np.abs(U - exact).max() < 1e-12 * np.abs(exact).max()
