"""Regenerate the committed field calibration, assets/calibration/pacmag.json, with the default
plan (the same as `twin field fit`; run after changing assets/coils/pacmag.toml — the
calibration test fails while it is stale)."""

from twin.field.calibration import DEFAULT_FILE, CalibrationPlan, calibrate, save_calibration
from twin.field.coils import load_coils

if __name__ == "__main__":
    calibration = calibrate(load_coils(), CalibrationPlan())
    save_calibration(calibration, DEFAULT_FILE, overwrite=True)
    print(f"wrote {DEFAULT_FILE} (RMS residual {1e3 * calibration.residual_rms:.4f} mT)")
