"""Shared fixtures: MuJoCo warnings fail the test that raised them."""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import mujoco
import pytest

from twin.field import BiotSavartField, CoilSystem, FittedField, load_calibration, load_coils


@pytest.fixture
def mujoco_warnings() -> Iterator[list[str]]:
    """Collect every MuJoCo warning (compile or runtime) raised during the test."""
    collected: list[str] = []
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(collected.append)
    try:
        yield collected
    finally:
        mujoco.set_mju_user_warning(previous)


@pytest.fixture(scope="session")
def all_runs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Every shipped scenario run once headless through the CLI (`twin run --all`)."""
    out = tmp_path_factory.mktemp("all_runs")
    result = subprocess.run(
        [sys.executable, "-m", "twin.cli", "run", "--all", "--out", str(out), "--no-progress"],
        capture_output=True,
        text=True,
        timeout=1800,
    )
    assert result.returncode == 0, result.stderr
    return out


@pytest.fixture(scope="session")
def coils() -> CoilSystem:
    return load_coils()


@pytest.fixture(scope="session")
def fitted() -> FittedField:
    return load_calibration()


@pytest.fixture(scope="session")
def truth(coils: CoilSystem) -> BiotSavartField:
    return BiotSavartField(coils)
