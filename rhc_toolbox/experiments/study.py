"""Monte Carlo studies: every (cell, run) of a study, in parallel, resumable.

``run_study(spec, out)`` resolves the study's cells (:mod:`rhc_toolbox.experiments.studyfile`),
gives run i of a cell the seed ``SeedSequence([study seed, cell key, i])`` — keyed by
the cell and the run index, never by execution order — and executes the runs that are
not done yet:

- **serially** in this process (``workers = 1``), on a **local process pool**
  (default: one worker per core; the runs of an included study that asks for
  ``workers = 1``, such as the timing study ``fig9``, run alone after the others), or
  on a **dask.distributed** cluster
  (``scheduler="tcp://…"``, the optional extra ``distributed``). A worker builds one
  :class:`~rhc_toolbox.sim.loop.ClosedLoop` per distinct scenario and resets it for
  every run; compiled code is shared through the on-disk cache.
- **Nothing is lost.** Workers only compute; this process writes each finished run
  atomically as ``runs/<cell>/<i>.npz`` (the traces) and then ``runs/<cell>/<i>.json``
  (its summary: the marker of a done run). A run counts as done only when both load
  and match the cell and seed, so a truncated file is recomputed. A run that raises is
  recorded under ``failed/`` with its traceback and the others carry on (the table
  marks the cell incomplete); ``resume`` skips every done run and recomputes nothing.
  Ctrl-C cancels what is queued and leaves only complete runs.

Runs are stored by cell, not by study, so a ``paper`` study that includes ``table1``
and ``fig8`` computes a cell they share once. Serial, local-parallel and dask
execution give bit-identical summaries (timings aside) and tables.
"""

from __future__ import annotations

import concurrent.futures
import functools
import json
import os
import shutil
import traceback
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from rhc_toolbox.errors import ScenarioError
from rhc_toolbox.experiments.paper_report import write_paper_report
from rhc_toolbox.experiments.runs import (
    CellRuns,
    RunOutcome,
    RunStore,
    RunTask,
    StudyResult,
    Traces,
)
from rhc_toolbox.experiments.study_report import write_study_outputs
from rhc_toolbox.experiments.studyfile import Cell, StudySpec, read_study
from rhc_toolbox.files import check_writable
from rhc_toolbox.progress import Progress
from rhc_toolbox.scenarios import scenario_from_dict

FloatArray = npt.NDArray[np.float64]

TIMING_KEYS = ("wall_time_s", "loop_time_s", "solve_time_ms", "solve_components_ms")
"""Summary entries that measure time: they differ between executions, nothing else does."""


def run_seed(root: int, cell: str, index: int) -> int:
    """The seed of run ``index`` of ``cell``: from ``SeedSequence([root, cell, index])``."""
    sequence = np.random.SeedSequence([root, int(cell, 16), index])
    return int(sequence.generate_state(1, dtype=np.uint32)[0])


@functools.lru_cache(maxsize=8)
def _loop(scenario_json: str) -> Any:
    """One closed loop per distinct scenario in this worker, built once, reset per run."""
    from rhc_toolbox.sim.loop import ClosedLoop

    return ClosedLoop(scenario_from_dict(json.loads(scenario_json)))


def execute(task: RunTask) -> RunOutcome:
    """Run one task (in any worker): reuse the worker's loop for its scenario."""
    from rhc_toolbox.sim.loop import run_loop

    try:
        loop = _loop(json.dumps(task.scenario, sort_keys=True))
        result = run_loop(loop, task.seed)
        distances = result.distances
        traces: Traces = {
            "time": result.time,
            "errors": result.errors,
            "states": result.states.astype(np.float32),
            "min_distance": distances.min(axis=1) if distances.size else np.zeros(0),
            "distances": distances.astype(np.float32),
            "current_true": result.current_true.astype(np.float32),
            "current_estimate": result.current_estimate.astype(np.float32),
        }
        summary = result.summary()
        summary.update(cell=task.cell, run=task.index)
        return RunOutcome(task, summary, traces)
    except Exception:  # a failing run is recorded, the study carries on
        return RunOutcome(task, error=traceback.format_exc())


Runner = Callable[[RunTask], RunOutcome]


def plan(spec: StudySpec, quick: bool) -> list[tuple[Cell, list[RunTask]]]:
    """Every cell with its run tasks (seeds keyed by the cell and the run index)."""
    runs = spec.run_count(quick)
    out = []
    for cell in spec.cells(quick):
        data = cell.scenario.to_dict()
        tasks = [RunTask(cell.key, i, run_seed(spec.seed, cell.key, i), data) for i in range(runs)]
        out.append((cell, tasks))
    return out


def _pool_outcomes(tasks: list[RunTask], workers: int, runner: Runner) -> Iterator[RunOutcome]:
    if workers == 1:
        yield from map(runner, tasks)
        return
    pool = concurrent.futures.ProcessPoolExecutor(max_workers=workers)
    try:
        futures = [pool.submit(runner, t) for t in tasks]
        for future in concurrent.futures.as_completed(futures):
            yield future.result()
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def _dask_outcomes(tasks: list[RunTask], scheduler: str, runner: Runner) -> Iterator[RunOutcome]:
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise ScenarioError(
            "--scheduler", 'needs dask.distributed: pip install -e ".[distributed]"'
        ) from None
    client = Client(scheduler)
    try:
        futures = client.map(runner, tasks, pure=False)
        for future in as_completed(futures):
            outcome: RunOutcome = future.result()
            yield outcome
    finally:
        client.close()


def _outcomes(
    tasks: list[RunTask], workers: int, scheduler: str | None, runner: Runner
) -> Iterator[RunOutcome]:
    if scheduler:
        return _dask_outcomes(tasks, scheduler, runner)
    return _pool_outcomes(tasks, workers, runner)


def collect(spec: StudySpec, root: Path, quick: bool) -> tuple[CellRuns, ...]:
    """Read the stored runs of every cell of ``spec`` (done and failed)."""
    store = RunStore(root)
    cells = []
    for cell, tasks in plan(spec, quick):
        done = [(t.index, store.load(t.cell, t.index, t.seed)) for t in tasks]
        cells.append(
            CellRuns(
                cell=cell,
                expected=len(tasks),
                summaries=tuple(s for _, s in done if s is not None),
                indices=tuple(i for i, s in done if s is not None),
                failures=tuple(
                    t.index for t in tasks if store.failure(t.cell, t.index) is not None
                ),
            )
        )
    return tuple(cells)


def _studies(spec: StudySpec) -> list[StudySpec]:
    """The studies that carry runs: the included ones for a paper study, else itself."""
    return [read_study(name) for name in spec.include] if spec.include else [spec]


def run_study(
    spec: StudySpec | str | Path,
    out: str | Path,
    *,
    runs: int | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    resume: bool = False,
    quick: bool = False,
    progress: bool = True,
    runner: Runner = execute,
) -> StudyResult:
    """Execute every run of a study that is not done yet, then write its report.

    Parameters
    ----------
    spec
        A :class:`~rhc_toolbox.experiments.studyfile.StudySpec`, a bundled study name or a file.
    out
        The study folder (runs, tables, figures, report); it must be a folder that can
        be created and written (checked before anything runs).
    runs
        Override the runs per cell.
    workers
        Local processes (default: the study's ``workers``, else one per core; 1 runs
        in this process).
    scheduler
        Address of a dask.distributed scheduler to run on instead.
    resume
        Continue a study in ``out``: done runs are skipped, nothing is recomputed.
        Without it, a folder that already holds runs is an error.
    quick
        The study's ``[quick]`` mode (few runs, a shortened scenario).
    progress
        Progress over runs with an ETA (:class:`~rhc_toolbox.progress.Progress`: a bar
        on a terminal, plain lines otherwise).
    runner
        The function that executes one :class:`RunTask` (the default builds the loop;
        tests inject failures through it). Must be picklable for pools and dask.
    """
    if not isinstance(spec, StudySpec):
        spec = read_study(spec)
    if runs is not None and runs < 1:
        raise ScenarioError("--runs", f"must be ≥ 1 (got {runs})")
    root = check_writable(out, "--out", folders=("runs",))
    store = RunStore(root)
    if store.runs.exists() and any(store.runs.iterdir()) and not resume:
        raise ScenarioError(
            "--out", f"{root} already holds study runs; pass --resume to continue it"
        )
    if workers is not None and workers < 1:
        raise ScenarioError("--workers", f"must be ≥ 1 (got {workers})")
    studies = [_with_runs(s, runs, quick) if runs else s for s in _studies(spec)]
    clean_staging(root)
    n_workers = workers or spec.workers or os.cpu_count() or 1
    pending: dict[tuple[str, int], RunTask] = {}
    serial: set[tuple[str, int]] = set()  # tasks of studies that time things (workers = 1)
    for study in studies:
        for _, tasks in plan(study, quick):
            for t in tasks:
                key = (t.cell, t.index)
                if key not in pending and store.load(t.cell, t.index, t.seed) is None:
                    pending[key] = t
                    if study.workers == 1 and workers is None and not scheduler:
                        serial.add((t.cell, t.index))
    parallel = [t for key, t in pending.items() if key not in serial]
    alone = [pending[key] for key in pending if key in serial]
    failed = 0
    bar = Progress(len(pending), f"study {spec.name}", "run", enabled=progress)
    try:
        for batch, count in ((parallel, n_workers), (alone, 1)):
            for outcome in _outcomes(batch, count, scheduler, runner):
                store.save(outcome)
                failed += outcome.summary is None
                bar.update()
    finally:
        bar.close()
    todo = list(pending.values())
    result = StudyResult(spec, root, quick, collect_all(studies, root, quick), len(todo), failed)
    write_report(result, studies)
    return result


def collect_all(studies: Iterable[StudySpec], root: Path, quick: bool) -> tuple[CellRuns, ...]:
    """The stored runs of every cell of several studies (each cell once, in order)."""
    seen: dict[str, CellRuns] = {}
    for study in studies:
        for cell_runs in collect(study, root, quick):
            seen.setdefault(cell_runs.cell.key, cell_runs)
    return tuple(seen.values())


def _with_runs(spec: StudySpec, runs: int, quick: bool) -> StudySpec:
    return replace(spec, quick_runs=runs) if quick else replace(spec, runs=runs)


def clean_staging(root: Path) -> None:
    """Remove temporary files an interrupted writer may have left (``.*`` in run folders)."""
    for path in (root / "runs").glob("*/.*"):
        if path.is_dir():
            shutil.rmtree(path, ignore_errors=True)
        else:
            path.unlink(missing_ok=True)


def write_report(result: StudyResult, studies: Sequence[StudySpec]) -> None:
    """The runner chooses the report: each study's tables and figures
    (:func:`~rhc_toolbox.experiments.study_report.write_study_outputs`) and, for a
    ``paper`` study, one per included study plus ``report.md``
    (:func:`~rhc_toolbox.experiments.paper_report.write_paper_report`, which re-runs the
    best run of each method to draw its figures)."""
    root = result.root
    if result.spec.report != "paper":
        write_study_outputs(result, studies[0], root)
        return
    outputs = {s.name: write_study_outputs(result, s, root / s.name) for s in studies}
    write_paper_report(result, outputs)
