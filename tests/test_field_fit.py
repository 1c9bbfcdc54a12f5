"""The solid-harmonic basis, the synthetic calibration and the fitted model against truth."""

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from twin.errors import TwinError
from twin.field import BiotSavartField, load_calibration
from twin.field.calibration import (
    DEFAULT_FILE,
    CalibrationPlan,
    calibrate,
    measure,
    read_calibration,
)
from twin.field.fitted import SMALL_BATCH
from twin.field.harmonic import harmonic_polynomials, laplacian
from twin.field.validation import compare


def test_basis_is_harmonic_with_2l_plus_1_polynomials_per_degree() -> None:
    basis = harmonic_polynomials(6)
    assert len(basis) == sum(2 * n + 1 for n in range(1, 7))
    for poly in basis:
        assert np.abs(laplacian(poly)).max() < 1e-12 * np.abs(poly).max()
    flat = np.array([p.ravel() for p in basis])
    assert np.linalg.matrix_rank(flat) == len(basis)  # independent


def test_shipped_calibration_is_current(coils) -> None:
    shipped = read_calibration()
    assert shipped.coils_sha256 == coils.sha256, "coil file changed: run tools/fit_field.py"
    refit = calibrate(coils, shipped.plan)
    expected = refit.field.coefficients
    tolerance = 1e-9 * np.abs(expected).max()
    np.testing.assert_allclose(shipped.field.coefficients, expected, rtol=1e-8, atol=tolerance)


def test_fitted_field_matches_truth_over_the_workspace_on_held_out_points(fitted, coils) -> None:
    report = compare(fitted, coils)
    assert report["rms_error_percent"] <= 0.5
    assert report["max_error_percent"] <= 2.0
    assert report["r2"] > 0.999
    np.testing.assert_allclose(
        report["centre_field_mT_per_pair"], report["centre_field_truth_mT_per_pair"], rtol=2e-3
    )


def test_fitted_gradient_is_the_derivative_of_the_fitted_field(fitted, coils) -> None:
    points = np.array([[0.02, -0.03, 0.01], [-0.06, 0.01, -0.03], [0.0, 0.0, 0.0]])
    currents = np.array([15.0, -8.0, 4.0])
    _, g = fitted.field_and_gradient(points, currents)
    h = 1e-6
    for j in range(3):
        step = np.zeros(3)
        step[j] = h
        plus, _ = fitted.field_and_gradient(points + step, currents)
        minus, _ = fitted.field_and_gradient(points - step, currents)
        np.testing.assert_allclose(g[:, :, j], (plus - minus) / (2 * h), atol=1e-7 * abs(g).max())
    scale = np.abs(g).max()
    assert np.abs(np.trace(g, axis1=1, axis2=2)).max() < 1e-9 * scale  # ∇·B = 0
    assert np.abs(g - g.transpose(0, 2, 1)).max() < 1e-9 * scale  # ∇×B = 0


def test_fitted_gradient_is_close_to_the_true_gradient_near_the_centre(fitted, coils) -> None:
    """Where the tip works the force needs ∂B/∂p to a few percent of its typical size."""
    rng = np.random.default_rng(5)
    points = rng.uniform(-0.03, 0.03, (40, 3))
    for currents in np.diag(coils.current_limits):
        _, g = fitted.field_and_gradient(points, currents)
        _, exact = BiotSavartField(coils).field_and_gradient(points, currents)
        assert np.sqrt(np.mean((g - exact) ** 2) / np.mean(exact**2)) < 0.1


def test_few_and_many_point_evaluations_agree(fitted) -> None:
    rng = np.random.default_rng(6)
    points = rng.uniform(-0.05, 0.05, (300, 3))
    currents = np.array([3.0, 7.0, -11.0])
    b_many, g_many = fitted.field_and_gradient(points, currents)
    for k in (0, 150, 299):
        b_one, g_one = fitted.field_and_gradient(points[k], currents)
        np.testing.assert_allclose(b_one[0], b_many[k], rtol=1e-12, atol=1e-18)
        np.testing.assert_allclose(g_one[0], g_many[k], rtol=1e-12, atol=1e-16)
    beta = fitted.unit_field(points)
    np.testing.assert_allclose(beta @ currents, b_many, rtol=1e-12, atol=1e-18)


def test_compiled_single_point_path_equals_the_batched_numpy_path(fitted) -> None:
    rng = np.random.default_rng(11)
    n = SMALL_BATCH + 50  # more than SMALL_BATCH at once: the numpy path
    r = fitted.workspace_radius * np.sqrt(rng.uniform(0, 1, n))
    angle = rng.uniform(0, 2 * np.pi, n)
    z = fitted.workspace_height * rng.uniform(-0.5, 0.5, n)
    points = np.column_stack([r * np.cos(angle), r * np.sin(angle), z])
    currents = np.array([-14.0, 5.0, 9.0])
    batched = (fitted.unit_field(points), *fitted.field_and_gradient(points, currents))
    scales = [np.abs(out).max() for out in batched]
    for k in range(0, n, 10):
        single = (fitted.unit_field(points[k]), *fitted.field_and_gradient(points[k], currents))
        for one, many, scale in zip(single, batched, scales, strict=True):
            np.testing.assert_allclose(one[0], many[k], rtol=1e-12, atol=1e-12 * scale)


def test_synthetic_measurements_carry_the_configured_seeded_noise(coils) -> None:
    plan = CalibrationPlan(points=300, probe_noise=2e-4, position_error=0.0, seed=4)
    m = measure(coils, plan)
    again = measure(coils, plan)
    np.testing.assert_array_equal(m.fields, again.fields)  # seeded
    exact = np.einsum("pij,vj->vpi", BiotSavartField(coils).unit_field(m.positions), m.currents)
    assert abs(np.std(m.fields - exact) / 2e-4 - 1) < 0.05
    moved = measure(coils, replace(plan, probe_noise=0.0, position_error=1e-3))
    offsets = np.linalg.norm(moved.fields - exact, axis=2)  # the probe was elsewhere
    assert 1e-6 < np.median(offsets) < 1e-3
    assert not np.array_equal(measure(coils, replace(plan, seed=5)).positions, m.positions)


def test_strict_model_rejects_a_point_outside_the_workspace(coils) -> None:
    strict = load_calibration(strict=True)
    strict.field_and_gradient(np.array([[0.064, 0.0, 0.032]]), coils.current_limits)
    with pytest.raises(TwinError, match=r"outside the calibrated workspace") as error:
        strict.field_and_gradient(np.array([[0.0, 0.0, 0.0], [0.0, 0.07, 0.0]]), np.ones(3))
    assert "(0.0, 70.0, 0.0) mm" in str(error.value)
    with pytest.raises(TwinError):
        strict.unit_field(np.array([[0.0, 0.0, -0.04]]))


def test_malformed_calibration_files_give_one_line_errors(tmp_path: Path) -> None:
    document = json.loads(DEFAULT_FILE.read_text())
    document["coefficients_T_per_A"][1] = document["coefficients_T_per_A"][1][:-1]
    path = tmp_path / "calibration.json"
    path.write_text(json.dumps(document))
    with pytest.raises(TwinError, match="coefficients for degree"):
        read_calibration(path)
    path.write_text("{")
    with pytest.raises(TwinError, match="is not valid JSON"):
        read_calibration(path)
    with pytest.raises(TwinError, match="run `twin field fit`"):
        read_calibration(tmp_path / "missing.json")


def test_degree_too_high_for_the_measurements_is_refused(coils) -> None:
    with pytest.raises(TwinError, match="lower the degree"):
        calibrate(coils, CalibrationPlan(degree=9, points=10, current_vectors=3))
