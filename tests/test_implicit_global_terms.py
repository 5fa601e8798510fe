"""The global terms of the 3D network, area (2.20) and volume (2.21), in the semi-implicit coupling's
K (``cell.implicit_terms = "all"``): their rank-one Gauss–Newton parts kept factored
(:mod:`rbc_fem.membrane.stiffness`), and the explicit time-step bound of the stiff volume penalty
they lift (k_V = 5000 N/m²: Δt <= 2e-5 s with the volume explicit, the §4.2.2 scene's note)."""

import numpy as np
import pytest
import scipy.sparse as sp

from rbc_fem.membrane.stiffness import SparsePlusLowRank, stiffness_operator
from rbc_fem.scene import SceneError, validate
from rbc_fem.simulation import Simulation

BOX = {"kind": "box", "size_um": [12.0, 10.0, 12.0], "h_um": 0.5}


def _doc(dt, terms, k_V=5000.0):
    return {"domain": BOX, "flow": {"kind": "rest"},
            "cell": {"model": "network3d", "level": 2, "center_um": [6.0, 5.0, 6.0], "axis": [0.0, 1.0, 0.0],
                     "k_V": k_V, "implicit_terms": terms},
            "time": {"dt": dt, "t_end": 1.0}, "output": {"every": 1000, "plots": False, "xdmf": False}}


def test_the_factored_stiffness_is_the_dense_hessian():
    """K = H_s + U diag(w) Uᵀ of every term (psd) against the dense ``hessian``: products with a
    vector and a block, the transpose's, and the array, to round-off; CSR where there is no
    low-rank part."""
    sim = Simulation(validate(_doc(1e-6, "all"), "k3d"))
    m = sim.membrane
    rng = np.random.default_rng(7)
    X = sim.X0 * (1 + 0.02 * rng.standard_normal(sim.X0.shape))
    H = m.hessian(X, terms="all", psd=True).toarray()
    K = stiffness_operator(*m.hessian_parts(X, terms="all", psd=True))
    assert isinstance(K, SparsePlusLowRank) and K.w.size == 2 and np.all(K.w > 0)
    v, B = rng.standard_normal(H.shape[0]), rng.standard_normal((H.shape[0], 5))
    scale = np.abs(H).max()
    assert np.abs(K @ v - H @ v).max() < 1e-12 * scale * np.abs(v).sum()
    assert np.abs(K.T @ B - H.T @ B).max() < 1e-12 * scale * np.abs(B).sum(axis=0).max()
    assert np.abs(K.toarray() - H).max() < 1e-13 * scale
    stiff = stiffness_operator(*m.hessian_parts(X, psd=True))
    assert isinstance(stiff, sp.csr_array)
    assert np.abs(stiff.toarray() - m.hessian(X, psd=True).toarray()).max() == 0.0


def test_implicit_terms_is_checked_before_anything_is_built():
    with pytest.raises(SceneError, match=r"cell.implicit_terms = 'volume'.*'stiff'.*'all'"):
        validate(_doc(1e-6, "volume"), "bad")


@pytest.mark.parametrize("terms", ["stiff", "all"])
def test_the_volume_penalty_in_k_lifts_its_time_step_bound(terms):
    """The rest shape stretched by 10 % along x relaxing in fluid at rest, k_V = 5000 N/m² at Δt =
    1e-4 s (5x the explicit volume term's bound): with the volume explicit ("stiff") the volume
    error alternates in sign and grows past 1 % (measured -5.6e-3, +2.2e-2, -7.7e-2); in K ("all")
    the first step's -1.1e-3 decays (-2.6e-4, -4.5e-5, ...) to below 1e-5 within the 8 steps, and
    the energy falls at every step."""
    sim = Simulation(validate(_doc(1e-4, terms), "kv3d"))
    ib, m = sim.cell, sim.membrane
    c = sim.X0.mean(axis=0)
    ib.X = c + (sim.X0 - c) * np.array([1.1, 1.1**-0.5, 1.1**-0.5])
    V0 = m.invariants(sim.X0)["volume"]
    vol, E = [], [m.energy(ib.X)]
    for _ in range(8):
        sim.step()
        vol.append(m.invariants(ib.X)["volume"] / V0 - 1)
        E.append(m.energy(ib.X))
        if not np.isfinite(vol[-1]) or abs(vol[-1]) > 0.05:
            break
    vol = np.array(vol)
    print(terms, " ".join(f"{v:+.2e}" for v in vol))
    if terms == "stiff":
        assert np.abs(vol).max() > 1e-2 and np.any(vol[1:] * vol[:-1] < 0)
    else:
        assert np.abs(vol).max() < 2e-3 and np.all(np.diff(np.abs(vol[:4])) < 0) and abs(vol[-1]) < 1e-5
        assert np.all(np.diff(E) < 0)
