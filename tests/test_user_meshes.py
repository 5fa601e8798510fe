"""Scenes with user meshes (issue 26 item 5): a gmsh .geo/.msh with named groups as a scene's domain,
and ``flow.initial`` from the steady solve for any flow.

The bundled cylinder channel (Schäfer–Turek 2D-1 scaled by 1e-3) is built from its scene at the
coarsest useful mesh and its steady drag, lift and pressure difference checked against golden values
and against the benchmark's reference; a periodic .msh with a uniform inflow reproduces the exact
uniform flow to round-off; bad mesh scenes are in tests/bad_scenes (mesh_*.toml, test_bad_input.py).
"""

import numpy as np
import pytest

from rbc_fem.domain.user_mesh import inspect_mesh_file
from rbc_fem.fluid.flows import MeshFlow
from rbc_fem.scene import SceneError, load_scene, validate
from rbc_fem.simulation import Simulation

from conftest import ROOT

GEO = ROOT / "meshes" / "cylinder_channel_2d.geo"
REF = {"c_D": 5.57953523384, "c_L": 0.010618948146, "dp": 0.11752016697}  # Schäfer–Turek 2D-1
RHO, U_BAR, D = 1000.0, 0.2, 1e-4  # the scene's (SI): Re = ρŪD/μ = 20


def _coefficients(sim):
    """c_D, c_L (the residual form on the cylinder) and Δp/ρ = (p(150, 200) - p(250, 200) µm)/ρ of the
    simulation's current (initial) state."""
    from rbc_fem.fluid.forces import BoundaryForce, PointValues

    s = sim.system
    p = sim.initial_pressure
    F = BoundaryForce(s, "cylinder").residual(sim.fluid.u, p).force
    pa, pb = PointValues(s, np.array([[150e-6, 200e-6], [250e-6, 200e-6]])).pressure(p)
    c = 2.0 * F / (RHO * U_BAR**2 * D)
    return c[0], c[1], (pa - pb) / RHO


def test_the_geo_file_is_inspected_without_building():
    info = inspect_mesh_file(GEO, 20.0)
    assert info.dim == 2 and info.group_names == ["cylinder", "inlet", "outlet", "walls"]
    assert info.other_groups == ("fluid",)
    assert np.allclose(info.lower, [0, 0], atol=1e-9) and np.allclose(info.upper, [2200, 410], atol=1e-9)
    assert inspect_mesh_file(GEO, 20.0) is info  # cached while the file is unchanged
    assert info.cells > 0 and 40.0 <= info.longest_edge <= 1.5 * 160.0  # 2h = 40 at the cylinder, 8h = 160 away


def test_cylinder_channel_scene_steady_drag_lift_and_pressure_difference():
    """The bundled scene at h = 10 µm (D/h = 10, 2500 velocity unknowns): flow.initial = "steady" is
    the steady Navier–Stokes solve (Re = 123 on the channel width: advection on). Golden values of
    this mesh, and the benchmark's reference within 1.5 % (c_D), 15 % (c_L), 1.5 % (Δp)."""
    scene = load_scene("cylinder_channel_2d", profile="quick")
    assert scene["domain"]["h_um"] == 10.0 and scene["domain"]["size_um"] == pytest.approx([2200, 410])
    sim = Simulation(scene)
    info = sim.initial_solve
    assert info is not None and info.method == "newton" and info.converged
    assert sim.system.Ru.n_reduced_global == 2500
    from rbc_fem.resources import count_unknowns  # the memory estimate's count: a lattice as fine as the mesh

    assert count_unknowns(scene).velocity == pytest.approx(2500, rel=0.1)
    c_D, c_L, dp = _coefficients(sim)
    assert (c_D, c_L, dp) == pytest.approx((5.526199, 0.011760, 0.118579), rel=2e-5)  # golden
    assert abs(c_D / REF["c_D"] - 1) < 0.015 and abs(c_L / REF["c_L"] - 1) < 0.15 and abs(dp / REF["dp"] - 1) < 0.015
    # the inflow: u = 4 u_max y (H - y) / H² at x = 0 (a node at y = 205 µm? the peak is bounded by it)
    assert sim.max_speed() == pytest.approx(0.3, rel=0.4)  # (the flow accelerates past the cylinder)
    u0 = sim.fluid.u.copy()
    sim.step()  # the scene's step (incremental, semi-implicit convection): the steady state is its fixed point
    du = u0.copy()
    du.axpy(-1.0, sim.fluid.u)
    assert du.norm() / u0.norm() < 1e-12  # (measured 1e-15; the dissertation's Lie step moves it by O(Δt))


def _periodic_msh(path, h_um=1.0, skip=()):
    """A 40 × 10 µm rectangle, periodic in x (setPeriodic), groups left/right/bottom/top (but ``skip``), as a .msh."""
    import gmsh

    gmsh.initialize(interruptible=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.model.add("periodic")
        occ = gmsh.model.occ
        occ.addRectangle(0, 0, 0, 40, 10)
        occ.synchronize()
        groups = {}
        for _, t in gmsh.model.getEntities(1):
            x0, y0, _, x1, y1, _ = gmsh.model.getBoundingBox(1, t)
            name = "left" if x1 < 1e-3 else "right" if x0 > 40 - 1e-3 else "bottom" if y1 < 1e-3 else "top"
            groups[name] = t
        for k, (name, t) in enumerate(groups.items(), start=1):
            if name not in skip:
                gmsh.model.addPhysicalGroup(1, [t], k, name=name)
        gmsh.model.addPhysicalGroup(2, [1], 10, name="fluid")
        T = np.eye(4)
        T[0, 3] = 40.0
        gmsh.model.mesh.setPeriodic(1, [groups["right"]], [groups["left"]], T.ravel().tolist())
        gmsh.option.setNumber("Mesh.MeshSizeMax", 2 * h_um)
        gmsh.model.mesh.generate(2)
        gmsh.write(str(path))
    finally:
        gmsh.finalize()


def test_periodic_msh_with_a_uniform_inflow_is_exact(tmp_path):
    """Periodic in x (the pair left/right), a uniform inflow through the bottom, outflow at the top:
    u = (0, V), p = 0 solves Navier–Stokes exactly; the steady solve of flow.initial = "navier-stokes"
    gives it to round-off on the unstructured .msh (h_um from the file)."""
    msh = tmp_path / "periodic.msh"
    _periodic_msh(msh)
    V = 1e-3
    raw = {"domain": {"kind": "mesh", "mesh": "periodic.msh", "periodic": [["left", "right"]], "inflow": "bottom",
                      "outflow": "top"},
           "flow": {"kind": "inflow", "u_mean": V, "inflow_profile": "parabolic", "initial": "navier-stokes"},
           "time": {"dt": 1e-6, "t_end": 1e-5}}
    scene = validate(raw, name="periodic", base=tmp_path)
    assert scene["domain"]["h_um"] == pytest.approx(1.0, rel=0.5)  # half the file's longest edge
    sim = Simulation(scene)
    assert sim.system.flow.periodic == (0,) and sim.initial_solve.converged
    u = sim.fluid.u.getArray().reshape(-1, 2)
    assert np.abs(u[:, 0]).max() < 1e-12 * V and np.abs(u[:, 1] - V).max() < 1e-10 * V
    with pytest.raises(SceneError, match=r"domain.periodic names 'west': not a boundary group of the file"):
        validate({**raw, "domain": {**raw["domain"], "periodic": [["west", "right"]]}}, name="p", base=tmp_path)


def test_a_boundary_in_no_group_is_refused(tmp_path):
    from rbc_fem.domain.user_mesh import mesh_file_domain

    msh = tmp_path / "open.msh"
    _periodic_msh(msh, h_um=2.0, skip=("top",))
    with pytest.raises(ValueError, match=r"open.msh: 20 boundary facets of the refined mesh belong to no named "
                                         r"physical group; the file names \['bottom', 'left', 'right'\]"):
        mesh_file_domain(msh)


def test_mesh_flow_checks_its_faces():
    box = {"a": ((0, 0, 0), (0, 1, 0)), "b": ((2, 0, 0), (2, 1, 0)), "c": ((2, 0, 0), (2, 0.5, 0)),
           "d": ((0, 0, 0), (2, 0, 0))}
    f = MeshFlow.from_groups(2, (0, 0), (2, 1), box, inflow=["b"], outflow=["a"], walls=["d"])
    assert f.inflow_axis == 0 and f.inflow_sign == -1 and f.widths == (1.0,)
    x = np.array([[2.0, 2.0, 2.0], [0.0, 0.25, 0.5], [0, 0, 0]])
    assert np.allclose(f.inflow_profile(3.0)(x)[0], [0.0, -2.25, -3.0])  # into the domain, 4 u s (1 - s)
    assert f.u_max_of_mean(2.0) == pytest.approx(3.0)
    with pytest.raises(ValueError, match=r"periodic pair \['a', 'c'\]: accepted are two faces of the same extent"):
        MeshFlow.from_groups(2, (0, 0), (2, 1), box, periodic=[("a", "c")])
    with pytest.raises(ValueError, match=r"group 'd' .* is not a flat face|inflow \['d'\] at y = 0"):
        MeshFlow.from_groups(2, (0, 0), (2, 1), {"d": ((0, 0.5, 0), (2, 0.5, 0))}, inflow=["d"])


def test_initial_stokes_on_the_lattice_holds_the_obstacle():
    """flow.initial = "stokes" for a lattice flow with a DLM disc: the steady Stokes solve with the
    multipliers (the fluid at rest inside the disc to solver tolerance), where "steady" starts from
    the parabola through the disc."""
    over = {"domain": {"size_um": [10.0, 5.0], "h_um": 0.25}, "obstacles": [{"center_um": [5.0, 2.5], "radius_um": 1.0}]}
    steady = Simulation(load_scene("disc_in_channel_2d", overrides=over))
    assert steady.initial_solve is None
    assert steady.constraints.max_violation(steady.fluid.u) > 0.5 * 0.025
    over["flow"] = {"initial": "stokes"}
    sim = Simulation(load_scene("disc_in_channel_2d", overrides=over))
    assert sim.initial_solve.method == "stokes" and sim.initial_solve.converged
    assert sim.constraints.max_violation(sim.fluid.u) < 1e-10 * 0.025
    assert 0.2 * 0.025 < sim.max_speed() < 0.025  # the disc slows the channel's flow


def test_lattice_faces_named_with_an_inflow_and_a_dlm_disc():
    """The lattice's faces as named boundaries (walls ymin/ymax, inflow xmin, outflow xmax) with a DLM
    disc: flow.initial = "stokes" holds the fluid at the constraint points to round-off, and the
    force on the disc (-Σλ) is the golden value of this lattice."""
    raw = {"domain": {"size_um": [40.0, 10.0], "h_um": 0.5, "walls": ["ymin", "ymax"], "inflow": "xmin",
                      "outflow": "xmax"},
           "flow": {"kind": "inflow", "u_mean": 0.01, "initial": "stokes"},
           "obstacles": [{"kind": "disc", "center_um": [10.0, 5.0], "radius_um": 2.0}],
           "time": {"dt": 1e-7, "t_end": 1e-6}}
    sim = Simulation(validate(raw, name="lattice_inflow"))
    assert sim.geometry.wall_axes == (1,) and sim.flow.u_max == pytest.approx(0.015)
    assert sim.initial_solve.method == "stokes" and sim.constraints.max_violation(sim.fluid.u) < 1e-12 * 0.01
    F = sim.constraints.hydrodynamic(None)[0][0]
    # drag along the flow; on the mid-line the exact lift is zero, the lattice's DLM disc gives 3.6 % of the drag
    assert F[0] > 0 and abs(F[1]) < 0.05 * F[0]
    assert F[0] == pytest.approx(1.05303792e-03, rel=1e-6)  # golden (N/m)


def _box_msh(path, h_um=1.0):
    """An 8 × 2 × 2 µm box with groups inlet (x = 0), outlet (x = 8), sides (the four others), as a .msh."""
    import gmsh

    gmsh.initialize(interruptible=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.model.add("box")
        gmsh.model.occ.addBox(0, 0, 0, 8, 2, 2)
        gmsh.model.occ.synchronize()
        groups = {"inlet": [], "outlet": [], "sides": []}
        for _, t in gmsh.model.getEntities(2):
            x0, _, _, x1, _, _ = gmsh.model.getBoundingBox(2, t)
            groups["inlet" if x1 < 1e-3 else "outlet" if x0 > 8 - 1e-3 else "sides"].append(t)
        for k, (name, tags) in enumerate(groups.items(), start=1):
            gmsh.model.addPhysicalGroup(2, tags, k, name=name)
        gmsh.model.addPhysicalGroup(3, [1], 10, name="fluid")
        gmsh.option.setNumber("Mesh.MeshSizeMax", 2 * h_um)
        gmsh.model.mesh.generate(3)
        gmsh.write(str(path))
    finally:
        gmsh.finalize()


def test_3d_box_msh_with_the_product_parabola_inflow(tmp_path):
    """3D: the inflow u = 16 u_max s(1-s) t(1-t) on x = 0 (mean 4/9 u_max): its flux is the mean speed
    times the inflow's area, to the P1 interpolation's error on this coarse mesh (Stokes solve)."""
    import ufl

    from rbc_fem._dolfinx import MPI, dolfinx

    _box_msh(tmp_path / "box.msh")
    raw = {"domain": {"kind": "mesh", "mesh": "box.msh", "walls": "sides", "inflow": "inlet", "outflow": "outlet"},
           "flow": {"kind": "inflow", "u_mean": 1e-3, "initial": "stokes"}, "time": {"dt": 1e-7, "t_end": 1e-6}}
    sim = Simulation(validate(raw, name="box", base=tmp_path))
    assert sim.system.d == 3 and sim.flow.u_max == pytest.approx(1e-3 * 9 / 4)
    dom = sim.domain
    ds = ufl.Measure("ds", domain=dom.fine, subdomain_data=dom.facet_tags)
    u = sim.system.to_function(sim.fluid.u)
    n = ufl.FacetNormal(dom.fine)
    flux = {k: dom.comm.allreduce(dolfinx.fem.assemble_scalar(dolfinx.fem.form(ufl.dot(u, n) * ds(dom.boundary_ids[k]))),
                                  op=MPI.SUM) for k in ("inlet", "outlet")}
    area = (2e-6) ** 2
    assert flux["inlet"] == pytest.approx(-0.955455508 * 1e-3 * area, rel=1e-6)  # into the domain (golden: 4.5 % low)
    assert flux["outlet"] == pytest.approx(-flux["inlet"], rel=1e-8)  # incompressible: what enters leaves


MPI_SCRIPT = r'''
import json
import numpy as np
from rbc_fem._dolfinx import MPI
from rbc_fem.fluid.forces import BoundaryForce, PointValues
from rbc_fem.scene import load_scene
from rbc_fem.simulation import Simulation
comm = MPI.COMM_WORLD
sim = Simulation(load_scene("cylinder_channel_2d", profile="quick"), comm=comm)
out = list(BoundaryForce(sim.system, "cylinder").residual(sim.fluid.u, sim.initial_pressure).force)
for _ in range(3):
    sim.step()
out += list(PointValues(sim.system, np.array([[150e-6, 200e-6], [250e-6, 200e-6], [1e-3, 1e-4]])).pressure(sim.fluid.p))
out += [sim.system.kinetic_energy(sim.fluid.u), sim.max_speed()]
if comm.rank == 0:
    open(f"X_{comm.size}.json", "w").write(json.dumps([float(v) for v in out]))
'''


@pytest.mark.heavy
def test_cylinder_channel_scene_serial_equals_two_ranks(tmp_path):
    """The mesh scene (the .geo meshed on rank 0, distributed, refined) on 2 ranks: the steady solve's
    force on the cylinder, the pressure at three points and the energy after 3 steps as serially."""
    from conftest import serial_and_two_ranks

    one, two = serial_and_two_ranks(MPI_SCRIPT, tmp_path)
    assert np.allclose(one, two, rtol=1e-9, atol=0), (one, two)
