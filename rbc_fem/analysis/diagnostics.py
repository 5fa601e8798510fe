"""Per-step diagnostics of the 2D cell: mass centre, phase angle φ, orientation angle η, and one
table row per output step (§2.1 Figure 2.1, §3.1.1, §3.2, §3.5).

All functions are pure numpy functions of the membrane positions ``X`` (N, 2), in metres, in the
order of the spring ring (:mod:`rbc_fem.membrane.ring2d`). Angles are in radians; x is the flow
direction and angles are counter-clockwise from it, like θ in :mod:`.angles`, unless noted.

* Mass centre x_c: the area centroid of the membrane polygon, the mass centre of a cell of uniform
  content (§2.1: the inner fluid is the outer one). It differs from the mean of the particles
  when the particles are unevenly spaced along the contour, which tank-treading and stretching
  make them (:func:`center_of_mass`).
* Inclination angle θ (Figure 2.1b): the long axis, :func:`.angles.inclination_angle`.
* Phase angle φ (Figure 2.1d, §3.2): the position of a marked membrane particle (at rest: a
  particle of the dimple) *in the frame of the cell*, the angle from the cell's short axis to the
  vector x_c → X_marked, measured clockwise, i.e. in the sense of the membrane rotation in the shear
  u = γ̇ y, and taken modulo 180° because the shape is symmetric about its mass centre (§3.2), in
  (-90°, 90°] (:func:`phase_angle`).
* Orientation angle η (§3.5, Poiseuille flow): the angle of the line from the mass centre to a
  fixed membrane particle, measured from the flow direction, in (-180°, 180°]; no long axis and no
  symmetry are assumed (:func:`orientation_angle`).
* :func:`record_cell`: the row of the cell history table, columns :data:`CELL_RECORD_COLUMNS`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..units import UM_PER_M
from .angles import inclination_angle, unwrap_axis_angle

__all__ = ["center_of_mass", "phase_angle", "orientation_angle", "unwrap_phase_angle",
           "unwrap_orientation_angle", "dimple_particle", "angle_histories", "CellReference",
           "CELL_RECORD_COLUMNS", "record_cell", "polygon_distance", "shape_distance",
           "aligned_shape_distance"]


def _positions(X) -> np.ndarray:
    X = np.asarray(X, dtype=float)
    if X.ndim != 2 or X.shape[1] != 2 or X.shape[0] < 3:
        raise ValueError(f"positions X have shape {X.shape}: expected (N, 2) with N >= 3")
    return X


def _marked_index(X: np.ndarray, marked) -> int:
    n = X.shape[0]
    i = int(marked)
    if i != marked or not -n <= i < n:
        raise ValueError(f"marked = {marked!r}: accepted range integer particle indices in "
                         f"[0, {n})")
    return i % n


def _wrap(a, period: float):
    """a modulo ``period`` in (-period/2, period/2]."""
    return period / 2 - np.mod(period / 2 - a, period)


def center_of_mass(X) -> np.ndarray:
    """Area centroid x_c = (1 / 6s) Σ_i (r_i + r_{i+1}) (r_i × r_{i+1}) of the membrane polygon,
    s = ½ Σ_i r_i × r_{i+1} its (signed) area as in eq. (2.8); (2,) in m.

    Either orientation of the ring gives the same point. This is the mass centre of the cell's
    content, not the mean of the particles ``X.mean(axis=0)``: the two coincide for evenly spaced
    particles on a shape symmetric about its centre, but not once the particles bunch up on one
    side of the contour (the mean is then pulled towards the bunch)."""
    X = _positions(X)
    Xn = np.roll(X, -1, axis=0)
    c = X[:, 0] * Xn[:, 1] - X[:, 1] * Xn[:, 0]
    s = 0.5 * c.sum()
    scale = np.ptp(X, axis=0).prod()
    if not abs(s) > 1e-12 * scale:
        raise ValueError(f"the membrane polygon has zero area ({s:.3g} m²): no centroid")
    return ((X + Xn) * c[:, None]).sum(axis=0) / (6.0 * s)


def phase_angle(X, marked: int) -> float:
    """Phase angle φ of the marked particle (§2.1 Figure 2.1d, §3.2), rad, in (-π/2, π/2].

        φ = (θ + π/2) - atan2(X_m - x_c)   modulo π,

    θ the inclination angle (:func:`.angles.inclination_angle`), x_c the mass centre
    (:func:`center_of_mass`), X_m = X[marked]: the clockwise angle from the short axis of the cell
    to the marked particle. The figure itself is not in the text; the convention is fixed by how
    §3.2-§3.4 use φ:

    * the marked particle sits in the dimple of the rest shape, on its short axis, and "dimple
      back to dimple" is φ back to 0 (§3.1.2, §3.4.1): hence φ = 0 on the short axis;
    * φ jumps (±90°) when the dimple particle passes the rim, the ends of the long axis (§3.3),
      and the barrier to tank-treading is the rest shape with φ shifted by 90° (§3.4.1, Fig. 3.22);
    * in tank-treading φ "increases monotonously to 90° and then jumps to -90°" (§3.2) while the
      membrane turns clockwise in the shear u = γ̇ y (the sense in which θ decreases when the cell
      tumbles): hence φ is measured clockwise;
    * the cell and its natural state are symmetric about the mass centre (§3.2): φ is taken
      modulo 180°, so the two dimples (and the two rims) are equivalent.

    φ is measured in the frame of the cell, so a rigid motion of the whole cell leaves it unchanged;
    a tumbling cell keeps φ within (-90°, 90°). For a circle (no long axis) φ is undefined."""
    X = _positions(X)
    m = _marked_index(X, marked)
    d = X[m] - center_of_mass(X)
    theta = inclination_angle(X)
    return float(_wrap(theta + np.pi / 2 - np.arctan2(d[1], d[0]), np.pi))


def orientation_angle(X, marked: int) -> float:
    """Orientation angle η for Poiseuille flow (§3.5, Figure 3.23), rad, in (-π, π]: the angle
    from the flow direction x (counter-clockwise, like θ) to the line from the mass centre x_c to
    the fixed membrane particle X[marked].

    Unlike θ and φ it needs neither a long axis nor the central symmetry, which slipper and
    parachute shapes lack (§3.5); it is a full angle. A tumbling cell turns η monotonically through
    ±180°, with a jump of the wrapped value; otherwise the cell swings (§3.5)."""
    X = _positions(X)
    d = X[_marked_index(X, marked)] - center_of_mass(X)
    return float(np.arctan2(d[1], d[0]))


def unwrap_phase_angle(phi) -> np.ndarray:
    """History of φ without the jumps of its wrapped value (φ has period π, §3.2): a
    tank-treading membrane then advances by π per jump."""
    return unwrap_axis_angle(phi)


def unwrap_orientation_angle(eta) -> np.ndarray:
    """History of η without the ±π jumps (η has period 2π, §3.5)."""
    return np.unwrap(np.asarray(eta, dtype=float))


def dimple_particle(X_rest) -> int:
    """Index of the particle of a rest shape in the dimple: the one whose direction from the mass
    centre is closest to the short axis, on the side (-sin θ, cos θ). For the rest shapes of
    :mod:`rbc_fem.membrane.rest_shape` (long axis x, particle 0 on +x, N divisible by 4) it is
    N/4. Either dimple will do: φ does not tell them apart."""
    X = _positions(X_rest)
    d = X - center_of_mass(X)
    th = inclination_angle(X)
    short = np.array([-np.sin(th), np.cos(th)])
    return int(np.argmax(d @ short / np.hypot(d[:, 0], d[:, 1])))


def point_polygon_distances(P, Q) -> np.ndarray:
    """The distance of each point of P to the closed polygon Q (both (n, 2), m), (n,)."""
    P, Q = _positions(P), _positions(Q)
    A, AB = Q, np.roll(Q, -1, axis=0) - Q
    t = np.clip(np.einsum("pkd,kd->pk", P[:, None, :] - A[None], AB) / np.einsum("kd,kd->k", AB, AB), 0.0, 1.0)
    return np.linalg.norm(P[:, None, :] - (A[None] + t[..., None] * AB[None]), axis=2).min(axis=1)


def polygon_distance(P, Q) -> float:
    """max over the points of P of their distance to the closed polygon Q: the one-sided
    Hausdorff distance, independent of which particle is where along Q (m)."""
    return float(point_polygon_distances(P, Q).max())


def shape_distance(X, Y, rms: bool = False) -> float:
    """How far the closed polygons X and Y differ in the frame of their mass centres (m),
    orientation kept, whatever the membrane's tank-treading has done to the particles' places
    along it: the Hausdorff distance, or with ``rms`` the root mean square of every particle's
    distance to the other polygon (both ways)."""
    X, Y = _positions(X), _positions(Y)
    X, Y = X - center_of_mass(X), Y - center_of_mass(Y)
    d = np.concatenate([point_polygon_distances(X, Y), point_polygon_distances(Y, X)])
    return float(np.sqrt(np.mean(d**2))) if rms else float(d.max())


def aligned_shape_distance(X, Y, rms: bool = False) -> float:
    """:func:`shape_distance` with the orientation taken out as well: each polygon turned about its
    mass centre so that its long axis (:func:`.angles.inclination_angle`) lies along x, Y also
    turned by π (the axis has no sign), the smaller of the two. How much a cell's shape has
    changed, whatever it has done to its place, inclination and particles (m)."""
    def along_x(P):
        P = _positions(P)
        P = P - center_of_mass(P)
        th = inclination_angle(P)
        c, s = np.cos(th), np.sin(th)
        return P @ np.array([[c, -s], [s, c]])    # rows turned by -θ
    Xa, Ya = along_x(X), along_x(Y)
    return min(shape_distance(Xa, Ya, rms), shape_distance(Xa, -Ya, rms))


def angle_histories(frames, marked: int) -> dict:
    """θ, φ, η (rad) of the frames (T, N, 2), each unwrapped: {'theta', 'phi', 'eta'}, arrays (T,).
    The frames must be close enough in time that no angle moves by a quarter turn between two."""
    frames = np.asarray(frames, dtype=float)
    th = np.array([inclination_angle(X) for X in frames])
    ph = np.array([phase_angle(X, marked) for X in frames])
    et = np.array([orientation_angle(X, marked) for X in frames])
    return {"theta": unwrap_axis_angle(th), "phi": unwrap_phase_angle(ph),
            "eta": unwrap_orientation_angle(et)}


# --------------------------------------------------------------------------------------------
# the cell history table
# --------------------------------------------------------------------------------------------

#: Columns of the cell history table, in order (one row per output step):
#:
#: ========================  ===========================================================
#: ``t_s``                   time, s
#: ``theta_deg``             inclination angle θ, degrees, in (-90, 90] (Figure 2.1b)
#: ``phi_deg``               phase angle φ of the marked particle, degrees, (-90, 90] (§3.2)
#: ``eta_deg``               orientation angle η of the marked particle, degrees, (-180, 180]
#: ``xc_um``, ``yc_um``      mass centre (area centroid), µm
#: ``area_error``            s / s_ref - 1 (dimensionless; §3.1.1 tracks it, < 0.1 %)
#: ``perimeter_error``       Σ l_i / P_ref - 1 (dimensionless; §3.1.1: < 0.5 %)
#: ``E_stretch``             E_l of eq. (2.6), N (= J/m, energy per unit thickness)
#: ``E_bend``                E_b of eq. (2.7), N
#: ``E_area``                Γ_s of eq. (2.8), N
#: ``E_total``               E_l + E_b + Γ_s, N
#: ========================  ===========================================================
#:
#: The angles are stored wrapped, as the dissertation plots them (Figure 3.6); unwrap them with
#: :func:`.angles.unwrap_axis_angle` (θ, φ) or ``np.unwrap`` (η) after ``np.radians``.
CELL_RECORD_COLUMNS = ("t_s", "theta_deg", "phi_deg", "eta_deg", "xc_um", "yc_um",
                       "area_error", "perimeter_error", "E_stretch", "E_bend", "E_area",
                       "E_total")


@dataclass(frozen=True)
class CellReference:
    """What the cell history is measured against: the reference area s_ref (m², signed as
    ``membrane.area``) and perimeter P_ref (m), and the marked particle for φ and η."""

    area: float
    perimeter: float
    marked: int

    @classmethod
    def from_positions(cls, membrane, X0, marked: int | None = None) -> "CellReference":
        """The reference of a cell whose initial (rest) positions are X0; ``marked`` defaults to
        the dimple particle of X0 (:func:`dimple_particle`)."""
        X0 = _positions(X0)
        m = dimple_particle(X0) if marked is None else _marked_index(X0, marked)
        return cls(float(membrane.area(X0)), float(membrane.perimeter(X0)), m)


def record_cell(membrane, X, t: float, reference: CellReference) -> dict:
    """The cell history row at time t (s) for positions X: a dict with the keys
    :data:`CELL_RECORD_COLUMNS`, in that order, all floats.

    ``membrane`` is the cell's :class:`rbc_fem.membrane.SpringRing2D` (``energies``, ``area``,
    ``perimeter``); ``reference`` a :class:`CellReference`. A table of rows is written with
    ``np.savetxt(path, [list(r.values()) for r in rows], delimiter=",",
    header=",".join(CELL_RECORD_COLUMNS), comments="")``."""
    X = _positions(X)
    m = reference.marked
    xc = center_of_mass(X)
    E = membrane.energies(X)
    row = (float(t), np.degrees(inclination_angle(X)), np.degrees(phase_angle(X, m)),
           np.degrees(orientation_angle(X, m)), xc[0] * UM_PER_M, xc[1] * UM_PER_M,
           membrane.area(X) / reference.area - 1.0,
           membrane.perimeter(X) / reference.perimeter - 1.0,
           E["stretch"], E["bend"], E["area"], E["total"])
    return dict(zip(CELL_RECORD_COLUMNS, map(float, row)))
