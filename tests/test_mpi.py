"""Serial and `mpiexec -n 2` runs agree to 1e-10 (relative) after a fixed number of steps."""

import json

import numpy as np
import pytest

from conftest import run_script

SCRIPT = r'''
import json, sys
import numpy as np
from rbc_fem._dolfinx import MPI, PETSc
opts = PETSc.Options()
opts["rbc_diffusion_ksp_rtol"] = 1e-14   # converged to round-off: the comparison is about the method
from rbc_fem.domain import box, rectangle
from rbc_fem.fluid import FlowConditions, FluidSystem, Inflow, LieSplitting, Outflow, Wall, BodyForce, parabolic_profile
from rbc_fem.fluid.spaces import owned_dof_coordinates
from rbc_fem.params import FluidParameters

case, route = sys.argv[1], sys.argv[2]
comm = MPI.COMM_WORLD
if case == "shear2d":
    dom = rectangle(8, 4, 0.25)
    flow = FlowConditions(periodic=(0,), walls=[Wall(("ymin",), (-2e-3, 0)), Wall(("ymax",), (2e-3, 0))])
    u0 = lambda x: np.vstack([1e-3 * np.sin(2 * np.pi * x[0] / 8e-6) * np.sin(np.pi * x[1] / 4e-6), 0 * x[0]])
elif case == "channel2d":
    dom = rectangle(8, 4, 0.25)
    flow = FlowConditions(walls=[Wall(("ymin", "ymax"))], inflows=[Inflow(("xmin",), parabolic_profile(0, 1, 0, 4e-6, 1e-3, 2))],
                          outflows=[Outflow(("xmax",))])
    u0 = lambda x: np.vstack([0 * x[0], 0 * x[0]])
else:
    dom = box((4, 2, 4), 0.25)
    flow = FlowConditions(periodic=(0, 2), walls=[Wall(("ymin",), (-1e-3, 0, 0)), Wall(("ymax",), (1e-3, 0, 0))],
                          body_forces=[BodyForce((0, 0, 1e4))])
    u0 = lambda x: np.vstack([0 * x[0], 1e-3 * np.sin(2 * np.pi * x[0] / 4e-6) * np.sin(np.pi * x[1] / 2e-6), 0 * x[0]])
s = FluidSystem(dom, FluidParameters(), flow)
ls = LieSplitting(s, 2e-8, projection=route)
ls.set_velocity(u0)
for _ in range(8):
    ls.step()
uf = s.to_function(ls.u)
pf = s.pressure_function(ls.p)
x = owned_dof_coordinates(s.V)
d = dom.gdim
U = uf.x.array[: x.shape[0] * d].reshape(-1, d)
xq = owned_dof_coordinates(s.Q)
P = pf.x.array[: xq.shape[0]]
X = np.concatenate(comm.allgather(x)); U = np.concatenate(comm.allgather(U))
XQ = np.concatenate(comm.allgather(xq)); P = np.concatenate(comm.allgather(P))
if comm.rank == 0:
    o = np.lexsort(np.round(X / 1e-9).T[::-1]); oq = np.lexsort(np.round(XQ / 1e-9).T[::-1])
    json.dump({"u": U[o].tolist(), "p": P[oq].tolist(),
               "fast": [ls.projection.fast is not None, ls.diffusion.fast is not None]}, open(f"out_{comm.size}.json", "w"))
'''


@pytest.mark.mpi
@pytest.mark.parametrize("case,route", [("shear2d", "schur"), ("channel2d", "uzawa"), ("shear3d", "schur")])
def test_serial_equals_two_ranks(tmp_path, case, route):
    run_script(SCRIPT, tmp_path, ranks=1, args=(case, route))
    run_script(SCRIPT, tmp_path, ranks=2, args=(case, route))
    a = json.loads((tmp_path / "out_1.json").read_text())
    b = json.loads((tmp_path / "out_2.json").read_text())
    # the lattice solvers run in the periodic cases, on 2 ranks in slabs (rbc_fem.fluid.lattice_mpi)
    assert a["fast"] == [route == "schur" and case != "channel2d", case != "channel2d"] and b["fast"] == a["fast"]
    for key in ("u", "p"):
        x, y = np.array(a[key]), np.array(b[key])
        rel = np.abs(x - y).max() / np.abs(x).max()
        print(case, key, "relative difference", rel)
        assert rel < 1e-10, (case, key, rel)


THREADS = r'''
import os
import rbc_fem._dolfinx as d
import scipy.sparse.linalg  # noqa: F401  (SuperLU and ARPACK: scipy's own OpenBLAS)
from threadpoolctl import threadpool_info
blas = {i["filepath"]: i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"}
import glob, os, scipy
# a scipy wheel ships its own OpenBLAS (numpy's is in numpy.libs): it must be among the capped ones
own = glob.glob(os.path.join(os.path.dirname(os.path.dirname(scipy.__file__)), "scipy.libs", "*openblas*"))
assert not own or any("scipy.libs" in f for f in blas), blas
blas = list(blas.values())
comm = d.MPI.COMM_WORLD
rows = comm.gather((comm.size, d.blas_threads, max(blas), os.cpu_count()), root=0)
if comm.rank == 0:  # one writer: the ranks' lines would interleave
    for r in rows:
        print("CAP", *r)
'''


def test_blas_threads_are_capped_per_rank(tmp_path, monkeypatch):
    """Serially and under mpiexec -n 2 numpy's BLAS runs one thread per process (two ranks'
    spinning OpenBLAS threads on two cores slowed the semi-implicit coupling's dense solves 7×);
    where the user set OPENBLAS_NUM_THREADS, nothing is changed."""
    for v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        monkeypatch.delenv(v, raising=False)
    for ranks in (1, 2):
        out = run_script(THREADS, tmp_path, ranks=ranks).stdout.split()
        lines = [out[i:i + 5] for i, w in enumerate(out) if w == "CAP"]
        assert len(lines) == ranks and all(c[2] == "1" and int(c[3]) == 1 for c in lines), lines
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "2")
    user = run_script(THREADS, tmp_path, ranks=2).stdout.split()
    assert user[user.index("CAP") + 2] == "None"
