"""``rhc-toolbox summarize`` on bad run summaries: one warning line per file, never a
traceback, and never a file in a hidden staging folder (issue 34, items 2 and 4)."""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path
from typing import Any

import pytest

from rhc_toolbox.cli import main
from rhc_toolbox.experiments.report import (
    REQUIRED_KEYS,
    SUMMARY_SCHEMA,
    find_summaries,
    summary_problem,
)

DEEP = 100_000
"""Nesting far beyond what the JSON parser can read (it raises RecursionError)."""
LONG_SEED = "7" * 5000
"""An integer beyond Python's int-string conversion limit (4300 digits)."""


@pytest.fixture(scope="module")
def real_summary() -> dict[str, Any]:
    """The ``summary.json`` content of one short real run, as a file holds it."""
    from rhc_toolbox import load_scenario, simulate

    scenario = load_scenario("paper-square", duration=0.2, **{"solver.compiled": False})
    summary = simulate(scenario, solver="pso", seed=0).summary()
    return dict(json.loads(json.dumps(summary)))


def write(path: Path, text: str) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text, encoding="utf-8")
    return path


def table_rows(out: str) -> list[list[str]]:
    """The cells of each row of the Markdown table in ``out`` (the header left out)."""
    lines = [line for line in out.splitlines() if line.startswith("| ")]
    return [[cell.strip() for cell in line.strip("|").split("|")] for line in lines[1:]]


def changed(summary: dict[str, Any], where: tuple[str, ...], value: object) -> str:
    """``summary`` as JSON text with the entry at ``where`` set to ``value``."""
    data = copy.deepcopy(summary)
    entry = data
    for key in where[:-1]:
        entry = entry[key]
    entry[where[-1]] = value
    return json.dumps(data)


def spliced(summary: dict[str, Any], key: str, literal: str) -> str:
    """``summary`` as JSON text with ``key``'s value replaced by the raw JSON ``literal``
    (for what ``json.dumps`` cannot write: 5000 digits, deep nesting)."""
    text = json.dumps({**summary, key: "@@"})
    return text.replace('"@@"', literal, 1)


WRONG: list[tuple[tuple[str, ...], object]] = [
    *[(("solver",), v) for v in (5, None, ["pso"], {})],
    *[(("seed",), v) for v in ("0", None, True, 1.5, -1, 2**64, [0], 1e308)],
    *[
        (("collisions_per_window",), v)
        for v in ("010", None, {"a": 0}, [0, "x", 0], [0, 2, 0], [1e308, 1e308], [math.nan])
    ],
    *[(("collision_events",), v) for v in ({}, None, "none", 3)],
    *[
        ((key,), v)
        for key in ("steady_error", "mean_error")
        for v in ("0.1", None, [0.1], {}, 1e308, math.inf, -math.inf, math.nan, -1.0)
    ],
    *[(("min_distance",), v) for v in ("1", [1.0], {}, 1e308, math.inf, math.nan, -0.5)],
    *[(("solve_time_ms",), v) for v in ([1.0], None, "fast", 2.0)],
    *[(("solve_time_ms", "median"), v) for v in ("1", None, [1], 1e308, math.inf, math.nan)],
    *[(("estimator",), v) for v in (5, None, ["truth"], {})],
    *[(("config_hash",), v) for v in (5, ["h"], {"h": 1})],
    *[((key,), v) for key in ("solver_options", "estimator_options") for v in ([], "x", None, 1)],
    *[(("current_rmse",), v) for v in ([], None, 0.1, "0")],
    *[(("current_rmse", "mean"), v) for v in ("0", [0.0], {}, 1e308, math.inf, math.nan)],
    *[
        ((key,), v)
        for key in ("current_speed", "position_std", "duration")
        for v in ("0.3", [0.3], {}, 1e308, math.inf, math.nan, -1.0)
    ],
    *[(("horizon",), v) for v in ("10", 10.5, [10], {}, 0, 1e308, math.inf, True)],
]
"""Entries the table reads set to a value of the wrong type or out of range."""

SPLICED: list[tuple[str, str]] = [
    ("seed", LONG_SEED),
    ("seed", "-" + LONG_SEED),
    ("collisions_per_window", f"[0, {LONG_SEED}, 0]"),
    ("solver_options", f'{{"particles": {LONG_SEED}}}'),
    ("collision_events", "[" * 200 + "]" * 200),
    ("solver_options", '{"a": ' + "[" * 500 + "]" * 500 + "}"),
    ("diagnostics", "[" * 300 + "]" * 300),
]
"""Entries whose JSON text the parser reads but that must not reach the table: a
5000-digit integer, nesting deeper than the schema allows."""

UNREADABLE: list[tuple[str, str]] = [
    ("not JSON", "this is not JSON {"),
    ("empty", ""),
    ("truncated", '{"solver": "pso", "se'),
    ("deep list", "[" * DEEP + "]" * DEEP),
    ("deep object", '{"a": ' * DEEP + "1" + "}" * DEEP),
    ("deep entry", '{"solver": "pso", "collision_events": ' + "[" * DEEP + "]" * DEEP + "}"),
    ("a list", "[1, 2, 3]"),
    ("a string", '"summary"'),
    ("a number", "3"),
    ("null", "null"),
    ("NaN", "NaN"),
    ("long integer", LONG_SEED),
]
"""Files that are not a JSON object at all: no entry to name."""


def assert_skipped_once(
    folder: Path, bad: Path, capsys: pytest.CaptureFixture[str], key: str | None
) -> str:
    """Run ``summarize`` on ``folder`` (one good summary besides ``bad``): exit 0, the
    table with the good run alone, one warning line naming ``bad`` (and ``key``)."""
    assert main(["summarize", str(folder)]) == 0
    out, err = capsys.readouterr()
    assert "Traceback" not in err and "Traceback" not in out
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"rhc-toolbox: warning: skipped {bad}: not "), lines[0]
    if key is not None:
        assert f"(wrong kind of {key}: expected " in lines[0] and ", got " in lines[0]
    rows = table_rows(out)
    assert len(rows) == 1 and rows[0][7] == "1", out
    return lines[0]


def assert_only_bad_is_an_error(folder: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """``summarize`` on a folder holding only a bad summary: exit 2, its warning, then
    one ``rhc-toolbox: error:`` line, no table."""
    assert main(["summarize", str(folder)]) == 2
    out, err = capsys.readouterr()
    assert out == "" and "Traceback" not in err
    lines = err.splitlines()
    assert len(lines) == 2, err
    assert lines[0].startswith("rhc-toolbox: warning: skipped ")
    assert lines[1].startswith("rhc-toolbox: error: paths: no run summary ")
    assert lines[1].endswith("(1 skipped)")


def test_a_real_summary_fits_the_schema(
    real_summary: dict[str, Any], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert summary_problem(real_summary) is None
    assert set(REQUIRED_KEYS) <= set(SUMMARY_SCHEMA) <= set(real_summary)
    write(tmp_path / "a" / "summary.json", json.dumps(real_summary))
    assert main(["summarize", str(tmp_path)]) == 0
    out, err = capsys.readouterr()
    assert err == "" and table_rows(out)[0][7] == "1"


@pytest.mark.parametrize(
    ("where", "value"), WRONG, ids=[f"{'.'.join(w)}={v!r}"[:60] for w, v in WRONG]
)
def test_an_entry_of_the_wrong_kind_is_skipped_naming_it(
    real_summary: dict[str, Any],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    where: tuple[str, ...],
    value: object,
) -> None:
    write(tmp_path / "good" / "summary.json", json.dumps(real_summary))
    bad = write(tmp_path / "bad" / "summary.json", changed(real_summary, where, value))
    line = assert_skipped_once(tmp_path, bad, capsys, where[0])
    assert SUMMARY_SCHEMA[where[0]].expected in line
    assert_only_bad_is_an_error(bad.parent, capsys)


@pytest.mark.parametrize(
    ("key", "literal"), SPLICED, ids=[f"{k}={v[:12]}...{len(v)}" for k, v in SPLICED]
)
def test_a_long_integer_or_deep_entry_is_skipped_naming_it(
    real_summary: dict[str, Any],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    key: str,
    literal: str,
) -> None:
    write(tmp_path / "good" / "summary.json", json.dumps(real_summary))
    bad = write(tmp_path / "bad" / "summary.json", spliced(real_summary, key, literal))
    line = assert_skipped_once(tmp_path, bad, capsys, key)
    assert LONG_SEED not in line and len(line) < 400
    assert_only_bad_is_an_error(bad.parent, capsys)


@pytest.mark.parametrize(("name", "text"), UNREADABLE, ids=[name for name, _ in UNREADABLE])
def test_a_file_that_is_no_json_object_is_skipped(
    real_summary: dict[str, Any],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    name: str,
    text: str,
) -> None:
    write(tmp_path / "good" / "summary.json", json.dumps(real_summary))
    bad = write(tmp_path / "bad" / "summary.json", text)
    line = assert_skipped_once(tmp_path, bad, capsys, None)
    assert len(line) < 400
    assert_only_bad_is_an_error(bad.parent, capsys)


def test_a_missing_entry_is_named(
    real_summary: dict[str, Any], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    write(tmp_path / "good" / "summary.json", json.dumps(real_summary))
    data = {k: v for k, v in real_summary.items() if k != "steady_error"}
    bad = write(tmp_path / "bad" / "summary.json", json.dumps(data))
    line = assert_skipped_once(tmp_path, bad, capsys, None)
    assert line.endswith(": not a run summary (missing steady_error)")


def test_a_bad_study_run_is_skipped_and_a_deep_study_json_ignored(
    real_summary: dict[str, Any], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cell = tmp_path / "study" / "runs" / ("a" * 16)
    write(cell / "0.json", json.dumps(real_summary))
    bad = write(cell / "1.json", changed(real_summary, ("seed",), "1"))
    write(tmp_path / "study" / "study.json", "[" * DEEP + "]" * DEEP)
    assert_skipped_once(tmp_path, bad, capsys, "seed")


def test_hidden_staging_folders_are_never_counted(
    real_summary: dict[str, Any], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    text = json.dumps(real_summary)
    write(tmp_path / "run" / "summary.json", text)
    staged = [
        tmp_path / "run" / ".plotrun.x" / "summary.json",
        tmp_path / ".staging-1234" / "summary.json",
        tmp_path / "run" / ".run.abc" / "deeper" / "summary.json",
        tmp_path / "study" / "runs" / ".staging" / ("a" * 16) / "0.json",
        tmp_path / "study" / ".tmp" / "runs" / ("a" * 16) / "0.json",
        tmp_path / "run" / ".summary.json",
    ]
    for path in staged:
        write(path, text)
    assert find_summaries([tmp_path]) == [tmp_path / "run" / "summary.json"]
    assert main(["summarize", str(tmp_path)]) == 0
    out, err = capsys.readouterr()
    assert err == ""
    rows = table_rows(out)
    assert len(rows) == 1 and rows[0][7] == "1", out
    # a hidden folder given itself is read: only what lies below the folders given counts
    assert find_summaries([staged[0].parent]) == [staged[0]]
