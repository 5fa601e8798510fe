"""gmsh-built domains (kind "refined"): T_2h from gmsh, T_h = refine(T_2h), dissertation §2.3.2.

Measured against analytic values: rectangle/box measures exactly; the constricted channel of §4.5
(eq. (4.4)) against the integral and arc length of its wall profile, with the error falling as h
shrinks. Also: parent maps, the boundary tags carried over by refine's parent-facet map, periodic
node matching, from_msh and its errors, the GUI .geo files, and 2 MPI ranks against serial.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.spatial import cKDTree

from rbc_fem._dolfinx import MPI, dolfinx
from rbc_fem.domain import (
    boundary_measure,
    box_gmsh,
    channel_wall_um,
    constricted_channel_2d,
    constricted_channel_3d,
    from_msh,
    rectangle_gmsh,
)
from rbc_fem.domain.core import (
    UM,
    barycentric,
    cell_vertex_coordinates,
    check_nested,
    tag_boundary_facets,
)
from rbc_fem.domain.lattice import box_markers

MESHES = Path(__file__).resolve().parents[1] / "meshes"
COMM = MPI.COMM_SELF

# ---- analytic values of the constricted channel, eq. (4.4) (µm) --------------------------------
# 2D area = ∫_0^50 2|Y1| dz = 2 [100 + 2.5·30 + 2.5·4 (1 - e^{-7.5})] = 370 - 20 e^{-7.5}
AREA_2D = 370.0 - 20.0 * np.exp(-7.5)
VOLUME_3D = 10.0 * AREA_2D
STEP = 5.0 - 2.5 * (1.0 + np.exp(-7.5))  # height of the step at z = 40
# one wall: flat 0..10, the curve (Y1' = (5/8) e^{(5/2)(1 - z/10)}), the step, flat 40..50
WALL_1 = 20.0 + STEP + quad(lambda z: np.hypot(1.0, 0.625 * np.exp(2.5 - z / 4.0)), 10, 40,
                            epsabs=1e-13, epsrel=1e-13)[0]


def total_boundary(domain) -> float:
    """Measure of the whole boundary of the fine mesh (untagged ds), summed over ranks."""
    import ufl

    form = dolfinx.fem.form(1.0 * ufl.ds(domain=domain.fine))
    return domain.comm.allreduce(dolfinx.fem.assemble_scalar(form), op=MPI.SUM)


def measures(domain) -> dict:
    """Volume and every named boundary measure, in µm^d / µm^(d-1)."""
    d = domain.gdim
    out = {name: boundary_measure(domain, name) / UM ** (d - 1) for name in domain.boundary_ids}
    out["volume"] = domain.volume() / UM**d
    out["boundary"] = total_boundary(domain) / UM ** (d - 1)
    return out


def box_tags_ok(domain) -> bool:
    """The box's facet tags are right: every tagged facet lies on the face its value names, and
    every boundary facet the geometric markers find on this rank carries that tag (in parallel
    the transfer also tags boundary facets of ghost cells, which locate_entities_boundary skips).
    """
    msh, tags, tdim = domain.fine, domain.facet_tags, domain.fine.topology.dim
    markers = box_markers(domain.lower, domain.upper, 1e-6 * domain.h)
    ref, ids = tag_boundary_facets(msh, markers)
    mid = msh.geometry.x[dolfinx.mesh.entities_to_geometry(msh, tdim - 1, tags.indices)].mean(axis=1)
    on_face = all(markers[name](mid[tags.values == v].T).all() for name, v in ids.items())
    found = set(zip(ref.indices.tolist(), ref.values.tolist()))
    have = set(zip(tags.indices.tolist(), tags.values.tolist()))
    return ids == domain.boundary_ids and on_face and found <= have


def nodes_on(msh, axis: int, value: float, extra=()) -> np.ndarray:
    """Fine-mesh nodes (m) with x_axis = value (and x_a = v for each (a, v) in ``extra``)."""
    x = msh.geometry.x[:, : msh.geometry.dim]
    tol = 1e-9 * UM
    mask = np.abs(x[:, axis] - value) < tol
    for a, v in extra:
        mask &= np.abs(x[:, a] - v) < tol
    return x[mask]


def assert_one_to_one(a: np.ndarray, b: np.ndarray, shift: np.ndarray) -> None:
    """The points ``a + shift`` are the points ``b``, one to one (to 1e-9 µm)."""
    assert len(a) == len(b) > 0
    dist, idx = cKDTree(b).query(a + shift)
    assert dist.max() < 1e-9 * UM
    assert len(np.unique(idx)) == len(b)


# ---- fixtures: each domain built once ------------------------------------------------------------


@pytest.fixture(scope="module")
def rect():
    return rectangle_gmsh(8.0, 4.0, 0.5, origin_um=(1.0, -2.0), periodic_axes=(0, 1), comm=COMM)


@pytest.fixture(scope="module")
def box3():
    return box_gmsh((4.0, 3.0, 2.0), 0.5, origin_um=(-1.0, 0.0, 2.0), periodic_axes=(0, 1, 2),
                    comm=COMM)


@pytest.fixture(scope="module")
def channels_2d():
    return {h: constricted_channel_2d(h, comm=COMM) for h in (1.0, 0.5, 0.25)}


@pytest.fixture(scope="module")
def channels_3d():
    return {h: constricted_channel_3d(h, comm=COMM) for h in (1.25, 0.625)}


# ---- rectangle and box ---------------------------------------------------------------------------


def test_rectangle_measures_exact(rect):
    m = measures(rect)
    assert rect.kind == "refined" and rect.gdim == 2
    assert sorted(rect.boundary_ids) == ["xmax", "xmin", "ymax", "ymin"]
    assert m["volume"] == pytest.approx(32.0, rel=1e-12)
    for name, length in {"xmin": 4, "xmax": 4, "ymin": 8, "ymax": 8}.items():
        assert m[name] == pytest.approx(length, rel=1e-12)
    assert m["boundary"] == pytest.approx(24.0, rel=1e-12)
    np.testing.assert_allclose(rect.lower, np.array([1.0, -2.0]) * UM)
    np.testing.assert_allclose(rect.upper, np.array([9.0, 2.0]) * UM)
    assert rect.h == pytest.approx(0.5 * UM)


def test_box_measures_exact(box3):
    m = measures(box3)
    assert sorted(box3.boundary_ids) == sorted(["xmin", "xmax", "ymin", "ymax", "zmin", "zmax"])
    assert m["volume"] == pytest.approx(24.0, rel=1e-12)
    for name, area in {"xmin": 6, "xmax": 6, "ymin": 8, "ymax": 8, "zmin": 12, "zmax": 12}.items():
        assert m[name] == pytest.approx(area, rel=1e-12)
    assert m["boundary"] == pytest.approx(52.0, rel=1e-12)


@pytest.mark.parametrize("which", ["rect", "box3"])
def test_transferred_tags_equal_geometric_tags(which, request):
    """refine's parent-facet transfer gives exactly the facets the geometric markers find."""
    dom = request.getfixturevalue(which)
    ref, ids = tag_boundary_facets(dom.fine, box_markers(dom.lower, dom.upper, 1e-6 * dom.h))
    assert ids == dom.boundary_ids
    np.testing.assert_array_equal(ref.indices, dom.facet_tags.indices)  # serial: identical
    np.testing.assert_array_equal(ref.values, dom.facet_tags.values)
    assert box_tags_ok(dom)


def test_rectangle_periodic_nodes_match(rect):
    lo, hi = rect.lower, rect.upper
    for a in range(2):
        shift = np.zeros(2)
        shift[a] = hi[a] - lo[a]
        assert_one_to_one(nodes_on(rect.fine, a, lo[a]), nodes_on(rect.fine, a, hi[a]), shift)


def test_box_periodic_nodes_match_faces_edges_corners(box3):
    lo, hi, L = box3.lower, box3.upper, box3.upper - box3.lower
    for a in range(3):  # faces (their edges and corners included)
        shift = np.eye(3)[a] * L[a]
        assert_one_to_one(nodes_on(box3.fine, a, lo[a]), nodes_on(box3.fine, a, hi[a]), shift)
    for a, b in ((0, 1), (0, 2), (1, 2)):  # each edge along the third axis, to all four copies
        base = nodes_on(box3.fine, a, lo[a], [(b, lo[b])])
        assert len(base) >= 2
        for sa in (0, 1):
            for sb in (0, 1):
                other = nodes_on(box3.fine, a, (lo, hi)[sa][a], [(b, (lo, hi)[sb][b])])
                shift = np.eye(3)[a] * L[a] * sa + np.eye(3)[b] * L[b] * sb
                assert_one_to_one(base, other, shift)
    corners = np.array(np.meshgrid(*zip(lo, hi), indexing="ij")).reshape(3, -1).T
    assert cKDTree(box3.fine.geometry.x).query(corners)[0].max() < 1e-9 * UM


def test_non_periodic_box_nodes_do_not_match():
    """Negative control: without setPeriodic the opposite faces' nodes differ (the test can fail)."""
    dom = box_gmsh((4.0, 3.0, 2.0), 0.5, comm=COMM)
    a, b = nodes_on(dom.fine, 0, dom.lower[0]), nodes_on(dom.fine, 0, dom.upper[0])
    shift = np.array([dom.lengths[0], 0, 0])
    assert len(a) != len(b) or cKDTree(b).query(a + shift)[0].max() > 1e-3 * dom.h


# ---- the constricted channel of §4.5 ---------------------------------------------------------


def test_channel_profile_eq_4_4():
    z = np.array([0.0, 9.99, 10.0, 25.0, 40.0, 40.01, 50.0])
    y = channel_wall_um(z)
    np.testing.assert_allclose(y[[0, 1, 2, 5, 6]], -5.0)
    assert y[3] == pytest.approx(-2.5 * (1 + np.exp(2.5 * (1 - 2.5))))
    assert y[4] == pytest.approx(-2.5013827, abs=1e-6)  # the abrupt step at z = 40
    dom = constricted_channel_2d(1.0, comm=COMM)
    np.testing.assert_array_equal(dom.meta["Y1_um"](z), y)
    assert dom.meta["periodic_axes"] == (0,)


def test_channel_2d_area_and_wall_converge(channels_2d):
    area_err, wall_err = [], []
    for h, dom in channels_2d.items():
        m = measures(dom)
        assert sorted(dom.boundary_ids) == ["wall", "xmax", "xmin"]
        assert min(m[k] for k in dom.boundary_ids) > 0
        assert m["xmin"] == pytest.approx(10.0, rel=1e-12)
        assert m["xmax"] == pytest.approx(10.0, rel=1e-12)
        assert m["boundary"] == pytest.approx(m["xmin"] + m["xmax"] + m["wall"], rel=1e-12)
        area_err.append(abs(m["volume"] / AREA_2D - 1))
        wall_err.append(abs(m["wall"] / (2 * WALL_1) - 1))
    print("2D channel: h", list(channels_2d), "area err", area_err, "wall err", wall_err)
    assert area_err[0] < 2e-3 and wall_err[0] < 2e-4
    for e in (area_err, wall_err):  # O(h^2): at least a factor 3 per halving of h
        assert e[1] < e[0] / 3 and e[2] < e[1] / 3


def test_channel_3d_volume_and_walls_converge(channels_3d):
    vol_err, wall_err = [], []
    for h, dom in channels_3d.items():
        m = measures(dom)
        assert sorted(dom.boundary_ids) == ["wall", "zmax", "zmin"]
        assert m["zmin"] == pytest.approx(100.0, rel=1e-12)
        assert m["zmax"] == pytest.approx(100.0, rel=1e-12)
        assert m["boundary"] == pytest.approx(m["zmin"] + m["zmax"] + m["wall"], rel=1e-12)
        vol_err.append(abs(m["volume"] / VOLUME_3D - 1))
        # wall = the two y-walls (10 deep) + the two x = ±5 faces (each the 2D section)
        wall_err.append(abs(m["wall"] / (2 * 10 * WALL_1 + 2 * AREA_2D) - 1))
    print("3D channel: h", list(channels_3d), "volume err", vol_err, "wall err", wall_err)
    assert vol_err[0] < 2e-3 and wall_err[0] < 1e-3
    assert vol_err[1] < vol_err[0] / 3 and wall_err[1] < wall_err[0] / 3
    dom = channels_3d[1.25]
    np.testing.assert_allclose(dom.lower, np.array([-5, -5, 0]) * UM)
    np.testing.assert_allclose(dom.upper, np.array([5, 5, 50]) * UM)


def test_channel_periodic_nodes_match(channels_2d, channels_3d):
    d2, d3 = channels_2d[0.5], channels_3d[1.25]
    assert_one_to_one(nodes_on(d2.fine, 0, 0.0), nodes_on(d2.fine, 0, 50 * UM),
                      np.array([50 * UM, 0]))
    assert_one_to_one(nodes_on(d3.fine, 2, 0.0), nodes_on(d3.fine, 2, 50 * UM),
                      np.array([0, 0, 50 * UM]))


# ---- parent maps -------------------------------------------------------------------------------


def test_fine_cells_inside_parents(rect, box3, channels_3d):
    for dom in (rect, box3, channels_3d[1.25]):
        tdim = dom.fine.topology.dim
        f2c = dom.fine_to_coarse_cell
        assert f2c.shape == (dom.fine.topology.index_map(tdim).size_local,)
        check_nested(dom.coarse, dom.fine, f2c)  # also asserted at build time
        n_coarse = dom.coarse.topology.index_map(tdim).size_local
        np.testing.assert_array_equal(np.bincount(f2c, minlength=n_coarse), 2**tdim)
        with pytest.raises(AssertionError, match="not inside"):  # a wrong map is caught
            check_nested(dom.coarse, dom.fine, np.roll(f2c, 7))


def test_parent_facet_meaning():
    """DOLFINx 0.11: parent_facet[i, j] = local facet of the parent that fine facet j lies in, or -1.

    i is the refined cell's input index (original_cell_index); local facet j is opposite vertex j.
    """
    dom = rectangle_gmsh(3.0, 2.0, 0.5, comm=COMM)
    coarse = dom.coarse
    coarse.topology.create_entities(1)
    fine, pc, pf = dolfinx.mesh.refine(coarse, option=dolfinx.mesh.RefinementOption.parent_cell_and_facet)
    idx = np.asarray(fine.topology.original_cell_index)
    pf = pf.reshape(-1, 3)[idx]
    verts = cell_vertex_coordinates(fine)
    parents = cell_vertex_coordinates(coarse, pc[idx])
    for j in range(3):
        mid = np.delete(verts, j, axis=1).mean(axis=1)
        lam = barycentric(parents, mid)
        on = pf[:, j] >= 0
        np.testing.assert_allclose(lam[on, pf[on, j]], 0.0, atol=1e-12)
        assert np.abs(lam[~on]).min(axis=1).min() > 0.1  # -1: inside the parent
    # 3 of the 4 children of a triangle touch 2 parent facets each, the middle one none
    assert (pf >= 0).sum() == 6 * coarse.topology.index_map(2).size_local
    # using parent_cell with the local fine index (the trap) misplaces most cells
    naive = barycentric(cell_vertex_coordinates(coarse, pc), verts.mean(axis=1)).min(axis=1)
    assert (naive < -1e-10).mean() > 0.5


# ---- from_msh --------------------------------------------------------------------------------


def _write_msh(path: Path, named: bool = True, groups: bool = True, scale: float = 1.0) -> None:
    """An L-shaped 2D mesh (µm × scale) with boundary groups "outer" and "notch"."""
    import gmsh

    started = not gmsh.isInitialized()
    if started:
        gmsh.initialize(interruptible=False)
    gmsh.option.setNumber("General.Terminal", 0)
    gmsh.model.add("lshape")
    occ = gmsh.model.occ
    big = occ.addRectangle(0, 0, 0, 4 * scale, 4 * scale)
    cut = occ.addRectangle(2 * scale, 2 * scale, 0, 2 * scale, 2 * scale)
    occ.cut([(2, big)], [(2, cut)])
    occ.synchronize()
    if groups:
        curves = [t for _, t in gmsh.model.getEntities(1)]
        notch = [t for t in curves  # the two edges of the notch: x = 2 and y = 2, both >= 2
                 if min(gmsh.model.getBoundingBox(1, t)[0:2]) > 1.99 * scale]
        gmsh.model.addPhysicalGroup(2, [t for _, t in gmsh.model.getEntities(2)], 10)
        gmsh.model.addPhysicalGroup(1, [t for t in curves if t not in notch], 1,
                                    name="outer" if named else "")
        gmsh.model.addPhysicalGroup(1, notch, 2, name="notch" if named else "")
    gmsh.option.setNumber("Mesh.MeshSizeMax", 0.5 * scale)
    gmsh.model.mesh.generate(2)
    gmsh.write(str(path))
    gmsh.model.remove()
    if started:
        gmsh.finalize()


def test_from_msh_round_trip(tmp_path):
    path = tmp_path / "lshape.msh"
    _write_msh(path)
    dom = from_msh(path, comm=COMM)
    m = measures(dom)
    assert dom.kind == "refined" and dom.gdim == 2
    assert dom.boundary_ids == {"outer": 1, "notch": 2}
    assert m["volume"] == pytest.approx(12.0, rel=1e-12)
    assert m["notch"] == pytest.approx(4.0, rel=1e-12)
    assert m["outer"] == pytest.approx(12.0, rel=1e-12)
    assert m["boundary"] == pytest.approx(16.0, rel=1e-12)
    np.testing.assert_allclose(dom.upper, [4 * UM, 4 * UM])
    assert 0.2 * UM < dom.h < 0.4 * UM  # half the longest edge of the file (sizes ~0.5)
    check_nested(dom.coarse, dom.fine, dom.fine_to_coarse_cell)
    # the same file, coordinates read as metres
    in_m = from_msh(str(path), unit="m", comm=COMM)
    assert in_m.volume() == pytest.approx(12.0, rel=1e-12)


def test_from_msh_errors(tmp_path):
    with pytest.raises(ValueError, match="accepted values.*'m'.*'um'"):
        from_msh(tmp_path / "x.msh", unit="mm", comm=COMM)
    missing = tmp_path / "missing.msh"
    with pytest.raises(ValueError, match="missing.msh: no such file"):
        from_msh(missing, comm=COMM)
    bad = tmp_path / "garbage.msh"
    bad.write_text("this is not a mesh\n")
    with pytest.raises(ValueError, match="garbage.msh: not a gmsh .msh file"):
        from_msh(bad, comm=COMM)
    good = tmp_path / "good.msh"
    _write_msh(good)
    truncated = tmp_path / "truncated.msh"
    truncated.write_bytes(good.read_bytes()[:2000])
    with pytest.raises(ValueError, match="truncated.msh: gmsh cannot read"):
        from_msh(truncated, comm=COMM)
    for name, kw in (("unnamed.msh", dict(named=False)), ("nogroups.msh", dict(groups=False))):
        _write_msh(tmp_path / name, **kw)
        with pytest.raises(ValueError, match=f"{name}: no named physical groups"):
            from_msh(tmp_path / name, comm=COMM)


def test_builders_leave_a_running_gmsh_alone():
    """A caller's gmsh session and current model survive a builder call; repeated calls work."""
    import gmsh

    gmsh.initialize(interruptible=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.model.add("mine")
        gmsh.model.occ.addDisk(0, 0, 0, 1, 1)
        gmsh.model.occ.synchronize()
        gmsh.option.setNumber("Mesh.MeshSizeMax", 0.3)
        for _ in range(2):
            rectangle_gmsh(2.0, 1.0, 0.5, comm=COMM)
        assert gmsh.isInitialized() and gmsh.model.getCurrent() == "mine"
        assert gmsh.model.getEntities(2) == [(2, 1)]
        assert gmsh.option.getNumber("Mesh.MeshSizeMax") == 0.3
    finally:
        gmsh.finalize()
    rectangle_gmsh(2.0, 1.0, 0.5, comm=COMM)
    assert not gmsh.isInitialized()


def test_invalid_arguments():
    with pytest.raises(ValueError, match="h_um"):
        rectangle_gmsh(2.0, 1.0, 0.0, comm=COMM)
    with pytest.raises(ValueError, match="periodic_axes"):
        rectangle_gmsh(2.0, 1.0, 0.5, periodic_axes=(2,), comm=COMM)
    with pytest.raises(ValueError, match="three edge lengths"):
        box_gmsh((1.0, 2.0), 0.5, comm=COMM)


# ---- the .geo files for the gmsh GUI -------------------------------------------------------------


def _mesh_geo(name: str, d: int, msh: Path) -> tuple[float, set, list]:
    """Mesh meshes/<name>.geo with the gmsh API and save it as ``msh``.

    Returns (measure in µm^d, boundary names, periodic slave entities).
    """
    import gmsh

    gmsh.initialize(interruptible=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.open(str(MESHES / f"{name}.geo"))
        gmsh.model.mesh.generate(d)
        gmsh.write(str(msh))
        names = {gmsh.model.getPhysicalName(d - 1, t) for _, t in gmsh.model.getPhysicalGroups(d - 1)}
        slaves = [t for _, t in gmsh.model.getEntities(d - 1)
                  if gmsh.model.mesh.getPeriodicNodes(d - 1, t)[0] not in (t, 0)
                  and len(gmsh.model.mesh.getPeriodicNodes(d - 1, t)[1]) > 0]
        tags, x, _ = gmsh.model.mesh.getNodes()
        pos = np.empty(int(tags.max()) + 1, dtype=np.int64)
        pos[tags.astype(np.int64)] = np.arange(len(tags))
        _, _, nodes = gmsh.model.mesh.getElements(d)
        v = x.reshape(-1, 3)[pos[nodes[0].astype(np.int64)]].reshape(-1, d + 1, 3)[:, :, :d]
        measure = float(np.abs(np.linalg.det(v[:, 1:] - v[:, :1])).sum()) / (2 if d == 2 else 6)
    finally:
        gmsh.finalize()
    return measure, names, slaves


@pytest.mark.parametrize(
    "name, d, build",
    [
        ("rectangle", 2, lambda: rectangle_gmsh(80.0, 20.0, 1.0, periodic_axes=(0,), comm=COMM)),
        ("constricted_channel_2d", 2, lambda: constricted_channel_2d(0.5, comm=COMM)),
        ("constricted_channel_3d", 3, lambda: constricted_channel_3d(1.0, comm=COMM)),
    ],
)
def test_geo_files_match_builders(name, d, build, tmp_path):
    """Each GUI .geo meshes to the builder's domain (0.5 %), and its .msh loads with from_msh."""
    measure, names, slaves = _mesh_geo(name, d, tmp_path / f"{name}.msh")
    dom = build()
    assert names == set(dom.boundary_ids)
    assert len(slaves) == 1  # the periodic face (default parameters: periodic along the channel)
    assert measure == pytest.approx(dom.volume() / UM**d, rel=5e-3)
    loaded = from_msh(tmp_path / f"{name}.msh", unit="um", comm=COMM)
    assert loaded.boundary_ids == dom.boundary_ids
    assert loaded.volume() / UM**d == pytest.approx(measure, rel=1e-12)
    assert all(boundary_measure(loaded, k) > 0 for k in loaded.boundary_ids)


# ---- 2 MPI ranks against serial ------------------------------------------------------------------

MPI_SCRIPT = textwrap.dedent(
    """
    import json, sys
    import numpy as np
    from rbc_fem._dolfinx import MPI
    from rbc_fem.domain import (box_gmsh, constricted_channel_2d, constricted_channel_3d,
                                from_msh, rectangle_gmsh)
    sys.path.insert(0, sys.argv[3])
    from test_domain_gmsh import box_tags_ok, measures

    comm = MPI.COMM_WORLD

    def abort(*exc):  # an error on one rank must not leave the other waiting
        sys.__excepthook__(*exc)
        sys.stderr.flush()
        comm.Abort(1)

    sys.excepthook = abort
    builders = {
        "rect": lambda: rectangle_gmsh(8.0, 4.0, 0.5, origin_um=(1.0, -2.0), periodic_axes=(0, 1),
                                       comm=comm),
        "box": lambda: box_gmsh((4.0, 3.0, 2.0), 0.5, origin_um=(-1.0, 0.0, 2.0),
                                periodic_axes=(0, 1, 2), comm=comm),
        "ch2": lambda: constricted_channel_2d(0.5, comm=comm),
        "ch3": lambda: constricted_channel_3d(1.25, comm=comm),
        "msh": lambda: from_msh(sys.argv[2], comm=comm),
    }
    out = {}
    for key, build in builders.items():
        dom = build()
        out[key] = measures(dom)
        f2c = dom.fine_to_coarse_cell
        out[key]["missing_parents"] = comm.allreduce(int((f2c < 0).sum()), op=MPI.SUM)
        out[key]["ghost_cells"] = comm.allreduce(dom.fine.topology.index_map(dom.gdim).num_ghosts)
        if key in ("rect", "box"):
            out[key]["tags_wrong"] = comm.allreduce(int(not box_tags_ok(dom)), op=MPI.SUM)
    # errors reach every rank as ValueError (none waits for the others)
    bad = sys.argv[2] + ".nogroups.msh"
    if comm.rank == 0:
        import gmsh
        gmsh.initialize(interruptible=False)
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.model.add("bare")
        gmsh.model.occ.addRectangle(0, 0, 0, 1, 1)
        gmsh.model.occ.synchronize()
        gmsh.model.mesh.generate(2)
        gmsh.write(bad)
        gmsh.finalize()
    comm.barrier()
    out["errors"] = []
    for path in (bad, sys.argv[2] + ".missing"):
        try:
            from_msh(path, comm=comm)
            kind = "none"
        except ValueError as exc:
            kind = "ValueError" if path in str(exc) else "unnamed"
        out["errors"].append(comm.allgather(kind))
    if comm.rank == 0:
        with open(sys.argv[1], "w") as f:
            json.dump(out, f)
    """
)


@pytest.mark.mpi
def test_two_ranks_agree_with_serial(tmp_path, rect, box3, channels_2d, channels_3d):
    msh = tmp_path / "lshape.msh"
    _write_msh(msh)
    script, result = tmp_path / "run.py", tmp_path / "out.json"
    script.write_text(MPI_SCRIPT)
    mpiexec = Path(sys.executable).parent / "mpiexec"
    if not mpiexec.exists():
        pytest.skip(f"no mpiexec next to {sys.executable}")
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PMI_", "PMIX_", "HYDRA_"))}
    proc = subprocess.run(
        [str(mpiexec), "-n", "2", sys.executable, str(script), str(result), str(msh),
         str(Path(__file__).parent)],
        capture_output=True, text=True, timeout=90, env=env,
    )
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    par = json.loads(result.read_text())
    assert par.pop("errors") == [["ValueError", "ValueError"]] * 2
    serial = {"rect": rect, "box": box3, "ch2": channels_2d[0.5], "ch3": channels_3d[1.25],
              "msh": from_msh(msh, comm=COMM)}
    for key, dom in serial.items():
        ref = measures(dom)
        got = par[key]
        assert got["missing_parents"] == 0
        assert got["ghost_cells"] > 0  # the parallel meshes are ghosted, tags still right
        assert got.get("tags_wrong", 0) == 0
        for name, value in ref.items():
            assert got[name] == pytest.approx(value, rel=1e-11), (key, name)
