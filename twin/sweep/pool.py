"""The process pools a sweep's work runs in on this machine: its runs (`backends.LocalPool`)
and, for a large sweep, the checks before them (`spec.load_plan`)."""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import signal
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor

THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


@contextlib.contextmanager
def one_thread_each() -> Iterator[None]:
    """Spawned workers inherit this environment: one BLAS/OpenMP thread each, as Ray gives its
    tasks. A worker's own BLAS threads only spin against the other workers (on 2 cores, two
    workers ran each run 2.5x slower than one process alone). A user's own setting stands."""
    added = [name for name in THREAD_VARIABLES if name not in os.environ]
    os.environ.update(dict.fromkeys(added, "1"))
    try:
        yield
    finally:
        for name in added:
            os.environ.pop(name, None)


@contextlib.contextmanager
def process_pool(workers: int) -> Iterator[ProcessPoolExecutor]:
    """Spawned workers: MuJoCo's EGL contexts and numba's threads do not survive a fork after
    they started."""
    pool = ProcessPoolExecutor(
        workers, mp_context=multiprocessing.get_context("spawn"), initializer=_deaf_to_ctrl_c
    )
    try:
        yield pool
    except BaseException:  # Ctrl-C, or an error: the work in flight ends with its workers
        # The workers ignore the terminal's SIGINT (one that arrived while a worker was still
        # importing left the pool waiting on it at exit, for as long as a run takes): they
        # are ended here instead, and the callers discard what they left half-written.
        for process in list(getattr(pool, "_processes", {}).values()):
            process.terminate()
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown()


def _deaf_to_ctrl_c() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
