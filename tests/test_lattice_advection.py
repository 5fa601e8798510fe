"""The advection's compiled lattice stencil (rbc_fem.fluid.lattice_advection): the forms of (2.63)-(2.65)
to round-off, exact values on fields whose integrals are known, the same step as DOLFINx's assembly,
and the cases it declines."""

import re

import numpy as np
import pytest

from rbc_fem.domain import box, rectangle, rectangle_gmsh
from rbc_fem.fluid import FlowConditions, FluidSystem, Inflow, Outflow, Wall, parabolic_profile
from rbc_fem.fluid.advection import AdvectionStep
from rbc_fem.fluid.lattice_advection import LatticeAdvection, kernel_module, lattice_advection
from rbc_fem.params import FluidParameters

FLUID = FluidParameters()


def _system(dom, periodic):
    d = dom.gdim
    walls = [Wall((f"{'xyz'[a]}min", f"{'xyz'[a]}max"), [0.0] * d) for a in range(d) if a not in periodic]
    return FluidSystem(dom, FLUID, FlowConditions(periodic=periodic, walls=walls))


@pytest.mark.parametrize("dom, periodic", [
    (rectangle(4.0, 2.0, 0.25), (0,)), (rectangle(3.0, 2.0, 0.25), ()), (rectangle(2.0, 2.0, 0.25), (0, 1)),
    (box((2.0, 1.5, 2.0), 0.25), (0, 2)), (box((1.5, 2.0, 1.0), 0.25), ()), (box((2.0, 1.0, 1.5), 0.25), (0, 1, 2)),
    (rectangle(1.0, 66.0, 0.25), (1,)), (box((0.5, 1.0, 33.0), 0.25), (2,)),
], ids=["2d-x", "2d-walls", "2d-xy", "3d-xz", "3d-walls", "3d-xyz", "2d-rows-in-blocks", "3d-rows-in-blocks"])
def test_stencil_equals_the_assembled_forms(dom, periodic):
    """C φ and A φ of random U, φ: the kernel and DOLFINx's assembly (then Rᵀ) agree to round-off,
    on every combination of periodic and walled axes (a wrong corner or tetrahedron: order one), and
    with rows longer than the kernel's block of 128 cubes (264 and 132)."""
    adv = AdvectionStep(_system(dom, periodic), 1e-7)
    assert adv.route == "lattice kernel"
    assert adv._kernel_error() < 1e-13


@pytest.mark.parametrize("dom", [rectangle(3.0, 2.0, 0.25), box((1.5, 1.0, 2.0), 0.25)], ids=["2d", "3d"])
def test_stencil_exact_on_affine_phi_and_constant_U(dom):
    """φ = M x, U constant (walls on every axis: φ need not be periodic). Then (U·∇)φ = M U, so
    C φ = (M U) ∫ N_i exactly, and ∫ (M U)_c U·∇N_i = (M U)_c U·∫∇N_i vanishes at interior nodes."""
    s = _system(dom, ())
    d = dom.gdim
    k, why = lattice_advection(s)
    assert k is not None, why
    rng = np.random.default_rng(3)
    M, U0 = rng.standard_normal((d, d)), rng.standard_normal(d)
    x = s.node_coordinates()
    phi = (x @ M.T).ravel()
    U = np.tile(U0, x.shape[0])
    C = k.apply(phi, U, 1.0, 0.0, np.empty_like(phi)).reshape(-1, d)
    A = k.apply(phi, U, 0.0, 1.0, np.empty_like(phi)).reshape(-1, d)
    m = s.m.getArray(readonly=True).reshape(-1, d)[:, 0]  # ∫ N_i (the lumped mass)
    np.testing.assert_allclose(C, np.outer(m, M @ U0), rtol=1e-12, atol=1e-12 * np.abs(C).max())
    h = dom.h
    lo, hi = x.min(0), x.max(0)
    interior = np.all((x > lo + 0.5 * h) & (x < hi - 0.5 * h), axis=1)
    assert interior.sum() > 10
    scale = np.abs(M @ U0).max() * np.abs(U0).max() * h ** (d - 1)
    assert np.abs(A[interior]).max() < 1e-12 * scale
    assert np.abs(A[~interior]).max() > 1e-3 * scale  # the boundary rows are not zero: the check can fail


def test_step_with_the_stencil_equals_the_assembled_step():
    """A whole advection step, Q = 4 sub-steps (2.65), on the 2D lattice periodic in x with walls
    in y: the kernel's and DOLFINx's agree to round-off; self-advection and transport by another
    field alike."""
    s = _system(rectangle(4.0, 2.0, 0.25), (0,))
    dt = 4 * 0.5 * 0.25e-6 / 2.0  # Q = 4 at speed 2 m/s (courant 0.5)
    rng = np.random.default_rng(5)
    u0 = s.new_velocity()
    u0.array[:] = rng.uniform(-1.0, 1.0, u0.array.size)
    u0.array[:2] = 2.0 / np.sqrt(2)  # the largest speed: 2 m/s
    V = u0.copy()
    V.array[:] = rng.uniform(-1.0, 1.0, V.array.size)
    out = {}
    for kernel in ("lattice", "dolfinx"):
        adv = AdvectionStep(s, dt, kernel=kernel)
        a, b = u0.copy(), V.copy()
        adv(a, 0.0)
        assert adv.substeps == 4
        adv.advect(b, u0, 0.0)
        out[kernel] = (a.array.copy(), b.array.copy())
    for x, y in zip(out["lattice"], out["dolfinx"]):
        assert np.abs(x - y).max() < 1e-13 * np.abs(y).max()
        assert np.abs(y - u0.array).max() > 1e-3  # the step moved the field


def test_declines_a_gmsh_mesh_with_the_reason():
    """A gmsh mesh falls back to DOLFINx's assembly and says why; ``kernel = 'lattice'`` then stops
    with the reason and the accepted choices; an unknown kernel is refused."""
    s = FluidSystem(rectangle_gmsh(2.0, 1.0, 0.25, periodic_axes=(0,)), FLUID,
                    FlowConditions(periodic=(0,), walls=[Wall(("ymin", "ymax"))]))
    adv = AdvectionStep(s, 1e-7)
    assert adv.lattice is None and "not a lattice" in adv.route
    with pytest.raises(ValueError, match=r"advection kernel = 'lattice': declined, the mesh is not a lattice.*'auto' or 'dolfinx'"):
        AdvectionStep(s, 1e-7, kernel="lattice")
    with pytest.raises(ValueError, match=r"advection kernel = 'fast'.*'auto', 'dolfinx', 'lattice'"):
        AdvectionStep(s, 1e-7, kernel="fast")


def test_inflow_and_outflow_step_equals_the_assembled_step():
    """A channel with a parabolic inflow and an outflow (the boundary term m_Γ of (2.65) assembled,
    C φ by the stencil), Q = 3: the same step as DOLFINx's assembly to round-off, the inflow values
    imposed."""
    um = 1.0
    flow = FlowConditions(walls=[Wall(("ymin", "ymax"))], outflows=[Outflow(("xmax",))],
                          inflows=[Inflow(("xmin",), parabolic_profile(0, 1, 0.0, 1e-6, um, 2))])
    s = FluidSystem(rectangle(2.0, 1.0, 0.125), FLUID, flow)
    rng = np.random.default_rng(9)
    u0 = s.from_callable(lambda x: np.vstack([um * 4 * x[1] / 1e-6 * (1 - x[1] / 1e-6), 0 * x[0]]))
    u0.array[:] += 0.1 * rng.uniform(-1, 1, u0.array.size)
    dt = 3 * 0.5 * 0.125e-6 / np.abs(u0.array.reshape(-1, 2)).max() / 1.5
    out = {}
    for kernel in ("lattice", "dolfinx"):
        adv = AdvectionStep(s, dt, kernel=kernel)
        a = u0.copy()
        adv(a, 0.0)
        assert adv.substeps == 3, adv.substeps
        out[kernel] = a.array.copy()
    assert adv.route.startswith("DOLFINx") and AdvectionStep(s, dt).route == "lattice kernel"
    y = out["dolfinx"]
    assert np.abs(out["lattice"] - y).max() < 1e-13 * np.abs(y).max()
    assert np.abs(y - u0.array).max() > 1e-3 * um


def test_kernel_refuses_wrong_arrays():
    k = LatticeAdvection(np.arange(12), (4, 3), (True, False), 0.25)
    a = np.zeros(24)
    with pytest.raises(ValueError, match="phi: a contiguous float64 array of 24 values expected"):
        k.apply(np.zeros(23), a, 1.0, 0.0, np.zeros(24))
    with pytest.raises(ValueError, match="out must not be phi or U"):
        k.apply(a, np.zeros(24), 1.0, 0.0, a)


@pytest.mark.heavy
def test_kernel_builds_in_a_fresh_cache(tmp_path, monkeypatch):
    """The first use on a machine compiles the C source (cffi) into the cache, renamed into place;
    a second load finds it there."""
    monkeypatch.setenv("RBC_FEM_CACHE", str(tmp_path / "cache"))
    mod = kernel_module()
    built = list((tmp_path / "cache").glob("_rbc_fem_advection_*.so"))
    assert len(built) == 1 and not [p for p in (tmp_path / "cache").iterdir() if p.is_dir()]
    assert kernel_module().lib.rbc_adv3 is not None and mod.lib.rbc_adv2 is not None


PLANES = '''
import json
import numpy as np
from rbc_fem._dolfinx import MPI
from rbc_fem.domain import box, rectangle
from rbc_fem.fluid import FlowConditions, FluidSystem, Wall
from rbc_fem.fluid.advection import AdvectionStep
from rbc_fem.params import FluidParameters
out = []
for dom, per in [(rectangle(4, 4, 0.25), (1,)), (box((4, 3, 4), 0.25), (0, 2)), (box((3, 4, 4), 0.25), (2,))]:
    d = dom.gdim
    walls = [Wall((f"{'xyz'[a]}min", f"{'xyz'[a]}max"), [0.0] * d) for a in range(d) if a not in per]
    adv = AdvectionStep(FluidSystem(dom, FluidParameters(), FlowConditions(periodic=per, walls=walls)), 1e-7)
    out.append([adv.route, adv._kernel_error()])
if MPI.COMM_WORLD.rank == 0:
    json.dump(out, open("planes.json", "w"))
'''


@pytest.mark.mpi
def test_planes_on_two_ranks_equal_the_assembled_forms(tmp_path):
    """On 2 ranks each takes the cubes of a block of planes (of the axis, periodic or walled, that
    keeps most nodes on their rank) and the next plane by a VecScatter, and adds its result back:
    the forms to round-off against DOLFINx's distributed assembly, in 2D and 3D."""
    import json

    from conftest import run_script

    run_script(PLANES, tmp_path, ranks=2)
    for route, err in json.loads((tmp_path / "planes.json").read_text()):
        assert re.fullmatch(r"lattice kernel, in planes of axis [0-2] on 2 ranks \(\d+ % of the nodes on their rank\)", route)
        assert err < 1e-13
