"""`twin calibrate`, end to end: read and check everything, fit, then write the folder."""

from __future__ import annotations

from pathlib import Path

from twin import atomic
from twin.calibration.fit import Fit, Setup, calibrate, check_keys
from twin.calibration.measurements import Measurements, read_measurements
from twin.calibration.outputs import calibrated_scenario, write_outputs
from twin.datafile import read_bytes
from twin.design import load_design
from twin.errors import TwinError
from twin.field import load_calibration, load_coils
from twin.model.mjcf import mount_position
from twin.scenario.model import model_chain
from twin.scenario.schema import load_scenario
from twin.sensors import Fibre


def run_calibration(
    measurements: Path, scenario_path: Path, keys: tuple[str, ...], out: Path
) -> tuple[Fit, Measurements, Path]:
    """Every input error is raised before the fit, and the fit's before anything is written."""
    atomic.check_replaceable(out, "folder", overwrite=False)
    scenario = load_scenario(scenario_path)
    text = read_bytes(scenario_path, "scenario").decode()
    check_keys(keys, rows=10**9, source=str(measurements))  # the names first, the count below
    if "fibre_twist_deg" in keys and not scenario.closes_the_loop:
        raise TwinError(
            f"{scenario_path} is an open loop and reads no fibre — fit fibre_twist_deg with a "
            "closed-loop or navigation scenario"
        )
    design = load_design(scenario.manipulator)
    coils = load_coils()
    field_map = load_calibration()
    start = scenario.model.parameters()
    chain = model_chain(design, scenario.magnets, start)
    base = mount_position(chain, scenario.configuration)
    m = read_measurements(measurements, chain, Fibre.from_design(design), base, coils, field_map)
    calibrated_scenario(text, scenario, start, measurements)  # a file it cannot rewrite
    setup = Setup(design, scenario.magnets, scenario.fidelity, scenario.configuration, field_map)
    fit = calibrate(setup, m, start, keys)
    calibrated = write_outputs(out, fit, m, scenario_path, text)
    return fit, m, calibrated
