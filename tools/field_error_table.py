"""Print how the fitted field's error on held-out points changes with the expansion degree
and with the calibration's probe noise and position error (each pair at its current limit)."""

from dataclasses import replace

from twin.field.calibration import CalibrationPlan, calibrate
from twin.field.coils import load_coils
from twin.field.validation import compare


def plans() -> list[CalibrationPlan]:
    base = CalibrationPlan()
    by_degree = [replace(base, degree=d) for d in range(3, 11)]
    by_noise = [replace(base, probe_noise=n * 1e-3) for n in (0.0, 0.02, 0.2, 0.5, 1.0)]
    by_position = [replace(base, position_error=e * 1e-3) for e in (0.0, 0.5)]
    return [*by_degree, *by_noise, *by_position, replace(base, probe_noise=0, position_error=0)]


def main() -> None:
    coils = load_coils()
    print("degree  probe noise mT  position error mm  |B| RMS %  |B| max %  ∂B/∂p RMS %")
    for plan in plans():
        r = compare(calibrate(coils, plan).field, coils)
        print(
            f"{plan.degree:6d}  {1e3 * plan.probe_noise:14.2f}  {1e3 * plan.position_error:17.2f}"
            f"  {r['rms_error_percent']:9.4f}  {r['max_error_percent']:9.3f}"
            f"  {r['gradient_rms_error_percent']:11.3f}"
        )


if __name__ == "__main__":
    main()
