"""Obstacle geometry (:mod:`rbc_fem.fluid.obstacles`, §2.3.6): signed distances and points of ∂ω of
the constriction (4.4) against brute force, user functions and gmsh meshes of ω, the declared
interface, and the scene kinds built by ``obstacle_from_spec`` with checked parameters."""

from __future__ import annotations

import numpy as np
import pytest

from rbc_fem.fluid.obstacles import (OBSTACLE_KINDS, Ball, ConstrictedChannel, Cylinder, Disc, FunctionObstacle,
                                     Obstacle, mesh_obstacle, obstacle_from_spec)
from rbc_fem.geometry.constriction import CHANNEL_UM, channel_wall_um

UM = 1e-6


# ------------------------------------------------------------------------------------------------
# Geometry
# ------------------------------------------------------------------------------------------------


def _brute_distance_to_walls(sy_um):
    """Distance (µm) to the interface of eq. (4.4) by brute force on a 2e5-point sampling."""
    s = np.linspace(10, 40, 200001)
    y1 = channel_wall_um(np.clip(s, 10, 40))
    step = np.stack([np.full(20001, 40.0), np.linspace(channel_wall_um(40.0), -5, 20001)], axis=1)
    curve = np.vstack([np.stack([s, y1], axis=1), step])
    curve = np.vstack([curve, curve * [1, -1]])
    from scipy.spatial import cKDTree

    return cKDTree(curve).query(sy_um)[0]


def test_constriction_signed_distance_and_boundary_points():
    ob = ConstrictedChannel(2)
    ob.prepare(np.array([0, -5]) * UM, np.array([50, 5]) * UM, 0.25 * UM)
    rng = np.random.default_rng(1)
    x = np.column_stack([rng.uniform(0, 50, 4000), rng.uniform(-5, 5, 4000)])
    phi = ob.signed_distance(x * UM) / UM
    y1 = channel_wall_um(x[:, 0])
    inside = (x[:, 1] < y1) | (x[:, 1] > -y1)
    assert np.array_equal(phi < 0, inside)
    near = np.abs(phi) < 3  # the brute-force sampling is accurate near the interface
    err = np.abs(np.abs(phi[near]) - _brute_distance_to_walls(x[near])).max()
    print("signed distance error vs brute force (µm)", err)
    assert err < 2e-4
    P = ob.boundary_points(0.25 * UM) / UM
    assert np.abs(ob.signed_distance(P * UM)).max() < 1e-9 * UM  # on ∂ω
    gaps = np.linalg.norm(np.diff(P[: np.argmax(np.diff(P[:, 1]) > 3)], axis=0), axis=1)  # lower wall
    assert 0.2 < gaps.min() and gaps.max() < 0.3
    assert np.any(np.all(np.isclose(P, [40.0, channel_wall_um(40.0)]), axis=1))  # the corner of the step
    # 3D: the same interface, extruded along x
    ob3 = ConstrictedChannel(3)
    ob3.prepare(np.array([-5, -5, 0]) * UM, np.array([5, 5, 50]) * UM, 0.25 * UM)
    x3 = np.column_stack([rng.uniform(-5, 5, x.shape[0]), x[:, 1], x[:, 0]])
    assert np.allclose(ob3.signed_distance(x3 * UM), phi * UM, atol=1e-15)


@pytest.mark.parametrize("kind", ["signed_distance", "levelset", "indicator"])
def test_function_obstacle_kinds(kind):
    c, r = np.array([3.0, 1.0]) * UM, 1.3 * UM
    f = {"signed_distance": lambda x: np.hypot(x[0] - c[0], x[1] - c[1]) - r,
         "levelset": lambda x: ((x[0] - c[0]) ** 2 + (x[1] - c[1]) ** 2) / r**2 - 1.0,
         "indicator": lambda x: np.hypot(x[0] - c[0], x[1] - c[1]) < r}[kind]
    ob = FunctionObstacle(f, kind=kind)
    h = 0.25 * UM
    ob.prepare(np.array([0, -2]) * UM, np.array([6, 4]) * UM, h)
    P = ob.boundary_points(h)
    on = np.abs(np.linalg.norm(P - c, axis=1) - r)
    gaps = np.linalg.norm(P[:, None] - P[None], axis=2) + np.eye(len(P))
    assert on.max() < 1e-9 * UM and gaps.min() > 0.99 * h and len(P) >= 2 * np.pi * r / (2 * h)
    x = np.random.default_rng(0).uniform([0, -2], [6, 4], (3000, 2)) * UM
    exact = np.linalg.norm(x - c, axis=1) - r
    err = np.abs(ob.signed_distance(x) - exact)[np.abs(exact) < 2 * h].max()
    print(kind, "distance error / h", err / h)
    assert err < (1e-12 if kind == "signed_distance" else 0.08) * h  # 0.6 h / q, q = 8


def test_bad_obstacle_parameters_raise_clear_errors():
    cases = [
        (lambda: Disc((1, 2), -1.0), "radius_um"),
        (lambda: Disc((1, 2, 3), 1.0), "center_um"),
        (lambda: Cylinder((0, 0, 0), 1.0, axis=3), "axis"),
        (lambda: ConstrictedChannel(4), "dim"),
        (lambda: FunctionObstacle(lambda x: x[0], kind="mask"), "kind"),
    ]
    for make, word in cases:
        with pytest.raises(ValueError, match=word):
            make()


def test_obstacle_from_a_gmsh_mesh(tmp_path):
    """A disc meshed by gmsh gives the same constraint points (away from ∂ω) as the analytic Disc."""
    import gmsh

    from rbc_fem.fluid.dlm import PointConstraints

    path = tmp_path / "disc.msh"
    gmsh.initialize()
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.model.add("disc")
        gmsh.model.occ.addDisk(0.0, 0.0, 0.0, 1.5, 1.5)
        gmsh.model.occ.synchronize()
        gmsh.model.addPhysicalGroup(2, [1], name="disc")
        gmsh.option.setNumber("Mesh.MeshSizeMax", 0.05)
        gmsh.model.mesh.generate(2)
        gmsh.write(str(path))
    finally:
        gmsh.finalize()
    ob = mesh_obstacle(path)
    x = np.zeros((3, 5))
    x[0] = [0.0, 1.4e-6, 1.6e-6, -1.0e-6, 0.0]
    x[1] = [0.0, 0.0, 0.0, -1.0e-6, 1.49e-6]
    assert ob.inside(x[:2].T).tolist() == [True, True, False, True, True]
    from rbc_fem.domain import rectangle
    from rbc_fem.fluid import FlowConditions, FluidSystem, Wall
    from rbc_fem.params import FluidParameters

    s = FluidSystem(rectangle(8, 6, 0.25, origin_um=(-4, -3)), FluidParameters(),
                    FlowConditions(periodic=(0,), walls=[Wall(("ymin", "ymax"))]))
    a = PointConstraints(s, [Disc((0, 0), 1.5)], boundary_points=False)
    b = PointConstraints(s, [ob], boundary_points=False)
    assert a.n_global == b.n_global > 0
    with pytest.raises(ValueError, match="accepted are 'um' and 'm'"):
        mesh_obstacle(path, unit="mm")


# ------------------------------------------------------------------------------------------------
# The declared interface, one wall profile, the scene kinds
# ------------------------------------------------------------------------------------------------


def test_obstacle_is_an_abstract_interface():
    """Obstacle declares signed_distance and boundary_points: a subclass without them cannot exist."""
    with pytest.raises(TypeError, match="abstract"):
        Obstacle()

    class HalfPlane(Obstacle):
        def signed_distance(self, x):
            return x[:, 0] - 1e-6

    with pytest.raises(TypeError, match="boundary_points"):
        HalfPlane()
    for cls in (Disc, Ball, Cylinder, ConstrictedChannel, FunctionObstacle):
        assert issubclass(cls, Obstacle) and not cls.__abstractmethods__


def test_one_definition_of_the_constriction_profile():
    """The gmsh builders and the obstacle use the same Y1 of (4.4): -5 outside, continuous at 10 µm,
    the step at 40 µm (Y1(40) = -2.5 (1 + e^(-15/2)) = -2.5014)."""
    import rbc_fem.domain as domain
    from rbc_fem.domain import gmsh_builders

    assert domain.channel_wall_um is channel_wall_um and gmsh_builders.CHANNEL_UM is CHANNEL_UM
    y = channel_wall_um([0.0, 10.0, 40.0, 45.0])
    assert y[0] == -5.0 and y[3] == -5.0 and abs(y[1] + 5.0) < 1e-15
    assert abs(y[2] + 2.5 * (1 + np.exp(-7.5))) < 1e-15
    src = open(ConstrictedChannel.__init__.__code__.co_filename).read()
    assert "gmsh_builders" not in src  # obstacle geometry does not import the gmsh builders


SPECS = [
    ("disc", 2, dict(center_um=[3.0, 1.0], radius_um=1.5), Disc((3.0, 1.0), 1.5)),
    ("ball", 3, dict(center_um=[1.0, 2.0, 3.0], radius_um=0.7, name="b"), Ball((1.0, 2.0, 3.0), 0.7)),
    ("cylinder", 3, dict(center_um=[1.0, 2.0, 3.0], radius_um=0.6, axis=1), Cylinder((1.0, 2.0, 3.0), 0.6, axis=1)),
    ("constriction", 2, {}, ConstrictedChannel(2)),
    ("constriction", 3, dict(length_um=40.0, breaks_um=[10.0, 30.0]),
     ConstrictedChannel(3, length_um=40.0, breaks_um=(10.0, 30.0))),
]


@pytest.mark.parametrize("kind,dim,params,direct", SPECS, ids=[f"{s[0]}{s[1]}d" for s in SPECS])
def test_obstacle_from_spec_builds_each_kind(kind, dim, params, direct):
    """Each scene kind gives the obstacle its constructor gives: the same class and signed distance."""
    assert set(OBSTACLE_KINDS) == {"disc", "ball", "cylinder", "constriction"}
    ob = obstacle_from_spec(kind, dim, **params)
    assert type(ob) is OBSTACLE_KINDS[kind] is type(direct) and ob.name == params.get("name", direct.name)
    if kind == "constriction":
        lo, hi = (np.array([0, -5]), np.array([50, 5])) if dim == 2 else (np.array([-5, -5, 0]), np.array([5, 5, 40]))
    else:
        lo, hi = np.zeros(dim), np.full(dim, 4.0)
    lo, hi = lo * UM, hi * UM
    for o in (ob, direct):
        o.prepare(lo, hi, 0.25 * UM)
    x = np.random.default_rng(2).uniform(lo, hi, (4000, dim))
    assert np.array_equal(ob.signed_distance(x), direct.signed_distance(x))
    assert (ob.signed_distance(x) < 0).any() and (ob.signed_distance(x) > 0).any()


@pytest.mark.parametrize("kind,dim,params,words", [
    ("blob", 2, {}, ["kind = 'blob'", "'disc', 'ball', 'cylinder', 'constriction'"]),
    ("disc", 3, dict(center_um=[0, 0, 0], radius_um=1), ["dim = 3", "2D"]),
    ("cylinder", 2, dict(center_um=[0, 0], radius_um=1), ["dim = 2", "3D"]),
    ("constriction", 4, {}, ["dim = 4", "(2, 3)"]),
    ("disc", 2, dict(center_um=[0, 0]), ["'radius_um' is required"]),
    ("disc", 2, dict(center_um=[0, 0], radius_um=1, radius=2), ["unknown parameter 'radius' = 2", "radius_um"]),
    ("disc", 2, dict(center_um=[0, 0], radius_um=-1.0), ["disc obstacle", "radius_um = -1.0", "positive"]),
    ("disc", 2, dict(center_um=[0, 0], radius_um="1"), ["radius_um = '1'", "number"]),
    ("disc", 2, dict(center_um=[0, 0], radius_um=True), ["radius_um = True", "number"]),
    ("disc", 2, dict(center_um=[0, 0, 0], radius_um=1), ["center_um = [0, 0, 0]", "2 coordinates"]),
    ("ball", 3, dict(center_um="abc", radius_um=1), ["center_um = 'abc'", "sequence of numbers"]),
    ("ball", 3, dict(center_um=[0, 0, float("nan")], radius_um=1), ["center_um", "finite"]),
    ("cylinder", 3, dict(center_um=[0, 0, 0], radius_um=1, axis=2.0), ["axis = 2.0", "0 (x), 1 (y) and 2 (z)"]),
    ("cylinder", 3, dict(center_um=[0, 0, 0], radius_um=1, axis="z"), ["axis = 'z'"]),
    ("constriction", 2, dict(breaks_um=[10, 60]), ["breaks_um = (10, 60)", "strictly inside (0, 50.0)"]),
    ("constriction", 3, dict(depth_um=0), ["depth_um = 0", "positive"]),
    ("constriction", 2, dict(profile_um=channel_wall_um), ["unknown parameter 'profile_um'"]),
    ("ball", 3, dict(center_um=[0, 0, 0], radius_um=1, name=""), ["name = ''", "non-empty string"]),
])
def test_obstacle_from_spec_refuses_bad_parameters(kind, dim, params, words):
    """A clear ValueError naming the parameter, its value and what is accepted."""
    with pytest.raises(ValueError) as err:
        obstacle_from_spec(kind, dim, **params)
    for w in words:
        assert w in str(err.value), (w, str(err.value))
