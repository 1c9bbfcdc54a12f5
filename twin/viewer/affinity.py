"""Keep the viewer's threads on one CPU.

The sim, GUI and viser threads take turns on the GIL however many CPUs there are. Spread over
CPUs, each hand-over wakes a thread on another, often idle, CPU (on a VM an exit to the
hypervisor) that then runs with cold caches; on one CPU a hand-over is a context switch.
Measured with `twin bench viewer` on the 2-core CI VM: flat out, attached over headless
median 0.93 pinned, 0.85-0.89 not.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

STAT = Path("/proc/thread-self/stat")
PROCESSOR_FIELD = 36  # "processor", field 39 of proc(5), counted after the ")" of comm


def current_cpu() -> int:
    """The CPU the calling thread last ran on."""
    return int(STAT.read_text().rsplit(")", 1)[1].split()[PROCESSOR_FIELD])


@contextmanager
def threads_on_one_cpu() -> Iterator[None]:
    """Threads started inside run on the CPU this thread is on now (they inherit its
    affinity); this thread is free again after. A no-op where Linux's affinity calls are
    missing."""
    if not hasattr(os, "sched_setaffinity") or not STAT.exists():
        yield
        return
    allowed = os.sched_getaffinity(0)
    os.sched_setaffinity(0, {current_cpu()})
    try:
        yield
    finally:
        os.sched_setaffinity(0, allowed)


@contextmanager
def threads_on_every_cpu() -> Iterator[None]:
    """The opposite, for one of the viewer's threads while it builds a session: threads
    started inside may run on every CPU the process's main thread may. Software GL (Mesa's
    llvmpipe) starts its rasteriser threads when the process's first renderer is made; made
    on one CPU, a 200×200 frame of the artery took 37 ms instead of 10."""
    if not hasattr(os, "sched_setaffinity"):
        yield
        return
    mine = os.sched_getaffinity(0)
    os.sched_setaffinity(0, os.sched_getaffinity(os.getpid()))
    try:
        yield
    finally:
        os.sched_setaffinity(0, mine)
