"""The §4.4/§4.5 shape classifier in the channel's and in the cell's frame
(`rbc_fem.analysis.shapes3d`): one set of rules, measured on constructed shapes."""

import math

import numpy as np
import pytest

from rbc_fem.analysis.shapes3d import cell_frame_measures, channel_frame_measures, classify_shape


def rotation(axis, angle):
    """The rotation matrix about unit ``axis`` by ``angle`` (Rodrigues)."""
    k = np.asarray(axis, float) / np.linalg.norm(axis)
    Kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(angle) * Kx + (1 - math.cos(angle)) * Kx @ Kx


@pytest.fixture(scope="module")
def rest():
    from rbc_fem.membrane.network3d import Network3DParameters
    from rbc_fem.membrane.rest_shape3d import get_rest_shape_3d

    r = get_rest_shape_3d(2, Network3DParameters())
    X = r.X * 1e6
    return X - X.mean(axis=0), r.triangles


def test_cell_frame_reads_a_turned_cup_as_the_cup_the_channel_frame_misses(rest):
    """A cup (the rest shape bent alike across x and y by 0.1 r², depth 1.6 µm along its axis)
    turned so that its axis lies along y, as §4.5's cell after the gap: the channel frame cuts
    it across its axis (mirror distance about y = c_y 0.56 µm, above 0.28 µm: 'slipper'); the cell
    frame finds the parachute class with the depths of the unturned cup to 3 % (the in-plane
    principal axes of a nearly axisymmetric cup are arbitrary, and the 194 nodes' extents vary
    with the direction by ~2 %), for either opening of the bowl, and the short axis along ±y."""
    X, tri = rest
    cup = X + np.column_stack([0 * X[:, 0], 0 * X[:, 0], -0.1 * (X[:, 0] ** 2 + X[:, 1] ** 2)])
    cup -= cup.mean(axis=0)           # on the channel's axis
    up = channel_frame_measures(cup, tri, (0.0, 0.0))
    assert classify_shape(up) == "parachute"
    for sign in (1.0, -1.0):          # the bowl opening towards +y or −y
        R = rotation([1.0, 0.0, 0.0], sign * math.pi / 2)
        turned = cup @ R.T + np.array([0.0, 0.0, 45.0])
        ch = channel_frame_measures(turned, tri, (0.0, 0.0))
        assert ch["s_xz"] == pytest.approx(0.556, abs=0.01) and classify_shape(ch) == "slipper"
        own = cell_frame_measures(turned, tri, (0.0, 0.0))
        assert classify_shape(own) == "parachute"
        assert abs(own["n"][1]) == pytest.approx(1.0, abs=1e-6)
        assert sorted([own["D_x"], own["D_y"]]) == pytest.approx(sorted([up["D_x"], up["D_y"]]), rel=0.03)
        assert max(own["s_yz"], own["s_xz"]) < 0.1


def test_cell_frame_rest_shape_is_a_disc_in_any_orientation_and_the_offset_is_the_channels(rest):
    """The rest disc under three rotations: class disc in the cell frame (depths below 1e-3 µm,
    thickness 2.443 µm along the short axis); shifted 0.3 µm off the channel's axis: a slipper,
    the offset measured in the channel's coordinates."""
    X, tri = rest
    for axis, angle in (([1, 0, 0], 0.0), ([1, 1, 0], 1.0), ([0.3, -1, 2], 2.2)):
        Y = X @ rotation(axis, angle).T
        m = cell_frame_measures(Y, tri, (0.0, 0.0))
        assert classify_shape(m) == "disc"
        assert max(abs(m["D_x"]), abs(m["D_y"])) < 1e-3
        assert m["L_z"] == pytest.approx(2.4429, abs=2e-3)
    m = cell_frame_measures(X @ rotation([1, 0, 0], 1.2).T + np.array([0.3, 0.0, 30.0]), tri, (0.0, 0.0))
    assert m["d_x"] == pytest.approx(0.3, abs=1e-12) and classify_shape(m) == "slipper"


def test_cell_frame_keeps_an_asymmetric_slipper(rest):
    """Bent about an off-centre line (the demos' constructed slipper) and turned: still a slipper
    in the cell frame (mirror distance above 0.28 µm)."""
    X, tri = rest
    slip = X + np.column_stack([0 * X[:, 0], 0 * X[:, 0], -0.1 * (X[:, 1] - 2.0) ** 2])
    slip -= slip.mean(axis=0)
    m = cell_frame_measures(slip @ rotation([1, 0, 0], math.pi / 2).T, tri, (0.0, 0.0))
    assert max(m["s_yz"], m["s_xz"]) > 0.28 and classify_shape(m) == "slipper"


def test_biconcave_measures_on_a_rim_thickened_on_one_side(rest):
    """The rest shape (largest thickness 2.4395 µm, dimple 0.9798 µm, the rim 2.4429 µm in every
    sector) is a biconcave disc; its z stretched by (1 + 0.1 cos φ) thickens one side of the rim
    to 2.68 µm and thins the other to 2.23 µm (not the full ±10 %: the nodes lie off the 45°
    sectors' middles), which the sectors find while the averaged profile stays within 2 %
    (still a biconcave disc by the 5 % rule); a flat slab of the same thickness has no dimple and
    is refused."""
    from rbc_fem.analysis.shapes3d import biconcave_measures, is_biconcave_disc

    X, tri = rest
    m0 = biconcave_measures(X, tri)
    assert m0["max_thickness"] == pytest.approx(2.4395, abs=1e-3) and m0["dimple_thickness"] == pytest.approx(0.9798, abs=1e-3)
    assert m0["rim_min"] == pytest.approx(2.4429, abs=1e-3) and m0["rim_max"] == pytest.approx(2.4429, abs=1e-3)
    assert is_biconcave_disc(m0, m0, 0.05)
    phi = np.arctan2(X[:, 1], X[:, 0])
    Y = X * np.column_stack([np.ones(len(X)), np.ones(len(X)), 1 + 0.1 * np.cos(phi)])
    m = biconcave_measures(Y, tri)
    assert m["rim_max"] == pytest.approx(2.680, abs=2e-3) and m["rim_min"] == pytest.approx(2.232, abs=2e-3)
    assert abs(m["max_thickness"] / m0["max_thickness"] - 1) < 0.02 and is_biconcave_disc(m, m0, 0.05)
    flat = X.copy()
    flat[:, 2] = np.sign(X[:, 2]) * 1.22       # a flat slab 2.44 µm thick: no dimple
    assert not is_biconcave_disc(biconcave_measures(flat, tri), m0, 0.05)


@pytest.mark.parametrize("tag, rim_range", [("alpha0", (0.332, 0.334)), ("alpha1", (0.007, 0.008))])
def test_go_and_stop_dissertation_end_shapes_are_biconcave_and_only_memory_evens_the_rim(tag, rim_range):
    """§4.2.3 at the dissertation profile (the stored end shapes, 40 ms at rest): both α are
    biconcave discs again by the thickness profile (α = 0: 2.395 µm, dimple 0.823; α = 1: 2.435,
    0.985); α = 1's rim is uniform again (range 0.007 µm), α = 0's stays 0.33 µm thicker on one
    side (2.41-2.75 µm)."""
    from pathlib import Path

    from rbc_fem.analysis.shapes3d import biconcave_measures, is_biconcave_disc

    s = np.load(Path(__file__).parent / "data" / f"ch4_2_3_dissertation_{tag}.npz")
    tri = s["tri"].astype(np.int64)
    m0, m = biconcave_measures(s["X0"] * 1e6, tri), biconcave_measures(s["X_end"] * 1e6, tri)
    assert is_biconcave_disc(m, m0, 0.05)
    assert rim_range[0] < m["rim_max"] - m["rim_min"] < rim_range[1]
