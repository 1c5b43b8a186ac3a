"""The runs of studies: their seeds and tasks, outcomes, the run folder, and what a report
reads.

:func:`plan` lists every cell's run tasks, each seeded by :func:`run_seed` from the
study's root seed, the cell key (or :data:`PAIRED`) and the run index.

A study's folder holds ``study.json`` (which study the folder holds: its name, a hash of
its resolved definition and whether it ran ``--quick``), ``runs/<cell>/<i>.npz`` (the
traces) and ``runs/<cell>/<i>.json`` (the summary that marks a run done), and ``failed/``
with the traceback of each run that raised. :class:`RunStore` reads and writes them, each
file atomically; :class:`CellRuns` and :class:`StudyResult` are what the runner
(:mod:`rhc_toolbox.experiments.study`) hands the reports
(:mod:`~rhc_toolbox.experiments.study_report`, :mod:`~rhc_toolbox.experiments.paper_report`),
so neither report imports the runner.
"""

from __future__ import annotations

import io
import json
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from rhc_toolbox.experiments.studyfile import Cell, StudySpec
from rhc_toolbox.files import atomic_write

Traces = dict[str, npt.NDArray[np.floating[Any]]]

MARKER = "study.json"
"""The file in a study folder that names the study it holds (:meth:`RunStore.marker`)."""


@dataclass(frozen=True)
class RunTask:
    """One run to execute: a resolved scenario (plain data), its seed and whether it
    records the solvers' diagnostics."""

    cell: str
    index: int
    seed: int
    scenario: dict[str, Any]
    diagnostics: bool = False


def run_seed(root: int, cell: str, index: int) -> int:
    """The seed of run ``index`` of ``cell``: from ``SeedSequence([root, cell, index])``."""
    sequence = np.random.SeedSequence([root, int(cell, 16), index])
    return int(sequence.generate_state(1, dtype=np.uint32)[0])


PAIRED = "0"
"""The cell key that seeds every cell's runs in a ``paired`` study (:func:`run_seed`)."""


def plan(spec: StudySpec, quick: bool) -> list[tuple[Cell, list[RunTask]]]:
    """Every cell with its run tasks (seeds keyed by the cell, or in a ``paired`` study
    by nothing but the study's seed, and the run index)."""
    runs = spec.run_count(quick)
    out = []
    for cell in spec.cells(quick):
        data = cell.scenario.to_dict()
        seeding = PAIRED if spec.paired else cell.key
        tasks = [
            RunTask(cell.key, i, run_seed(spec.seed, seeding, i), data, spec.diagnostics)
            for i in range(runs)
        ]
        out.append((cell, tasks))
    return out


@dataclass(frozen=True)
class RunOutcome:
    """What a worker sends back: the summary and traces of a run, or a traceback."""

    task: RunTask
    summary: dict[str, Any] | None = None
    traces: Traces = field(default_factory=dict)
    error: str | None = None


class RunStore:
    """The folder of a study's runs: ``study.json``, ``runs/<cell>/<i>.{npz,json}``,
    ``failed/``."""

    def __init__(self, root: Path) -> None:
        self.root = root
        self.runs = root / "runs"
        self.failed = root / "failed"
        self.marker_path = root / MARKER

    def marker(self) -> dict[str, Any] | None:
        """The ``study.json`` of the folder: which study it holds, or None when the folder
        has none (or it is not a JSON object)."""
        try:
            data = json.loads(self.marker_path.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return None
        return data if isinstance(data, dict) else None

    def write_marker(self, marker: dict[str, Any]) -> None:
        """Write ``study.json`` atomically (the folder is created if need be)."""
        self.root.mkdir(parents=True, exist_ok=True)
        text = json.dumps(marker, indent=1, sort_keys=True) + "\n"
        atomic_write(self.marker_path, lambda f: f.write(text.encode()))

    def stored_cells(self) -> list[str]:
        """The cell folders below ``runs/`` that hold at least one run summary."""
        if not self.runs.is_dir():
            return []
        return sorted(
            p.name
            for p in self.runs.iterdir()
            if p.is_dir() and not p.name.startswith(".") and any(p.glob("[0-9]*.json"))
        )

    def holds_runs(self) -> bool:
        """Whether ``runs/`` holds anything (done runs, or a staging file of one)."""
        return self.runs.is_dir() and any(self.runs.iterdir())

    def _paths(self, cell: str, index: int) -> tuple[Path, Path]:
        folder = self.runs / cell
        return folder / f"{index}.json", folder / f"{index}.npz"

    def load(
        self, cell: str, index: int, seed: int, diagnostics: bool = False
    ) -> dict[str, Any] | None:
        """The summary of a done run, or None (missing, truncated, another run's, or
        without the diagnostics that ``diagnostics`` asks for)."""
        summary_path, traces_path = self._paths(cell, index)
        try:
            summary: dict[str, Any] = json.loads(summary_path.read_text(encoding="utf-8"))
            with np.load(traces_path, allow_pickle=False) as data:
                data["errors"]
        except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile):
            return None
        if summary.get("cell") != cell or summary.get("seed") != seed:
            return None
        if diagnostics and "diagnostics" not in summary:
            return None
        return summary

    def traces(self, cell: str, index: int) -> Traces:
        """The stored traces of a done run."""
        with np.load(self._paths(cell, index)[1], allow_pickle=False) as data:
            return {k: data[k] for k in data.files}

    def save(self, outcome: RunOutcome) -> None:
        """Write a finished run (traces, then the summary that marks it done) or its
        failure, each file atomically."""
        task = outcome.task
        if outcome.summary is None:
            self.failed.mkdir(parents=True, exist_ok=True)
            text = f"cell {task.cell} run {task.index} seed {task.seed}\n{outcome.error}"
            path = self.failed / f"{task.cell}-{task.index}.txt"
            atomic_write(path, lambda f: f.write(text.encode()))
            return
        summary_path, traces_path = self._paths(task.cell, task.index)
        summary_path.parent.mkdir(parents=True, exist_ok=True)
        buffer = io.BytesIO()
        arrays: dict[str, Any] = dict(outcome.traces)
        np.savez_compressed(buffer, **arrays)
        atomic_write(traces_path, lambda f: f.write(buffer.getvalue()))
        text = json.dumps(outcome.summary, indent=1, sort_keys=True) + "\n"
        atomic_write(summary_path, lambda f: f.write(text.encode()))
        (self.failed / f"{task.cell}-{task.index}.txt").unlink(missing_ok=True)

    def failure(self, cell: str, index: int) -> str | None:
        """The recorded traceback of a failed run, if any."""
        path = self.failed / f"{cell}-{index}.txt"
        return path.read_text(encoding="utf-8") if path.exists() else None


@dataclass(frozen=True)
class CellRuns:
    """The runs of one cell as stored: summaries of done runs, failures, expected count."""

    cell: Cell
    expected: int
    summaries: tuple[dict[str, Any], ...]
    indices: tuple[int, ...]
    failures: tuple[int, ...]

    @property
    def complete(self) -> bool:
        """Every expected run is done."""
        return len(self.summaries) == self.expected


@dataclass(frozen=True)
class StudyResult:
    """The cells of one study with their stored runs (from :func:`run_study`)."""

    spec: StudySpec
    root: Path
    quick: bool
    cells: tuple[CellRuns, ...]
    computed: int
    failed: int

    @property
    def store(self) -> RunStore:
        """The run store the results were read from."""
        return RunStore(self.root)
