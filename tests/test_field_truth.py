"""The coil-system file and the Biot–Savart truth against textbook fields and magpylib."""

from pathlib import Path

import magpylib
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from twin.errors import TwinError
from twin.field import load_coils
from twin.field.biot_savart import Filaments, filament_field, pair_filaments
from twin.paths import COILS

MU_0 = 4e-7 * np.pi  # within 1e-9 of the CODATA value magpylib uses


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_one_loop_on_its_axis_matches_the_textbook_formula(axis: int) -> None:
    a, z0, turns = 0.1, 0.03, 7.0
    loop = Filaments(axis, np.array([z0]), np.array([a]), np.array([turns]))
    z = np.linspace(-0.3, 0.3, 61)
    points = np.zeros((len(z), 3))
    points[:, axis] = z
    b = filament_field(points, loop)
    expected = MU_0 * turns * a**2 / (2 * (a**2 + (z - z0) ** 2) ** 1.5)
    np.testing.assert_allclose(b[:, axis], expected, rtol=1e-8)
    assert np.abs(np.delete(b, axis, axis=1)).max() < 1e-12 * expected.max()


def test_filaments_match_magpylib_circle_objects_off_axis(coils) -> None:
    """The pair-frame arithmetic against magpylib's own rotated Circle objects."""
    rng = np.random.default_rng(3)
    points = rng.uniform(-0.06, 0.06, (50, 3))
    # Rotations that carry a Circle's own axis (z) onto x, y and z.
    onto = [Rotation.from_rotvec([0, np.pi / 2, 0]), Rotation.from_rotvec([-np.pi / 2, 0, 0])]
    onto.append(Rotation.identity())
    for pair in coils.pairs:
        f = pair_filaments(pair, coils.loops_axial, coils.loops_radial)
        loops = []
        for offset, radius, turns in zip(f.offsets, f.radii, f.turns, strict=True):
            centre = np.zeros(3)
            centre[pair.axis] = offset
            loops.append(
                magpylib.current.Circle(
                    position=centre, orientation=onto[pair.axis], diameter=2 * radius, current=turns
                )
            )
        expected = magpylib.getB(magpylib.Collection(loops), points)
        np.testing.assert_allclose(filament_field(points, f), expected, rtol=1e-9, atol=1e-15)


def _deviation(beta_column, radius: float) -> float:
    """Largest |B(p) - B(0)| / |B(0)| over points on a sphere of the given radius."""
    directions = np.vstack([np.eye(3), -np.eye(3), np.ones((1, 3)) / np.sqrt(3)])
    b = beta_column(np.vstack([np.zeros((1, 3)), radius * directions]))
    return float(np.max(np.linalg.norm(b[1:] - b[0], axis=1)) / np.linalg.norm(b[0]))


def test_helmholtz_pair_is_uniform_to_fourth_order_and_the_others_are_not(truth) -> None:
    def column(j):
        return lambda p: truth.unit_field(p)[:, :, j]

    helmholtz_10, helmholtz_20 = _deviation(column(0), 0.01), _deviation(column(0), 0.02)
    assert helmholtz_10 < 1e-4  # 1 part in 10⁴ within 10 mm of the centre
    assert 12 < helmholtz_20 / helmholtz_10 < 20  # quartic: the r² term is cancelled
    for j in (1, 2):  # spacing ≠ radius: a second-order change remains
        close, far = _deviation(column(j), 0.01), _deviation(column(j), 0.02)
        assert close > 10 * helmholtz_10
        assert 3.5 < far / close < 4.5


def test_each_pair_gives_55_mT_along_its_axis_at_its_current_limit(coils, truth) -> None:
    beta = truth.unit_field(np.zeros((1, 3)))[0]
    for j, pair in enumerate(coils.pairs):
        b = beta[:, j] * pair.current_limit
        assert abs(np.linalg.norm(b) - 0.055) < 0.02 * 0.055
        assert abs(b[pair.axis]) > (1 - 1e-12) * np.linalg.norm(b)  # along the pair's axis


def test_truth_gradient_is_curl_and_divergence_free(coils, truth) -> None:
    points = np.array([[0.03, -0.02, 0.01], [-0.05, 0.03, -0.025]])
    _, g = truth.field_and_gradient(points, coils.current_limits)
    scale = np.abs(g).max()
    assert np.abs(np.trace(g, axis1=1, axis2=2)).max() < 1e-6 * scale  # ∇·B = 0
    assert np.abs(g - g.transpose(0, 2, 1)).max() < 1e-6 * scale  # ∇×B = 0


def test_workspace_is_the_65_mm_cylinder_about_z(coils) -> None:
    inside = np.array([[0.064, 0, 0.032], [0, 0, 0], [-0.03, 0.05, -0.03]])
    outside = np.array([[0.066, 0, 0], [0.046, 0.046, 0], [0, 0, 0.033]])
    assert coils.contains(inside).all()
    assert not coils.contains(outside).any()
    np.testing.assert_array_equal(coils.current_limits, [20.0, 20.0, 20.0])


SHIPPED = (COILS / "pacmag.toml").read_text()


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ('name = "PaCMag"', 'name = "PaCMag', "is not valid TOML"),
        ("loops_axial = 3", "loops_axial = 3\nloops = 9", "unknown key 'truth.loops'"),
        ("radius_mm = 65\n", "", "missing key 'workspace.radius_mm'"),
        ("mean_radius_mm = 183", "mean_radius_mm = 150", "may touch"),
        ("radius_mm = 65\n", "radius_mm = 105\n", "inside the workspace's bounding sphere"),
        ('axis = "y"', 'axis = "x"', "axes x, y and z"),
        ("current_limit_A = 20\n", "current_limit_A = 50\n", "exceeds the amplifier's peak"),
        ("turns_per_coil = 385", "turns_per_coil = 38.5", "pair.0.turns_per_coil"),
    ],
)
def test_bad_coil_files_give_one_line_errors(tmp_path: Path, old, new, message) -> None:
    assert old in SHIPPED
    path = tmp_path / "coils.toml"
    path.write_text(SHIPPED.replace(old, new, 1))
    with pytest.raises(TwinError) as error:
        load_coils(path)
    assert message in str(error.value)
    assert "\n" not in str(error.value)


def _magpylib_field(points: np.ndarray, f: Filaments) -> np.ndarray:
    """The filaments' B through magpylib's own loop formula (the truth before it was
    compiled): the independent check of the compiled kernel."""
    rho = points.copy()
    rho[:, f.axis] = 0.0
    r = np.linalg.norm(rho, axis=1)
    z = points[:, f.axis, None] - f.offsets
    shape = z.shape
    h = magpylib.core.current_circle_Hfield(
        r0=np.broadcast_to(f.radii, shape).ravel(),
        r=np.broadcast_to(r[:, None], shape).ravel(),
        z=z.ravel(),
        i0=np.broadcast_to(f.turns, shape).ravel(),
    )
    h_r, h_z = h[0].reshape(shape).sum(axis=1), h[2].reshape(shape).sum(axis=1)
    safe_r = np.where(r > 0, r, 1.0)
    b = magpylib.mu_0 * h_r[:, None] * rho / safe_r[:, None]
    b[:, f.axis] = magpylib.mu_0 * h_z
    return b


def _awkward_points() -> np.ndarray:
    """Random workspace points, and points on, next to (ρ → 0) and far off each axis."""
    rng = np.random.default_rng(11)
    points = rng.uniform(-0.07, 0.07, (400, 3))
    for axis in range(3):
        block = points[100 * axis : 100 * axis + 40]
        across = [k for k in range(3) if k != axis]
        block[:20, across] = 0.0  # on the axis
        block[20:, across] *= 10.0 ** rng.uniform(-12, -3, (20, 1))  # approaching it
    points[300:340] *= 1.6  # off-centre, beyond the workspace, still inside the windings
    points[340] = 0.0
    return points


def test_compiled_loop_field_matches_magpylib_everywhere(coils) -> None:
    from twin.field.biot_savart import MU_0 as COMPILED_MU_0

    assert magpylib.mu_0 == COMPILED_MU_0
    points = _awkward_points()
    for pair in coils.pairs:
        f = pair_filaments(pair, coils.loops_axial, coils.loops_radial)
        expected = _magpylib_field(points, f)
        atol = 1e-15 * np.abs(expected).max()
        np.testing.assert_allclose(filament_field(points, f), expected, rtol=1e-9, atol=atol)


def test_truth_gradient_is_a_fine_central_difference_of_magpylib(coils, truth) -> None:
    """field_and_gradient differentiates the loop formula itself (forward in z, then the
    curl- and divergence-free identities): it equals a fine central difference of
    magpylib's field, (B(p + h e_j) − B(p − h e_j))/2h with h = 1 µm (truncation ~(h/d)²/6
    ~ 1e-10 and round-off ~ε·d/h ~ 1e-11 relative), on and near the axes included."""
    h = 1e-6
    points = _awkward_points()[::5]
    currents = np.array([14.0, -9.0, 17.0])
    filaments = [pair_filaments(p, coils.loops_axial, coils.loops_radial) for p in coils.pairs]

    def field(p: np.ndarray) -> np.ndarray:
        return sum(c * _magpylib_field(p, f) for c, f in zip(currents, filaments, strict=True))

    b, g = truth.field_and_gradient(points, currents)
    np.testing.assert_allclose(b, field(points), rtol=1e-9, atol=1e-15 * np.abs(b).max())
    expected = np.stack(
        [(field(points + h * e) - field(points - h * e)) / (2 * h) for e in np.eye(3)], axis=2
    )
    np.testing.assert_allclose(g, expected, rtol=1e-7, atol=1e-9 * np.abs(expected).max())


def test_truth_gradient_is_exact_on_the_axes_and_at_the_centre(coils, truth) -> None:
    """On a pair's axis the across-axis terms meet their limit (u⊗u/ρ² has none there):
    the gradient is continuous onto the axis and still curl- and divergence-free."""
    currents = np.array([14.0, -9.0, 17.0])
    on = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.02], [0.02, 0.0, 0.0], [0.0, -0.02, 0.0]])
    near = on + 1e-9 * np.array([1.0, -1.0, 1.0]) / np.sqrt(3)
    _, g_on = truth.field_and_gradient(on, currents)
    _, g_near = truth.field_and_gradient(near, currents)
    scale = np.abs(g_on).max()
    assert np.isfinite(g_on).all()
    assert np.abs(g_on - g_near).max() < 1e-6 * scale
    assert np.abs(np.trace(g_on, axis1=1, axis2=2)).max() < 1e-9 * scale
    assert np.abs(g_on - g_on.transpose(0, 2, 1)).max() < 1e-9 * scale
