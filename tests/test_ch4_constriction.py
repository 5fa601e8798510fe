"""The §4.5 constricted-channel demo (issue 24 scene 5): the scene's effects and its U_max map
against the square duct's series, the blockage's points of Λ_h against eq. (4.4), the demo's shape
classifier and stage threshold (cheap, default tier), and the demo's ``--smoke`` run (heavy tier)."""

import json
import math

import numpy as np
import pytest

from conftest import ROOT, run_script

DEMO = ROOT / "demos" / "ch4_5_constriction.py"
SCENE = "ch4_5_constriction"


def square_duct_centre(G, side, mu, terms=200):
    """The centre speed of Poiseuille flow in a square duct of side ``side`` (series, White's
    Viscous Fluid Flow (3-48) with a = b = side/2): u_c = 16 a² G/(μ π³) Σ_{i odd} (-1)^((i-1)/2)
    (1 - 1/cosh(iπ/2)) / i³."""
    a = side / 2
    i = np.arange(1, 2 * terms, 2)
    s = np.sum((-1.0) ** ((i - 1) // 2) * (1.0 - 1.0 / np.cosh(i * np.pi / 2)) / i**3)
    return 16 * a * a * G / (mu * np.pi**3) * s


def test_constriction_scene_effects_and_the_u_max_map():
    """The scene: the channel (-5, 5) × (-5, 5) × (0, 50) µm as a duct periodic along z with the
    constriction obstacle, level 2 vertical at z = 5 µm, semi-implicit; its effects: the DLM
    multipliers, the body force, the monolithic step, no moving walls, no memory term at α = 0 and
    one at α = 0.3; u_max = 1 mm/s maps to the gradient whose centre speed in the 10 µm square duct
    without the blockage is 1 mm/s (G = 1.629e5 Pa/m by the series, to 1e-4), and 1 % of u_max to
    1 % of G; quick h = 5/6 µm with the cell at z = 8 µm, dissertation h = 5/8 µm (5/16 does not
    factor on this machine) at z = 5 µm; the Krylov route with blocks up to 9000 dofs."""
    from rbc_fem.effects import imposed_flow, plan_effects
    from rbc_fem.scene import load_scene

    sc = load_scene(SCENE)
    assert sc.profile == "quick" and sc["domain"]["h_um"] == pytest.approx(5 / 6, abs=1e-15)
    diss = load_scene(SCENE, profile="dissertation")
    assert diss["domain"]["h_um"] == 0.625 and diss["cell"]["center_um"] == [0.0, 0.0, 5.0]
    d = sc["domain"]
    assert d["geometry"] == "duct" and d["size_um"] == [10.0, 10.0, 50.0] and d["origin_um"] == [-5.0, -5.0, 0.0]
    assert [o["kind"] for o in sc["obstacles"]] == ["constriction"]
    c = sc["cell"]
    assert c["level"] == 2 and c["center_um"] == [0.0, 0.0, 8.0] and c["axis"] == [0.0, 0.0, 1.0]
    assert c["coupling"] == "semi-implicit" and c["marked"] == "dimple"
    on = {k: e.on for k, e in plan_effects(sc).items()}
    assert on["dlm"] and on["body_force"] and on["monolithic"] and on["coupling"]
    assert not on["moving_walls"] and not on["shape_memory"] and not on["advection"]
    assert plan_effects(load_scene(SCENE, overrides={"cell": {"alpha": 0.3}}))["shape_memory"].on
    G = imposed_flow(sc).pressure_gradient
    G_series = 1e-3 / square_duct_centre(1.0, 10e-6, 1.2e-3)
    assert G == pytest.approx(G_series, rel=1e-4) and G == pytest.approx(1.629e5, rel=1e-3)
    relaxed = imposed_flow(load_scene(SCENE, overrides={"flow": {"u_max": 1e-5}})).pressure_gradient
    assert relaxed == pytest.approx(0.01 * G, rel=1e-12)


def test_implicit_max_block_key_default_and_pass_through():
    """cell.implicit_max_block: by default 6000 dofs and the saddle's dense-block cap stays
    selected_inverse's 2.5e7 entries (every existing scene bit for bit); set, it reaches the
    coupling (the Krylov route's block preconditioner) and the cap becomes max_block²; 0 is refused
    naming the key."""
    from rbc_fem.scene import SceneError, load_scene
    from rbc_fem.simulation import Simulation

    from rbc_fem.cells import COUPLING_KEYS

    assert COUPLING_KEYS["implicit_max_block"][1] == 6000
    coarse = {"domain": {"h_um": 1.25}}
    sim = Simulation(load_scene(SCENE, overrides={**coarse, "cell": {"implicit_max_block": 6000}}))
    assert sim.fluid.stokes.block_entries == 2.5e7 and sim.cell.mobility.max_block == 6000
    sim = Simulation(load_scene(SCENE, overrides=coarse))  # the scene's 9000
    assert sim.fluid.stokes.block_entries == 8.1e7 and sim.cell.mobility.max_block == 9000
    with pytest.raises(SceneError, match="implicit_max_block"):
        load_scene(SCENE, overrides={"cell": {"implicit_max_block": 0}})


def test_constriction_blockage_points_follow_eq_4_4():
    """Λ_h of the scene's obstacle on the h = 1.25 µm lattice (dissertation layout): every node
    point lies in ω at least h/2 deep (|y| ≥ |Y1(z)| + h/2), every point of ∂ω on the interface
    (|y| = |Y1(z)| on the graph, or on the step at z = 40 µm), and the blockage's points fill both
    halves alike (the counts of y < 0 and y > 0 equal)."""
    from rbc_fem.domain import box
    from rbc_fem.fluid import FlowConditions, FluidSystem, Wall
    from rbc_fem.fluid.dlm import PointConstraints
    from rbc_fem.fluid.obstacles import ConstrictedChannel
    from rbc_fem.geometry.constriction import channel_wall_um

    h = 1.25
    s = FluidSystem(box((10, 10, 50), h, origin_um=(-5, -5, 0)),
                    flow=FlowConditions(periodic=(2,), walls=[Wall(("xmin", "xmax", "ymin", "ymax"))]))
    pc = PointConstraints(s, ConstrictedChannel(3))
    x = pc.points * 1e6
    nodes, bnd = x[pc.kind == 0], x[pc.kind == 1]
    assert len(nodes) > 0 and len(bnd) > 0 and pc.n_global == len(x)
    Y = np.abs(channel_wall_um(nodes[:, 2]))
    assert np.all(np.abs(nodes[:, 1]) >= Y + h / 2 - 1e-9)
    gap = np.abs(np.abs(bnd[:, 1]) - np.abs(channel_wall_um(bnd[:, 2])))
    on_step = (np.abs(bnd[:, 2] - 40.0) < 1e-6) & (np.abs(bnd[:, 1]) >= 2.5 - 1e-6)
    assert np.all((gap < 1e-6) | on_step), float(gap[~on_step].max())
    assert np.sum(x[:, 1] < 0) == np.sum(x[:, 1] > 0)


def shapes_cell():
    """The demo's "Shapes" cell, executed on its own (the demo runs at import)."""
    src = DEMO.read_text()
    ns = {"np": np, "math": math}
    exec(compile(src[src.index("# ## Shapes"):src.index("# ## The marked particle")], str(DEMO), "exec"), ns)
    return ns


def test_constriction_demo_classifier_and_the_narrow_part():
    """The classifier (the §4.4 demo's rules) on the level-2 rest shape (axis along z): a disc;
    bent alike across x and y: a parachute (the cup after the exit); bent across y only: a 2D
    parachute; bent about an off-centre line, or shifted 0.3 µm off the channel's axis: a
    slipper. The narrow part starts where the gap 2|Y1| falls to 5.5 µm: z = 19.21 µm."""
    from rbc_fem.geometry.constriction import channel_wall_um
    from rbc_fem.membrane.network3d import Network3DParameters
    from rbc_fem.membrane.rest_shape3d import get_rest_shape_3d

    ns = shapes_cell()
    rest = get_rest_shape_3d(2, Network3DParameters())
    X = rest.X * 1e6 - (rest.X * 1e6).mean(axis=0)
    r2x, r2y = X[:, 0] ** 2, X[:, 1] ** 2
    zero = 0 * r2x
    got = {}
    for name, Y in (("disc", X), ("parachute", X + np.column_stack([zero, zero, -0.1 * (r2x + r2y)])),
                    ("2D parachute", X + np.column_stack([zero, zero, -0.1 * r2y])),
                    ("slipper", X + np.column_stack([zero, zero, -0.1 * (X[:, 1] - 2.0) ** 2]))):
        m = ns["shape_measures"](Y + np.array([0.0, 0.0, 25.0]), rest.triangles)
        got[name] = ns["classify"](m)
    assert got == {k: k for k in got}
    m = ns["shape_measures"](X + np.array([0.0, 0.3, 25.0]), rest.triangles)
    assert m["d_y"] == pytest.approx(0.3, abs=1e-12) and ns["classify"](m) == "slipper"
    assert m["L_z"] == pytest.approx(2.4429, abs=1e-3) and m["z_c"] == pytest.approx(25.0, abs=1e-12)
    z_narrow = 10.0 * (1.0 - math.log(0.1) / 2.5)
    assert z_narrow == pytest.approx(19.2103, abs=1e-4)
    assert 2 * abs(float(channel_wall_um(z_narrow))) == pytest.approx(5.5, abs=1e-12)


@pytest.mark.heavy
def test_ch4_5_constriction_smoke(tmp_path):
    """demos/ch4_5_constriction.py --smoke (serial, h = 1.25 µm, 3 steps per leg): the results table
    with both α, the steady flow's wide-part and throat speeds (the throat faster), the pictures,
    each leg's membrane XDMF; after 3 steps the cell is the rest disc at z = 8 µm, not yet in the
    narrow part."""
    run_script(DEMO.read_text(), tmp_path, timeout=1500, args=("--smoke", "--out", "smoke"))
    out = tmp_path / "smoke"
    text = (out / "results.md").read_text()
    assert "(smoke run)" in text and "| 0 |" in text and "| 0.3 |" in text
    got = json.loads((out / "numbers.json").read_text())
    assert got["flow"]["u_max_throat"] > got["flow"]["u_max_wide"] > 0
    assert got["G"] == pytest.approx(1.629e5, rel=1e-3)
    for tag in ("alpha0", "alpha0.3"):
        a = got[tag]
        assert (out / f"{tag}_pass0" / "membrane.xdmf").is_file()
        assert a["class_end"] == "disc" and a["z_end"] == pytest.approx(8.0, abs=0.05)
        assert not math.isfinite(a["t_in_ms"]) and a["volume"] < 1e-3
    assert (out / "stages_alpha0.png").stat().st_size > 0 and (out / "movie_alpha0.gif").stat().st_size > 0
