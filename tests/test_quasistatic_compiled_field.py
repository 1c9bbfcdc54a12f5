"""The fitted field map handed to the solver as its polynomial tables (`PolynomialField`),
evaluated inside the solver's compiled iterate, gives the same field and the same solve as
the map's own Python call, to the bit."""

from __future__ import annotations

import numpy as np
import pytest

from twin.design import load_design
from twin.errors import TwinError
from twin.estimator.model import solver_field
from twin.model.chain import build_chain
from twin.quasistatic import PolynomialField, QuasiStaticModel

CHAIN = build_chain(load_design("long"), magnet_count=2)
CURRENTS = np.array([6.0, -4.0, 9.0])


def _polynomial(fitted, currents: np.ndarray = CURRENTS) -> PolynomialField:
    return PolynomialField.from_tables(fitted._links, fitted._table, currents)


def test_polynomial_field_is_the_fitted_map_to_the_bit(fitted) -> None:
    points = np.random.default_rng(4).uniform(-0.04, 0.04, (5, 3))
    b, g = _polynomial(fitted)(points)
    b_ref, g_ref = fitted.field_and_gradient(points, CURRENTS)
    assert np.array_equal(b, b_ref) and np.array_equal(g, g_ref)


def test_a_solve_on_the_compiled_field_is_the_solve_on_the_python_call(fitted) -> None:
    compiled, python = QuasiStaticModel(CHAIN), QuasiStaticModel(CHAIN)
    for scale in (1.0, 1.1, 1.2):  # warm starts and the reused factor too
        currents = scale * CURRENTS
        a = compiled.solve(_polynomial(fitted, currents))

        def field(p: np.ndarray, c: np.ndarray = currents) -> tuple[np.ndarray, np.ndarray]:
            return fitted.field_and_gradient(p, c)

        b = python.solve(field)
        assert a.converged and b.converged and a.iterations == b.iterations
        for name in ("q", "segment_positions", "tip_position", "tip_rotation", "on_stop"):
            assert np.array_equal(getattr(a, name), getattr(b, name)), name
        assert a.energy == b.energy and a.kkt_residual == b.kkt_residual


def test_the_estimator_uses_the_tables_of_a_fitted_map_only_when_it_may(fitted) -> None:
    assert isinstance(solver_field(fitted, CURRENTS), PolynomialField)
    strict = type(fitted)(
        fitted.coefficients,
        fitted.degree,
        fitted.reference_radius,
        fitted.workspace_radius,
        fitted.workspace_height,
        strict=True,
    )
    assert not isinstance(solver_field(strict, CURRENTS), PolynomialField)


def test_polynomial_field_rejects_bad_tables_and_non_finite_values(fitted) -> None:
    with pytest.raises(TwinError):
        PolynomialField(fitted._links, np.zeros((3, 12)))
    table = _polynomial(fitted).table.copy()
    table[0, 0] = np.nan
    with pytest.raises(TwinError, match="non-finite"):
        QuasiStaticModel(CHAIN).solve(PolynomialField(fitted._links, table))


def test_the_compiled_iteration_hands_an_unstable_pose_to_the_escape_step(fitted) -> None:
    """A field against the hanging tube's magnets (tilted 10°, 40 mT): the straight start
    is unstable, its Hessian indefinite. The compiled iteration stops there and the Python
    one takes the escape step and goes on: the same solve as Python's all the way."""
    tilt = np.radians(10)
    table = np.zeros((len(fitted._links), 12))
    table[0, :3] = 40e-3 * np.array([np.sin(tilt), 0.0, np.cos(tilt)])  # up; the tube hangs
    polynomial = PolynomialField(fitted._links, table)
    compiled, python = QuasiStaticModel(CHAIN), QuasiStaticModel(CHAIN)
    a = compiled.solve(polynomial)
    b = python.solve(lambda p: polynomial(p))  # not a PolynomialField: the Python iteration
    assert a.converged and b.converged and a.iterations == b.iterations
    assert a.tip_rotation[2, 0] > -0.9  # off the straight down (-z) pose, > 25° towards it
    for name in ("q", "tip_position", "on_stop"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
