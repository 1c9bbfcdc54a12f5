"""What `twin calibrate` writes: calibration.json, residuals.csv, plots and the calibrated
scenario, all into one folder that appears whole or not at all (`twin.atomic.directory`).

The calibrated values describe the twin's *model*, not the rig: the calibrated scenario is
the input one with a `[model]` section (the estimator's stiffness and moment scales, base
tilt, magnet offset and fibre twist: the fitted keys and the input's values of the others)
and `_calibrated` added to its name; its `[mismatch]`, the simulated rig, is kept.
"""

from __future__ import annotations

import json
import re
import tomllib
from pathlib import Path

import numpy as np

from twin import atomic
from twin.calibration.fit import KEYS, Fit, key_value
from twin.calibration.measurements import Measurements
from twin.errors import TwinError
from twin.scenario.model import ModelParameters
from twin.scenario.schema import Scenario

FORMAT = "twin-calibration/1"
SCENARIO_FILE = "calibrated_scenario.toml"
_TABLE = re.compile(r"^\s*\[")
_MODEL_TABLE = re.compile(r"^\s*\[\s*model\s*\]\s*(#.*)?$")
_NAME = re.compile(r'^(\s*name\s*=\s*)(".*?"|\'.*?\')(\s*(#.*)?)$')


def calibrated_scenario(
    text: str, scenario: Scenario, parameters: ModelParameters, source: Path
) -> str:
    """The scenario file's text with its `[model]` table replaced by `parameters` (checked
    with the start's before the fit, so that a file it cannot rewrite costs no fit)."""
    lines = text.splitlines()
    kept, in_model, in_tables, renamed = [], False, False, False
    for line in lines:
        if _TABLE.match(line):
            in_tables = True
            in_model = bool(_MODEL_TABLE.match(line))
        if in_model:
            continue
        match = None if in_tables or renamed else _NAME.match(line)
        if match:
            line = f'{match.group(1)}"{scenario.name}_calibrated"{match.group(3)}'
            renamed = True
        kept.append(line)
    wanted = {key: key_value(parameters, key) for key in KEYS}
    kept += [
        "",
        f"[model]  # twin calibrate {source.name}: the twin's model of the rig, fitted",
        *(f"{key} = {value!r}" for key, value in wanted.items()),
    ]
    out = "\n".join(kept) + "\n"
    # Check what was made: a rewrite the scenario's own schema reads back as meant.
    try:
        check = Scenario.model_validate(tomllib.loads(out))
    except (tomllib.TOMLDecodeError, ValueError) as error:
        raise TwinError(f"cannot write the calibrated scenario: {error}".split("\n")[0]) from None
    if (
        not renamed
        or check.model.model_dump() != wanted
        or check.model_dump(exclude={"name", "model"})
        != (scenario.model_dump(exclude={"name", "model"}))
    ):
        raise TwinError(
            'cannot rewrite this scenario file (write its name as name = "..." at the top and '
            "[model], if any, as a table)"
        )
    return out


def document(fit: Fit, m: Measurements, scenario_path: Path) -> dict[str, object]:
    before, after = fit.before.tip_errors(m), fit.after.tip_errors(m)
    shape_before, shape_after = fit.before.shape_errors(m), fit.after.shape_errors(m)
    has_shapes = bool(len(m.segments))
    return {
        "format": FORMAT,
        "measurements": str(m.source),
        "measurements_sha256": m.sha256,
        "given": m.given,
        "scenario": str(scenario_path),
        "rows": m.rows,
        "shape_segments": [int(i) + 1 for i in m.segments],
        "fitted": list(fit.keys),
        "parameters": {
            key: {
                "start": key_value(fit.start, key),
                "value": key_value(fit.parameters, key),
                "sigma": fit.sigma.get(key),
                "fitted": key in fit.keys,
            }
            for key in KEYS
        },
        "correlation": np.round(fit.correlation, 6).tolist(),
        "condition_normalised_JtJ": fit.condition,
        "tip_error_mm": {
            "rms_before": _rms_mm(before),
            "rms_after": _rms_mm(after),
            "max_before": float(1e3 * before.max()),
            "max_after": float(1e3 * after.max()),
        },
        "fibre_tip_error_mm": _fibre_errors(fit, m),
        "shape_error_mm": (
            {
                "mean_before": float(1e3 * shape_before.mean()),
                "mean_after": float(1e3 * shape_after.mean()),
            }
            if has_shapes
            else None
        ),
        "unconverged_solves_after": int((~fit.after.converged).sum()),
        "problems": fit.problems,
        "evaluations": fit.evaluations,
        "fit_seconds": fit.seconds,
        "status": fit.status,
    }


def residual_rows(fit: Fit, m: Measurements) -> str:
    """Per row, the model's tip and shape errors before and after, and the fibre's tip
    error where the twist is fitted."""
    columns = {
        "tip_error": (fit.before.tip_errors(m), fit.after.tip_errors(m)),
        "shape_error": (fit.before.shape_errors(m), fit.after.shape_errors(m)),
    }
    fibre = fit.fibre_tip_errors(m)
    if fibre is not None:
        columns["fibre_tip_error"] = fibre
    header = ["row", *(f"{name}_{when}_mm" for name in columns for when in ("before", "after"))]
    lines = [",".join(header)]
    for i in range(m.rows):
        cells = [values[i] for pair in columns.values() for values in pair]
        lines.append(
            f"{m.lines[i]}," + ",".join("" if np.isnan(v) else f"{1e3 * v:.4f}" for v in cells)
        )
    return "\n".join(lines) + "\n"


def write_outputs(
    out: Path, fit: Fit, m: Measurements, scenario_path: Path, scenario_text: str
) -> Path:
    """The folder `out`, written whole; returns the calibrated scenario's path in it."""
    scenario = Scenario.model_validate(tomllib.loads(scenario_text))
    calibrated = calibrated_scenario(scenario_text, scenario, fit.parameters, m.source)
    with atomic.directory(out) as tmp:
        doc = json.dumps(document(fit, m, scenario_path), indent=2, allow_nan=False)
        (tmp / "calibration.json").write_text(doc + "\n")
        (tmp / "residuals.csv").write_text(residual_rows(fit, m))
        (tmp / SCENARIO_FILE).write_text(calibrated)
        _plots(tmp, fit, m)
    return out / SCENARIO_FILE


def _plots(folder: Path, fit: Fit, m: Measurements) -> None:
    import matplotlib

    matplotlib.use("Agg")  # files only, no display
    import matplotlib.pyplot as plt

    rows = np.array(m.lines)
    fig, ax = plt.subplots(figsize=(8, 3.5))
    ax.bar(rows - 0.2, 1e3 * fit.before.tip_errors(m), 0.4, label="before")
    ax.bar(rows + 0.2, 1e3 * fit.after.tip_errors(m), 0.4, label="after")
    ax.set(xlabel="measurement (file row)", ylabel="tip error (mm)", title="Model vs measured tip")
    ax.legend()
    fig.tight_layout()
    fig.savefig(folder / "tip_errors.png", dpi=100)
    plt.close(fig)
    fig, axes = plt.subplots(1, 3, figsize=(11, 3.6))
    for ax, (a, b) in zip(axes, ((0, 1), (0, 2), (1, 2)), strict=True):
        ax.scatter(1e3 * m.tips[:, a], 1e3 * m.tips[:, b], s=14, c="k", label="measured")
        ax.scatter(1e3 * fit.before.tips[:, a], 1e3 * fit.before.tips[:, b], s=8, label="before")
        ax.scatter(1e3 * fit.after.tips[:, a], 1e3 * fit.after.tips[:, b], s=8, label="after")
        if fit.after.fibre is not None:  # the fibre's tip, rolled by the fitted twist
            fibre = fit.after.fibre[:, -1]
            ax.scatter(1e3 * fibre[:, a], 1e3 * fibre[:, b], s=8, marker="x", label="fibre, after")
        ax.set(xlabel=f"{'xyz'[a]} (mm)", ylabel=f"{'xyz'[b]} (mm)")
        ax.set_aspect("equal", adjustable="datalim")
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(folder / "tips.png", dpi=100)
    plt.close(fig)


def _fibre_errors(fit: Fit, m: Measurements) -> dict[str, float] | None:
    """The fibre's reconstructed tip against the measured one, where the twist is fitted."""
    fibre = fit.fibre_tip_errors(m)
    if fibre is None:
        return None
    return {"rms_before": _rms_mm(fibre[0]), "rms_after": _rms_mm(fibre[1])}


def _rms_mm(errors: np.ndarray) -> float:
    return float(1e3 * np.sqrt(np.mean(errors**2)))
