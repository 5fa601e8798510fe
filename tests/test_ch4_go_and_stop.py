"""The §4.2.3 go-and-stop demo of the 3D cell (issue 24, scene 2): its scene's numbers and the
demo's body-frame distance of the marked particle on constructed rigid motions of the level-2 rest
shape (cheap, default tier), and its ``--smoke`` run (every leg 3 steps: shear, recovery, rest; tables and pictures
written; heavy tier: ~3 min under load, the 3D set-ups)."""

import ast
import json
import math

import numpy as np
import pytest

from conftest import ROOT, run_script

DEMO = ROOT / "demos" / "ch4_2_3_go_and_stop.py"


def demo_functions(*names):
    """The demo's module-level functions ``names``, compiled alone from its source (the demo itself
    runs its cases at import)."""
    from rbc_fem.analysis.cell3d import node_areas, principal_axes

    tree = ast.parse(DEMO.read_text())
    defs = [n for n in tree.body if isinstance(n, ast.FunctionDef) and n.name in names]
    assert sorted(d.name for d in defs) == sorted(names)
    ns = {"np": np, "node_areas": node_areas, "principal_axes": principal_axes}
    exec(compile(ast.Module(body=defs, type_ignores=[]), str(DEMO), "exec"), ns)
    return [ns[n] for n in names]


def rotation(axis, angle):
    """The rotation matrix about ``axis`` by ``angle`` (rad), Rodrigues."""
    k = np.asarray(axis, float) / np.linalg.norm(axis)
    Kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(angle) * Kx + (1 - math.cos(angle)) * Kx @ Kx


def test_ch4_2_3_scene_is_section_4_2_3s_experiment():
    """§4.2.3: the 20 µm box at Δx = 5/16 µm (quick: 1/2 µm), walls in y, level 2, Ca = 1.1 (K =
    1063.5 1/s at μ = 1.2e-3 Pa·s, k_l = 7.5e-6 N/m, a = 2.8 µm), the walls stopped at 16.7 ms and
    40 ms at rest after it, the disc flat (axis along the gradient), the marked particle in the
    dimple, the volume penalty 5000 N/m² (the §4.2.2 work-around)."""
    from rbc_fem.effects import imposed_flow
    from rbc_fem.scene import load_scene

    d = load_scene("ch4_2_3_go_and_stop", profile="dissertation")
    q = load_scene("ch4_2_3_go_and_stop", profile="quick")
    assert d["domain"]["size_um"] == q["domain"]["size_um"] == [20.0, 20.0, 20.0]
    assert d["domain"]["h_um"] == 5 / 16 and q["domain"]["h_um"] == 0.5
    f = imposed_flow(d)
    c = d["cell"]
    K = 1.1 * (math.sqrt(3) / 4 * c["k_l"]) / (d["fluid"]["mu"] * c["capillary_radius_um"] * 1e-6)
    assert f.shear_rate == pytest.approx(K, rel=1e-12) and K == pytest.approx(1063.5, rel=1e-3)
    assert f.wall_speed == pytest.approx(K * 10e-6, rel=1e-12)   # ±U at y = 0, 20 µm
    assert d["flow"]["schedule"] == "go-and-stop" and d["flow"]["t_stop"] == 0.0167
    assert d["time"]["t_end"] == pytest.approx(0.0167 + 0.040, rel=1e-12)
    assert c["level"] == 2 and c["alpha"] == 0.0 and c["k_V"] == 5000.0 and c["marked"] == "dimple"
    assert c["axis"] == [0.0, 1.0, 0.0] and c["center_um"] == [10.0, 10.0, 10.0]
    assert d["flow"]["initial"] == "rest" and c["coupling"] == "semi-implicit"


def test_ch4_2_3_body_frame_distance_is_zero_under_rigid_motion_and_follows_a_flip():
    """The demo's distance d of the marked (dimple) node to its initial body-frame place: 0 (to
    1e-12 µm) along a rigid half turn of the level-2 rest shape about an axis in its plane (a flip), with a drift
    (the short axis' sign followed through the frames: the shell's principal axes alone would put
    the particle in the opposite dimple, 2 z_0 = 0.98 µm away, after the flip); the Kabsch
    rotation recovers the turn (180°) and the short axis turned by 180°. Moving the marked node
    to the opposite dimple's place gives d = 2 z_0."""
    from rbc_fem.analysis.cell3d import body_frame, node_areas
    from rbc_fem.membrane.rest_shape3d import get_rest_shape_3d

    _, body_place, best_rotation, rotation_angle = demo_functions("short_axes", "body_place", "best_rotation",
                                                                   "rotation_angle")
    rest = get_rest_shape_3d(2)
    X0, tri = rest.X, np.asarray(rest.triangles)
    top = np.flatnonzero(X0[:, 2] > 0)
    m = int(top[np.argmin(np.hypot(X0[top, 0], X0[top, 1]))])      # the scene's "dimple" node
    angles = np.radians(np.arange(0, 181, 10))
    frames = np.array([X0 @ rotation([1.0, 0.3, 0.0], a).T + np.array([1e-6, -2e-6, 0.5e-6]) * a for a in angles])
    rho, z, n = body_place(frames, tri, m)
    d = np.hypot(rho, z - z[0])
    assert z[0] == pytest.approx(0.48990e-6, rel=1e-4, abs=0) and rho[0] < 1e-15
    assert np.max(d) < 1e-18
    assert abs(body_frame(frames[-1], tri, m)[2] + z[0]) < 1e-15      # the bare principal frame: flipped
    R = best_rotation(frames[0], frames[-1], node_areas(frames[0], tri))
    assert math.degrees(rotation_angle(R)) == pytest.approx(180.0, abs=1e-6)
    assert np.allclose(R, rotation([1.0, 0.3, 0.0], np.pi), atol=1e-12)
    assert math.degrees(np.arccos(np.clip(n[0] @ n[-1], -1, 1))) == pytest.approx(180.0, abs=1e-6)
    bottom = np.flatnonzero(X0[:, 2] < 0)
    b = int(bottom[np.argmin(np.hypot(X0[bottom, 0], X0[bottom, 1]))])
    X1 = X0.copy()
    X1[[m, b]] = X0[[b, m]]                  # the marked node where the other dimple's was
    rho1, z1, _ = body_place(np.array([X0, X1]), tri, m)
    assert np.hypot(rho1[1], z1[1] - z1[0]) == pytest.approx(2 * z[0], rel=1e-9)


def test_ch4_2_3_both_dimples_are_alike_for_the_level_2_network():
    """The demo counts the particle back at either dimple (d_dimple): a half turn about an axis in the
    disc's plane (x, and x turned by 30°, 60°, 90° about the axis) maps the level-2 rest shape's nodes
    onto its nodes (to 3e-11 m of 4 µm: the rest shape's own symmetry error) and its triangles onto
    its triangles, so the natural state of (2.17)-(2.18) holds as well with the marked dimple node in
    the other dimple; a half turn about an axis 15° off does not (a node 0.52 µm from any node)."""
    from scipy.spatial import cKDTree

    from rbc_fem.membrane.rest_shape3d import get_rest_shape_3d

    rest = get_rest_shape_3d(2)
    X, tri = rest.X, np.asarray(rest.triangles)
    tree, faces = cKDTree(X), {tuple(sorted(t)) for t in tri}
    for deg, maps in ((0, True), (30, True), (60, True), (90, True), (15, False)):
        a = math.radians(deg)
        d, idx = tree.query(X @ rotation([math.cos(a), math.sin(a), 0.0], math.pi).T)
        if maps:
            assert d.max() < 1e-10 and len(set(idx)) == len(X), (deg, d.max())
            assert all(tuple(sorted(idx[t])) in faces for t in tri), deg
        else:
            assert d.max() > 0.5e-6, (deg, d.max())


@pytest.mark.heavy
def test_ch4_2_3_go_and_stop_smoke(tmp_path):
    """demos/ch4_2_3_go_and_stop.py --smoke (serial, 3-5 min under load, 68 s CPU): the table with the three α,
    the distance curve, the renders and the movies, each leg's membrane XDMF; after 3 steps of shear and
    3 + 3 at rest the marked particle is still within 0.1 µm of its dimple and the cell near its rest shape
    (B within 2 % of the rest thickness, the volume within 0.1 %)."""
    run_script(DEMO.read_text(), tmp_path, timeout=900, args=("--smoke", "--out", "smoke"))
    out = tmp_path / "smoke"
    text = (out / "results.md").read_text()
    assert text.count("(smoke run)") == 9 and "| 0.3 (4.10, 4.11) |" in text
    assert (out / "movie_alpha0.3.gif").stat().st_size > 0
    assert (out / "distance.png").stat().st_size > 0 and (out / "shapes.png").stat().st_size > 0
    got = json.loads((out / "numbers.json").read_text())
    assert sorted(got) == ["alpha0", "alpha0.3", "alpha1"]
    for case, a in got.items():
        assert all((out / f"{case}_{leg}" / "membrane.xdmf").is_file() for leg in ("go", "recover", "rest"))
        assert a["steps"] == 9 and 0 < a["d_end"] < 0.1 and 0 < a["volume"] < 1e-3, (case, a)
        assert abs(a["B_end"] / 2.4394553 - 1) < 0.02, (case, a["B_end"])
