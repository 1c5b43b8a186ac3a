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
  Ctrl-C cancels what is queued, leaves only complete runs and says how many
  (:class:`~rhc_toolbox.errors.StudyInterrupted`).
- **One study per folder.** When a study starts, ``study.json`` records its name and a
  hash of its resolved definition (:func:`definition_hash`: the cells and seeds); a
  folder that holds another study, or this one with other cells or seed (a ``--quick``
  study resumed without ``--quick``, an edited study file), is refused before anything
  is written (:func:`check_folder`). A folder with runs but no ``study.json`` (from a
  version before it) is continued only when all its runs are runs of this study.
- **An unreachable scheduler** is one error after ``CONNECT_TIMEOUT_S`` seconds.

Runs are stored by cell, not by study, so a ``paper`` study that includes ``table1``
and ``fig8`` computes a cell they share once. Serial, local-parallel and dask
execution give bit-identical summaries (timings aside) and tables.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import json
import shutil
import traceback
import types
from collections.abc import Callable, Generator, Iterable, Iterator, Mapping, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from rhc_toolbox.config.parse import record_bytes
from rhc_toolbox.errors import ScenarioError, StudyInterrupted, Terminated
from rhc_toolbox.experiments.contrasts import contrast_lines
from rhc_toolbox.experiments.fairness import write_fairness_report
from rhc_toolbox.experiments.heading_repair import write_heading_repair_report
from rhc_toolbox.experiments.hull_speed import write_hull_speed_report
from rhc_toolbox.experiments.mechanism import write_mechanism_report
from rhc_toolbox.experiments.paper_report import write_paper_report
from rhc_toolbox.experiments.passes import write_passes_report
from rhc_toolbox.experiments.pool import (
    WORKERS_PER_CORE,
    max_workers,
    pool_outcomes,
    usable_cores,
)
from rhc_toolbox.experiments.readings import write_readings_report
from rhc_toolbox.experiments.runs import (
    MARKER,
    CellRuns,
    RunOutcome,
    RunStore,
    RunTask,
    StudyResult,
    Traces,
    plan,
    run_seed,
)
from rhc_toolbox.experiments.study_report import QUICK, write_study_outputs
from rhc_toolbox.experiments.studyfile import Cell, StudySpec, read_study, runs_value
from rhc_toolbox.files import atomic_write, check_writable, output_lock
from rhc_toolbox.progress import Progress
from rhc_toolbox.scenarios import scenario_from_dict

FloatArray = npt.NDArray[np.float64]

TIMING_KEYS = ("wall_time_s", "loop_time_s", "solve_time_ms", "solve_components_ms")
"""Summary entries that measure time: they differ between executions, nothing else does."""


@functools.lru_cache(maxsize=8)
def _loop(scenario_json: str, diagnostics: bool = False) -> Any:
    """One closed loop per distinct scenario (and diagnostics flag) in this worker, built
    once, reset per run."""
    from rhc_toolbox.sim.loop import ClosedLoop

    return ClosedLoop(scenario_from_dict(json.loads(scenario_json)), diagnostics=diagnostics)


DIAGNOSTIC_TRACES = {
    "close_steps": np.int16,
    "plan_slack": np.float32,
    "pair_slack": np.float32,
    "best_repaired": np.int8,
    "best_du0": np.float32,
    "best_domega0": np.float32,
    "initial_spread": np.float32,
    "initial_u0_std": np.float32,
    "initial_omega0_std": np.float32,
    "initial_close_share": np.float32,
}
"""The per-step diagnostics a study with ``diagnostics = true`` stores with each run's
traces, (K, N) each, with their stored dtypes (the summary's ``diagnostics`` entry has
the run's totals, the repair counts by depth and step among them)."""


def execute(task: RunTask) -> RunOutcome:
    """Run one task (in any worker): reuse the worker's loop for its scenario."""
    from rhc_toolbox.sim.loop import run_loop

    try:
        loop = _loop(json.dumps(task.scenario, sort_keys=True), task.diagnostics)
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
        if task.diagnostics:
            for name, dtype in DIAGNOSTIC_TRACES.items():
                traces[name] = getattr(result, name).astype(dtype)
        summary = result.summary()
        summary.update(cell=task.cell, run=task.index)
        return RunOutcome(task, summary, traces)
    except Exception:  # a failing run is recorded, the study carries on
        return RunOutcome(task, error=traceback.format_exc())


Runner = Callable[[RunTask], RunOutcome]


CONNECT_TIMEOUT_S = 5.0
"""How long :func:`run_study` tries to reach a dask scheduler before it gives up (s)."""


def connect(address: str, timeout: float = CONNECT_TIMEOUT_S) -> Any:
    """A ``distributed.Client`` connected to the scheduler at ``address``.

    Raises
    ------
    ScenarioError
        ``--scheduler``: dask.distributed is not installed, the address is malformed, or
        no scheduler answered within ``timeout`` seconds (one line, no traceback).
    """
    try:
        from distributed import Client
    except ImportError:
        raise ScenarioError(
            "--scheduler", 'needs dask.distributed: pip install -e ".[distributed]"'
        ) from None
    try:
        return Client(address, timeout=timeout)
    except (OSError, ValueError) as error:  # refused, timed out, unknown scheme, no port
        reason = (str(error).splitlines() or [type(error).__name__])[0]
        raise ScenarioError(
            "--scheduler", f"cannot reach a dask scheduler at {address}: {reason}"
        ) from None


def _dask_outcomes(tasks: list[RunTask], client: Any, runner: Runner) -> Iterator[RunOutcome]:
    from distributed import as_completed

    futures = client.map(runner, tasks, pure=False)
    for future in as_completed(futures):
        outcome: RunOutcome = future.result()
        yield outcome


def _outcomes(
    tasks: list[RunTask], workers: int, client: Any | None, runner: Runner
) -> Generator[RunOutcome, None, None]:
    if not tasks:
        return
    if client is not None:
        yield from _dask_outcomes(tasks, client, runner)
    else:
        yield from pool_outcomes(tasks, workers, runner)


def definition_hash(
    plans: Mapping[str, Sequence[tuple[Cell, list[RunTask]]]],
    seeds: Mapping[str, int],
    paired: Mapping[str, bool] | None = None,
) -> str:
    """What the runs of a study folder are, as 16 hex digits: per study that carries runs
    (the included ones of a ``paper`` study), its name, root seed, the keys of its
    cells (the quick cells in ``--quick`` mode) and, for a ``paired`` study, that it is.
    The run counts are left out, so ``--resume --runs N`` may extend a study."""
    paired = paired or {}
    data = [
        {"name": name, "seed": seeds[name], "cells": [cell.key for cell, _ in cells]}
        | ({"paired": True} if paired.get(name) else {})
        for name, cells in plans.items()
    ]
    text = json.dumps(data, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _describe(name: str, definition: str, quick: bool) -> str:
    return f"{name!r} ({'quick, ' if quick else ''}definition {definition[:8]})"


def check_folder(
    store: RunStore,
    name: str,
    definition: str,
    quick: bool,
    seeds: Mapping[str, int],
    resume: bool,
) -> None:
    """Refuse a study folder that holds runs the study must not mix with its own.

    Without ``resume`` a folder that holds a study (``study.json`` or runs) is refused.
    With it, the folder's ``study.json`` must name the same study with the same
    definition (:func:`definition_hash`). A folder with runs but no ``study.json``
    (written before it was recorded) is continued only when every stored cell is a cell
    of this study (``seeds``: cell key → the root seed of its study) and every readable
    run summary has the seed this study gives it; ``study.json`` is then written.

    Raises
    ------
    ScenarioError
        One line naming the folder, the study it holds and this one.
    """
    root, has_marker = store.root, store.marker_path.exists()
    if not has_marker and not store.holds_runs():
        return
    marker = store.marker()
    held = marker.get("name") if marker else None
    if not resume:
        what = f"study {held!r}" if isinstance(held, str) else "study runs"
        raise ScenarioError("--out", f"{root} already holds {what}; pass --resume to continue it")
    if has_marker:
        if (
            marker is None
            or not isinstance(held, str)
            or not isinstance(marker.get("definition"), str)
        ):
            raise ScenarioError(
                "--resume", f"{store.marker_path} does not name a study; use another --out"
            )
        old_quick = bool(marker.get("quick"))
        if held == name and marker["definition"] == definition:
            return
        way = "with" if old_quick else "without"
        why = (
            ""
            if held != name
            else f": it ran {way} --quick; resume it {way} --quick or"
            if old_quick != quick
            else ": the study's cells or seed changed;"
        )
        raise ScenarioError(
            "--resume",
            f"{root} holds study {_describe(held, marker['definition'], old_quick)}, not "
            f"{_describe(name, definition, quick)}{why or ';'} use another --out",
        )
    foreign = [cell for cell in store.stored_cells() if cell not in seeds]
    mode = " in --quick mode" if quick else ""
    if foreign:
        raise ScenarioError(
            "--resume",
            f"{root} holds runs without {MARKER} (an older version's) of {len(foreign)} "
            f"cell{'s' if len(foreign) > 1 else ''} not in {name!r}{mode} "
            f"(e.g. runs/{foreign[0]}); use another --out",
        )
    for cell in store.stored_cells():
        for path in sorted(store.runs.glob(f"{cell}/[0-9]*.json")):
            try:
                seed = json.loads(path.read_text(encoding="utf-8")).get("seed")
                index = int(path.stem)
            except (OSError, ValueError, AttributeError):
                continue  # unreadable: not a done run, recomputed
            if seed != run_seed(seeds[cell], cell, index):
                raise ScenarioError(
                    "--resume",
                    f"{root} holds runs without {MARKER} (an older version's) with other "
                    f"seeds than {name!r} gives them (e.g. runs/{cell}/{path.name}); "
                    "use another --out",
                )


def collect(spec: StudySpec, root: Path, quick: bool) -> tuple[CellRuns, ...]:
    """Read the stored runs of every cell of ``spec`` (done and failed)."""
    store = RunStore(root)
    cells = []
    for cell, tasks in plan(spec, quick):
        done = [(t.index, store.load(t.cell, t.index, t.seed, t.diagnostics)) for t in tasks]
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


def check_workers(workers: int | None, field: str) -> None:
    """Refuse a worker count outside 1..:func:`~rhc_toolbox.experiments.pool.max_workers`
    (``None``: the default, one per core), naming ``field`` and why it ends there."""
    limit = max_workers()
    if workers is not None and not 1 <= workers <= limit:
        cores = usable_cores()
        shown = workers if abs(workers) < 10**12 else "more"
        raise ScenarioError(
            field,
            f"must be an integer in 1..{limit}: {WORKERS_PER_CORE} processes for each of this "
            f"machine's {cores} core{'' if cores == 1 else 's'}; the runs are CPU-bound, so "
            f"more processes only share the cores and multiply the memory (got {shown})",
        )


def check_disk(root: Path, cells: Iterable[tuple[Cell, Sequence[RunTask]]]) -> None:
    """Refuse a study whose runs cannot fit on ``root``'s disk: each stored run takes at
    most its record (:func:`~rhc_toolbox.config.parse.record_bytes`; compressed on disk)
    and its summary; runs already stored count too, as a bound."""
    need = count = 0
    for cell, tasks in cells:
        scenario = cell.scenario
        per_run = record_bytes(scenario.steps, scenario.vehicles.count) + SUMMARY_BYTES
        need += per_run * len(tasks)
        count += len(tasks)
    free = shutil.disk_usage(_existing_folder(root)).free
    if need > free:
        raise ScenarioError(
            "--runs",
            f"the study's {count} runs may need up to {need / 1e9:.3g} GB, "
            f"but the disk of {root} has {free / 1e9:.3g} GB free; ask for fewer runs "
            "or another --out",
        )


def _existing_folder(path: Path) -> Path:
    """``path`` or its nearest existing ancestor."""
    while not path.exists() and path.parent != path:
        path = path.parent
    return path


SUMMARY_BYTES = 4096
"""An upper bound on one stored run's summary (about 1.6 kB measured)."""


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
    connect_timeout: float = CONNECT_TIMEOUT_S,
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
        Address of a dask.distributed scheduler to run on instead (reached within
        ``connect_timeout`` seconds, else a :class:`~rhc_toolbox.errors.ScenarioError`).
    resume
        Continue a study in ``out``: done runs are skipped, nothing is recomputed.
        Without it, a folder that already holds a study is an error; with it, a folder
        that holds another study (or this study with other cells or seed) is one
        (:func:`check_folder`).
    quick
        The study's ``[quick]`` mode (few runs, a shortened scenario).
    progress
        Progress over runs with an ETA (:class:`~rhc_toolbox.progress.Progress`: a bar
        on a terminal, plain lines otherwise).
    runner
        The function that executes one :class:`RunTask` (the default builds the loop;
        tests inject failures through it). Must be picklable for pools and dask.
    connect_timeout
        Seconds to reach the ``scheduler`` before giving up (the ``distributed.Client``
        timeout, which also bounds its reconnection attempts).

    Raises
    ------
    ScenarioError
        Bad arguments, a folder that holds another study, an unreachable scheduler;
        nothing is written then.
    StudyInterrupted
        Ctrl-C (a :class:`KeyboardInterrupt`): the finished runs are kept for ``resume``;
        it says how many.
    """
    if not isinstance(spec, StudySpec):
        spec = read_study(spec)
    if runs is not None:
        runs_value(runs, "--runs")
    check_workers(workers, "--workers")
    check_workers(spec.workers, "workers")
    root = check_writable(out, "--out", folders=("runs",))
    store = RunStore(root)
    studies = [_with_runs(s, runs, quick) if runs else s for s in _studies(spec)]
    plans = {study.name: plan(study, quick) for study in studies}
    check_disk(root, [cell_tasks for p in plans.values() for cell_tasks in p])
    seeds: dict[str, int] = {}  # cell key → the root seed of the (first) study that has it
    for study in studies:
        for cell, _ in plans[study.name]:
            seeds.setdefault(cell.key, study.seed)
    definition = definition_hash(
        plans, {s.name: s.seed for s in studies}, {s.name: s.paired for s in studies}
    )
    check_folder(store, spec.name, definition, quick, seeds, resume)
    with output_lock(root, "--out"):  # one writer per study folder
        client = connect(scheduler, connect_timeout) if scheduler else None
        try:
            return _run(
                spec, studies, plans, store, definition, workers, client, quick, progress, runner
            )
        finally:
            if client is not None:
                client.close()


def _run(
    spec: StudySpec,
    studies: list[StudySpec],
    plans: Mapping[str, list[tuple[Cell, list[RunTask]]]],
    store: RunStore,
    definition: str,
    workers: int | None,
    client: Any | None,
    quick: bool,
    progress: bool,
    runner: Runner,
) -> StudyResult:
    """Execute the pending runs of a checked study folder, then write its report."""
    root = store.root
    n_workers = workers or spec.workers or usable_cores()
    pending: dict[tuple[str, int], RunTask] = {}
    planned: set[tuple[str, int]] = set()
    serial: set[tuple[str, int]] = set()  # tasks of studies that time things (workers = 1)
    for study in studies:
        for _, tasks in plans[study.name]:
            for t in tasks:
                key = (t.cell, t.index)
                if (
                    key not in planned
                    and store.load(t.cell, t.index, t.seed, t.diagnostics) is None
                ):
                    pending[key] = t
                    if study.workers == 1 and workers is None and client is None:
                        serial.add(key)
                planned.add(key)
    clean_staging(root)
    store.write_marker(
        {
            "name": spec.name,
            "definition": definition,
            "quick": quick,
            "report": spec.report,
            "runs_per_cell": {s.name: s.run_count(quick) for s in studies},
            "cells": list(dict.fromkeys(cell.key for p in plans.values() for cell, _ in p)),
        }
    )
    parallel = [t for key, t in pending.items() if key not in serial]
    alone = [pending[key] for key in pending if key in serial]
    failed = saved = 0
    bar = Progress(len(pending), f"study {spec.name}", "run", enabled=progress)
    try:
        try:
            for batch, count in ((parallel, n_workers), (alone, 1)):
                with contextlib.closing(_outcomes(batch, count, client, runner)) as outcomes:
                    for outcome in outcomes:
                        store.save(outcome)
                        failed += outcome.summary is None
                        saved += outcome.summary is not None
                        bar.update()
        finally:
            bar.close()
        result = StudyResult(
            spec, root, quick, collect_all(studies, root, quick), len(pending), failed
        )
        write_report(result, studies, n_workers if client is None else 1, progress)
    except KeyboardInterrupt as interrupt:  # the finished runs stay for --resume
        kept = len(planned) - len(pending) + saved
        raise StudyInterrupted(str(root), kept, isinstance(interrupt, Terminated)) from None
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


ReportWriter = Callable[[StudyResult, StudySpec, Mapping[str, Any]], None]
REPORT_WRITERS: Mapping[str, ReportWriter] = types.MappingProxyType(
    {
        "fairness": write_fairness_report,
        "readings": write_readings_report,
        "heading-repair": write_heading_repair_report,
        "hull-speed": write_hull_speed_report,
    }
)
"""The reports that write ``report.md`` beside a study's tables, by ``report`` kind."""


CONTRASTED_REPORTS = frozenset({"table", "cells", "backends"})
"""The report kinds of a paired study that also write ``contrasts.md``
(:func:`write_contrasts`)."""


def write_contrasts(
    result: StudyResult, study: StudySpec, cells: Sequence[CellRuns], folder: Path
) -> None:
    """``contrasts.md``: every cell against its group's first on the paired seeds
    (:func:`~rhc_toolbox.experiments.contrasts.contrast_lines`), if any can be tested."""
    lines = contrast_lines(cells, [axis.paths for axis in study.axes])
    if not lines:
        return
    title = f"# {study.name}{QUICK if result.quick else ''}: every cell against the first"
    text = "\n".join([title, "", *lines]) + "\n"
    atomic_write(folder / "contrasts.md", lambda f: f.write(text.encode()))


def write_report(
    result: StudyResult, studies: Sequence[StudySpec], workers: int = 1, progress: bool = False
) -> None:
    """The runner chooses the report: each study's tables and figures
    (:func:`~rhc_toolbox.experiments.study_report.write_study_outputs`) and, for a
    ``paper`` study, one per included study plus ``report.md``
    (:func:`~rhc_toolbox.experiments.paper_report.write_paper_report`, which re-runs the
    best run of each method to draw its figures)."""
    root = result.root
    if result.spec.report == "mechanism":
        write_mechanism_report(result)
        return
    if result.spec.report == "passes":  # its replays run in ``workers`` processes
        write_passes_report(result, workers, progress)
        return
    if result.spec.report in REPORT_WRITERS:  # report.md beside the study's tables
        outputs = write_study_outputs(result, studies[0], root)
        REPORT_WRITERS[result.spec.report](result, studies[0], outputs)
        return
    if result.spec.report != "paper":
        outputs = write_study_outputs(result, studies[0], root)
        if studies[0].paired and result.spec.report in CONTRASTED_REPORTS:
            write_contrasts(result, studies[0], outputs["cells"], root)
        return
    outputs = {s.name: write_study_outputs(result, s, root / s.name) for s in studies}
    write_paper_report(result, outputs)
