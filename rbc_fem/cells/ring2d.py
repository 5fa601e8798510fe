"""``cell.model = "ring2d"``: the 2D spring ring with shape memory of §2.1 (eqs. (2.6)-(2.10)).

Its keys (s*, α, N, k_l, k_b, k_s, R0, the initial shape, placement and the marked particle), the
biconcave rest shape it starts from (:func:`rbc_fem.membrane.get_rest_shape`, cached), the
inclination/phase history of :mod:`rbc_fem.analysis.diagnostics` and the motion classifier.
"""

from __future__ import annotations

import math

import numpy as np

from ..units import UM
from .base import BuiltCell, check_placement, register

__all__ = ["Ring2DCell"]

_num = (int, float)


def _vec(n):
    return lambda v: len(v) == n and all(isinstance(a, _num) and not isinstance(a, bool) for a in v)


#: spacing of the membrane particles against the mesh size h: above WARN_SPACING·h the fluid leaks
#: between them (Peskin's kernel is 4h wide), above MAX_SPACING·h their kernels no longer overlap
WARN_SPACING, MAX_SPACING = 2.0, 4.0


class Ring2DCell:
    """The entry of ``cell.model = "ring2d"`` (see :class:`rbc_fem.cells.base.CellModel`)."""

    name = "ring2d"
    dim = 2
    guard_invariants = {"area": "area_tolerance", "perimeter": "perimeter_tolerance"}
    schema: dict[str, tuple] = {
        "swelling_ratio": ((_num,), 0.481, lambda v: 0 < v <= 1, "a number in (0, 1] (s*, §2.1)"),
        "alpha": ((_num,), 1.0, lambda v: 0 <= v <= 1, "a number in [0, 1] (shape memory, (2.7))"),
        "n_particles": ((int,), 76, lambda v: 8 <= v <= 100_000 and v % 2 == 0,
                        "an even integer in [8, 100000]"),
        "k_l": ((_num,), 5e-8, lambda v: 0 < v <= 1.0, "a stretching constant in (0, 1] N (2.6)"),
        "k_b": ((_num,), 5e-10, lambda v: 0 < v <= 1e-2, "a bending constant in (0, 1e-2] N (2.7)"),
        "k_s": ((_num,), 1e-5, lambda v: 0 <= v <= 1.0, "an area-penalty constant in [0, 1] N (2.8)"),
        "radius_um": ((_num,), 2.8, lambda v: 0.1 <= v <= 100, "a radius R0 of the initial circle in "
                      "[0.1, 100] µm"),
        "initial_shape": ((str,), "rest", lambda v: v in ("rest", "circle"),
                          "'rest' (the biconcave rest shape of s*) or 'circle' (radius R0; the area penalty "
                          "then reduces it to s*)"),
        "center_um": ((list,), None, _vec(2), "a list of 2 coordinates in µm"),
        "angle_deg": ((_num,), 0.0, lambda v: -360 <= v <= 360,
                      "an angle in [-360, 360] degrees (long axis vs the flow)"),
        "marked": ((int, str), "dimple", lambda v: v == "dimple" if isinstance(v, str) else v >= 0,
                   "'dimple' (the particle at the centre of the upper dimple, §3.1.2) or a particle index"),
    }

    # -- scene ------------------------------------------------------------------------------------
    def check(self, name: str, c: dict, values: dict) -> list[str]:
        from ..scene import SceneError

        d = values["domain"]
        lo, hi = check_placement(name, self.name, "rectangle", c, d, c["n_particles"])
        R0, h = c["radius_um"], d["h_um"]
        if c["initial_shape"] == "circle" and not lo[1] + R0 < c["center_um"][1] < hi[1] - R0:
            raise SceneError(f"{name}: cell.radius_um = {R0!r} at cell.center_um = {c['center_um']!r}: the initial "
                             f"circle crosses a wall (y = {lo[1]:g} or {hi[1]:g} µm); accepted: a centre more than R0 "
                             "from each wall")
        spacing = 2 * R0 * math.sin(math.pi / c["n_particles"])
        if spacing > MAX_SPACING * h:
            raise SceneError(f"{name}: cell.n_particles = {c['n_particles']!r} with radius_um = {R0!r}: the "
                             f"particle spacing {spacing:.3g} µm is {spacing / h:.2g} h (domain.h_um = {h!r}); "
                             f"the immersed boundary needs at most {MAX_SPACING:g} h: accepted n_particles >= "
                             f"{2 * math.ceil(math.pi / math.asin(min(1.0, MAX_SPACING * h / (2 * R0))) / 2)}")
        warn = []
        if spacing > WARN_SPACING * h:
            warn.append(f"cell: particle spacing {spacing:.3g} µm is {spacing / h:.2g} h (> {WARN_SPACING:g} h): "
                        "fluid may leak through the membrane; raise cell.n_particles or refine domain.h_um")
        return warn

    def size(self, c: dict) -> tuple[int, float]:
        return int(c["n_particles"]), float(c["radius_um"])

    def capillary_time(self, c: dict, mu: float) -> float:
        """Ca / γ̇ = μ R0³ / B with B = k_b l0 / 4, l0 = 2 R0 sin(π/N) (see :mod:`rbc_fem.scene`)."""
        from ..scene import capillary_time

        return capillary_time(mu, c["radius_um"] * UM, c["k_b"], c["n_particles"])

    def effects(self, c: dict) -> list:
        from ..effects import Effect

        return [Effect("membrane", True, f"{self.name}: N = {c['n_particles']}, s* = {c['swelling_ratio']}"),
                Effect("shape_memory", c["alpha"] > 0,
                       f"α = {c['alpha']}: non-uniform natural angles in (2.7)" if c["alpha"] > 0
                       else "α = 0: the memory sum of (2.7) has zero weight and is not built"),
                Effect("area_penalty", c["k_s"] > 0,
                       f"k_s = {c['k_s']} N (2.8)" if c["k_s"] > 0 else "cell.k_s = 0")]

    # -- construction -----------------------------------------------------------------------------
    def build(self, c: dict, effects: dict) -> BuiltCell:
        from ..analysis.diagnostics import dimple_particle
        from ..membrane import Ring2DParameters, SpringRing2D, circle, get_rest_shape

        params = Ring2DParameters(k_l=float(c["k_l"]), k_b=float(c["k_b"]), k_s=float(c["k_s"]),
                                  R0=c["radius_um"] * UM, N=int(c["n_particles"]), alpha=float(c["alpha"]))
        rest = get_rest_shape(params.replace(k_s=max(params.k_s, 1e-12)), swelling_ratio=float(c["swelling_ratio"]))
        area = rest.area_target if effects["area_penalty"].on else None
        # shape memory only at α > 0: otherwise the uniform natural state, θ⁰ = 0 ((2.7))
        theta0 = rest.theta0 if effects["shape_memory"].on else None
        model = SpringRing2D(params, l0=rest.l0, theta0=theta0, area_target=area)
        X = rest.X if c["initial_shape"] == "rest" else circle(params.R0, params.N)
        # "dimple": the centre of a dimple of the rest shape (also when the run starts from a circle)
        marked = dimple_particle(rest.X) if c["marked"] == "dimple" else int(c["marked"])
        a = math.radians(c["angle_deg"])
        rot = np.array([[math.cos(a), math.sin(a)], [-math.sin(a), math.cos(a)]])
        return BuiltCell(model, X @ rot + np.asarray(c["center_um"], dtype=float) * UM, marked)

    # -- diagnostics ------------------------------------------------------------------------------
    def reference(self, built: BuiltCell):
        from ..analysis.diagnostics import CellReference

        return CellReference.from_positions(built.membrane, built.X0, built.marked)

    def record(self, membrane, X, t, reference) -> dict[str, float]:
        from ..analysis.diagnostics import record_cell

        return record_cell(membrane, X, t, reference)

    def summary(self, rows: list[dict]) -> dict:
        from ..analysis.motion import classify_motion
        from ..summary import jsonable

        t = np.array([r["t_s"] for r in rows])
        th = np.radians([r["theta_deg"] for r in rows])
        ph = np.radians([r["phi_deg"] for r in rows])
        s = {"final_inclination_deg": float(np.degrees(th[-1])),
             "max_area_error": float(np.max(np.abs([r["area_error"] for r in rows]))),
             "max_perimeter_error": float(np.max(np.abs([r["perimeter_error"] for r in rows])))}
        if len(t) >= 3:
            s["motion"] = jsonable(classify_motion(t, th, ph, transient=0.2 * (t[-1] - t[0])))
        return s


register(Ring2DCell())
