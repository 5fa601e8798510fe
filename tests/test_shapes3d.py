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
