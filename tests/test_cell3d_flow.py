"""The 3D cell in flow (issue 23, item 5): the §4.1 level-2 network through the scenes' semi-implicit
coupling, on the monolithic step with the Krylov route and the tabulated mobility (the direct
solve declines in 3D: footprints of ~10⁴ dofs). A 12 × 10 × 12 µm box at h = 1/2 µm keeps each
case to seconds; the 20 µm box of §4.2.3 is benchmarks/cell3d_step.py's."""

import numpy as np
import pytest

from rbc_fem.ib.stability import explicit_dt_estimate, membrane_stiffness
from rbc_fem.params import FluidParameters
from rbc_fem.scene import validate
from rbc_fem.simulation import Simulation

UM = 1e-6
BOX = {"kind": "box", "size_um": [12.0, 10.0, 12.0], "h_um": 0.5}


def _doc(flow, dt, **cell):
    return {"domain": BOX, "flow": flow,
            "cell": {"model": "network3d", "level": 2, "center_um": [6.0, 5.0, 6.0], "axis": [0.0, 1.0, 0.0],
                     **cell},
            "time": {"dt": dt, "t_end": 1.0}, "output": {"every": 1000, "plots": False, "xdmf": False}}


def _estimate(sim):
    fp = FluidParameters()
    return explicit_dt_estimate(membrane_stiffness(sim.membrane, sim.X0), sim.domain.h, fp.rho, fp.mu, 3)


@pytest.fixture(scope="module")
def rest_box():
    """The cell at rest in the box, and the explicit estimate for it (≈ 4e-8 s)."""
    sim = Simulation(validate(_doc({"kind": "rest"}, 1e-6), "rest3d"))
    return sim, _estimate(sim)


def test_a_stretched_3d_cell_relaxes_at_rest_keeping_its_volume(rest_box):
    """The rest shape stretched by 10 % along x (volume kept: 1.1 × 1.1^-½ × 1.1^-½), in fluid at
    rest, semi-implicit at 250× the explicit estimate: the membrane energy falls at every step
    (to below a third in 20 steps), the volume stays within the dissertation's ±0.4 % (§4.2.3) and
    the global area within ±0.7 %; the centroid moves by less than 0.01 µm (GMRES's tolerance
    1e-2: measured 1.3 nm)."""
    sim0, est = rest_box
    dt = 250 * est
    sim = Simulation(validate(_doc({"kind": "rest"}, dt), "relax3d"))
    ib, m = sim.cell, sim.membrane
    c = sim.X0.mean(axis=0)
    X = c + (sim.X0 - c) * np.array([1.1, 1.1**-0.5, 1.1**-0.5])
    ib.X = X.copy()
    E = [m.energy(X)]
    inv0 = m.invariants(sim.X0)
    for _ in range(20):
        sim.step()
        E.append(m.energy(ib.X))
    inv = m.invariants(ib.X)
    vol, area = inv["volume"] / inv0["volume"] - 1, inv["area"] / inv0["area"] - 1
    print(f"dt = {dt:.2e} s ({dt / est:.0f}x), E/E0 {E[-1] / E[0]:.3f}, volume {vol:.2e}, area {area:.2e}, "
          f"GMRES its {ib.iterations}, {ib.costs()['preconditioner_from']}")
    assert ib.solve == "krylov" and ib.costs()["preconditioner_from"] == "table"
    assert np.all(np.diff(E) < 0) and E[-1] < E[0] / 3
    assert abs(vol) < 4e-3 and abs(area) < 7e-3
    assert np.abs(ib.X.mean(axis=0) - c).max() < 1e-2 * UM


def test_a_3d_cell_carried_by_a_uniform_flow_keeps_its_shape(rest_box):
    """Both walls moving at U = 1 mm/s and the fluid moving with them (a uniform flow): the cell is
    carried along at U (centroid speed within 0.1 %) and keeps its rest shape (to 1e-4 of its
    diameter over 20 steps at 250× the explicit estimate)."""
    from rbc_fem.fluid import FlowConditions, FluidSystem, Wall
    from rbc_fem.fluid.monolithic import MonolithicStokes
    from rbc_fem.ib.implicit import SemiImplicitIB

    sim0, est = rest_box
    U, dt = 1e-3, 250 * est
    s = FluidSystem(sim0.domain, FluidParameters(),
                    FlowConditions(periodic=(0, 2), walls=[Wall(("ymin", "ymax"), [U, 0.0, 0.0])]))
    fl = MonolithicStokes(s, dt)
    fl.set_velocity(lambda x: np.vstack([U + 0 * x[0], 0 * x[0], 0 * x[0]]))
    ib = SemiImplicitIB(fl, sim0.membrane, sim0.X0, solve="krylov", hessian_terms=sim0.membrane.stiff_terms)
    for _ in range(20):
        ib.step()
    Y0, Y = sim0.X0 - sim0.X0.mean(axis=0), ib.X - ib.X.mean(axis=0)
    speed = (ib.X.mean(axis=0) - sim0.X0.mean(axis=0)) / (20 * dt)
    print(f"centroid speed / U {speed / U}, shape change {np.abs(Y - Y0).max() / (8 * UM):.2e} of 8 µm")
    assert abs(speed[0] / U - 1) < 1e-3 and np.abs(speed[1:]).max() < 1e-6 * U
    assert np.abs(Y - Y0).max() < 1e-4 * 8 * UM


def test_a_3d_run_restarts_bit_for_bit(tmp_path, rest_box):
    """A level-2 cell in shear (Ca = 0.5) run 4 steps straight, and 2 + 2 steps from the first leg's
    checkpoint: every array of the two final checkpoints is equal (the tabulated mobility is taken
    again from the checkpointed source positions)."""
    from rbc_fem.run import run_scene

    sim0, est = rest_box
    doc = _doc({"kind": "shear", "capillary_number": 0.5}, 200 * est)
    quiet = {"progress": False, "log": lambda *a: None}
    run_scene(validate(doc, "c3d"), tmp_path / "straight", steps=4, **quiet)
    run_scene(validate(doc, "c3d"), tmp_path / "first", steps=2, **quiet)
    run_scene(validate(doc, "c3d"), tmp_path / "second", steps=2, restart=tmp_path / "first" / "checkpoint.npz",
              **quiet)
    a, b = np.load(tmp_path / "straight" / "checkpoint.npz"), np.load(tmp_path / "second" / "checkpoint.npz")
    assert sorted(a.files) == sorted(b.files) and a["r0/table_sources"].size > 0
    for k in a.files:
        assert np.array_equal(a[k], b[k]), k
    assert int(b["r0/n"]) == 4 and np.abs(a["r0/X"] - sim0.X0).max() > 1e-4 * UM  # it moved


SCRIPT = r'''
import json, sys, warnings
import numpy as np
warnings.simplefilter("ignore")
from rbc_fem._dolfinx import MPI
from rbc_fem.scene import validate
from rbc_fem.simulation import Simulation
doc = {"domain": {"kind": "box", "size_um": [12.0, 10.0, 12.0], "h_um": 0.5},
       "flow": {"kind": "shear", "capillary_number": 0.5},
       "cell": {"model": "network3d", "level": 2, "center_um": [6.2, 5.1, 5.9], "axis": [0.0, 1.0, 0.0],
                "implicit_solve": "krylov", "rtol": 1e-8},
       "time": {"dt": 1e-4, "t_end": 1.0}, "output": {"every": 1000, "plots": False, "xdmf": False}}
sim = Simulation(validate(doc, "mpi3d"))
for _ in range(4):
    sim.step()
if MPI.COMM_WORLD.rank == 0:
    json.dump({"X": sim.cell.X.tolist(), "X0": sim.X0.tolist(), "tables": sim.cell.mobility.table.builds},
              open(f"X_{MPI.COMM_WORLD.size}.json", "w"))
'''


@pytest.mark.mpi
@pytest.mark.heavy  # two 3D set-ups and runs; the 3D test membrane's serial = 2 ranks is heavy too
def test_a_3d_cell_in_shear_on_two_ranks_equals_the_serial_run(tmp_path):
    """The Krylov route with the tabulated mobility over PETSc's distributed solves (the monolithic
    step on 2 ranks: MUMPS): node positions after 4 steps of 1e-4 s at GMRES rtol 1e-8 equal the
    serial run's (to 1e-9 of the cell's radius), with the same tables taken."""
    import json

    from conftest import run_script

    run_script(SCRIPT, tmp_path, ranks=1)
    run_script(SCRIPT, tmp_path, ranks=2)
    a, b = (json.loads((tmp_path / f"X_{n}.json").read_text()) for n in (1, 2))
    X1, X2, X0 = np.array(a["X"]), np.array(b["X"]), np.array(a["X0"])
    d = np.abs(X1 - X2).max() / (4 * UM)
    print(f"serial vs 2 ranks: {d:.1e} of 4 µm; moved {np.abs(X1 - X0).max() / UM:.3f} µm; tables {a['tables']}")
    assert a["tables"] == b["tables"] > 0 and d < 1e-9 and np.abs(X1 - X0).max() > 1e-3 * UM
