"""A sweep from file to results: every run validated and built first, the backend started,
the outputs checked, then the runs, the table rewritten as each one completes."""

from __future__ import annotations

import contextlib
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from tqdm import tqdm

from twin import atomic
from twin.sweep.backends import Backend, Task, open_backend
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
    plan = load_plan(path)  # every input error before any output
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
        with _bar(plan, len(rows), progress) as bar:

            def record(row: Row) -> None:
                rows[str(row["run"])] = row
                if row["status"] == "killed":  # its worker died mid-write, perhaps
                    atomic.discard_partial(out / str(row["run"]))
                if row["status"] not in FINISHED:  # an earlier sweep's would pass for this one's
                    atomic.remove(out / str(row["run"]))
                write_tables(out, plan, rows)
                bar.update(row["status"] not in FINISHED)

            runner.run(tasks, record)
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
