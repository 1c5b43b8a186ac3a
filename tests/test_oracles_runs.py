"""Independent oracles for the study seeds, run tasks and run folder
(rhc_toolbox/experiments/runs.py), on tmp_path with hand-built tasks and specs.

The oracles are the documented contracts: a run's seed depends on the root seed, the
cell key (a hex hash) and the run index and on nothing else (so not on the order of the
cells); a paired study seeds run i of every cell alike; ``--quick`` runs ``[quick] runs``
runs; the store's files read back as written, a run is done only when its summary and
traces both load and name its own cell and seed, and failures are recorded and cleared.
"""

from __future__ import annotations

import json
import locale
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from rhc_toolbox.experiments.runs import (
    MARKER,
    PAIRED,
    CellRuns,
    RunOutcome,
    RunStore,
    RunTask,
    StudyResult,
    plan,
    run_seed,
)
from rhc_toolbox.experiments.studyfile import StudySpec, study_from_dict

STUDY: dict[str, Any] = {
    "name": "oracle",
    "base": "paper-square",
    "runs": 3,
    "seed": 11,
    "set": {"duration": 1.0},
    "axis": [{"path": "current.speed", "values": [0.2, 0.3, 0.4]}],
    "quick": {"runs": 2, "set": {"duration": 0.5}},
}


def spec(**changes: Any) -> StudySpec:
    return study_from_dict({**STUDY, **changes})


# --------------------------------------------------------------------------- seeds


def test_run_seeds_are_distinct_per_root_cell_and_index() -> None:
    """Distinct (root, cell, index) give distinct 32-bit seeds (a 3 × 3 × 4 grid of 36
    would collide with probability ~1e-7); the same triple gives the same seed."""
    seeds = {
        (root, cell, i): run_seed(root, cell, i)
        for root in (0, 7, 2020)
        for cell in ("0", "9de865594b25a7a0", "ad846982fae54e8e")
        for i in range(4)
    }
    assert len(set(seeds.values())) == len(seeds)
    assert all(0 <= s < 2**32 and isinstance(s, int) for s in seeds.values())
    assert run_seed(7, "ad846982fae54e8e", 2) == seeds[(7, "ad846982fae54e8e", 2)]


def test_the_cell_key_is_read_as_hexadecimal() -> None:
    """The cell key is a hex digest: "0a" and "a" and "A" are the same number (same
    seed), "10" is sixteen (not ten: another seed than "a"), and "g" is no hex digit."""
    assert run_seed(3, "0a", 1) == run_seed(3, "a", 1) == run_seed(3, "A", 1)
    assert run_seed(3, "10", 1) != run_seed(3, "a", 1)
    with pytest.raises(ValueError):
        run_seed(3, "g", 1)
    assert PAIRED == "0"


def test_plan_has_every_cell_with_its_runs_and_seeds() -> None:
    """3 cells × 3 runs (2 with ``--quick``, whose scenario is the quick one); run i of
    a cell has index i, the cell's key, the cell's resolved scenario as plain data and
    the seed of (11, key, i); the seeds of a non-paired study differ across cells."""
    s = spec()
    full = plan(s, False)
    assert [c.label["current.speed"] for c, _ in full] == [0.2, 0.3, 0.4]
    for cell, tasks in full:
        assert [t.index for t in tasks] == [0, 1, 2]
        assert all(t.cell == cell.key for t in tasks)
        assert all(t.scenario == cell.scenario.to_dict() for t in tasks)
        assert all(t.scenario["duration"] == 1.0 for t in tasks)
        assert [t.seed for t in tasks] == [run_seed(11, cell.key, i) for i in range(3)]
        assert not any(t.diagnostics for t in tasks)
    seeds = [t.seed for _, tasks in full for t in tasks]
    assert len(set(seeds)) == 9
    quick = plan(s, True)
    assert [len(tasks) for _, tasks in quick] == [2, 2, 2]
    assert all(t.scenario["duration"] == 0.5 for _, tasks in quick for t in tasks)


def test_paired_study_seeds_run_i_of_every_cell_alike() -> None:
    """``paired = true``: run i of every cell has the seed of (11, "0", i) — equal across
    cells, distinct across runs; the cells keep their own keys; diagnostics are passed on."""
    full = plan(spec(paired=True, diagnostics=True), False)
    per_cell = [[t.seed for t in tasks] for _, tasks in full]
    assert per_cell[0] == per_cell[1] == per_cell[2]
    assert per_cell[0] == [run_seed(11, "00", i) for i in range(3)]
    assert len(set(per_cell[0])) == 3
    assert len({tasks[0].cell for _, tasks in full}) == 3
    assert all(t.diagnostics for _, tasks in full for t in tasks)


def test_seeds_do_not_depend_on_the_order_of_the_cells() -> None:
    """Reversing the axis values lists the cells the other way round, each cell with the
    same key and seeds (keyed by the cell, not its position)."""
    forward = {c.key: [t.seed for t in ts] for c, ts in plan(spec(), False)}
    axis = [{"path": "current.speed", "values": [0.4, 0.3, 0.2]}]
    backward = plan(spec(axis=axis), False)
    assert [c.label["current.speed"] for c, _ in backward] == [0.4, 0.3, 0.2]
    assert {c.key: [t.seed for t in ts] for c, ts in backward} == forward


# --------------------------------------------------------------------------- store


def task(cell: str = "ab12", index: int = 0, seed: int = 5) -> RunTask:
    return RunTask(cell, index, seed, {"name": "hand"})


def done(t: RunTask, **summary: Any) -> RunOutcome:
    traces = {"errors": np.array([[0.5, 1.5]]), "t": np.array([0.0, 0.1])}
    return RunOutcome(t, {"cell": t.cell, "seed": t.seed, "rmse": 0.25, **summary}, traces)


def test_defaults_of_tasks_and_outcomes() -> None:
    """A task records no diagnostics unless asked; an outcome holds nothing by default."""
    t = task()
    assert t.diagnostics is False
    o = RunOutcome(t)
    assert o.summary is None and o.traces == {} and o.error is None


def test_the_marker_reads_back_and_is_none_when_missing_or_not_an_object(tmp_path: Path) -> None:
    """study.json: None while absent, written (into a folder created with its parents)
    as sorted JSON indented by one with a final newline, read back; not JSON or not an
    object is None."""
    store = RunStore(tmp_path / "a" / "b")
    assert store.marker_path == tmp_path / "a" / "b" / MARKER and MARKER == "study.json"
    assert store.marker() is None
    store.write_marker({"name": "ü", "hash": "h", "quick": False})
    assert store.marker() == {"name": "ü", "hash": "h", "quick": False}
    text = store.marker_path.read_text(encoding="utf-8")
    assert text == '{\n "hash": "h",\n "name": "\\u00fc",\n "quick": false\n}\n'
    store.write_marker({"name": "again"})  # the folder exists already
    assert store.marker() == {"name": "again"}
    store.marker_path.write_text("[1, 2]")
    assert store.marker() is None
    store.marker_path.write_text("{not json")
    assert store.marker() is None
    store.marker_path.write_bytes(b"\xff\xfe{")
    assert store.marker() is None


def test_saved_runs_read_back_and_are_done(tmp_path: Path) -> None:
    """A saved run (into a fresh folder) is done: load gives its summary, traces gives
    the arrays as written, the summary file is sorted JSON indented by one; a second run
    of the same cell goes into the existing folder."""
    store = RunStore(tmp_path / "new" / "study")
    assert store.runs == tmp_path / "new" / "study" / "runs"
    assert store.failed == tmp_path / "new" / "study" / "failed"
    assert not store.holds_runs() and store.stored_cells() == []
    store.save(done(task()))
    store.save(done(task(index=1, seed=6), note="é"))
    assert store.load("ab12", 0, 5) == {"cell": "ab12", "seed": 5, "rmse": 0.25}
    assert store.load("ab12", 1, 6) == {"cell": "ab12", "seed": 6, "rmse": 0.25, "note": "é"}
    traces = store.traces("ab12", 0)
    assert sorted(traces) == ["errors", "t"]
    np.testing.assert_array_equal(traces["errors"], [[0.5, 1.5]])
    np.testing.assert_array_equal(traces["t"], [0.0, 0.1])
    text = (store.runs / "ab12" / "0.json").read_text(encoding="utf-8")
    assert text == '{\n "cell": "ab12",\n "rmse": 0.25,\n "seed": 5\n}\n'
    assert (store.runs / "ab12" / "1.npz").is_file()
    assert store.holds_runs() and store.stored_cells() == ["ab12"]
    assert store.failure("ab12", 0) is None


def test_a_run_is_done_only_with_its_own_cell_and_seed_and_both_files(tmp_path: Path) -> None:
    """Not done: nothing stored; a summary naming another seed or another cell; a
    truncated summary; traces missing, truncated or without ``errors``; diagnostics asked
    for but absent. Done with diagnostics when the summary holds them."""
    store = RunStore(tmp_path)
    assert store.load("ab12", 0, 5) is None
    store.save(done(task()))
    assert store.load("ab12", 0, 6) is None
    assert store.load("ab12", 0, 5, diagnostics=True) is None
    assert store.load("ab12", 0, 5, diagnostics=False) is not None
    summary, traces = store.runs / "ab12" / "0.json", store.runs / "ab12" / "0.npz"
    # a summary copied into another cell's folder names its own cell
    other = store.runs / "cd34"
    other.mkdir()
    (other / "0.json").write_bytes(summary.read_bytes())
    (other / "0.npz").write_bytes(traces.read_bytes())
    assert store.load("cd34", 0, 5) is None
    good = traces.read_bytes()
    traces.write_bytes(good[:100])
    assert store.load("ab12", 0, 5) is None
    traces.write_bytes(b"")
    assert store.load("ab12", 0, 5) is None
    traces.unlink()
    assert store.load("ab12", 0, 5) is None
    np.savez(traces, t=np.zeros(2))  # no "errors" array
    assert store.load("ab12", 0, 5) is None
    traces.write_bytes(good)
    assert store.load("ab12", 0, 5) is not None
    summary.write_text(summary.read_text()[:20])
    assert store.load("ab12", 0, 5) is None
    store.save(done(task(), diagnostics={"iterations": [3]}))
    assert store.load("ab12", 0, 5, diagnostics=True)["diagnostics"] == {"iterations": [3]}  # type: ignore[index]


def test_the_store_never_unpickles(tmp_path: Path) -> None:
    """Traces are read with allow_pickle=False: a run whose ``errors`` is an object
    array (pickled by savez) is not done, and reading such traces raises."""
    store = RunStore(tmp_path)
    t = task()
    ragged = np.empty(2, dtype=object)
    ragged[0], ragged[1] = [1.0], [1.0, 2.0]
    store.save(RunOutcome(t, {"cell": t.cell, "seed": t.seed}, {"errors": ragged}))
    assert store.load("ab12", 0, 5) is None
    with pytest.raises(ValueError):
        store.traces("ab12", 0)


def test_failed_runs_are_recorded_and_cleared_by_a_later_success(tmp_path: Path) -> None:
    """A failure (into a fresh folder) writes failed/<cell>-<i>.txt with a header line
    "cell … run … seed …" and the traceback, and no summary (not done); a later success
    of that run removes its failure only."""
    store = RunStore(tmp_path / "fresh" / "s")
    store.save(RunOutcome(task(index=2, seed=9), error="Traceback\nRuntimeError: boom"))
    store.save(RunOutcome(task(index=3, seed=4), error="other"))
    path = store.failed / "ab12-2.txt"
    assert path.read_text() == "cell ab12 run 2 seed 9\nTraceback\nRuntimeError: boom"
    assert store.failure("ab12", 2) == "cell ab12 run 2 seed 9\nTraceback\nRuntimeError: boom"
    assert store.failure("ab12", 0) is None
    assert store.load("ab12", 2, 9) is None
    assert not store.holds_runs()
    store.save(done(task(index=2, seed=9)))
    assert store.failure("ab12", 2) is None and not path.exists()
    assert store.failure("ab12", 3) == "cell ab12 run 3 seed 4\nother"
    assert store.load("ab12", 2, 9) is not None


def test_stored_cells_and_holds_runs(tmp_path: Path) -> None:
    """stored_cells: the sorted cell folders with at least one ``<digits>.json``; not a
    hidden (staging) folder, a file, a folder with only traces or a non-run JSON.
    holds_runs: anything at all below runs/ (a staging file too)."""
    store = RunStore(tmp_path)
    assert not store.holds_runs()
    store.runs.mkdir()
    assert not store.holds_runs() and store.stored_cells() == []
    (store.runs / ".stage").mkdir()
    assert store.holds_runs() and store.stored_cells() == []
    for name, files in {
        "ff": ["12.json"],
        "0b": ["0.json", "0.npz"],
        "c1": ["0.npz"],
        "d2": ["notes.json"],
        ".tmp9": ["0.json"],
    }.items():
        (store.runs / name).mkdir(exist_ok=True)
        for f in files:
            (store.runs / name / f).write_text("{}")
    (store.runs / "1.json").write_text("{}")
    assert store.stored_cells() == ["0b", "ff"]


# --------------------------------------------------------------------------- results


def test_cell_runs_complete_only_with_every_expected_run(tmp_path: Path) -> None:
    """complete ⇔ as many done summaries as expected runs (2 of 3 is not; 3 of 3 is);
    a StudyResult's store is the run store of its folder."""
    cell = plan(spec(), True)[0][0]
    part = CellRuns(cell, 3, ({}, {}), (0, 2), (1,))
    full = CellRuns(cell, 3, ({}, {}, {}), (0, 1, 2), ())
    assert not part.complete and full.complete
    assert not CellRuns(cell, 1, ({}, {}), (0, 1), ()).complete
    result = StudyResult(spec(), tmp_path, True, (part, full), computed=5, failed=1)
    store = result.store
    assert isinstance(store, RunStore) and store.root == tmp_path
    assert store.runs == tmp_path / "runs"


@pytest.fixture
def ascii_locale() -> Any:
    """LC_CTYPE = "C" for the test (the locale encoding open() uses without an encoding
    becomes ASCII), restored afterwards; skipped where that cannot happen (UTF-8 mode)."""
    old = locale.setlocale(locale.LC_CTYPE)
    try:
        locale.setlocale(locale.LC_CTYPE, "C")
        encoding = locale.getpreferredencoding(False).lower().replace("-", "")
        if sys.flags.utf8_mode or encoding in ("utf8", "utf_8"):
            pytest.skip("the C locale is UTF-8 here")
        yield
    finally:
        locale.setlocale(locale.LC_CTYPE, old)


def test_the_store_reads_utf8_whatever_the_locale(tmp_path: Path, ascii_locale: Any) -> None:
    """Study files are UTF-8 (tracebacks hold "≥", a hand-edited study.json or summary
    may hold "ü"): read back under a locale whose encoding is ASCII they are the same
    text, not a decoding failure (a failure() error, a marker or run taken for absent)."""
    store = RunStore(tmp_path)
    store.save(RunOutcome(task(), error="ScenarioError: speed: must be ≥ 0 m/s"))
    store.marker_path.write_bytes('{"name": "ü"}'.encode())
    store.save(done(task(index=1)))
    summary = {"cell": "ab12", "seed": 5, "label": "ü"}
    (store.runs / "ab12" / "1.json").write_bytes(json.dumps(summary, ensure_ascii=False).encode())
    assert (
        store.failure("ab12", 0) == "cell ab12 run 0 seed 5\nScenarioError: speed: must be ≥ 0 m/s"
    )
    assert store.marker() == {"name": "ü"}
    assert store.load("ab12", 1, 5) == summary
