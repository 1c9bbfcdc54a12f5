"""A sweep from file to results: every run validated and built first, the backend started,
the outputs checked, then the runs, the table rewritten as they complete."""

from __future__ import annotations

import contextlib
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from tqdm import tqdm

from twin import atomic
from twin.sweep.backends import Backend, Task, local_workers, open_backend
from twin.sweep.results import (
    FINISHED,
    Row,
    finished_rows,
    in_order,
    output_names,
    write_summary,
    write_tables,
)
from twin.sweep.spec import Plan, load_plan

# Between two rewrites of the table: at least this long, and this many times what the last
# rewrite took (the table's writes then take at most a tenth of the sweep's process).
MIN_REWRITE_S = 1.0
REWRITE_SPACING = 10


@dataclass(frozen=True)
class Outcome:
    plan: Plan
    rows: list[Row]  # in the plan's order
    skipped: int  # runs --resume found finished
    running_s: float  # the backend's start, its runs and its shutdown


def run_sweep(
    path: Path,
    out: Path,
    backend: str = "local",
    workers: int | None = None,
    address: str | None = None,
    resume: bool = False,
    progress: bool = True,
) -> Outcome:
    # every input error before any output: the options' before the runs' (which take a while)
    plan = load_plan(path, local_workers(backend, workers, address), progress)
    return run_plan(plan, out, open_backend(backend, workers, address), resume, progress)


def run_plan(
    plan: Plan,
    out: Path,
    backend: contextlib.AbstractContextManager[Backend],
    resume: bool = False,
    progress: bool = True,
) -> Outcome:
    """`backend` is entered (a local Ray started) only once the inputs are known good."""
    rows = finished_rows(out, plan) if resume else {}
    todo = [run for run in plan.runs if run.name not in rows]
    tasks = [Task(run, out.resolve(), plan.path) for run in todo]
    began = time.perf_counter()
    with backend as runner:
        check_outputs(out, plan, rows)
        table = _Table(out, plan, rows)
        with _bar(plan, len(rows), progress) as bar:

            def record(row: Row) -> None:
                rows[str(row["run"])] = row
                if row["status"] == "killed":  # its worker died mid-write, perhaps
                    atomic.discard_partial(out / str(row["run"]))
                if row["status"] not in FINISHED:  # an earlier sweep's would pass for this one's
                    atomic.remove(out / str(row["run"]))
                table.changed()
                bar.update(row["status"] not in FINISHED)

            try:
                runner.run(tasks, record)
            finally:  # interrupted too: the table holds every run that finished
                table.write()
    running = time.perf_counter() - began
    write_summary(out, plan, rows)
    return Outcome(plan, in_order(plan, rows), len(plan.runs) - len(todo), running)


def check_outputs(out: Path, plan: Plan, kept: dict[str, Row]) -> None:
    """Replace only what twin wrote: refuse before any run rather than after."""
    atomic.check_writable(out)
    for run in plan.runs:
        if run.name not in kept:
            atomic.check_replaceable(out / run.name, "folder", overwrite=False)
    for name in output_names(plan):
        atomic.check_replaceable(out / name, "file", overwrite=False)


class _Table:
    """results.csv and .parquet, rewritten as runs complete, but not sooner than
    MIN_REWRITE_S, nor REWRITE_SPACING times the last rewrite's time, after the last: one
    rewrite takes ~0.1 s at 1 000 rows and ~1.1 s at 10 000, so rewriting after every run
    of a 10 000-run sweep took ~1.5 h of the sweep's process."""

    def __init__(self, out: Path, plan: Plan, rows: dict[str, Row]) -> None:
        self.out, self.plan, self.rows = out, plan, rows
        self.due = 0.0  # time.perf_counter() from which the next change rewrites the table
        self.pending = False

    def changed(self) -> None:
        self.pending = True
        if time.perf_counter() >= self.due:
            self.write()

    def write(self) -> None:
        if not self.pending:
            return
        start = time.perf_counter()
        write_tables(self.out, self.plan, self.rows)
        self.pending = False
        took = time.perf_counter() - start
        self.due = start + max(MIN_REWRITE_S, REWRITE_SPACING * took)


class _Bar:
    """Runs done, failed, and the time left, on stderr."""

    def __init__(self, bar: tqdm) -> None:
        self.bar = bar
        self.failed = 0

    def update(self, failed: bool) -> None:
        self.failed += failed
        self.bar.set_postfix(failed=self.failed, refresh=False)
        self.bar.update(1)


@contextlib.contextmanager
def _bar(plan: Plan, done: int, progress: bool) -> Iterator[_Bar]:
    with tqdm(
        total=len(plan.runs),
        initial=done,
        desc=plan.name,
        unit="run",
        file=sys.stderr,
        disable=not progress,
        dynamic_ncols=True,
    ) as bar:
        bar.set_postfix(failed=0)
        yield _Bar(bar)
