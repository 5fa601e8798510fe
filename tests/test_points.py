"""Point location on T_h (:mod:`rbc_fem.fluid.points`): P1 values at fixed points, NaN outside the mesh."""

import numpy as np

from rbc_fem.domain import rectangle
from rbc_fem.fluid import FlowConditions, FluidSystem, Wall
from rbc_fem.fluid.points import PointEvaluator
from rbc_fem.params import FluidParameters

UM = 1e-6


def test_point_evaluator_reproduces_linear_fields_and_marks_points_outside():
    """P1 interpolation is exact for linear fields: at arbitrary points (cell interiors, nodes, the
    periodic seam x = 0) the values match to round-off; points outside the box are NaN."""
    s = FluidSystem(rectangle(8, 4, 0.5), FluidParameters(),
                    FlowConditions(periodic=(0,), walls=[Wall(("ymin", "ymax"))]))
    f = lambda x: np.vstack([1.0 + 2e5 * x[1], -3.0 + 5e5 * x[1]])  # noqa: E731  (periodic in x)
    X = np.vstack([np.random.default_rng(3).uniform([0, 0], [8, 4], (200, 2)),
                   [[0.0, 1.0], [8.0, 2.5], [4.0, 0.0], [1.5, 4.0]],  # the seam, nodes, walls
                   [[3.0, 4.5], [-1.0, 2.0]]]) * UM  # outside
    ev = PointEvaluator(s, X)
    v = ev.values(s.from_callable(f))
    inside = np.arange(len(X)) < len(X) - 2
    assert np.array_equal(ev.found, inside)
    assert np.isnan(v[~inside]).all()
    assert np.abs(v[inside] - f(X[inside].T).T).max() < 1e-12
