"""rhc_toolbox.progress: a tqdm bar on a terminal, plain periodic lines elsewhere."""

from __future__ import annotations

import io

import pytest

from rhc_toolbox.progress import Progress, duration, track


class Clock:
    """A fake clock advanced by hand."""

    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


class Terminal(io.StringIO):
    """A stream that says it is a terminal."""

    def isatty(self) -> bool:
        return True


def test_plain_lines_every_tenth(capsys: pytest.CaptureFixture[str]) -> None:
    out, clock = io.StringIO(), Clock()
    progress = Progress(800, "run paper-square [smc-pso]", "step", stream=out, clock=clock)
    assert not progress.terminal
    for _ in range(400):
        clock.now += 0.03
        progress.update()
    lines = out.getvalue().splitlines()
    assert len(lines) == 5
    assert lines[0] == "run paper-square [smc-pso]: 80/800 steps, 2.4 s elapsed, ~22 s left"
    assert lines[-1] == "run paper-square [smc-pso]: 400/800 steps, 12 s elapsed, ~12 s left"
    for _ in range(400):
        clock.now += 0.03
        progress.update()
    progress.close()
    lines = out.getvalue().splitlines()
    assert len(lines) == 10
    assert lines[-1] == "run paper-square [smc-pso]: 800/800 steps, 24 s elapsed"
    assert "\r" not in out.getvalue()
    assert capsys.readouterr() == ("", "")  # only the given stream


def test_a_line_every_30_s_when_a_tenth_takes_longer() -> None:
    out, clock = io.StringIO(), Clock()
    progress = Progress(1000, "study table1", "run", stream=out, clock=clock)
    for _ in range(10):
        clock.now += 4.0
        progress.update()
    line = "study table1: 8/1000 runs, 32 s elapsed, ~1 h 06 min left"
    assert out.getvalue().splitlines() == [line]


def test_small_totals_and_the_last_line() -> None:
    out = io.StringIO()
    with Progress(3, "compare paper-square", "snapshot", stream=out, clock=Clock()) as progress:
        for _ in range(3):
            progress.update()
    assert [line.split(",")[0] for line in out.getvalue().splitlines()] == [
        "compare paper-square: 1/3 snapshots",
        "compare paper-square: 2/3 snapshots",
        "compare paper-square: 3/3 snapshots",
    ]


def test_disabled_writes_nothing() -> None:
    out, terminal = io.StringIO(), Terminal()
    for stream in (out, terminal):
        items = track(range(5), 5, "x", "step", enabled=False, stream=stream)
        assert list(items) == [0, 1, 2, 3, 4]
    assert out.getvalue() == terminal.getvalue() == ""


def test_a_terminal_gets_a_tqdm_bar() -> None:
    terminal = Terminal()
    with Progress(4, "run paper-square [pso]", "step", stream=terminal) as progress:
        assert progress.terminal
        for _ in range(4):
            progress.update()
    text = terminal.getvalue()
    assert "\r" in text and "run paper-square [pso]" in text and "4/4" in text


def test_track_counts_each_item_after_its_work() -> None:
    out, seen = io.StringIO(), []
    for item in track("abcd", 4, "letters", "letter", stream=out):
        seen.append((item, out.getvalue().count("\n")))
    assert seen == [("a", 0), ("b", 1), ("c", 2), ("d", 3)]
    assert out.getvalue().splitlines()[-1].startswith("letters: 4/4 letters, ")


@pytest.mark.parametrize(
    ("seconds", "text"),
    [
        (-0.2, "0.0 s"),
        (0.42, "0.4 s"),
        (9.94, "9.9 s"),
        (9.96, "10 s"),
        (59.4, "59 s"),
        (185.0, "3 min 05 s"),
        (7380.0, "2 h 03 min"),
    ],
)
def test_duration(seconds: float, text: str) -> None:
    assert duration(seconds) == text
