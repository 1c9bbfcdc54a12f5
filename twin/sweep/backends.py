"""Where a sweep's runs execute: a local process pool, or Ray tasks (a cluster, or a local Ray
started on demand). Both call the same `execute` in a worker process, and runs are
deterministic, so both give the same rows.

A run that raises costs only itself (`execute` turns it into a failed row). A worker process
that dies takes down a process pool with every run in flight on it, so the pool keeps only as
many runs in flight as it has workers: after a break, each of those is run again alone, and the
one whose worker dies again is the run that killed it. Ray loses only the dead worker's task.
"""

from __future__ import annotations

import contextlib
import logging
import os
import socket
import time
from collections import deque
from collections.abc import Callable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

from twin import atomic
from twin.errors import TwinError
from twin.plant.plant import warnings_counted_not_printed
from twin.scenario.build import build_loop
from twin.scenario.run import Prepared, run_prepared
from twin.sweep.pool import one_thread_each, process_pool
from twin.sweep.results import Row, failed_row, ok_row
from twin.sweep.spec import Run

# Tests only: "raise:RUN,exit:RUN" makes those runs raise, or end their worker mid-write.
TEST_HOOK = "TWIN_SWEEP_TEST_HOOK"
DIED = "its worker process died (it crashed, was killed or ran out of memory)"
Record = Callable[[Row], None]


@dataclass(frozen=True)
class Task:
    run: Run
    out: Path  # absolute: a worker's working folder is not the caller's on every backend
    source: Path  # the sweep file, named in the run's outputs


def execute(task: Task) -> Row:
    """One run, in a worker: its folder written by `twin run`'s machinery, its row returned
    (MuJoCo's warnings counted in its health, not printed mid-sweep)."""
    start = time.perf_counter()
    try:
        with warnings_counted_not_printed():
            _test_hook(task)
            prepared = Prepared(task.source, task.run.scenario, build_loop(task.run.scenario))
            result = run_prepared(prepared, task.out, progress=False)
    except Exception as error:  # a run that fails costs only itself: its row says why
        return failed_row(task.run, "failed", _reason(error), time.perf_counter() - start)
    return ok_row(task.run, result.metrics, time.perf_counter() - start)


def _reason(error: Exception) -> str:
    text = " ".join(str(error).split())
    reason = text if isinstance(error, TwinError) else f"{type(error).__name__}: {text}"
    return reason[:500]


def _test_hook(task: Task) -> None:
    for entry in os.environ.get(TEST_HOOK, "").split(","):
        action, _, run = entry.partition(":")
        if run == task.run.name and action == "raise":
            raise RuntimeError("test hook: this run raises")
        if run == task.run.name and action == "exit":
            with atomic.directory(task.out / run):  # dies with its folder half-written
                os._exit(3)


class Backend(Protocol):
    def run(self, tasks: list[Task], record: Record) -> None: ...


class Serial:
    """In this process, one run after another (the benchmark's baseline; no crash isolation)."""

    def run(self, tasks: list[Task], record: Record) -> None:
        for task in tasks:
            record(execute(task))


class LocalPool:
    """A process pool on this machine (`pool.process_pool`)."""

    def __init__(self, workers: int) -> None:
        self.workers = workers

    def run(self, tasks: list[Task], record: Record) -> None:
        waiting = deque(tasks)
        try:
            with one_thread_each():
                while waiting:
                    for lost in self._until_broken(waiting, record):
                        # its worker was ended with the pool, perhaps in the middle of writing
                        atomic.discard_partial(lost.out / lost.run.name)
                        self._alone(lost, record)
        except BaseException:  # interrupted: the ended workers' folders are half-written
            for task in tasks:
                atomic.discard_partial(task.out / task.run.name)
            raise

    def _until_broken(self, waiting: deque[Task], record: Record) -> list[Task]:
        """Run tasks off `waiting` until it is empty or the pool breaks; the runs in flight
        when it broke are returned."""
        with process_pool(self.workers) as pool:
            flying: dict[Future[Row], Task] = {}
            while waiting or flying:
                while waiting and len(flying) < self.workers:
                    task = waiting.popleft()
                    flying[pool.submit(execute, task)] = task
                done, _ = wait(flying, return_when=FIRST_COMPLETED)
                if any(isinstance(f.exception(), BrokenProcessPool) for f in done):
                    done = wait(flying).done  # the rest of the flight fails with it, at once
                lost = []
                for future in done:
                    task = flying.pop(future)
                    if isinstance(future.exception(), BrokenProcessPool):
                        lost.append(task)
                    else:
                        record(future.result())
                if lost:
                    return lost
        return []

    def _alone(self, task: Task, record: Record) -> None:
        with process_pool(1) as pool:
            try:
                record(pool.submit(execute, task).result())
            except BrokenProcessPool:
                record(failed_row(task.run, "killed", DIED))


class RayTasks:
    """Each run a Ray task of one CPU, never retried: a run whose worker dies is reported."""

    def run(self, tasks: list[Task], record: Record) -> None:
        import ray

        remote = ray.remote(execute).options(num_cpus=1, max_retries=0)
        flying = {remote.remote(task): task for task in tasks}
        while flying:
            done, _ = ray.wait(list(flying), num_returns=1)
            for ref in done:
                task = flying.pop(ref)
                try:
                    record(ray.get(ref))
                except ray.exceptions.RayError as error:  # the worker died, or its node did
                    first = str(error).strip().split("\n")[0]
                    record(failed_row(task.run, "killed", f"its Ray worker died: {first}"))


def local_workers(name: str, workers: int | None, address: str | None) -> int:
    """The processes a sweep runs on this machine (`--workers`, by default one a core), once
    the options are known to go together."""
    if address is not None and name != "ray":
        raise TwinError("--address names a Ray cluster — add --backend ray, or drop --address")
    if address is not None and workers is not None:
        raise TwinError(
            "--workers sizes this machine's pool or local Ray; a cluster at --address uses its "
            "own CPUs — drop one of them"
        )
    return workers or len(os.sched_getaffinity(0))  # the cores this process may use


@contextlib.contextmanager
def open_backend(name: str, workers: int | None, address: str | None) -> Iterator[Backend]:
    """The named backend, started (a local Ray on demand) and shut down after."""
    count = local_workers(name, workers, address)
    if name == "local":
        yield LocalPool(count)
        return
    with _ray(address, count):
        yield RayTasks()


@contextlib.contextmanager
def _ray(address: str | None, workers: int) -> Iterator[None]:
    import ray

    if address is not None and address != "auto":
        _check_reachable(address)
    # Quiet: no dashboard, no banner, no worker logs mirrored onto the progress bar.
    os.environ.setdefault("RAY_ACCEL_ENV_VAR_OVERRIDE_ON_ZERO", "0")
    try:
        ray.init(
            # "local": a Ray of its own, not whichever this machine already runs (joining one
            # refused our num_cpus, and would run the sweep on a cluster nobody named)
            address="local" if address is None else address,
            num_cpus=workers if address is None else None,
            include_dashboard=False,
            log_to_driver=False,
            logging_level=logging.ERROR,
        )
    except (ConnectionError, RuntimeError, ValueError) as error:
        where = f"the Ray cluster at {address}" if address else "a local Ray"
        raise TwinError(f"cannot start {where}: {' '.join(str(error).split())[:300]}") from None
    try:
        yield
    finally:
        ray.shutdown()


# What an HTTP/2 client sends first: the preface, then an empty SETTINGS frame. Ray's head
# (GCS) and its client server (ray://) are gRPC servers, whose first frame back is SETTINGS.
HTTP2_HELLO = b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n" + bytes([0, 0, 0, 4, 0, 0, 0, 0, 0])
HTTP2_SETTINGS = 4  # the frame type, byte 3 of a frame's 9-byte header
REACH_TIMEOUT = 5.0  # s


def _check_reachable(address: str) -> None:
    """Fail in seconds: Ray retries an unreachable head for minutes, logging as it goes, and
    waits on a port that answers but is not Ray's (a web server) until it is killed."""
    host, _, port = address.removeprefix("ray://").rpartition(":")
    if not host or not port.isdigit():
        raise TwinError(
            f"--address {address!r}: give HOST:PORT, ray://HOST:PORT or auto (a running Ray here)"
        )
    try:
        link = socket.create_connection((host.strip("[]"), int(port)), REACH_TIMEOUT)
    except OSError as error:  # refused, unknown host, or no answer (TimeoutError) at all
        raise TwinError(
            f"cannot reach the Ray cluster at {address}: {error.strerror or error} — check "
            "--address, or leave it out for a local Ray"
        ) from None
    reply = b""
    with link:
        try:
            link.sendall(HTTP2_HELLO)
            while len(reply) < 9 and (more := link.recv(9 - len(reply))):
                reply += more
        except OSError:  # it took the connection, then said nothing (timed out) or hung up
            pass
    if len(reply) < 9 or reply[3] != HTTP2_SETTINGS:
        raise TwinError(
            f"--address {address} answers, but not as Ray does (no gRPC there) — check the "
            "port: a Ray head listens on 6379, its client server (ray://) on 10001"
        )
