"""Record a rehearsal and replay it: the commands of every control tick (currents, the
field they were for, the stage target) with their times, and the scenario they drove.

Replaying sends the same commands at the same ticks to a plant built from the same scenario;
MuJoCo is deterministic, so the tube follows the same trajectory (tests/test_navigation.py
holds it to 1e-6 m). Who steered — a person in the viewer, the autopilot — does not matter.

The file is JSON: `format`, the scenario's TOML text and the fingerprint of its validated
content, the control period, and one row per tick [t_s, I1, I2, I3, Bx, By, Bz, saturated,
stage_target_m or null]. A scenario that names a recording (`control.replay`) must be the
one it was recorded with, less its name, description and outputs.
"""

from __future__ import annotations

import json
import math
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from pydantic import ValidationError

from twin import atomic
from twin.errors import TwinError, validation_message
from twin.field import beyond_limits
from twin.loop import Command, Estimate, Sample
from twin.model.mjcf import STAGE_STROKE
from twin.scenario.schema import fingerprint

if TYPE_CHECKING:
    from twin.scenario.schema import Scenario

FORMAT = "twin-rehearsal/1"
ROW = 9
MAX_BYTES = 512 * 2**20  # a day of 20 Hz ticks is ~150 MB
MAX_FIELD = 1.0  # T: a scenario's field keys stop at 1000 mT (the coils bound them on build)


@dataclass(frozen=True)
class Recording:
    scenario_toml: str  # the scenario's file as it was
    scenario_fingerprint: str
    control_period: float  # s
    rows: np.ndarray  # (n, 9): t, currents (3), field (3), saturated, stage target (nan: none)
    source: Path | None = None  # the file it was loaded from

    @classmethod
    def of(
        cls,
        scenario: Scenario,
        scenario_toml: str,
        control_period: float,
        samples: Sequence[Sample],
    ) -> Recording:
        rows = np.array([command_row(s.truth.time, s.command) for s in samples], dtype=float)
        rows = rows.reshape(-1, ROW)
        return cls(scenario_toml, fingerprint(scenario), control_period, rows)

    def scenario(self, where: Path) -> Scenario:
        """The scenario it was recorded with, validated as a scenario file is."""
        from twin.scenario.schema import Navigation, Scenario

        try:
            scenario = Scenario.model_validate(tomllib.loads(self.scenario_toml))
        except tomllib.TOMLDecodeError as error:
            raise TwinError(f"recording {where}: its scenario is not valid TOML: {error}") from None
        except ValidationError as error:
            raise TwinError(validation_message(error, where, Scenario)) from None
        if not isinstance(scenario.control, Navigation):
            raise TwinError(f"recording {where} is not of a navigation scenario — record one")
        self.check_recorded_with(scenario, where)
        return scenario

    def check_recorded_with(self, scenario: Scenario, where: Path) -> None:
        if fingerprint(scenario) != self.scenario_fingerprint:
            raise TwinError(
                f"recording {where} was recorded for another scenario (or its scenario was "
                "edited) — replay it with the scenario it names (twin run --replay FILE)"
            )

    def save(self, path: Path) -> None:
        body = {
            "format": FORMAT,
            "scenario_fingerprint": self.scenario_fingerprint,
            "control_period_s": self.control_period,
            "scenario_toml": self.scenario_toml,
            "commands": [
                [*row[:7].tolist(), bool(row[7]), None if math.isnan(row[8]) else float(row[8])]
                for row in self.rows
            ],
        }
        atomic.write_text(path, json.dumps(body, separators=(",", ":")) + "\n")

    @property
    def duration(self) -> float:
        return float(self.rows[-1, 0] + self.control_period) if len(self.rows) else 0.0


def command_row(time: float, command: Command) -> list[float]:
    """One tick's row: t, currents, field, saturated, stage target (nan: none)."""
    stage = math.nan if command.stage_target is None else command.stage_target
    return [time, *command.currents, *command.field, float(command.saturated), stage]


class Recorder:
    """Every tick's command from t = 0, as a loop's `on_sample` observer: for a run that keeps
    only a window of its samples (the viewer's), 9 numbers a tick instead of the sample."""

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        self._rows: list[list[float]] = []

    def __call__(self, sample: Sample) -> None:
        self._rows.append(command_row(sample.truth.time, sample.command))

    def __len__(self) -> int:
        return len(self._rows)

    def recording(self, scenario: Scenario, scenario_toml: str, control_period: float) -> Recording:
        rows = np.array(self._rows, dtype=float).reshape(-1, ROW)
        return Recording(scenario_toml, fingerprint(scenario), control_period, rows)


def load_recording(path: Path) -> Recording:
    """A recording file, checked whole: a corrupt or truncated one is refused in one line."""
    where = f"recording {path}"
    try:
        if path.stat().st_size > MAX_BYTES:
            raise TwinError(f"{where} is larger than {MAX_BYTES >> 20} MB — is it a recording?")
        body = json.loads(path.read_text())
    except FileNotFoundError:
        raise TwinError(f"{where} does not exist — check the path") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, RecursionError) as error:
        raise TwinError(
            f"{where} cannot be read ({error}): corrupt or truncated — record it again"
        ) from None
    try:
        if not isinstance(body, dict) or body.get("format") != FORMAT:
            raise ValueError(f"it is not a {FORMAT} file")
        period = body["control_period_s"]
        rows = [_row(r) for r in body["commands"]]
        toml = body["scenario_toml"]
        tag = body["scenario_fingerprint"]
        if not (
            isinstance(period, int | float)
            and not isinstance(period, bool)
            and 0 < period <= 10
            and math.isfinite(period)
        ):
            raise ValueError("control_period_s must be a period in (0, 10] s")
        period = float(period)
        if not isinstance(toml, str) or not isinstance(tag, str) or not rows:
            raise ValueError("it has no scenario or no commands")
        array = np.array(rows, dtype=float)
        ticks = array[:, 0] / period
        if np.abs(ticks - np.arange(len(ticks))).max() > 1e-6:
            raise ValueError("its command times are not one per control tick from 0")
    except (KeyError, TypeError, ValueError) as error:
        what = f"missing {error}" if isinstance(error, KeyError) else str(error)
        raise TwinError(f"{where} is not a usable recording: {what}") from None
    return Recording(toml, tag, period, array, path)


def named_recording(scenario: Scenario, folder: Path) -> Recording | None:
    """The recording a scenario names (`control.replay`, relative to `folder`, its file's),
    checked to be of this scenario; None when it names none."""
    named = getattr(scenario.control, "replay", None)
    if named is None:
        return None
    path = folder / named
    recording = load_recording(path)
    recording.check_recorded_with(scenario, path)
    return recording


def _row(row: object) -> list[float]:
    if not isinstance(row, list) or len(row) != ROW:
        raise ValueError(f"a command row must have {ROW} entries")
    *numbers, saturated, stage = row
    if stage is not None:
        numbers.append(stage)
    if not all(isinstance(v, int | float) and not isinstance(v, bool) for v in numbers):
        raise ValueError("a command row holds a non-number")
    if not isinstance(saturated, bool):
        raise ValueError("a command row's saturated flag is not true or false")
    if not all(math.isfinite(v) for v in numbers):
        raise ValueError("a command row holds NaN or infinity")
    field = math.sqrt(sum(b * b for b in numbers[4:7]))
    if field > MAX_FIELD:
        raise ValueError(
            f"a command row's field is {1e3 * field:.4g} mT, beyond the "
            f"{1e3 * MAX_FIELD:g} mT any coil system here makes (fields are in T)"
        )
    if stage is not None and abs(stage) > STAGE_STROKE / 2:
        raise ValueError(
            f"a stage target of {1e3 * stage:g} mm is off the stage's "
            f"±{500 * STAGE_STROKE:g} mm stroke"
        )
    values = [float(v) for v in numbers[: ROW - 2]]
    return [*values, float(saturated), math.nan if stage is None else float(stage)]


class ReplayDriver:
    """A `Controller` that sends a recording's command for each tick; after its last tick it
    holds the last command."""

    def __init__(self, recording: Recording, control_period: float, limits: np.ndarray) -> None:
        if abs(recording.control_period - control_period) > 1e-9:
            raise TwinError(
                f"the recording ticks every {recording.control_period:g} s but the scenario "
                f"every {control_period:g} s — replay it with the scenario it was recorded with"
            )
        # The amplifiers cannot drive more: a recording that asks for it was not made here.
        beyond = beyond_limits(recording.rows[:, 1:4], limits)
        if beyond is not None:
            tick, pair = beyond
            raise TwinError(
                f"the recording asks pair {pair + 1} for {recording.rows[tick, 1 + pair]:g} A "
                f"at t = {recording.rows[tick, 0]:g} s, beyond its {limits[pair]:g} A limit — "
                "it was not recorded on these coils"
            )
        self.recording = recording

    def reset(self) -> None:
        pass

    def update(self, time: float, estimate: Estimate) -> Command:
        rows = self.recording.rows
        row = rows[min(round(time / self.recording.control_period), len(rows) - 1)]
        stage = None if math.isnan(row[8]) else float(row[8])
        return Command(row[1:4].copy(), row[4:7].copy(), bool(row[7]), None, stage)
