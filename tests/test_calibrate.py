"""`twin calibrate`: the model's stiffness scale, moment scale and base tilt fitted to
measurements made on a rig with a hidden mismatch; and, optionally, the magnets' offset and
the fibre's twist, on a rig that has those too.

The rig is the MuJoCo plant (`build_parts` with the scenario's `[mismatch]`: E ×1.25, dipole
×0.7, mount tilted 0.5°), settled under each held set of currents (~0.2 s of wall time per
row), read through 0.3 mm of Gaussian noise per coordinate. The field set: horizontal tube,
fields up to 25 mT mostly upwards (against gravity) with ±8 mT sideways, so the tube is bent
both ways by both loads and few flexures sit on their stops; shape points at every segment
end, as a stereo rig gives them — from the tip alone the tilt is not identified (σ ≈ 0.2°).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from twin.calibration.fit import Predictor, Setup
from twin.calibration.measurements import (
    CURRENTS,
    FIELDS,
    TIP,
    grating_columns,
    read_measurements,
)
from twin.cli import run_cli
from twin.model.mjcf import mount_position
from twin.scenario.fused import fibre_sensor, reconstruction_of
from twin.scenario.model import ModelParameters, model_chain
from twin.scenario.parts import build_parts
from twin.scenario.run import prepare
from twin.scenario.schema import ModelSection, load_scenario
from twin.sensors import Fibre

TRUTH = {"stiffness_scale": 1.25, "moment_scale": 0.7, "base_tilt_deg": 0.5}
NOISE = 0.3e-3  # m, per coordinate
FIT_ROWS, HELD_OUT_ROWS = 40, 12
SCENARIO = f"""name = "rig"
configuration = "horizontal"
magnets = 3
duration_s = 4

[control]
kind = "currents"
points = [[0, 0, 0, 0], [4, 5, 0, 5]]

[mismatch]  # the rig: what calibration must find
stiffness_scale = {TRUTH["stiffness_scale"]}
moment_scale = {TRUTH["moment_scale"]}
base_tilt_deg = {TRUTH["base_tilt_deg"]}
"""
# The rig of the optional keys: its magnets sit 2 mm beyond their seat, its fibre is rolled
# 15° in the channel, and each pose comes with the fibre's reading (1 pm of noise).
OPTIONAL_TRUTH = {**TRUTH, "magnet_offset_mm": 2.0, "fibre_twist_deg": 15.0}
OPTIONAL_SCENARIO = f"""name = "rig"
configuration = "horizontal"
magnets = 3
duration_s = 10

[control]  # [sensors] belongs to a closed loop
kind = "closed_loop"
shape = "line"
amplitude_mm = 2
period_s = 4
kp_Nm_per_rad_s = 2.5e-3
ki_Nm_per_rad_s2 = 1.2e-3

[mismatch]
stiffness_scale = {TRUTH["stiffness_scale"]}
moment_scale = {TRUTH["moment_scale"]}
base_tilt_deg = {TRUTH["base_tilt_deg"]}
magnet_offset_mm = {OPTIONAL_TRUTH["magnet_offset_mm"]}

[sensors]
vision = "ideal"
fbg_twist_deg = {OPTIONAL_TRUTH["fibre_twist_deg"]}
"""


def _settle(plant, currents: np.ndarray):
    """The plant's state at rest under held currents (from the last shape)."""
    plant.set_currents(currents)
    for steps in range(50, 4001, 50):
        for _ in range(50):
            plant.step()
        if steps >= 200 and np.abs(plant.data.qvel).max() < 1e-5:
            break
    else:
        raise AssertionError("the plant did not come to rest")
    return plant.state()


def _csv(
    currents: np.ndarray,
    tips: np.ndarray,
    shapes: np.ndarray | None,
    wavelengths: np.ndarray | None = None,
    fibre: Fibre | None = None,
) -> str:
    header = [*CURRENTS, *TIP]
    columns = [currents, 1e3 * tips]
    if shapes is not None:
        header += [f"seg{i + 1}_{a}_mm" for i in range(shapes.shape[1]) for a in "xyz"]
        columns.append(1e3 * shapes.reshape(len(shapes), -1))
    if wavelengths is not None and fibre is not None:
        header += grating_columns(fibre)
        columns.append(1e9 * wavelengths.reshape(len(wavelengths), -1))
    table = np.hstack(columns)
    return "\n".join([",".join(header), *(",".join(f"{v:.6f}" for v in row) for row in table)])


def _make_rig(folder: Path, text: str, with_fibre: bool) -> dict:
    """Measurements of the plant of scenario `text` under a seeded set of fields: the fit
    rows (with shape points, and the fibre's reading if `with_fibre`) and held-out tips."""
    scenario_path = folder / "rig.toml"
    scenario_path.write_text(text)
    scenario = load_scenario(scenario_path)
    parts = build_parts(scenario)
    rng = np.random.default_rng(11)
    n = FIT_ROWS + HELD_OUT_ROWS
    fields = np.column_stack(
        [rng.uniform(-8e-3, 8e-3, n), rng.uniform(-8e-3, 8e-3, n), rng.uniform(0, 25e-3, n)]
    )
    beta = parts.field_map.unit_field(np.zeros((1, 3)))[0]
    currents = np.linalg.solve(beta, fields.T).T  # these fields at the workspace centre
    settled = [_settle(parts.plant, c) for c in currents]
    tips = np.array([s.tip_position for s in settled]) + rng.normal(0, NOISE, (n, 3))
    shapes = np.array([s.segment_positions for s in settled])
    shapes = shapes + rng.normal(0, NOISE, shapes.shape)
    fbg = fibre_sensor(parts, scenario)
    wavelengths = np.array([fbg.measure(s).wavelengths for s in settled]) if with_fibre else None
    fit = slice(0, FIT_ROWS)
    csv = folder / "measurements.csv"
    fibre = Fibre.from_design(parts.design)
    csv.write_text(
        _csv(
            currents[fit],
            tips[fit],
            shapes[fit],
            None if wavelengths is None else wavelengths[fit],
            fibre,
        )
    )
    return {
        "folder": folder,
        "scenario": scenario_path,
        "csv": csv,
        "parts": parts,
        "held_out": (currents[FIT_ROWS:], tips[FIT_ROWS:]),
        "rows": (currents, tips, shapes),
    }


@pytest.fixture(scope="module")
def rig(tmp_path_factory: pytest.TempPathFactory) -> dict:
    return _make_rig(tmp_path_factory.mktemp("rig"), SCENARIO, with_fibre=False)


@pytest.fixture(scope="module")
def calibrated(rig: dict) -> dict:
    return _calibrate(rig)


def _calibrate(rig: dict, *fit: str) -> dict:
    """`twin calibrate` on the rig's measurements (with --fit `fit`, if given)."""
    out = rig["folder"] / "calibrated"
    args = ["calibrate", str(rig["csv"]), "--scenario", str(rig["scenario"]), "--out", str(out)]
    assert run_cli([*args, *fit]) == 0
    return {"out": out, "doc": json.loads((out / "calibration.json").read_text())}


def test_the_fit_recovers_the_hidden_mismatch(calibrated: dict) -> None:
    doc = calibrated["doc"]
    p = doc["parameters"]
    print({key: (p[key]["value"], p[key]["sigma"]) for key in TRUTH}, doc["fit_seconds"])
    _assert_default_keys_recovered(p)
    for key in TRUTH:  # the reported 1σ is honest: the truth lies within 4 of them
        assert p[key]["sigma"] > 0 and abs(p[key]["value"] - TRUTH[key]) < 4 * p[key]["sigma"]
    assert doc["condition_normalised_JtJ"] < 100  # the field set separates the three keys
    errors = doc["tip_error_mm"]
    assert errors["rms_after"] < 0.7 < 3 < errors["rms_before"]  # noise: 0.3·√3 = 0.52 mm
    assert doc["unconverged_solves_after"] == 0 and doc["problems"] == []
    assert doc["fit_seconds"] < 10


def _assert_default_keys_recovered(p: dict) -> None:
    """The issue's bounds: both scales within 3 %, the tilt within 0.1°."""
    for key in ("stiffness_scale", "moment_scale"):
        assert abs(p[key]["value"] / TRUTH[key] - 1) < 0.03, key
    assert abs(p["base_tilt_deg"]["value"] - TRUTH["base_tilt_deg"]) < 0.1


def test_the_outputs_are_written_whole(calibrated: dict) -> None:
    out = calibrated["out"]
    names = {p.name for p in out.iterdir()}
    assert {"calibration.json", "residuals.csv", "tip_errors.png", "tips.png"} <= names
    rows = (out / "residuals.csv").read_text().splitlines()
    assert rows[0].startswith("row,tip_error_before_mm,tip_error_after_mm")
    after = np.array([float(r.split(",")[2]) for r in rows[1:]])
    before = np.array([float(r.split(",")[1]) for r in rows[1:]])
    assert len(after) == FIT_ROWS and after.mean() < before.mean() / 3


def test_the_calibrated_model_predicts_held_out_fields(rig: dict, calibrated: dict) -> None:
    currents, tips = rig["held_out"]
    p = calibrated["doc"]["parameters"]
    fitted = ModelParameters(
        p["stiffness_scale"]["value"],
        p["moment_scale"]["value"],
        math.radians(p["base_tilt_deg"]["value"]),
    )
    held = rig["folder"] / "held_out.csv"
    held.write_text(_csv(currents, tips, None))
    m = _measurements(rig, held)
    errors = {}
    for name, parameters in (("before", ModelParameters()), ("after", fitted)):
        errors[name] = Predictor(_setup(rig), m)(parameters).tip_errors(m).mean()
    print({k: 1e3 * v for k, v in errors.items()})
    assert errors["after"] < errors["before"] / 5


def _setup(rig: dict) -> Setup:
    parts, scenario = rig["parts"], load_scenario(rig["scenario"])
    return Setup(parts.design, 3, scenario.fidelity, scenario.configuration, parts.field_map)


def _measurements(rig: dict, path: Path):
    """The file at `path` read against the rig's design, as `twin calibrate` reads it."""
    parts, scenario = rig["parts"], load_scenario(rig["scenario"])
    chain = model_chain(parts.design, 3, ModelParameters())
    base = mount_position(chain, scenario.configuration)
    fibre = Fibre.from_design(parts.design)
    return read_measurements(path, chain, fibre, base, parts.coils, parts.field_map)


def test_the_calibrated_scenario_runs_with_the_fitted_model(calibrated: dict) -> None:
    path = calibrated["out"] / "calibrated_scenario.toml"
    scenario = load_scenario(path)
    p = calibrated["doc"]["parameters"]
    assert scenario.name == "rig_calibrated"
    assert scenario.mismatch.stiffness_scale == TRUTH["stiffness_scale"]  # the rig is kept
    for key in TRUTH:
        assert getattr(scenario.model, key) == p[key]["value"]
    prepared = prepare(path)  # what `twin run` does before running: it builds
    parts = build_parts(scenario)
    model = parts.quasi_static(scenario)
    nominal = build_parts(load_scenario(path.parent.parent / "rig.toml")).quasi_static(scenario)
    ratio = model.kin.stiffness / nominal.kin.stiffness
    assert np.allclose(ratio, p["stiffness_scale"]["value"], rtol=1e-12)
    assert model.moment_scale == p["moment_scale"]["value"]
    tilt = np.degrees(np.arccos(np.clip(model.kin.base_rotation[0, 0], -1, 1)))
    assert tilt == pytest.approx(abs(p["base_tilt_deg"]["value"]), abs=1e-9)
    assert prepared.scenario == scenario


def test_fields_at_the_tip_are_read_as_the_currents_that_make_them(rig: dict) -> None:
    parts = rig["parts"]
    currents, tips, _ = rig["rows"]
    fields = np.array(
        [
            parts.field_map.field_and_gradient(t[None], c)[0][0]
            for c, t in zip(currents, tips, strict=True)
        ]
    )
    path = rig["folder"] / "fields.csv"
    table = np.hstack([1e3 * fields, 1e3 * tips])
    header = ",".join([*FIELDS, *TIP])
    path.write_text(header + "\n" + "\n".join(",".join(f"{v:.9f}" for v in r) for r in table))
    m = _measurements(rig, path)
    assert m.given == "fields" and np.allclose(m.currents, currents, rtol=1e-6, atol=1e-6)


def _bad(rig: dict, text: str, tmp_path: Path, *extra: str) -> tuple[int, Path]:
    path = tmp_path / "bad.csv"
    path.write_text(text)
    out = tmp_path / "out"
    code = run_cli(
        ["calibrate", str(path), "--scenario", str(rig["scenario"]), "--out", str(out), *extra]
    )
    return code, out


def _rows(rig: dict, n: int = 10) -> list[str]:
    return rig["csv"].read_text().splitlines()[: n + 1]


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda rows: [rows[0].replace("tip_z_mm", "tip_w_mm"), *rows[1:]], "unknown column"),
        (
            lambda rows: [
                rows[0].replace(",tip_z_mm", ""),
                *[",".join(r.split(",")[:5] + r.split(",")[6:]) for r in rows[1:]],
            ],
            "missing column tip_z_mm",
        ),
        (
            lambda rows: [rows[0], rows[1].replace(rows[1].split(",")[3], "nan", 1), *rows[2:]],
            "not finite",
        ),
        (
            lambda rows: [rows[0], rows[1].replace(rows[1].split(",")[0], "x", 1), *rows[2:]],
            "not a number",
        ),
        (lambda rows: rows[:4], "too few to fit 3 keys"),
        (lambda rows: [rows[0], *(_scale(r, 3, 6, 1000) for r in rows[1:])], "outside the"),
        (lambda rows: [rows[0], *(_scale(r, 3, 6, 1e-3) for r in rows[1:])], "look like metres"),
        (lambda rows: [rows[0], *(_shift(r, 3, 20) for r in rows[1:])], "beyond its"),
        (lambda rows: [rows[0], *(_scale(r, 0, 3, 1000) for r in rows[1:])], "exceeds its"),
        (
            lambda rows: [
                rows[0],
                *(",".join(rows[1].split(",")[:3] + r.split(",")[3:]) for r in rows[1:]),
            ],
            "every row holds the same currents",
        ),
        (lambda rows: [*rows, rows[2]], "row 12 repeats row 3's values"),
        # it was written out in full: 300 digits
        (lambda rows: [rows[0], _scale(rows[1], 4, 5, 1e300), *rows[2:]], "e+301, "),
    ],
    ids=[
        "unknown",
        "missing",
        "nan",
        "text",
        "few",
        "micrometres",
        "metres",
        "frame",
        "milliamps",
        "one field",
        "repeated",
        "huge",
    ],
)
def test_bad_measurements_are_one_line_and_write_nothing(
    rig: dict, tmp_path: Path, capsys: pytest.CaptureFixture[str], edit, message: str
) -> None:
    code, out = _bad(rig, "\n".join(edit(_rows(rig))) + "\n", tmp_path)
    err = capsys.readouterr().err.strip()
    assert code == 2 and err.startswith("error: ") and "\n" not in err
    assert message in err and len(err) < 400, err
    assert not out.exists()


def test_a_fit_that_explains_nothing_is_written_but_said_to_be_so(
    rig: dict, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Currents in kA under the A header: the coils barely bend the tube, the fit runs both
    scales into their bounds and misses the tips by ~17 mm. It must not pass for a fit."""
    rows = rig["csv"].read_text().splitlines()
    code, out = _bad(
        rig, "\n".join([rows[0], *(_scale(r, 0, 3, 1e-3) for r in rows[1:])]), tmp_path
    )
    err = capsys.readouterr().err
    assert code == 1, err
    assert "warning: calibration: stiffness_scale stopped at its bound" in err
    assert "it does not explain these measurements" in err
    problems = json.loads((out / "calibration.json").read_text())["problems"]
    assert any(p.startswith("the fitted model still misses the tips by") for p in problems)


def test_a_scenario_whose_model_cannot_be_rewritten_is_refused_before_the_fit(
    rig: dict, tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch
) -> None:
    def no_fit(*args: object) -> None:
        raise AssertionError("the fit ran")

    monkeypatch.setattr("twin.calibration.run.calibrate", no_fit)
    inline = tmp_path / "inline.toml"
    text = rig["scenario"].read_text()
    top = text.index("\n[")  # a top-level key, before the first table
    inline.write_text(text[:top] + "\nmodel = { stiffness_scale = 1.1 }" + text[top:])
    out = tmp_path / "out"
    args = ["calibrate", str(rig["csv"]), "--scenario", str(inline), "--out", str(out)]
    assert run_cli(args) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: cannot") and err.count("\n") == 1, err
    assert not out.exists()


def test_an_unknown_key_is_refused_before_the_fit(
    rig: dict, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code, out = _bad(rig, rig["csv"].read_text(), tmp_path, "--fit", "stiffness_scale,twist")
    assert code == 2 and "unknown key 'twist'" in capsys.readouterr().err
    assert not out.exists()


def _scale(row: str, start: int, stop: int, factor: float) -> str:
    cells = row.split(",")
    cells[start:stop] = [f"{float(c) * factor:g}" for c in cells[start:stop]]
    return ",".join(cells)


def _shift(row: str, column: int, mm: float) -> str:
    """The tip in another frame: 20 mm along x."""
    cells = row.split(",")
    cells[column] = f"{float(cells[column]) + mm:g}"
    return ",".join(cells)


@pytest.fixture(scope="module")
def optional(tmp_path_factory: pytest.TempPathFactory) -> dict:
    """All five keys fitted to the rig with the magnets offset and the fibre twisted."""
    rig = _make_rig(tmp_path_factory.mktemp("optional"), OPTIONAL_SCENARIO, with_fibre=True)
    return {**rig, **_calibrate(rig, "--fit", ",".join(OPTIONAL_TRUTH))}


def test_the_fit_recovers_the_magnets_offset_and_the_fibres_twist(optional: dict) -> None:
    doc = optional["doc"]
    p = doc["parameters"]
    print({key: (p[key]["value"], p[key]["sigma"]) for key in OPTIONAL_TRUTH}, doc["fit_seconds"])
    _assert_default_keys_recovered(p)
    # The magnets' weight (0.24 g) is the offset's only lever: known to ~1 mm from these rows
    assert p["magnet_offset_mm"]["sigma"] < 1.5
    for key in ("stiffness_scale", "moment_scale", "base_tilt_deg", "magnet_offset_mm"):
        assert abs(p[key]["value"] - OPTIONAL_TRUTH[key]) < 4 * p[key]["sigma"], key
    # The twist's σ (~0.1°) is the noise's alone; the reconstruction's own error (~0.2 mm at
    # the tip, linear κ between the stations) biases the roll by more
    assert abs(p["fibre_twist_deg"]["value"] - OPTIONAL_TRUTH["fibre_twist_deg"]) < 1.0
    fibre = doc["fibre_tip_error_mm"]  # the untwisted fibre's tip is off by its roll
    # what is left is the reconstruction's own error on these bends (4 stations, 16 mm of
    # tip travel): the fibre rolled by the true twist does no better
    m = _measurements(optional, optional["csv"])
    truth = Predictor(_setup(optional), m, fibre=True)(ModelSection(**OPTIONAL_TRUTH).parameters())
    errors = truth.fibre_tip_errors(m)
    at_truth = 1e3 * np.sqrt(np.mean(errors**2))
    print(fibre, at_truth, doc["tip_error_mm"])
    assert fibre["rms_after"] <= at_truth < fibre["rms_before"] / 3
    assert doc["tip_error_mm"]["rms_after"] < 0.7
    rows = (optional["out"] / "residuals.csv").read_text().splitlines()
    assert rows[0].endswith(",fibre_tip_error_before_mm,fibre_tip_error_after_mm")
    after = np.array([float(r.split(",")[-1]) for r in rows[1:]])
    assert np.sqrt(np.mean(after**2)) == pytest.approx(fibre["rms_after"], rel=1e-3)


def test_the_calibrated_scenario_carries_the_offset_and_the_twist(optional: dict) -> None:
    p = optional["doc"]["parameters"]
    path = optional["out"] / "calibrated_scenario.toml"
    scenario = load_scenario(path)
    assert prepare(path).scenario == scenario  # `twin run` builds it
    parts = build_parts(scenario)
    seated = model_chain(parts.design, 3, ModelParameters()).magnet_centres()
    shift = parts.nominal.magnet_centres() - seated
    assert np.allclose(shift, 1e-3 * p["magnet_offset_mm"]["value"], atol=1e-12)
    plant_shift = parts.plant.chain.magnet_centres() - seated  # the rig's own, kept
    assert np.allclose(plant_shift, 1e-3 * OPTIONAL_TRUTH["magnet_offset_mm"], atol=1e-12)
    twist = reconstruction_of(parts, scenario).calibration.twist_offset
    assert twist == pytest.approx(math.radians(p["fibre_twist_deg"]["value"]), abs=1e-12)


@pytest.mark.parametrize(
    ("scenario", "message"),
    [("optional", "has no fibre reading"), ("rig", "open loop and reads no fibre")],
)
def test_the_twist_is_not_fitted_without_a_fibre(
    rig: dict,
    optional: dict,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    scenario: str,
    message: str,
) -> None:
    """Measurements without the fibre's wavelengths, or a scenario without a fibre."""
    on = {"rig": rig, "optional": optional}[scenario]
    code, out = _bad(on, rig["csv"].read_text(), tmp_path, "--fit", "fibre_twist_deg")
    err = capsys.readouterr().err.strip()
    assert code == 2 and message in err and "\n" not in err
    assert not out.exists()


def _grating(row: str, column: int, factor: float) -> str:
    cells = row.split(",")
    cells[column] = f"{float(cells[column]) * factor:g}"
    return ",".join(cells)


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda rows: [",".join(r.split(",")[:-1]) for r in rows], "missing column fbg"),
        (
            lambda rows: [rows[0].replace("fbg1_core0_nm", "fbg9_core0_nm"), *rows[1:]],
            "names no grating",
        ),
        (lambda rows: [rows[0], *(_grating(r, -1, 1e-9) for r in rows[1:])], "must be in nm"),
    ],
    ids=["missing", "no-such-grating", "metres"],
)
def test_bad_fibre_readings_are_one_line_and_write_nothing(
    optional: dict, tmp_path: Path, capsys: pytest.CaptureFixture[str], edit, message: str
) -> None:
    rows = optional["csv"].read_text().splitlines()[:11]
    code, out = _bad(optional, "\n".join(edit(rows)) + "\n", tmp_path)
    err = capsys.readouterr().err.strip()
    assert code == 2 and err.startswith("error: ") and "\n" not in err
    assert message in err, err
    assert not out.exists()
