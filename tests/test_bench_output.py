"""`twin bench` tables: rows of different kinds (a camera's, the viewer panel's, the dm_env
task's) share one table, each column where any row has it."""

from __future__ import annotations

import json

import pytest

from twin.bench.timing import emit


def test_rows_with_different_keys_print_every_column(capsys: pytest.CaptureFixture[str]) -> None:
    rows = [{"camera": "tip", "render_ms": 10.09}, {"camera": "env", "steps_per_s": 331.2}]
    emit("mixed", rows, as_json=False)
    title, header, first, second = capsys.readouterr().out.splitlines()
    assert title == "mixed" and header.split() == ["camera", "render_ms", "steps_per_s"]
    assert first.split() == ["tip", "10.09"] and second.split() == ["env", "331.2"]
    assert second.index("331.2") == header.index("steps_per_s")  # in its own column
    emit("mixed", rows, as_json=True)
    assert json.loads(capsys.readouterr().out)["rows"] == rows
