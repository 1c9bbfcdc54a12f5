"""A sweep's results: one row per run (its varied values, its metrics flattened, its health,
wall time and status) as results.csv and results.parquet, and summary.md with plots of each
headline metric against each varied key. Every file is written atomically (twin.atomic), the
tables after each run, so a sweep killed at any point leaves them consistent."""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq
from matplotlib.figure import Figure

from twin import atomic
from twin.errors import TwinError
from twin.scenario.schema import fingerprint
from twin.sweep.spec import Plan, Run, Value, describe

Row = dict[str, Value | None]
CSV, PARQUET, SUMMARY = "results.csv", "results.parquet", "summary.md"
LEAD = ["run", "status", "reason"]
# Columns that measure the machine, not the run: they differ between two runs of one scenario.
TIMING = ("wall_s", "real_time_factor")
SKIPPED = {"scenario", "health.real_time_factor"}  # the run's name; a copy of real_time_factor
# Plotted against each varied key (and in summary.md's table) where the base scenario has them.
HEADLINE = [
    "tip_error_mm.x.mean",
    "tip_error_mm.y.mean",
    "tip_error_mm.z.mean",
    "shape_error_mm.mean",
    "tracking_error_mm.desired_vs_truth.mean",
    "tracking_error_deg.desired_vs_truth.mean",
    "estimate_error_mm.fusion.mean",
    "navigation.success_rate",
    "navigation.path_ratio",
    "wall_contact.force_N.max",
    "health.max_penetration_mm",
    "health.saturated_fraction",
    "health.past_stop_fraction",
    "real_time_factor",
    "wall_s",
]


# A run that finished: "ok"; "unhealthy" where its health names a problem; "missed" where
# it is healthy but failed a declared tolerance or missed a target (`twin run` exits 1).
FINISHED = ("ok", "unhealthy", "missed")


def ok_row(run: Run, metrics: dict[str, Any], wall_s: float) -> Row:
    health, failures = metrics["health"], metrics.get("tolerance_failures", [])
    status, reason = "ok", ""
    if not health["ok"]:
        status, reason = "unhealthy", "; ".join(health["problems"])
    elif failures:
        status, reason = "missed", "; ".join(failures)
    return (
        _lead(run, status, reason)
        | {"scenario_fingerprint": fingerprint(run.scenario)}
        | flatten(metrics)
        | {"wall_s": wall_s}
    )


def failed_row(run: Run, status: str, reason: str, wall_s: float | None = None) -> Row:
    """A run that raised ("failed") or whose worker died ("killed"): its row says why."""
    return _lead(run, status, " ".join(reason.split())) | {"wall_s": wall_s}


def _lead(run: Run, status: str, reason: str) -> Row:
    return {"run": run.name, "status": status, "reason": reason, **run.values}


def flatten(metrics: dict[str, Any], prefix: str = "") -> Row:
    """metrics.json's leaves as dotted columns; lists of messages (health problems, tolerance
    failures) joined into one cell."""
    flat: Row = {}
    for key, value in metrics.items():
        column = f"{prefix}{key}"
        if isinstance(value, dict):
            flat |= flatten(value, f"{column}.")
        elif isinstance(value, list) and all(isinstance(v, str) for v in value):
            flat[column] = "; ".join(value)
        elif isinstance(value, list):  # records (a navigation's targets): as JSON
            flat[column] = json.dumps(value, separators=(",", ":"))
        elif isinstance(value, bool | int | float | str) and column not in SKIPPED:
            flat[column] = value
    return flat


def columns(plan: Plan, rows: Iterable[Row]) -> list[str]:
    """Status and varied values first, metrics in the order the runs gave them, wall time last."""
    seen = dict.fromkeys([*LEAD, *plan.keys])
    for row in rows:
        seen |= dict.fromkeys(row)
    seen.pop("wall_s", None)
    return [*seen, "wall_s"]


def in_order(plan: Plan, rows: dict[str, Row]) -> list[Row]:
    return [rows[run.name] for run in plan.runs if run.name in rows]


def write_tables(out: Path, plan: Plan, rows: dict[str, Row]) -> None:
    ordered = in_order(plan, rows)
    names = columns(plan, ordered)
    full = [{name: row.get(name) for name in names} for row in ordered]
    atomic.write_text(out / CSV, to_csv(names, full))
    buffer = io.BytesIO()
    pq.write_table(pa.Table.from_pylist(full), buffer)
    atomic.write_bytes(out / PARQUET, buffer.getvalue())


def to_csv(names: list[str], rows: list[Row]) -> str:
    """Floats as repr (they read back exactly), missing values as empty cells."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(names)
    for row in rows:
        writer.writerow(
            [
                "" if row[n] is None else repr(row[n]) if isinstance(row[n], float) else row[n]
                for n in names
            ]
        )
    return buffer.getvalue()


def finished_rows(out: Path, plan: Plan) -> dict[str, Row]:
    """For --resume: the rows of runs that finished before on the scenario this plan gives
    them (its values, and the base scenario as it is now), whose folders are still there.
    Failed and killed runs are run again."""
    path = out / PARQUET
    if not path.exists():
        return {}
    try:
        rows = pq.read_table(path).to_pylist()
    except (OSError, pa.ArrowException) as error:
        raise TwinError(
            f"cannot resume from {path}: {' '.join(str(error).split())} — run without --resume"
        ) from None
    runs = {run.name: run for run in plan.runs}
    return {
        row["run"]: row
        for row in rows
        if row.get("run") in runs
        and row.get("status") in FINISHED
        and row.get("scenario_fingerprint") == fingerprint(runs[row["run"]].scenario)
        and atomic.is_intact(out / row["run"])  # a file of it deleted or changed: run again
    }


def output_names(plan: Plan) -> list[str]:
    """Every file the sweep writes beside the run folders (for checks before it starts)."""
    return [CSV, PARQUET, SUMMARY, *(plot_name(key) for key in plan.varying())]


def plot_name(key: str) -> str:
    return f"sweep_{key}.png"


def write_summary(out: Path, plan: Plan, rows: dict[str, Row]) -> None:
    ordered = in_order(plan, rows)
    # A metric no run has, or zero in every run (no saturation, no walls), would plot nothing.
    shown = [m for m in HEADLINE if any(_finite(row.get(m)) and row[m] != 0 for row in ordered)]
    for key in plan.varying():
        atomic.write_bytes(out / plot_name(key), plot_against(key, shown, ordered))
    atomic.write_text(out / SUMMARY, summary_text(plan, ordered, shown))


def summary_text(plan: Plan, rows: list[Row], shown: list[str]) -> str:
    statuses = ("ok", "unhealthy", "missed", "failed", "killed")
    counts = {s: sum(row["status"] == s for row in rows) for s in statuses}
    varied = plan.varying()
    fixed = [k for k in plan.keys if k not in varied]
    lines = [
        f"# Sweep {plan.name}",
        "",
        f"Sweep file `{plan.path}`, base scenario `{plan.base}`; {len(rows)} runs: "
        + ", ".join(f"{n} {s}" for s, n in counts.items())
        + f". Varied: {', '.join(f'`{k}`' for k in varied) or 'nothing'}"
        + (f"; set in every run: {describe(plan.runs[0].values, fixed)}" if fixed else "")
        + f". Every run's outputs are in its folder; all its metrics in `{CSV}` and `{PARQUET}`.",
        "",
        "| " + " | ".join(["run", "status", *varied, *shown]) + " |",
        "|" + "---|" * (2 + len(varied) + len(shown)),
    ]
    for row in rows:
        cells = [row["run"], row["status"], *(row.get(k) for k in [*varied, *shown])]
        lines.append("| " + " | ".join(_show(c) for c in cells) + " |")
    for title, which in (
        ("Runs whose health names a problem", ("unhealthy",)),
        ("Runs that missed a tolerance or a target", ("missed",)),
        ("Runs that did not complete", ("failed", "killed")),
    ):
        listed = [row for row in rows if row["status"] in which]
        if listed:
            lines += ["", f"## {title}", ""]
            lines += [f"- {row['run']} ({row['status']}): {row['reason']}" for row in listed]
    lines += ["", "## Metrics against each varied key", ""]
    lines += [f"![metrics against {key}]({plot_name(key)})" for key in plan.varying()]
    return "\n".join(lines) + "\n"


def plot_against(key: str, metrics: list[str], rows: list[Row]) -> bytes:
    """One panel per metric, its value in each finished run against the run's `key`: the
    unhealthy ones as red crosses, those that missed as orange triangles."""
    groups = [  # the kinds present only: an empty scatter still puts its label in the legend
        ([row for row in rows if row["status"] == status], style)
        for status, style in (
            ("ok", {"c": "tab:blue", "label": "ok"}),
            ("unhealthy", {"c": "tab:red", "marker": "x", "label": "unhealthy"}),
            ("missed", {"c": "tab:orange", "marker": "v", "label": "missed"}),
        )
        if any(row["status"] == status for row in rows)
    ]
    cols = 3
    lines = max(1, math.ceil(len(metrics) / cols))
    fig = Figure(figsize=(4 * cols, 2.8 * lines), layout="constrained")
    axes = fig.subplots(lines, cols, squeeze=False).ravel()
    for ax, metric in zip(axes, metrics, strict=False):
        for group, style in groups:
            x = [_axis_value(row.get(key)) for row in group]
            ax.scatter(x, [row.get(metric) for row in group], s=14, **style)
        ax.set_xlabel(key, fontsize=8)
        ax.set_ylabel(metric, fontsize=8)
        ax.tick_params(labelsize=7)
    if metrics and any(style["label"] != "ok" for _, style in groups):  # what the marks mean
        axes[0].legend(fontsize=7)
    for ax in axes[len(metrics) :]:
        ax.set_visible(False)
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=80)
    return buffer.getvalue()


def _axis_value(value: object) -> object:
    """Numbers on a numeric axis; strings and booleans as categories."""
    return str(value) if isinstance(value, bool | str) else value


def _finite(value: object) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def _show(value: object) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    return "" if value is None else str(value)
