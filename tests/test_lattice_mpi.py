"""The lattice Fourier solvers on several ranks (:mod:`rbc_fem.fluid.lattice_mpi`): the transforms in
slabs against the serial solver, and the monolithic step on 2 ranks against one."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import serial_and_two_ranks
from rbc_fem._dolfinx import MPI


@pytest.mark.parametrize("shape, dirichlet", [((8, 7, 6), (False, True, False)), ((6, 9), (False, True)),
                                              ((8, 5, 7), (False, True, True)), ((5, 6), (False, False))])
def test_slab_transforms_solve_the_lattice_diffusion_operator(shape, dirichlet):
    """(α h^d + μ h^{d-2} L) x = b with the 5/7-point Laplacian L applied by finite differences
    (periodic wrap; identity rows on the walls, whose columns the interior rows do not see): the
    slab solve on one rank inverts it to round-off."""
    from rbc_fem.fluid.lattice_mpi import SlabTransforms

    h, alpha, mu = 0.3, 2.0, 0.7
    d = len(shape)
    t = SlabTransforms(MPI.COMM_SELF, shape, dirichlet, h, alpha, mu)
    rng = np.random.default_rng(3)
    x = rng.standard_normal(shape + (2,))
    inner = tuple(slice(1, -1) if w else slice(None) for w in dirichlet)
    xz = np.zeros_like(x)  # the interior rows do not see the walls (their columns are eliminated)
    xz[inner] = x[inner]
    lap = sum(2 * xz - np.roll(xz, 1, a) - np.roll(xz, -1, a) for a in range(d))
    Ax = x.copy()  # the walls' identity rows
    Ax[inner] = (alpha * h**d * xz + mu * h ** (d - 2) * lap)[inner]
    got = t.solve(Ax.copy())
    assert np.abs(got - x).max() < 1e-12 * np.abs(x).max()


STEP = r'''
import json, sys
import numpy as np
from rbc_fem._dolfinx import MPI
from rbc_fem.domain import box, rectangle
from rbc_fem.fluid import FlowConditions, FluidSystem, Wall
from rbc_fem.fluid import LieSplitting
from rbc_fem.fluid.monolithic import MonolithicStokes
from rbc_fem.params import FluidParameters
case, scheme = sys.argv[1], sys.argv[2]
comm = MPI.COMM_WORLD
if case == "2d":
    dom, periodic = rectangle(8, 4, 1 / 4), (0,)
elif case == "3d":
    dom, periodic = box((4, 4, 3), 1 / 4), (0, 2)
else:  # the duct: periodic along z only
    dom, periodic = box((4, 3, 4), 1 / 4), (2,)
d = dom.gdim
if case == "duct":
    flow = FlowConditions(periodic=periodic, walls=[Wall(("xmin", "xmax", "ymin", "ymax"), [0.0] * d)])
else:
    flow = FlowConditions(periodic=periodic, walls=[Wall(("ymax",), [1e-3] + [0.0] * (d - 1)),
                                                   Wall(("ymin",), [-1e-3] + [0.0] * (d - 1))])
s = FluidSystem(dom, FluidParameters(), flow)
st = MonolithicStokes(s, 1e-5) if scheme == "monolithic" else LieSplitting(s, 1e-7)
X = s.node_coordinates()
for a in periodic:  # the periodic image a rank holds may be either end
    X[:, a] = np.round(X[:, a] - dom.lower[a], 12) % np.round(dom.lengths[a], 12)
load = s.new_velocity()
f = load.array.reshape(-1, d)
f[:] = 0.0
f[:, 0] = 1e-12 * np.sin(2 * np.pi * X[:, 1] / dom.upper[1]) * np.cos(2 * np.pi * X[:, d - 1] / dom.upper[d - 1])
for _ in range(3):
    st.step(load)
u = np.vstack(comm.allgather(st.u.getArray(readonly=True).reshape(-1, d)))
Xa = np.vstack(comm.allgather(X))
order = np.lexsort(np.round(Xa, 12).T[::-1])
if comm.rank == 0:
    names = st.linear_solvers()
    json.dump({"solver": " ".join(v for k, v in names.items() if k not in ("advection", "saddle_divergence")),
               "advection": names.get("advection"), "divergence": names.get("saddle_divergence"),
               "u": u[order].tolist()}, open(f"X_{comm.size}.json", "w"))
'''


@pytest.mark.parametrize("scheme, serial, distributed", [
    ("monolithic", "LatticeStokesSchur", "DistributedStokesSchur"),
    ("lie", "LatticeHelmholtz LatticeSchur", "DistributedHelmholtz GatheredSolver")])
@pytest.mark.parametrize("case", ["2d", "3d", "duct"])
def test_fluid_step_on_two_ranks_equals_one(case, scheme, serial, distributed, tmp_path):
    """Three fluid steps (moving walls, a load): on 2 ranks by the slab transforms, serially by the
    serial lattice solvers; the same velocity to round-off (the monolithic step: one saddle solve;
    the Lie step: its diffusion and its projection's pressure solve, and its advection by the
    lattice stencil, on 2 ranks in blocks of planes; the saddle solve's B and Bᵀ by their lattice
    stencil, on 2 ranks on the slabs), as the step's ``linear_solvers``
    (the run summary's ``fluid_solvers``) says."""
    import json

    serial_and_two_ranks(STEP, tmp_path, args=(case, scheme))
    one, two = (json.loads((tmp_path / f"X_{n}.json").read_text()) for n in (1, 2))
    assert one["solver"] == serial and two["solver"] == distributed
    if scheme == "lie":
        assert one["advection"] == "lattice kernel" and two["advection"].startswith("lattice kernel, in planes of axis")
    else:  # B and Bᵀ: the lattice stencil serially and in slabs on 2 ranks, read off the same rows
        assert one["divergence"].startswith("lattice stencil (") and two["divergence"].startswith("lattice stencil in slabs (")
        assert one["divergence"].split("(")[1].rstrip(")") in two["divergence"]  # the classes, taps and reach
    u1, u2 = np.array(one["u"]), np.array(two["u"])
    assert np.abs(u2 - u1).max() < 1e-13 * np.abs(u1).max()


SADDLE = r'''
import json, sys
import numpy as np
from rbc_fem._dolfinx import MPI
from rbc_fem.domain import box, rectangle
from rbc_fem.fluid import FlowConditions, FluidSystem, Wall
from rbc_fem.fluid.monolithic import MonolithicStokes
from rbc_fem.params import FluidParameters
case = sys.argv[1]
comm = MPI.COMM_WORLD
dom, periodic = (box((4, 4, 3), 1 / 4), (0, 2)) if case == "3d" else (rectangle(1.5, 2, 1 / 4), (0,))
d = dom.gdim
flow = FlowConditions(periodic=periodic, walls=[Wall(("ymax",), [1e-3] + [0.0] * (d - 1)),
                                               Wall(("ymin",), [-1e-3] + [0.0] * (d - 1))])
fast = MonolithicStokes(FluidSystem(dom, FluidParameters(), flow), 1e-5).stokes.fast
n = fast._u.getLocalSize() + fast._p.getLocalSize()
b = np.random.default_rng(comm.rank).standard_normal((n, 2))  # two columns: each solved on its own
x1 = fast.solve_array(b)
on = fast.slab_stencil is not None
fast.slab_stencil = None
x2 = fast.solve_array(b)
err = comm.allreduce(float(np.abs(x1 - x2).max()), op=MPI.MAX) / comm.allreduce(float(np.abs(x2).max()), op=MPI.MAX)
if comm.rank == 0:
    json.dump({"route": fast.stencil_route, "on": on, "err": err}, open("X_2.json", "w"))
'''


@pytest.mark.parametrize("case", ["3d", "thin"])
def test_saddle_solve_by_the_slab_stencil_equals_the_one_by_petsc_products(case, tmp_path):
    """On 2 ranks the saddle solve's B u and Bᵀ p by the stencil on the slabs (one all-reduce) give
    PETSc's products' solution to round-off, over several right-hand sides; a slab thinner than the
    stencil's reach allows (3 planes, reach 2, a 6-plane axis) declines it, saying why, and keeps
    PETSc's products."""
    import json

    from conftest import run_script

    run_script(SADDLE, tmp_path, ranks=2, args=(case,))
    got = json.loads((tmp_path / "X_2.json").read_text())
    if case == "3d":
        assert got["on"] and got["route"].startswith("lattice stencil in slabs (")
        assert got["err"] < 1e-12
    else:
        assert not got["on"]
        assert got["route"] == ("PETSc's distributed matrix (a slab of 3 planes with the stencil's reach 2 "
                                "(the slab axis has 6 planes))")
        assert got["err"] == 0.0
