"""The run-time guard on a 3D cell (issue 23 item 4): every check triggered by a constructed state of
the level-2 network in a small shear box, the §4.2.2 bounds as defaults, and a deliberately unstable
explicit run stopped with its cause, a suggested Δt and the last good checkpoint."""

from __future__ import annotations

import numpy as np
import pytest

from rbc_fem.guard import Guard, inverted_triangles, local_area_bound, triangle_neighbours
from rbc_fem.scene import validate


def doc3d(**kw):
    d = {"domain": {"kind": "box", "size_um": [12.0, 8.0, 12.0], "h_um": 0.5},
         "flow": {"kind": "shear", "capillary_number": 0.5},
         "cell": {"model": "network3d", "axis": [0.0, 1.0, 0.0], "coupling": "explicit"},
         "time": {"dt": 1e-7, "t_end": 1.0}, "output": {"xdmf": False, "plots": False}}
    d.update(kw)
    return d


@pytest.fixture(scope="module")
def sim():
    from rbc_fem.simulation import Simulation

    return Simulation(validate(doc3d(), "g3d"))


def _check(sim, X, U=None, **options):
    """The guard's verdict on the cell at X (velocity U), the other state as built."""
    keep = sim.cell.X.copy(), sim.cell.U.copy()
    guard = Guard(sim, {**sim.scene["guard"], **options})
    try:
        sim.cell.X = X
        if U is not None:
            sim.cell.U = U
        return guard.check()
    finally:
        sim.cell.X, sim.cell.U = keep


def test_the_default_bounds_are_the_dissertations(sim):
    g = sim.scene["guard"]
    assert (g["volume_tolerance"], g["surface_area_tolerance"], g["local_area_tolerance"]) == (4e-3, 7e-3, "auto")
    assert [local_area_bound(n) for n in (50, 194, 770, 3074)] == [0.01, 0.01, 0.02, 0.05]
    assert Guard(sim, g).local_area_tolerance == 0.01
    assert _check(sim, sim.cell.X.copy()) is None


def test_triangle_neighbours_of_the_sphere_and_an_inverted_triangle():
    from rbc_fem.membrane.sphere import level0, subdivide

    X, T = subdivide(*level0())
    nb = triangle_neighbours(T)
    assert nb.shape == T.shape and np.all(nb != np.arange(len(T))[:, None])
    shared = [len(set(T[i]) & set(T[j])) for i in range(len(T)) for j in nb[i]]
    assert set(shared) == {2}
    assert inverted_triangles(X, T, nb).size == 0
    X = X / np.linalg.norm(X, axis=1)[:, None]
    i = int(np.flatnonzero((T == 0).any(axis=1))[0])
    a, b = [v for v in T[i] if v != 0]
    Y = X.copy()
    Y[0] = X[a] + X[b] - X[0]  # node 0 slid across the edge a-b: triangle i turned over
    assert i in inverted_triangles(Y, T, nb)
    for s in (0.9, 0.5):  # pushed in along its normal: a dent, no triangle turned over
        Y = X.copy()
        Y[0] *= s
        assert inverted_triangles(Y, T, nb).size == 0
    Y[0] = -0.5 * X[0]  # through the centre: its star folds through the cell
    assert set(np.flatnonzero((T == 0).any(axis=1))) <= set(inverted_triangles(Y, T, nb))
    with pytest.raises(ValueError, match="not closed"):
        triangle_neighbours(T[1:])


def _centre(X):
    return X.mean(axis=0)


def test_each_check_is_triggered_by_a_constructed_state(sim):
    X0 = sim.cell.X.copy()
    c = _centre(X0)
    h = sim.domain.h
    # non-finite
    X = X0.copy()
    X[3, 1] = np.nan
    assert _check(sim, X).check == "non-finite"
    # a vertex beyond the wall y = 8 µm
    X = X0.copy()
    X[int(np.argmax(X[:, 1])), 1] = 8.05e-6
    s = _check(sim, X)
    assert s.check == "wall" and "crossed a wall (y range" in s.message
    # a vertex moving 1.5 lattice cells in the step
    U = np.zeros_like(X0)
    U[7, 0] = 1.5 * h / sim.dt
    s = _check(sim, X0.copy(), U)
    assert s.check == "cfl" and "1.5 mesh cells" in s.message
    # energy growth beyond × 100: a 30 % uniform stretch
    assert _check(sim, c + 1.3 * (X0 - c)).check == "energy"
    # volume +0.6 % (area +0.4 %): a uniform scaling by 1.002
    s = _check(sim, c + 1.002 * (X0 - c))
    assert s.check == "volume" and "volume drift +0.6" in s.message and "±0.400%" in s.message
    # at dt = 1e-7 s, below the stable estimate: a drift Δt does not cure (measured: stable_dt.py --3d)
    assert "a smaller dt does not cure" in s.message and s.suggested_dt == sim.dt
    # area: a volume-keeping stretch diag(s, 1/√s, 1/√s) changes the area only
    st = np.array([1.06, 1.06 ** -0.5, 1.06 ** -0.5])
    s = _check(sim, c + (X0 - c) * st)
    assert s.check == "area" and "±0.700%" in s.message
    # local area: one node slid along the surface (global area and volume change far less)
    X = X0.copy()
    k = 11
    nbrs = np.unique(sim.membrane.cells[(sim.membrane.cells == k).any(axis=1)])
    X[k] += 0.15 * (X0[nbrs[nbrs != k][0]] - X0[k])
    s = _check(sim, X)
    assert s.check == "local_area" and "beyond ±1.000%" in s.message
    assert _check(sim, X, local_area_tolerance=0.5) is None
    # an inverted triangle: node k slid across the opposite edge of one of its triangles
    X = X0.copy()
    tri = sim.membrane.cells[np.flatnonzero((sim.membrane.cells == k).any(axis=1))[0]]
    a, b = [v for v in tri if v != k]
    X[k] = X0[a] + X0[b] - X0[k]
    s = _check(sim, X, volume_tolerance=1.0, surface_area_tolerance=1.0, energy_growth=1e6)
    assert s.check == "inverted" and "inverted triangle" in s.message


def test_the_guard_keeps_the_local_area_reference_of_the_runs_start(sim):
    g = Guard(sim, sim.scene["guard"])
    state = g.state()
    assert np.array_equal(state["guard_local_areas"], g.areas0)
    g2 = Guard(sim, sim.scene["guard"])
    g2.areas0 = g2.areas0 * 1.5
    g2.set_state(state)
    assert np.array_equal(g2.areas0, g.areas0)


def test_an_unstable_explicit_3d_run_is_stopped_with_cause_advice_and_last_good_checkpoint(tmp_path):
    """Δt = 2e-5 s is ~10x the measured explicit limit of this cell (1.7e-6 s, benchmarks/stable_dt.py
    --3d): the guard stops it within a few steps, names the IB stiffness limit and suggests 0.8x
    the estimate; checkpoint_last_good.npz holds a state that passed the checks."""
    from rbc_fem.checkpoint import read_checkpoint
    from rbc_fem.run import run_scene

    s = run_scene(validate(doc3d(time={"dt": 2e-5, "t_end": 1.0}), "g3d"), tmp_path / "o", steps=20,
                  progress=False, log=lambda *a: None)
    g = s["guard"]
    assert s["status"] == "stopped by guard" and g["step"] <= 20
    assert "explicit immersed-boundary stiffness limit" in g["message"]
    assert g["suggested_dt"] < 2e-6
    from rbc_fem._dolfinx import MPI

    meta, state = read_checkpoint(tmp_path / "o" / "checkpoint_last_good.npz", MPI.COMM_WORLD)
    assert int(state["last_good"]) == g["step"] and int(state["n"]) == g["step"] - 1  # checked every step
    assert np.all(np.isfinite(state["X"]))


def test_dt_auto_for_the_3d_cell_keeps_the_measured_margin(sim):
    """time.dt = "auto" (explicit) for this cell: dt_safety 0.5 × the calibrated estimate
    (0.4 × the model's 2.76e-6 s) = 5.52e-7 s, 3.1x below the blow-up threshold measured by
    ``benchmarks/stable_dt.py --3d`` (stable 1.70e-6 s, unstable 1.86e-6 s)."""
    from rbc_fem.ib.stability import CALIBRATION, auto_time_step

    dt, why = auto_time_step(sim.membrane, sim.X0, sim.flow, sim.domain.h, 3, sim.fluid_params,
                             sim.scene["numerics"], "explicit", False, 1.0)
    assert CALIBRATION[3] == 0.4 and "explicit IB estimate" in why
    assert dt == pytest.approx(5.52e-7, rel=2e-3)
    assert 1.70e-6 / dt > 3.0
