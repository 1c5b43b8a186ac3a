"""A process pool for long studies whose Ctrl-C never hangs (issue 32's CI failure).

:func:`pool_outcomes` maps a runner over tasks in worker processes. Ctrl-C (or a
caller leaving the loop) stops the pool's runs at once: the queued ones are cancelled
and the workers, which take SIGINT only while a run computes (:func:`_interruptible`),
end the runs in flight and exit. No worker is killed while it sends a result back: that
left half a message in the pool's pipe, and the driver's reader (which the interpreter
joins at exit) waiting for the rest of it for good.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import os
import signal
import time
from collections.abc import Callable, Iterator, Sequence
from typing import TypeVar


def _leave_ctrl_c_to_the_driver() -> None:
    """Pool worker initializer: ignore SIGINT between runs (:func:`_interruptible` takes
    it while a run computes). A worker interrupted while it reads the pool's queue, or
    killed while it sends a result back, can hang the driver for good. SIGTERM gets its
    default action back: the driver takes SIGTERM like Ctrl-C and stops the pool
    (:func:`_stop_pool`), whose last resort, ``terminate``, must end a worker."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)  # not the command line's (forked) handler


TaskT = TypeVar("TaskT")
OutcomeT = TypeVar("OutcomeT")


def _interruptible(runner: Callable[[TaskT], OutcomeT], task: TaskT) -> OutcomeT:
    """Run ``task`` in a pool worker with Ctrl-C taken as :class:`KeyboardInterrupt`.

    Only while the run computes: the outcome is sent back to the driver with SIGINT
    ignored again, so an interrupt never leaves half a result in the pool's pipe (the
    driver's reader would wait for the rest of it forever, and the interpreter joins
    that reader at exit). An interrupted run reaches the driver as its exception.
    """
    signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        return runner(task)
    finally:
        signal.signal(signal.SIGINT, signal.SIG_IGN)


WORKERS_PER_CORE = 4
"""The most worker processes per core :func:`max_workers` admits: a study's runs are
CPU-bound, so more processes than cores only share them, and each process holds its own
compiled solvers and record."""


def usable_cores() -> int:
    """The cores this process may run on (its affinity mask where the system has one)."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1  # pragma: no cover (not Linux)


def max_workers() -> int:
    """The most local worker processes a study may ask for: :data:`WORKERS_PER_CORE`
    per usable core."""
    return WORKERS_PER_CORE * usable_cores()


STOP_TIMEOUT_S = 10.0
"""How long :func:`_stop_pool` waits for interrupted workers to exit before it kills
them (s)."""

_STOP_POLL_S = 0.1


def _stop_pool(
    pool: concurrent.futures.ProcessPoolExecutor, timeout: float = STOP_TIMEOUT_S
) -> None:
    """Stop a pool's runs now: cancel the queued ones and interrupt the ones in flight.

    The workers are sent SIGINT (again every 0.1 s, for the few runs the pool had
    already queued), which :func:`_interruptible` turns into the end of the current
    run; each then exits when the pool's shutdown reaches it. Only a worker still alive
    after ``timeout`` seconds is killed, which can leave the pool's reader waiting on a
    half-sent result; a terminal's Ctrl-C that reached a worker before its initializer
    ran is such a case.
    """
    processes = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        alive = [process for process in processes if process.is_alive()]
        if not alive:
            return
        for process in alive:
            with contextlib.suppress(ProcessLookupError):
                os.kill(process.pid, signal.SIGINT)
        alive[0].join(timeout=_STOP_POLL_S)
    for process in processes:
        process.terminate()
        process.join(timeout=5.0)


def pool_outcomes(
    tasks: Sequence[TaskT], workers: int, runner: Callable[[TaskT], OutcomeT]
) -> Iterator[OutcomeT]:
    """``runner`` over ``tasks`` in ``workers`` processes (in this one for 1), outcomes
    in the order they finish; Ctrl-C (or leaving the loop) stops the pool's runs at once
    (:func:`_stop_pool`). ``runner`` and the tasks must pickle."""
    if workers == 1 or len(tasks) <= 1:
        yield from map(runner, tasks)
        return
    pool = concurrent.futures.ProcessPoolExecutor(  # no idle process for fewer tasks
        max_workers=min(workers, len(tasks)), initializer=_leave_ctrl_c_to_the_driver
    )
    try:
        futures = [pool.submit(_interruptible, runner, t) for t in tasks]
        for future in concurrent.futures.as_completed(futures):
            yield future.result()
    except BaseException:  # Ctrl-C, here or in the caller (GeneratorExit): stop the runs now
        _stop_pool(pool)  # the runs in flight are lost; the finished ones are saved
        raise
    pool.shutdown(wait=True)


__all__ = ["STOP_TIMEOUT_S", "WORKERS_PER_CORE", "max_workers", "pool_outcomes", "usable_cores"]
