"""`twin field ...` commands: SI inside, mm and mT printed at this edge."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from twin import atomic
from twin.errors import TwinError

if TYPE_CHECKING:  # the commands import the field package lazily, to start fast
    from twin.field.source import FieldSource

app = typer.Typer(no_args_is_help=True)
MAX_POINTS = 1_000_000  # held-out or probe points: ~1 GB of work arrays at most
HOLD_OUT = 0.2  # share of measured rows held out of the fit, by default

CoilsOption = Annotated[
    Path | None, typer.Option("--coils", help="Coil-system file (default: the shipped PaCMag).")
]
# The synthetic probe's defaults (the shipped calibration's plan)
POINTS, CURRENT_VECTORS, PROBE_NOISE_MT, POSITION_ERROR_MM = 600, 6, 0.05, 0.1
CalibrationOption = Annotated[
    Path | None,
    typer.Option("--calibration", help="Calibration file (default: the shipped one)."),
]


@app.command()
def fit(
    degree: Annotated[int, typer.Option(help="Degree of the potential's expansion.")] = 7,
    points: Annotated[int, typer.Option(help="Probe positions in the workspace.")] = POINTS,
    current_vectors: Annotated[int, typer.Option(help="Current vectors (>= 3).")] = CURRENT_VECTORS,
    probe_noise_mT: Annotated[
        float, typer.Option("--probe-noise-mT", help="σ of each measured component.")
    ] = PROBE_NOISE_MT,
    position_error_mm: Annotated[
        float, typer.Option("--position-error-mm", help="σ of the probe position per axis.")
    ] = POSITION_ERROR_MM,
    seed: Annotated[int, typer.Option(help="Seed of the synthetic measurements.")] = 1,
    coils: CoilsOption = None,
    out: Annotated[Path | None, typer.Option(help="Calibration file to write.")] = None,
    replace_shipped: Annotated[
        bool, typer.Option("--replace-shipped", help="Rewrite the shipped calibration instead.")
    ] = False,
    measurements: Annotated[
        Path | None,
        typer.Option(
            help="A lab's probe CSV (x_mm,y_mm,z_mm,I1_A,I2_A,I3_A,Bx_mT,By_mT,Bz_mT) to fit "
            "instead of synthetic data; --seed then picks the held-out rows."
        ),
    ] = None,
    hold_out: Annotated[
        float, typer.Option("--hold-out", help="Share of the measured rows held out of the fit.")
    ] = HOLD_OUT,
    as_json: Annotated[bool, typer.Option("--json", help="Print machine-readable JSON.")] = False,
) -> None:
    """(Re)build the calibration: probe measurements (synthetic, or a lab's), then a fit."""
    from twin.field.calibration import DEFAULT_FILE, CalibrationPlan, calibrate, save_calibration
    from twin.field.coils import load_coils
    from twin.field.harmonic import basis_size

    if (out is None) == (not replace_shipped):
        raise TwinError("give --out FILE, or --replace-shipped to rewrite the shipped calibration")
    if measurements is not None:
        synthetic = {
            "--points": points != POINTS,
            "--current-vectors": current_vectors != CURRENT_VECTORS,
            "--probe-noise-mT": probe_noise_mT != PROBE_NOISE_MT,
            "--position-error-mm": position_error_mm != POSITION_ERROR_MM,
        }
        given = [option for option, changed in synthetic.items() if changed]
        if given:
            raise TwinError(
                f"{', '.join(given)} shape synthetic probes; --measurements fits a lab's own "
                "— drop one of them"
            )
        check_bounds("--hold-out", hold_out, 0.01, 0.9)
        check_bounds("--seed", seed, 0, 2**32 - 1)
        path = DEFAULT_FILE if out is None else out
        atomic.check_replaceable(path, "file", overwrite=replace_shipped)
        fit_measurements(
            measurements, degree, hold_out, seed, coils, path, replace_shipped, as_json
        )
        return
    if hold_out != HOLD_OUT:
        raise TwinError("--hold-out picks measured rows: give --measurements FILE too")
    check_bounds("--points", points, 1, MAX_POINTS)
    check_bounds("--current-vectors", current_vectors, 3, 1000)
    check_bounds("--degree", degree, 1, 12)
    check_bounds("--probe-noise-mT", probe_noise_mT, 0, 100)
    check_bounds("--position-error-mm", position_error_mm, 0, 100)
    check_bounds("--seed", seed, 0, 2**32 - 1)
    path = DEFAULT_FILE if out is None else out
    atomic.check_replaceable(path, "file", overwrite=replace_shipped)  # before the fit's work
    plan = CalibrationPlan(
        degree, points, current_vectors, probe_noise_mT * 1e-3, position_error_mm * 1e-3, seed
    )
    calibration = calibrate(load_coils(coils), plan)
    save_calibration(calibration, path, overwrite=replace_shipped)
    typer.echo(
        f"wrote {path}: degree {degree}, {points} points × {current_vectors} current vectors, "
        f"RMS residual {1e3 * calibration.residual_rms:.4f} mT"
    )
    if 3 * points < 2 * basis_size(degree):  # each pair's field: 3 components a point
        typer.echo(
            f"warning: {3 * points} field components a pair for {basis_size(degree)} "
            "coefficients: the fit all but interpolates, so its residual says little — run "
            "`twin field validate` on it, or fit more points",
            err=True,
        )


def fit_measurements(
    measurements: Path,
    degree: int,
    hold_out: float,
    seed: int,
    coils: Path | None,
    path: Path,
    overwrite: bool,
    as_json: bool,
) -> None:
    from twin.field.calibration import save_calibration
    from twin.field.coils import load_coils
    from twin.field.measured import fit_measured, read_probe_data

    system = load_coils(coils)
    result = fit_measured(read_probe_data(measurements, system), system, degree, hold_out, seed)
    save_calibration(result.calibration, path, overwrite=overwrite)
    report = {"degree": degree, "fitted_rows": result.fitted_rows, **result.report}
    if as_json:
        typer.echo(json.dumps({"file": str(path), **report}, indent=2))
        return
    typer.echo(
        f"wrote {path}: degree {degree}, fitted to {result.fitted_rows} measured rows, "
        f"RMS residual {1e3 * result.calibration.residual_rms:.4f} mT\n"
        f"  held-out {report['held_out_rows']} rows: |B| error RMS "
        f"{report['rms_error_percent']:.3f} %   max {report['max_error_percent']:.3f} % (over "
        f"the {report['percent_over_rows']} with |B| ≥ 1 mT)   RMS {report['rms_error_mT']:.4f} mT"
    )


@app.command()
def validate(
    as_json: Annotated[bool, typer.Option("--json", help="Print machine-readable JSON.")] = False,
    calibration: CalibrationOption = None,
    coils: CoilsOption = None,
    points: Annotated[int, typer.Option(help="Held-out points.")] = 4000,
) -> None:
    """The fitted model against Biot-Savart truth on held-out points, each pair at its limit."""
    from twin.field.calibration import DEFAULT_FILE, check_current, read_calibration
    from twin.field.coils import load_coils
    from twin.field.validation import compare

    check_bounds("--points", points, 2, MAX_POINTS)
    system = load_coils(coils)
    path = calibration or DEFAULT_FILE
    fitted = read_calibration(path)
    check_current(fitted, system, path)
    report = {"degree": fitted.plan.degree, **compare(fitted.field, system, points)}
    if as_json:
        typer.echo(json.dumps(report, indent=2))
        return
    centre = ", ".join(f"{b:.2f}" for b in report["centre_field_mT_per_pair"])
    truth = ", ".join(f"{b:.2f}" for b in report["centre_field_truth_mT_per_pair"])
    typer.echo(
        f"fitted field (degree {report['degree']}) vs Biot-Savart on {points} held-out points, "
        "each pair at its current limit\n"
        f"  |B| error    RMS {report['rms_error_percent']:.3f} %   "
        f"max {report['max_error_percent']:.3f} %   R² {report['r2']:.7f}\n"
        f"  ∂B/∂p error  RMS {report['gradient_rms_error_percent']:.3f} % of RMS |∂B/∂p|\n"
        f"  centre field per pair {centre} mT (truth {truth} mT)"
    )


@app.command("map")
def field_map(
    currents: Annotated[str, typer.Option(help="Current per pair in A, e.g. 20,0,-5.")],
    out: Annotated[Path, typer.Option(help="Folder for the PNG maps.")] = Path("field_map"),
    truth: Annotated[bool, typer.Option(help="Map the Biot-Savart truth instead.")] = False,
    calibration: CalibrationOption = None,
    coils: CoilsOption = None,
) -> None:
    """PNG maps of |B| and |∂B/∂p| over the workspace's mid-planes z = 0 and y = 0."""
    from twin.field.biot_savart import BiotSavartField
    from twin.field.calibration import DEFAULT_FILE, check_current, read_calibration
    from twin.field.coils import load_coils
    from twin.field.maps import write_maps

    system = load_coils(coils)
    amps = parse_currents(currents, system.current_limits.tolist())
    model: FieldSource
    if truth:
        model = BiotSavartField(system)
    else:
        path = calibration or DEFAULT_FILE
        fitted = read_calibration(path)
        check_current(fitted, system, path)
        model = fitted.field
    for path in write_maps(model, system, amps, out):
        typer.echo(f"wrote {path}")


def parse_currents(text: str, limits: list[float]) -> list[float]:
    try:
        amps = [float(part) for part in text.split(",")]
    except ValueError:
        raise TwinError(f"--currents '{text}' must be 3 numbers in A, e.g. 20,0,-5") from None
    if len(amps) != 3 or not all(math.isfinite(a) for a in amps):
        raise TwinError(f"--currents '{text}' must be 3 finite numbers in A, e.g. 20,0,-5")
    for pair, (amp, limit) in enumerate(zip(amps, limits, strict=True), start=1):
        if abs(amp) > limit:
            raise TwinError(f"--currents: {amp:g} A on pair {pair} exceeds its {limit:g} A limit")
    return amps


def check_bounds(option: str, value: float, low: float, high: float) -> None:
    """A numeric option must be finite and within [low, high]; NaN fails every comparison."""
    if not low <= value <= high:
        raise TwinError(f"{option} must be between {low:g} and {high:g} (got {value:g})")
