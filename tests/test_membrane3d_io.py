"""Output of a triangulated (3D) membrane: the XDMF time series of a moving sphere (read back by
read_membrane, h5py and, where it opens, VTK's XdmfReader) and off-screen pyvista pictures."""

import xml.etree.ElementTree as ET

import h5py
import numpy as np
import pytest

from rbc_fem.io.membrane_xdmf import MembraneWriter, read_membrane
from rbc_fem.membrane.sphere import R_SPHERE, sphere_mesh


def _frames(m, n=3):
    """A sphere stretched along x and moving along y: frame k at t = k ms."""
    return [m.X * np.array([1 + 0.1 * k, 1, 1 / (1 + 0.1 * k)]) + np.array([0, 0.2e-6 * k, 0])
            for k in range(n)]


def test_xdmf_of_a_moving_sphere(tmp_path):
    m = sphere_mesh(1, use_cache=False)
    w = MembraneWriter(tmp_path / "cell.xdmf", m.triangles)
    frames = _frames(m)
    for k, X in enumerate(frames):
        w.write(1e-3 * k, X, velocity=2 * X, radius=np.linalg.norm(X, axis=1))
        ET.fromstring((tmp_path / "cell.xdmf").read_text())       # valid after every write
    root = ET.parse(tmp_path / "cell.xdmf").getroot()
    grids = root.findall(".//Grid[@CollectionType='Temporal']/Grid")
    assert [float(g.find("Time").get("Value")) for g in grids] == [0.0, 1e-3, 2e-3]
    topo, geom = grids[2].find("Topology"), grids[2].find("Geometry")
    assert (topo.get("TopologyType"), topo.get("NumberOfElements")) == ("Triangle", "96")
    assert topo.find("DataItem").get("Dimensions") == "96 3"
    assert geom.get("GeometryType") == "XYZ" and geom.find("DataItem").get("Dimensions") == "50 3"
    assert geom.find("DataItem").text == "cell.h5:/X/2"
    attrs = {a.get("Name"): (a.get("AttributeType"), a.find("DataItem").get("Dimensions"))
             for a in grids[1].findall("Attribute")}
    assert attrs == {"velocity": ("Vector", "50 3"), "radius": ("Scalar", "50")}
    with h5py.File(tmp_path / "cell.h5") as h5:
        assert np.array_equal(h5["cells"][()], m.triangles)
        assert np.array_equal(h5["X/2"][()], frames[2]) and h5["radius/1"].shape == (50,)
    h = read_membrane(tmp_path / "cell.xdmf", names=("velocity", "radius"))
    assert h.t.tolist() == [0.0, 1e-3, 2e-3] and h.X.shape == (3, 50, 3)
    assert np.array_equal(h.X, np.array(frames)) and np.array_equal(h.data["velocity"], 2 * h.X)
    assert np.allclose(h.data["radius"][0], R_SPHERE, rtol=1e-12)

    pv = pytest.importorskip("pyvista")
    reader = pv.XdmfReader(str(tmp_path / "cell.xdmf"))
    assert reader.time_values == pytest.approx([0.0, 1e-3, 2e-3], rel=1e-12)
    reader.set_active_time_value(2e-3)
    grid = reader.read()
    assert (grid.n_points, grid.n_cells) == (50, 96) and set(grid.celltypes) == {5}   # VTK_TRIANGLE
    assert np.array_equal(np.asarray(grid.points), frames[2])
    assert np.allclose(grid.point_data["velocity"], 2 * frames[2], rtol=1e-15, atol=0)


def test_xdmf_writer_refuses_bad_cells_and_frames(tmp_path):
    m = sphere_mesh(0)
    with pytest.raises(ValueError, match=r"cells of shape \(24, 4\).*accepted a non-empty \(m, 2\)"):
        MembraneWriter(tmp_path / "a.xdmf", np.zeros((24, 4), int))
    with pytest.raises(ValueError, match=r"cells of shape \(24, 3\), dtype float64"):
        MembraneWriter(tmp_path / "a.xdmf", m.triangles.astype(float))
    w = MembraneWriter(tmp_path / "b.xdmf", m.triangles)
    with pytest.raises(ValueError, match=r"X of shape \(13, 3\): accepted \(n, 2\) or \(n, 3\) with n > 13"):
        w.write(0.0, m.X[:13])
    with pytest.raises(ValueError, match=r"point data 'force' of shape \(14, 3, 1\)"):
        w.write(0.0, m.X, force=np.zeros((14, 3, 1)))
    assert not (tmp_path / "b.xdmf").exists()                     # nothing written by a refused frame


def _non_background(img: np.ndarray) -> np.ndarray:
    """Pixels that differ from the white background."""
    rgb = img[..., :3].astype(float)
    rgb = rgb / 255.0 if rgb.max() > 1.0 else rgb
    return np.any(rgb < 0.95, axis=-1)


def test_render_spheres_to_png_and_gif(tmp_path):
    pytest.importorskip("pyvista")
    from matplotlib.image import imread

    from rbc_fem.io.render3d import render_membranes, write_membrane_movie

    m = sphere_mesh(2, use_cache=False, equalise=False)
    squashed = m.X * np.array([1.3, 1.0, 0.45])
    png = render_membranes([(m.X, m.triangles), (squashed, m.triangles)], tmp_path / "p" / "two.png",
                           marked=[0, None], views=["xy", "xz"], titles=["sphere", "squashed"],
                           panel_size=(200, 200))
    img = imread(png)
    assert img.shape[:2] == (200, 400)
    left, right = _non_background(img[:, :200]), _non_background(img[:, 200:])
    # the sphere (a disc ~0.7 of the panel wide at zoom 1.3) and its title cover 0.42 of its panel
    # (measured), the squashed shape seen edge-on (xz, 0.45 as high as wide) 0.28
    assert 0.3 < left.mean() < 0.55 and 0.15 < right.mean() < 0.8 * left.mean()
    red = (img[..., 0] > 0.8) & (img[..., 1] < 0.3) & (img[..., 2] < 0.3)
    assert red[:, :200].sum() > 20 and red[:, 200:].sum() == 0   # the marked node, left panel only
    with pytest.raises(ValueError, match=r"view = 'top': accepted 'xy', 'xz', 'yz', 'iso'"):
        render_membranes((m.X, m.triangles), tmp_path / "x.png", views="top")
    with pytest.raises(ValueError, match=r"marked = 999: accepted a node index in 0\.\.193"):
        render_membranes((m.X, m.triangles), tmp_path / "x.png", marked=999)

    pytest.importorskip("imageio")
    import imageio.v3 as iio

    gif = write_membrane_movie(_frames(m, 4), m.triangles, tmp_path / "move.gif", marked=3,
                               view="xy", titles=[f"t = {k} ms" for k in range(4)],
                               window_size=(160, 160))
    frames = iio.imread(gif, index=None)
    assert frames.shape[:3] == (4, 160, 160)
    cover = [_non_background(f).mean() for f in frames]
    assert min(cover) > 0.1 and not np.array_equal(frames[0], frames[3])   # a moving shape



def test_render3d_says_what_is_missing_without_pyvista(monkeypatch, tmp_path):
    import sys

    from rbc_fem.io import render3d

    monkeypatch.setitem(sys.modules, "pyvista", None)      # as if the viz extra were not installed
    m = sphere_mesh(0)
    with pytest.raises(ImportError, match=r"render3d needs pyvista \(the 'viz' extra\)"):
        render3d.render_membranes((m.X, m.triangles), tmp_path / "x.png")
    assert not (tmp_path / "x.png").exists()
