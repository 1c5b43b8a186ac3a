"""No test asserts a wall time (issue 32): a loaded or slower machine must not fail a test.
Timings are measured by the benchmark harness; a test may bound a command only as a
hang guard (a subprocess ``timeout``), may compare two measured times (a reported time
within the time measured around the call) and may bound a time from below (a time is
positive; a call that sleeps 0.03 s takes at least that), never from above by a number."""

from __future__ import annotations

import ast
from pathlib import Path

TESTS = Path(__file__).parent
CLOCKS = {"monotonic", "perf_counter", "time", "process_time", "monotonic_ns", "perf_counter_ns"}
TIMING_NAMES = {"elapsed", "seconds", "wall", "wall_s", "duration", "took", "runtime"}


def reads_a_clock_or_a_timing(node: ast.AST) -> bool:
    """Whether ``node`` calls ``time.<clock>()`` or names a timing variable."""
    for sub in ast.walk(node):
        if isinstance(sub, ast.Call) and isinstance(sub.func, ast.Attribute):
            owner = sub.func.value
            if sub.func.attr in CLOCKS and isinstance(owner, ast.Name) and owner.id == "time":
                return True
        if isinstance(sub, ast.Name) and sub.id in TIMING_NAMES:
            return True
    return False


def is_number(node: ast.AST) -> bool:
    return isinstance(node, ast.Constant) and isinstance(node.value, int | float)


def wall_time_assertions(source: str) -> list[int]:
    """Lines of ``assert`` statements bounding a clock reading or a timing from above by a
    number (``t < 5``, ``5 > t``, each link of a chained comparison on its own)."""
    lines = []
    for node in ast.walk(ast.parse(source)):
        if not isinstance(node, ast.Assert):
            continue
        for compare in (n for n in ast.walk(node.test) if isinstance(n, ast.Compare)):
            operands = [compare.left, *compare.comparators]
            for op, left, right in zip(compare.ops, operands[:-1], operands[1:], strict=True):
                above = isinstance(op, ast.Lt | ast.LtE) and is_number(right)
                below = isinstance(op, ast.Gt | ast.GtE) and is_number(left)
                timed = left if above else right if below else None
                if timed is not None and reads_a_clock_or_a_timing(timed):
                    lines.append(node.lineno)
    return lines


def test_the_rule_finds_the_assertions_it_forbids() -> None:
    forbidden = [
        "assert time.monotonic() - start < 5",
        "assert elapsed < 10, elapsed",
        "assert 0 < seconds <= 60",
        "assert 10 > elapsed",
        "assert not out.exists() and time.perf_counter() - t0 < 1.0",
    ]
    for line in forbidden:
        assert wall_time_assertions(line) == [1], line
    allowed = [
        "assert 0 < r.wall_time_s <= elapsed",  # two measured times
        "assert sum(r.wall_time_s for r in results) <= elapsed",
        "assert proc.returncode == 0",
        "assert len(lines) == 2",
        "deadline = time.monotonic() + 120",  # a hang guard's loop, not an assertion
        "assert 0.03 <= sum(r.wall_time_s for r in results) <= elapsed",  # after a sleep
        "assert np.all(seconds >= 0) and np.all(seconds <= wall)",
    ]
    for line in allowed:
        assert wall_time_assertions(line) == [], line


def test_no_test_asserts_a_wall_time() -> None:
    found = {
        path.name: lines
        for path in sorted(TESTS.glob("test_*.py"))
        if path.name != Path(__file__).name
        and (lines := wall_time_assertions(path.read_text(encoding="utf-8")))
    }
    assert found == {}
