"""Shared fixtures: MuJoCo warnings fail the test that raised them."""

from __future__ import annotations

from collections.abc import Iterator

import mujoco
import pytest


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
