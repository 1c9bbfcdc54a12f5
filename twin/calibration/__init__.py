"""Calibrating the twin's quasi-static model to a lab's measured tips and shapes
(`twin calibrate`): not to be confused with `twin.field.calibration`, the coil field's."""
