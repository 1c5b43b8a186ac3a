"""Aggregate ``summary.json`` files of many runs into a Table 1-style comparison.

The summaries are those of single runs (``summary.json``, written by ``rhc-toolbox run``)
and those of study runs (``runs/<cell>/<i>.json`` in a study folder), found below the
folders given, in any mix; files in hidden folders below them (a writer's staging folder,
``.<name>.XXXX``) are not. A file that is not valid JSON (truncated) or not a run summary
(:data:`REQUIRED_KEYS` missing, or an entry not as :data:`SUMMARY_SCHEMA` declares) is
skipped with one :class:`~rhc_toolbox.errors.SummaryWarning` naming it and the entry; it
never aborts the table.

Runs are grouped by study cell — the ``config_hash`` of their summary (the resolved
scenario without the seed, with the backend and estimator that ran and their options
in force) — so two cells are never merged into one row, even when they share a solver.
Summaries written before cells were recorded are grouped by solver. Per cell: the
backend, estimator, current speed, position noise σ_pos and horizon, the options that
tell cells of the same backend and estimator apart, the number of runs, N_co
(corner-window collision observations, DESIGN.md §3),
N_total = windows × runs, p_ca = (1 − N_co/N_total)·100 %, mean steady and mean
errors, the mean current-estimation RMSE (``current_rmse.mean`` of each run, averaged
over the runs; empty for summaries without it), the smallest pairwise distance seen and
the median per-vehicle solve time.
"""

from __future__ import annotations

import json
import math
import re
import warnings
from collections import defaultdict
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from rhc_toolbox.config.convert import SEED_LIMIT
from rhc_toolbox.errors import SummaryWarning
from rhc_toolbox.experiments.runs import RunStore
from rhc_toolbox.experiments.stats import Rate, mean_interval
from rhc_toolbox.experiments.tables import interval
from rhc_toolbox.sim.metrics import success_rate

FloatArray = npt.NDArray[np.float64]

LARGEST = 1e15
"""The largest magnitude of a number the table reads (errors in m, times in ms, speeds,
the horizon): far beyond any run, and small enough that sums, means and the bootstrap
over any number of runs stay finite (1e308 would overflow them)."""
MAX_DEPTH = 32
"""How deeply the entries of a run summary may nest lists and objects (they nest 3 or 4
levels); deeper ones would exhaust the stack of whatever prints or compares them."""
MAX_DIGITS = 100
"""The most digits of an integer in a run summary (a seed has at most 20); longer ones
are not converted (Python refuses beyond 4300 digits)."""

Check = Callable[[object], str | None]
"""Whether an entry fits: ``None`` when it does, else what it is instead (``'abc'``)."""


@dataclass(frozen=True)
class SummaryField:
    """How one entry of a run summary that ``summarize`` reads must look.

    Attributes
    ----------
    expected
        What the entry must be, as the warning on a skipped file says it.
    check
        ``None`` when a value fits, else what the value is instead (:data:`Check`).
    required
        Whether a summary without the entry is skipped (the others may be absent).
    """

    expected: str
    check: Check
    required: bool = False


class _LongInteger:
    """An integer literal of more than :data:`MAX_DIGITS` digits, left unconverted."""

    def __init__(self, digits: int) -> None:
        self.digits = digits


def _shown(value: object) -> str:
    """A short description of a JSON value for a warning (never its full text)."""
    if isinstance(value, _LongInteger):
        return f"an integer of {value.digits} digits"
    if value is None or isinstance(value, bool):
        return json.dumps(value)
    if isinstance(value, int) and abs(value) >= 10**20:
        return f"an integer of {len(str(abs(value)))} digits"
    if isinstance(value, int | float):
        return repr(value)
    if isinstance(value, str):
        return repr(value) if len(value) <= 30 else f"{value[:27]!r}..."
    if isinstance(value, list):
        return f"a list of {len(value)} item{'' if len(value) == 1 else 's'}"
    return "an object" if isinstance(value, dict) else type(value).__name__


def _number_in(
    low: float, high: float = LARGEST, *, integer: bool = False, null: bool = False
) -> Check:
    """An integer (``integer``) or finite number in ``low..high`` (``null``: or null)."""

    def check(value: object) -> str | None:
        if value is None and null:
            return None
        if isinstance(value, bool) or not isinstance(value, int | float):
            return _shown(value)
        if integer and not isinstance(value, int):
            return _shown(value)
        return None if low <= value <= high else _shown(value)

    return check


def _string(*, null: bool = False) -> Check:
    """A string (``null``: or null)."""
    return lambda value: (
        None if isinstance(value, str) or (null and value is None) else _shown(value)
    )


def _list_of(item: Check | None = None) -> Check:
    """A list whose items each fit ``item`` (any items without it)."""

    def check(value: object) -> str | None:
        if not isinstance(value, list):
            return _shown(value)
        for i, entry in enumerate(value if item else ()):
            wrong = item(entry) if item else None
            if wrong is not None:
                return f"a list whose item {i} is {wrong}"
        return None

    return check


def _object_with(key: str | None = None, entry: Check | None = None) -> Check:
    """An object whose ``key`` fits ``entry`` (absent counts as null; any object without
    ``key``)."""

    def check(value: object) -> str | None:
        if not isinstance(value, dict):
            return _shown(value)
        wrong = entry(value.get(key)) if key is not None and entry is not None else None
        return None if wrong is None else f"an object whose {key} is {wrong}"

    return check


def _observation(value: object) -> str | None:
    """A collision observation of a corner window: 0 or 1 (not a bool)."""
    return None if not isinstance(value, bool) and value in (0, 1) else _shown(value)


_MEASURE = f"a finite number in 0..{LARGEST:g}"
SUMMARY_SCHEMA: dict[str, SummaryField] = {
    "solver": SummaryField("a string", _string(), required=True),
    "seed": SummaryField(
        "an integer in 0..2**64 - 1", _number_in(0, SEED_LIMIT - 1, integer=True), required=True
    ),
    "collisions_per_window": SummaryField(
        "a list of 0/1 observations", _list_of(_observation), required=True
    ),
    "collision_events": SummaryField("a list of events", _list_of(), required=True),
    "steady_error": SummaryField(_MEASURE, _number_in(0), required=True),
    "mean_error": SummaryField(_MEASURE, _number_in(0), required=True),
    "min_distance": SummaryField(
        f"null (no pairs) or {_MEASURE}", _number_in(0, null=True), required=True
    ),
    "solve_time_ms": SummaryField(
        f"an object whose median is {_MEASURE}",
        _object_with("median", _number_in(0)),
        required=True,
    ),
    "estimator": SummaryField("a string", _string()),
    "config_hash": SummaryField("null or a string", _string(null=True)),
    "solver_options": SummaryField("an object", _object_with()),
    "estimator_options": SummaryField("an object", _object_with()),
    "current_rmse": SummaryField(
        f"an object whose mean is null or {_MEASURE}",
        _object_with("mean", _number_in(0, null=True)),
    ),
    "current_speed": SummaryField(f"null or {_MEASURE}", _number_in(0, null=True)),
    "position_std": SummaryField(f"null or {_MEASURE}", _number_in(0, null=True)),
    "horizon": SummaryField(
        f"null or an integer in 1..{LARGEST:g}", _number_in(1, integer=True, null=True)
    ),
    "duration": SummaryField(f"null or {_MEASURE}", _number_in(0, null=True)),
}
"""The schema of a run summary (``summary.json``, a study's ``runs/<cell>/<i>.json``;
:meth:`~rhc_toolbox.sim.result.SimulationResult.summary` writes them): every entry
``summarize`` reads, with what it must be. Other entries may be anything, nested at most
:data:`MAX_DEPTH` deep with integers of at most :data:`MAX_DIGITS` digits."""

REQUIRED_KEYS = tuple(key for key, field in SUMMARY_SCHEMA.items() if field.required)
"""The entries of a run summary the table reads; a JSON file without them is skipped."""

_STUDY_RUN = re.compile(r"[0-9]+\.json")
_CELL = re.compile(r"[0-9a-f]{16}")


@dataclass(frozen=True)
class SolverRow:
    """One solver's aggregate over its runs."""

    solver: str
    estimator: str
    current_speed: float | None
    position_std: float | None
    horizon: int | None
    cell: str
    differs: str
    runs: int
    seeds: tuple[int, ...]
    n_co: int
    n_total: int
    p_ca: float
    steady_error: float
    colliding: Rate
    """Runs with a collision event, of the runs (exact interval: :meth:`Rate.interval`)."""
    steady_interval: tuple[float, float]
    """Bootstrap 95 % interval of the mean steady error (NaNs for one run)."""
    current_rmse: float | None
    mean_error: float
    min_distance: float
    collision_events: int
    median_solve_ms: float


def is_study_run(path: Path) -> bool:
    """Whether ``path`` is the summary of a study run: ``runs/<cell>/<i>.json``."""
    return (
        _STUDY_RUN.fullmatch(path.name) is not None
        and _CELL.fullmatch(path.parent.name) is not None
        and path.parent.parent.name == "runs"
    )


def find_summaries(paths: Iterable[str | Path]) -> list[Path]:
    """Run summaries given directly or found below the given folders: ``summary.json``
    files and study runs (``runs/<cell>/<i>.json``), each once. Below a folder, in path
    order, a study's runs in the order of its table (the cells as its ``study.json``
    lists them, then the run index). Below a folder, a file or folder whose name starts
    with ``.`` is never one, nor anything in it: a writer's staging (``.<name>.XXXX``,
    :func:`~rhc_toolbox.files.staged_directory`) or temporary file."""
    found: dict[Path, None] = {}
    ranks: dict[Path, dict[str, int]] = {}

    def order(p: Path) -> tuple[str, int, int, str, int]:
        if not is_study_run(p):
            return (str(p.parent), 0, 0, p.name, 0)
        root = p.parents[2]
        if root not in ranks:
            cells = (_study_marker(root) or {}).get("cells")
            listed = [c for c in cells if isinstance(c, str)] if isinstance(cells, list) else []
            ranks[root] = {c: i for i, c in enumerate(listed)}
        rank = ranks[root].get(p.parent.name, len(ranks[root]))
        return (str(root), 1, rank, p.parent.name, int(p.stem))

    for path in map(Path, paths):
        if path.is_file():
            found.setdefault(path)
            continue
        below = [
            p
            for p in path.rglob("*.json")
            if not any(part.startswith(".") for part in p.relative_to(path).parts)
            and (p.name == "summary.json" or is_study_run(p))
        ]
        for p in sorted(below, key=order):
            found.setdefault(p)
    return list(found)


def quick_studies(paths: Iterable[Path]) -> list[tuple[Path, str]]:
    """The study folders (and study names) of the study runs among ``paths`` whose
    ``study.json`` says they were run ``--quick``."""
    out: dict[Path, str] = {}
    for root in {p.parent.parent.parent for p in paths if is_study_run(p)}:
        marker = _study_marker(root)
        if marker and marker.get("quick"):
            name = marker.get("name")
            out[root] = name if isinstance(name, str) else "?"
    return sorted(out.items())


def _study_marker(root: Path) -> dict[str, Any] | None:
    """The ``study.json`` of ``root`` (:meth:`RunStore.marker`); None for one nested too
    deeply to be read, too."""
    try:
        return RunStore(root).marker()
    except RecursionError:
        return None


def summary_problem(data: object, detail: bool = False) -> str | None:
    """What keeps parsed JSON from being a run summary the table can read, or None.

    Parameters
    ----------
    data
        Parsed JSON (:func:`parse_summary`).
    detail
        Say, for each entry of the wrong kind, what :data:`SUMMARY_SCHEMA` expects and
        what it is (``wrong kind of seed: expected an integer in 0..2**64 - 1, got
        'x'``); without, only name the entries (``wrong kind of seed, steady_error``).

    Returns
    -------
    str or None
        ``a JSON list, not an object``, ``missing KEY, ...`` (:data:`REQUIRED_KEYS`),
        ``wrong kind of KEY, ...``, or None for a summary the table can read.
    """
    if not isinstance(data, dict):
        return f"a JSON {type(data).__name__}, not an object"
    missing = [k for k in REQUIRED_KEYS if k not in data]
    if missing:
        return f"missing {', '.join(missing)}"
    wrong = summary_errors(data)
    if not wrong:
        return None
    if detail:
        return "wrong kind of " + "; ".join(f"{key}: {why}" for key, why in wrong)
    return f"wrong kind of {', '.join(key for key, _ in wrong)}"


def summary_errors(data: dict[str, Any]) -> list[tuple[str, str]]:
    """The entries of a summary that are not as :data:`SUMMARY_SCHEMA` declares (those
    present), then those nested deeper than :data:`MAX_DEPTH` or holding an integer of
    more than :data:`MAX_DIGITS` digits: ``(key, "expected ..., got ...")`` each, in
    the schema's order, then the summary's."""
    wrong = []
    for key, field in SUMMARY_SCHEMA.items():
        got = field.check(data[key]) if key in data else None
        if got is not None:
            wrong.append((key, f"expected {field.expected}, got {got}"))
    named = {key for key, _ in wrong}
    for key, value in data.items():
        got = _unreadable(value)
        if got is not None and key not in named:
            wrong.append(
                (
                    key,
                    f"expected lists and objects nested at most {MAX_DEPTH} deep and integers "
                    f"of at most {MAX_DIGITS} digits, got {got}",
                )
            )
    return wrong


def _unreadable(value: object) -> str | None:
    """What in ``value`` is nested deeper than :data:`MAX_DEPTH` or an integer too long
    (:class:`_LongInteger`), or None; walked without recursion."""
    stack = [(value, 0)]
    while stack:
        entry, depth = stack.pop()
        if isinstance(entry, _LongInteger):
            return _shown(entry)
        if isinstance(entry, dict | list):
            if depth == MAX_DEPTH:
                return f"entries nested deeper than {MAX_DEPTH} levels"
            items = entry.values() if isinstance(entry, dict) else entry
            stack.extend((item, depth + 1) for item in items)
    return None


def _parse_int(text: str) -> int | _LongInteger:
    """An integer literal of JSON; one of more than :data:`MAX_DIGITS` digits is left
    unconverted (:class:`_LongInteger`), for :func:`summary_errors` to name its entry."""
    digits = len(text.lstrip("-"))
    return int(text) if digits <= MAX_DIGITS else _LongInteger(digits)


def parse_summary(text: str) -> Any:
    """The JSON value of a summary file's ``text``, its integers of more than
    :data:`MAX_DIGITS` digits left unconverted (:func:`summary_errors` names them).

    Raises
    ------
    json.JSONDecodeError
        ``text`` is not JSON (e.g. truncated).
    RecursionError
        ``text`` nests lists or objects too deeply for the parser.
    ValueError
        Any other reason ``text`` cannot be read as JSON.
    """
    return json.loads(text, parse_int=_parse_int)


def _cell_settings(summary: dict[str, Any]) -> dict[str, Any]:
    """The settings of a run that can tell two cells apart, flat."""
    flat = {f"solver.{k}": v for k, v in summary.get("solver_options", {}).items()}
    flat.update({f"estimator.{k}": v for k, v in summary.get("estimator_options", {}).items()})
    flat.update(
        {k: summary.get(k) for k in ("duration", "horizon", "current_speed", "position_std")}
    )
    return flat


def _differences(groups: dict[str, list[dict[str, Any]]]) -> dict[str, str]:
    """Per cell, the settings whose values differ among cells of the same backend and
    estimator."""
    by_solver: dict[tuple[str, str], list[str]] = defaultdict(list)
    for cell, runs in groups.items():
        by_solver[runs[0]["solver"], runs[0].get("estimator", "")].append(cell)
    out = {cell: "" for cell in groups}
    for cells in by_solver.values():
        if len(cells) < 2:
            continue
        settings = {cell: _cell_settings(groups[cell][0]) for cell in cells}
        keys = sorted({k for s in settings.values() for k in s})
        varying = [k for k in keys if len({json.dumps(s.get(k)) for s in settings.values()}) > 1]
        for cell in cells:
            shown = [k for k in varying if k not in ("current_speed", "horizon", "position_std")]
            out[cell] = ", ".join(f"{k}={settings[cell].get(k)}" for k in shown)
    return out


def aggregate(summaries: Sequence[dict[str, Any]]) -> list[SolverRow]:
    """Group run summaries by study cell and aggregate them (cells in first-seen order)."""
    groups: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for summary in summaries:
        groups[summary.get("config_hash") or f"solver:{summary['solver']}"].append(summary)
    differs = _differences(groups)
    rows = []
    for cell, runs in groups.items():
        first = runs[0]
        per_run, n_total = corner_collisions(runs)
        n_co = int(per_run.sum())
        rows.append(
            SolverRow(
                solver=first["solver"],
                estimator=first.get("estimator", ""),
                current_speed=first.get("current_speed"),
                position_std=first.get("position_std"),
                horizon=first.get("horizon"),
                cell=cell if first.get("config_hash") else "",
                differs=differs[cell],
                runs=len(runs),
                seeds=tuple(sorted(run["seed"] for run in runs)),
                n_co=n_co,
                n_total=n_total,
                p_ca=success_rate(n_co, n_total) if n_total else float("nan"),
                steady_error=float(np.mean([run["steady_error"] for run in runs])),
                colliding=Rate(sum(bool(run["collision_events"]) for run in runs), len(runs)),
                steady_interval=_steady_interval([run["steady_error"] for run in runs]),
                current_rmse=_mean_current_rmse(runs),
                mean_error=float(np.mean([run["mean_error"] for run in runs])),
                min_distance=_min_distance(runs),
                collision_events=sum(len(run["collision_events"]) for run in runs),
                median_solve_ms=float(np.median([run["solve_time_ms"]["median"] for run in runs])),
            )
        )
    return rows


def _steady_interval(values: Sequence[float]) -> tuple[float, float]:
    """:func:`~rhc_toolbox.experiments.stats.mean_interval` of the runs' steady errors;
    NaNs for fewer than two runs or a non-finite value."""
    if len(values) < 2 or not np.isfinite(values).all():
        return math.nan, math.nan
    return mean_interval(values)


def corner_collisions(summaries: Sequence[dict[str, Any]]) -> tuple[FloatArray, int]:
    """Per run, its collision observations in the corner windows, and N_total, the
    number of observations (windows × runs) of these runs (DESIGN.md §3)."""
    windows = [run["collisions_per_window"] for run in summaries]
    per_run = np.array([sum(w) for w in windows], dtype=float)
    return per_run, sum(len(w) for w in windows)


def _min_distance(runs: Sequence[dict[str, Any]]) -> float:
    """The smallest distance of any run (NaN when no run has one, e.g. one vehicle)."""
    values = [run["min_distance"] for run in runs if run["min_distance"] is not None]
    return float(min(values)) if values else math.nan


def _mean_current_rmse(runs: Sequence[dict[str, Any]]) -> float | None:
    """Mean over runs of each run's mean current RMSE; ``None`` when a run lacks it."""
    values = [run.get("current_rmse", {}).get("mean") for run in runs]
    if any(v is None for v in values):
        return None
    return float(np.mean(values))


def read_summaries(
    paths: Iterable[str | Path],
) -> tuple[list[dict[str, Any]], list[tuple[Path, str]]]:
    """Every run summary below ``paths`` (:func:`find_summaries`), and the files skipped
    with the reason, one line: not readable, not valid JSON (e.g. truncated, or nested
    too deeply), not a run summary (:func:`summary_problem`: an entry missing or not as
    :data:`SUMMARY_SCHEMA` declares, named with what it must be)."""
    summaries: list[dict[str, Any]] = []
    skipped: list[tuple[Path, str]] = []
    for path in find_summaries(paths):
        try:
            data = parse_summary(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError) as error:
            skipped.append((path, f"not readable ({error.__class__.__name__})"))
            continue
        except json.JSONDecodeError as error:
            skipped.append((path, f"not valid JSON, truncated? ({error})"))
            continue
        except RecursionError:
            skipped.append((path, "not valid JSON (lists or objects nested too deeply)"))
            continue
        except ValueError as error:
            skipped.append((path, f"not valid JSON ({error})"))
            continue
        problem = summary_problem(data, detail=True)
        if problem:
            skipped.append((path, f"not a run summary ({problem})"))
        else:
            summaries.append(data)
    return summaries, skipped


def load_summaries(paths: Iterable[str | Path]) -> list[dict[str, Any]]:
    """Every run summary below ``paths``; each file skipped (:func:`read_summaries`) is
    named in a :class:`~rhc_toolbox.errors.SummaryWarning`."""
    summaries, skipped = read_summaries(paths)
    for path, reason in skipped:
        warnings.warn(f"skipped {path}: {reason}", SummaryWarning, stacklevel=2)
    return summaries


def markdown_table(rows: Sequence[SolverRow]) -> str:
    """The aggregate as a Markdown table."""
    head = (
        "| solver | estimator | V_c (m/s) | σ_pos (m) | M | cell | differs in | runs "
        "| N_co / N_total | p_ca (%) | runs colliding [95 % CI] | steady_error [95 % CI] "
        "| current RMSE (m/s) | mean_error | min distance (m) | collision events "
        "| median solve (ms) |\n"
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
    )
    lines = [
        f"| {r.solver} | {r.estimator} | {_number(r.current_speed)} | {_number(r.position_std)} "
        f"| {_number(r.horizon)} | {r.cell[:8]} | {r.differs} | {r.runs} | {r.n_co} / {r.n_total} "
        f"| {r.p_ca:.1f} | {_colliding(r.colliding)} "
        f"| {interval(r.steady_error, *r.steady_interval)} | "
        f"{'' if r.current_rmse is None else f'{r.current_rmse:.4f}'} | {r.mean_error:.3f} | "
        f"{r.min_distance:.2f} | "
        f"{r.collision_events} | {r.median_solve_ms:.1f} |"
        for r in rows
    ]
    return "\n".join([head, *lines])


def _colliding(rate: Rate) -> str:
    """``3/10 [7, 65] %``: the runs with a collision event and the exact interval."""
    low, high = rate.interval()
    return f"{rate.k}/{rate.n} [{100 * low:.0f}, {100 * high:.0f}] %"


def _number(value: float | None) -> str:
    return "" if value is None else f"{value:g}"
