"""Progress of a long loop on stderr: a tqdm bar on a terminal, plain lines elsewhere.

A bar redraws itself with carriage returns, which fill a log file (``2> run.log``, a CI
job, a batch system) with one long line. When the stream is not a terminal,
:class:`Progress` writes instead one plain line every tenth of the work or every 30 s,
whichever comes first, and one at the end::

    run paper-square [smc-pso]: 400/800 steps, 12 s elapsed, ~12 s left

Used by the closed loop (:func:`rhc_toolbox.sim.loop.run_loop`), the studies, the solver
comparison and the benchmark.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable, Iterable, Iterator
from types import TracebackType
from typing import Any, TextIO, TypeVar

from tqdm import tqdm

T = TypeVar("T")

EVERY_FRACTION = 0.1
"""A plain line each time another tenth of the work is done..."""
EVERY_SECONDS = 30.0
"""...or when this long has passed since the last line."""


def duration(seconds: float) -> str:
    """``seconds`` for a person: ``"0.4 s"``, ``"12 s"``, ``"3 min 05 s"``, ``"2 h 03 min"``."""
    if seconds < 9.95:
        return f"{max(0.0, seconds):.1f} s"
    whole = round(seconds)
    if whole < 60:
        return f"{whole} s"
    if whole < 3600:
        return f"{whole // 60} min {whole % 60:02d} s"
    return f"{whole // 3600} h {whole % 3600 // 60:02d} min"


class Progress:
    """Progress over ``total`` units of work, shown on ``stream``.

    Parameters
    ----------
    total
        Units of work (steps, runs, snapshots).
    label
        What is running, e.g. ``"run paper-square [smc-pso]"``.
    unit
        The unit's name (plural ``unit + "s"`` in the plain lines).
    enabled
        False shows nothing.
    stream
        Where to write (default: ``sys.stderr`` at construction). A tqdm bar when
        ``stream.isatty()``, plain lines otherwise.
    clock
        Seconds as a float (default :func:`time.monotonic`; tests pass a fake one).

    Examples
    --------
    >>> import io
    >>> out = io.StringIO()
    >>> with Progress(4, "demo", "step", stream=out) as bar:
    ...     for _ in range(4):
    ...         bar.update()
    >>> out.getvalue().splitlines()[-1].startswith("demo: 4/4 steps")
    True
    """

    def __init__(
        self,
        total: int,
        label: str,
        unit: str,
        *,
        enabled: bool = True,
        stream: TextIO | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.total, self.label, self.unit = total, label, unit
        self.stream: TextIO = sys.stderr if stream is None else stream
        self.enabled = enabled
        self.done = 0
        self._clock = clock
        self._start = self._last_line = clock()
        self._next = self._step_of_next_line(0)
        self._bar: Any = None
        if enabled and _is_terminal(self.stream):
            self._bar = tqdm(total=total, desc=label, unit=unit, file=self.stream)

    @property
    def terminal(self) -> bool:
        """True when a tqdm bar is drawn (an enabled progress on a terminal)."""
        return self._bar is not None

    def _step_of_next_line(self, done: int) -> int:
        """The count at which the next tenth of the work is complete."""
        tenth = max(1, math.ceil(self.total * EVERY_FRACTION))
        return (done // tenth + 1) * tenth

    def update(self, n: int = 1) -> None:
        """Count ``n`` more units done."""
        self.done += n
        if not self.enabled:
            return
        if self._bar is not None:
            self._bar.update(n)
            return
        now = self._clock()
        finished = self.done >= self.total
        if finished or self.done >= self._next or now - self._last_line >= EVERY_SECONDS:
            self._write_line(now)

    def line(self, now: float | None = None) -> str:
        """The plain line for the progress so far."""
        elapsed = (self._clock() if now is None else now) - self._start
        text = f"{self.label}: {self.done}/{self.total} {self.unit}s, {duration(elapsed)} elapsed"
        if 0 < self.done < self.total:
            text += f", ~{duration(elapsed / self.done * (self.total - self.done))} left"
        return text

    def _write_line(self, now: float) -> None:
        # one write: a Ctrl-C between a line and its newline would glue the next line on
        self.stream.write(self.line(now) + "\n")
        self.stream.flush()
        self._last_line = now
        self._next = self._step_of_next_line(self.done)

    def close(self) -> None:
        """Finish the bar (a terminal's); plain lines need nothing."""
        if self._bar is not None:
            self._bar.close()
            self._bar = None

    def __enter__(self) -> Progress:
        return self

    def __exit__(
        self,
        kind: type[BaseException] | None,
        value: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        self.close()


def track(
    items: Iterable[T],
    total: int,
    label: str,
    unit: str,
    *,
    enabled: bool = True,
    stream: TextIO | None = None,
) -> Iterator[T]:
    """Yield ``items`` (``total`` of them), counting each one on a :class:`Progress`."""
    with Progress(total, label, unit, enabled=enabled, stream=stream) as progress:
        for item in items:
            yield item
            progress.update()


def _is_terminal(stream: TextIO) -> bool:
    isatty = getattr(stream, "isatty", None)
    try:
        return bool(isatty()) if callable(isatty) else False
    except ValueError:  # a closed stream
        return False
