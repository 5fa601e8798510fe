"""A 2D cell coupled to the fluid (explicit IB, §2.3.5): rest state, relaxation, ranks."""

import numpy as np
import pytest

from rbc_fem._dolfinx import MPI
from rbc_fem.domain import rectangle
from rbc_fem.fluid import FlowConditions, FluidSystem, LieSplitting, Wall
from rbc_fem.ib.explicit import ExplicitIB
from rbc_fem.membrane import Ring2DParameters, SpringRing2D, get_rest_shape, signed_area
from rbc_fem.params import FluidParameters

from conftest import serial_and_two_ranks

R0 = 2.8e-6


def _quiescent(h=0.125):
    dom = rectangle(16, 12, h, origin_um=(-8, -6))
    return FluidSystem(dom, FluidParameters(), FlowConditions(periodic=(0,), walls=[Wall(("ymin", "ymax"))]))


@pytest.mark.parametrize("alpha,u_bound", [(0.0, 1e-7), (1.0, 2e-6)])
def test_cell_at_rest_shape_stays_at_rest(alpha, u_bound):
    """The biconcave rest shape (s* = 0.481) in fluid at rest, dissertation k_l, k_b, k_s, N = 76,
    h = 1/8 µm, dt = 1e-8 s, 1500 steps. At α = 0 the rest shape is an equilibrium (spurious
    velocity 2e-8 m/s measured); at α > 0 it is not exactly one: the uniform-bending force it was
    balanced with is weighted by 1 - α, leaving α·F_b,uniform (4.4e-6 N/m at α = 1), which moves it
    by ~1e-4 R0 at ~6e-7 m/s."""
    s = _quiescent()
    rest = get_rest_shape(Ring2DParameters(alpha=alpha), 0.481)
    model = rest.model(alpha=alpha)
    ib = ExplicitIB(LieSplitting(s, 1e-8, advection=False), model, rest.X)
    for _ in range(1500):
        ib.step()
    umax = s.comm.allreduce(float(np.abs(ib.fluid.u.getArray()).max()), op=MPI.MAX)
    print(f"alpha={alpha}: max |u| = {umax:.2e} m/s, max |X - X0| / R0 = {np.abs(ib.X - rest.X).max() / R0:.2e}")
    assert umax < u_bound
    assert np.abs(ib.X - rest.X).max() < 2e-4 * R0
    assert abs(model.area(ib.X) / model.area(rest.X) - 1) < 1e-5


@pytest.mark.parametrize("midpoint", [False, True])
def test_ellipse_relaxes_and_keeps_its_area(midpoint):
    """An elliptical ring (3.5 × 2 µm) with a uniform natural state relaxes in fluid at rest; the
    enclosed area changes by 9.6e-6 relative over 5000 steps (measured), bound 0.1 % (§3.1.1)."""
    s = _quiescent()
    th = np.linspace(0, 2 * np.pi, 76, endpoint=False)
    X0 = np.stack([3.5e-6 * np.cos(th), 2.0e-6 * np.sin(th)], axis=1)
    m = SpringRing2D(Ring2DParameters(alpha=1.0), theta0=np.zeros(76), area_target=signed_area(X0))
    ib = ExplicitIB(LieSplitting(s, 1e-8, advection=False), m, X0, midpoint=midpoint)
    energies = [m.energy(X0)]
    for k in range(5):
        for _ in range(500):
            ib.step()
        energies.append(m.energy(ib.X))
    loss = signed_area(ib.X) / signed_area(X0) - 1
    print("area change", loss, "energy ratio", energies[-1] / energies[0])
    assert abs(loss) <= 1e-3
    assert np.all(np.diff(energies) < 0) and energies[-1] < 0.05 * energies[0]  # it relaxes


SCRIPT = r'''
import json, numpy as np
from rbc_fem._dolfinx import MPI, PETSc
PETSc.Options()["rbc_diffusion_ksp_rtol"] = 1e-14
from rbc_fem.domain import rectangle
from rbc_fem.fluid import FlowConditions, FluidSystem, LieSplitting, Wall
from rbc_fem.ib.explicit import ExplicitIB
from rbc_fem.membrane import Ring2DParameters, get_rest_shape
from rbc_fem.params import FluidParameters
dom = rectangle(16, 12, 0.25, origin_um=(-8, -6))
s = FluidSystem(dom, FluidParameters(), FlowConditions(periodic=(0,), walls=[Wall(("ymin",), (-3e-3, 0)), Wall(("ymax",), (3e-3, 0))]))
rest = get_rest_shape(Ring2DParameters(alpha=0.5), 0.481)
ib = ExplicitIB(LieSplitting(s, 1e-8), rest.model(), rest.X * np.array([1.02, 0.98]) + np.array([7.9e-6, 0.0]), midpoint=True)
for _ in range(40):
    ib.step()
if MPI.COMM_WORLD.rank == 0:
    json.dump(ib.X.tolist(), open(f"X_{MPI.COMM_WORLD.size}.json", "w"))
'''


@pytest.mark.mpi
def test_cell_serial_equals_two_ranks(tmp_path):
    """A cell across the periodic seam in shear flow: positions agree between 1 and 2 ranks."""
    a, b = serial_and_two_ranks(SCRIPT, tmp_path)
    d = np.abs(a - b).max() / R0
    print("max position difference / R0", d)
    assert d < 1e-10
