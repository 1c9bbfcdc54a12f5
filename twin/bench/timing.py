"""Shared timing and reporting for the `twin bench` commands."""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from typing import Any

import typer


def us_per_call(fn: Callable[[], object], min_seconds: float = 0.3, repeats: int = 5) -> float:
    """Best-of-`repeats` mean wall time of `fn` in µs; each repeat runs for ≥ min_seconds.

    The best repeat is reported because these machines are noisy and noise only adds time.
    """
    fn()
    n = 1
    while True:  # find a batch size that lasts long enough to time
        start = time.perf_counter()
        for _ in range(n):
            fn()
        elapsed = time.perf_counter() - start
        if elapsed >= min_seconds / repeats:
            break
        n *= 2
    best = elapsed / n
    for _ in range(repeats - 1):
        start = time.perf_counter()
        for _ in range(n):
            fn()
        best = min(best, (time.perf_counter() - start) / n)
    return best * 1e6


def emit(title: str, rows: list[dict[str, Any]], as_json: bool) -> None:
    """Print benchmark rows as an aligned table, or as JSON with `--json`."""
    if as_json:
        typer.echo(json.dumps({"benchmark": title, "rows": rows}, indent=2))
        return
    typer.echo(title)
    keys = list(dict.fromkeys(k for row in rows for k in row))  # rows may differ (camera, env)
    cells = [[_cell(row.get(k, "")) for k in keys] for row in rows]
    widths = [max(len(k), *(len(c[i]) for c in cells)) for i, k in enumerate(keys)]
    typer.echo("  ".join(k.ljust(w) for k, w in zip(keys, widths, strict=True)))
    for c in cells:
        typer.echo("  ".join(v.ljust(w) for v, w in zip(c, widths, strict=True)))


def _cell(value: Any) -> str:
    if value is None:  # a figure that does not apply to the row (null in --json)
        return "-"
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)
