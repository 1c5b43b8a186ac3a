"""Why a pass collides: a case-control audit of passes and counterfactual replays of the
collisions (issue 33, items 2 and 3; the ``passes`` study).

The mechanism study's evidence looked at collisions only: "each collision follows a plan
of the pair on d_safe". A referee asks what share of the passes that did *not* collide
followed one too. Here the unit is a **pass**: a pair of vehicles that swaps sides in a
switch window (its relative position at the window's end points against the one at its
start; windows [t_s − 5 s, t_s + 15 s) around every pattern switch t_s). **Cases**
collide there, **controls** do not. Each pass gets a reference time (a case's collision
start, a control's closest approach) and exposures measured for the *pair itself* over
two spans before it (:data:`LOOKBACKS_S`: the last 2 s, and 2–10 s before) from the
diagnostic ``pair_slack``, which is the slack of each vehicle's applied plan to that one
neighbour:

- *plan on d_safe*: a plan of either vehicle at d_safe of the other (within
  :data:`~rhc_toolbox.sim.result.ON_D_SAFE` of the repair margin: where Alg. 3 leaves a
  repaired particle);
- *plan inside d_safe*: a plan of either vehicle predicted to come closer than d_safe
  to the other;
- *repaired plan applied*: either vehicle applied a repaired particle (Alg. 3; this one
  is the vehicle's, not the pair's).

Each exposure is reported with its share among cases and among controls and the odds
ratio with its exact conditional interval and Fisher's p (Holm over the exposures;
:func:`~rhc_toolbox.experiments.stats.compare_rates`). A claim "collisions follow X"
stands only if that interval excludes 1. The passes of one run share the run and are
not independent; the intervals treat them as if they were (a cluster-level check: the
share of runs whose cases and controls differ, is left for later).

Then, for every case, the closed loop is replayed from :data:`REPLAY_BEFORE_S` before
the collision (:mod:`rhc_toolbox.sim.replay`) under each of :data:`INTERVENTIONS`,
applied to the pair's two vehicles, for :data:`REPLAY_BEFORE_S` +
:data:`REPLAY_AFTER_S`. A case is *avoided* when the pair has no collision in the
replayed span. ``none`` is the unchanged replay (it must reproduce every collision bit
for bit); ``random streams re-drawn`` changes nothing but the pair's random numbers:
the control group, since a chaotic closed loop can avoid a collision after any change.
Each intervention is compared with it over the same cases by McNemar's exact test
(Holm over the interventions). Each replay is written to ``replays/`` as it finishes,
so an interrupted report resumes.
"""

from __future__ import annotations

import functools
import json
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

from rhc_toolbox.experiments.mechanism import LEAD_S, TAIL_S
from rhc_toolbox.experiments.pool import pool_outcomes
from rhc_toolbox.experiments.runs import StudyResult, Traces
from rhc_toolbox.experiments.stats import (
    PairedRateContrast,
    Rate,
    RateContrast,
    compare_paired_rates,
    compare_rates,
    holm,
    holm_adjusted,
)
from rhc_toolbox.files import atomic_write
from rhc_toolbox.plots.passes import Share, plot_passes
from rhc_toolbox.plots.style import save_png
from rhc_toolbox.progress import Progress
from rhc_toolbox.sim.replay import Intervention, continue_run
from rhc_toolbox.sim.result import ON_D_SAFE

LOOKBACKS_S: tuple[tuple[float, float], ...] = ((0.0, 2.0), (2.0, 10.0))
"""The spans (s before a pass's reference time) over which exposures are measured: the
last 2 s, where a colliding pair's plans are already part of the collision (two
vehicles closer than d_safe plan inside it), and 2–10 s before, a precursor."""

REPLAY_BEFORE_S = 10.0
"""A case's replay starts this long (s) before its collision …"""
REPLAY_AFTER_S = 10.0
"""… and ends this long after the collision started (or at the run's end)."""

PLACEBO = "random streams re-drawn"
"""The control intervention: the pair's solver random numbers re-drawn, nothing else."""

INTERVENTIONS: Mapping[str, Mapping[str, Any]] = {
    "none": {},
    PLACEBO: {"reseed": 1},
    "repair off": {"changes": {"repair": False}},
    "SMC off": {"changes": {"smc_iterations": 0}},
    "rhpso": {"solver": "rhpso"},
}
"""The interventions of a case's replays, applied to the pair's two vehicles: label →
:class:`~rhc_toolbox.sim.replay.Intervention` fields (``vehicles`` is the pair)."""

EXPOSURES = ("plan on d_safe", "plan inside d_safe", "repaired plan applied")


@dataclass(frozen=True)
class PassAudit:
    """One pass: a pair that swapped sides in a switch window.

    Attributes
    ----------
    run, seed
        The run's index in its cell and its seed.
    pair
        The two vehicles (0-based, a < b).
    switch
        The pattern switch t_s (s) whose window the pass is in.
    case
        Whether the pair collided in the window.
    reference
        A case's collision start, a control's closest approach (s).
    exposures
        ``"<exposure> (<near>–<far> s before)"`` → exposed.
    """

    run: int
    seed: int
    pair: tuple[int, int]
    switch: float
    case: bool
    reference: float
    exposures: Mapping[str, bool]


def switch_times(scenario: Any) -> tuple[float, ...]:
    """Every pattern switch t_s of a scenario's schedule (s)."""
    return tuple(float(entry.start) for entry in scenario.formation.schedule[1:])


def exposure_names() -> list[str]:
    """The exposure columns, look-back by look-back."""
    return [
        f"{name} ({near:g}–{far:g} s before)" for near, far in LOOKBACKS_S for name in EXPOSURES
    ]


def find_passes(
    summary: Mapping[str, Any], traces: Traces, scenario: Any, run: int
) -> tuple[list[PassAudit], int]:
    """The passes of one stored run with diagnostics and ``pair_slack``, and how many
    collisions in its switch windows were not passes (the pair did not swap sides)."""
    time = np.asarray(traces["time"], dtype=np.float64)
    steps = time[:-1]  # the time each plan was applied
    states = np.asarray(traces["states"], dtype=np.float64)
    slack = np.asarray(traces["pair_slack"], dtype=np.float64)  # (K, N, N)
    repaired = np.asarray(traces["best_repaired"]) == 1
    margin = float(getattr(scenario.solver.options, "repair_margin", 1e-6))
    on = np.abs(slack - margin) < ON_D_SAFE
    inside = slack < 0
    events = summary.get("collision_events", [])
    n = states.shape[1]
    passes, not_passes = [], 0
    for t_s in switch_times(scenario):
        low, high = t_s - LEAD_S, t_s + TAIL_S
        first = int(np.searchsorted(time, low))
        last = min(int(np.searchsorted(time, high)), time.size - 1)
        if last <= first:
            continue
        for a in range(n):
            for b in range(a + 1, n):
                hits = [
                    float(e["start"])
                    for e in events
                    if tuple(e["pair"]) == (a + 1, b + 1) and low <= float(e["start"]) < high
                ]
                rel = states[first : last + 1, b, :2] - states[first : last + 1, a, :2]
                if float(rel[0] @ rel[-1]) >= 0:  # no swap: not a pass
                    not_passes += len(hits)
                    continue
                closest = first + int(np.argmin(np.hypot(rel[:, 0], rel[:, 1])))
                reference = hits[0] if hits else float(time[closest])
                exposures = {}
                for near, far in LOOKBACKS_S:
                    before = (steps >= reference - far) & (steps < reference - near)
                    pair = {
                        "plan on d_safe": on[:, a, b] | on[:, b, a],
                        "plan inside d_safe": inside[:, a, b] | inside[:, b, a],
                        "repaired plan applied": repaired[:, a] | repaired[:, b],
                    }
                    for name, flags in pair.items():
                        label = f"{name} ({near:g}–{far:g} s before)"
                        exposures[label] = bool((before & flags).any())
                passes.append(
                    PassAudit(
                        run=run,
                        seed=int(summary["seed"]),
                        pair=(a, b),
                        switch=t_s,
                        case=bool(hits),
                        reference=reference,
                        exposures=exposures,
                    )
                )
    return passes, not_passes


@dataclass(frozen=True)
class ExposureContrast:
    """One exposure among cases and controls (Fisher's test, Holm-adjusted p)."""

    exposure: str
    contrast: RateContrast

    def row(self) -> str:
        c = self.contrast
        low, high = c.odds_interval
        verdict = "excludes 1" if c.differs else "includes 1"
        return (
            f"| {self.exposure} | {c.a.describe()} | {c.b.describe()} | "
            f"{_num(c.odds_ratio)} ({_num(low)}–{_num(high)}; {verdict}) | {_p(c.p_value)} |"
        )


def case_control(passes: Sequence[PassAudit]) -> list[ExposureContrast]:
    """Every exposure's cases-against-controls contrast, Holm-adjusted over them; empty
    without both cases and controls."""
    cases = [p for p in passes if p.case]
    controls = [p for p in passes if not p.case]
    if not cases or not controls:
        return []
    raw = []
    for name in exposure_names():
        a = Rate(sum(p.exposures[name] for p in cases), len(cases))
        b = Rate(sum(p.exposures[name] for p in controls), len(controls))
        raw.append((name, compare_rates(a, b)))
    adjusted = holm_adjusted([c for _, c in raw])
    return [ExposureContrast(name, c) for (name, _), c in zip(raw, adjusted, strict=True)]


# --- counterfactual replays ------------------------------------------------------------


@dataclass(frozen=True)
class ReplayTask:
    """One case replayed under one intervention (plain data: it goes to a worker)."""

    key: str
    label: str
    scenario: Mapping[str, Any]
    seed: int
    start: int
    end: int
    pair: tuple[int, int]
    diagnostics: bool


@dataclass(frozen=True)
class ReplayOutcome:
    """Whether the case's pair still collided in the replayed span."""

    key: str
    label: str
    collided: bool
    closest_m: float
    error: str | None = None


def intervention_for(label: str, pair: tuple[int, int]) -> Intervention:
    """The :data:`INTERVENTIONS` entry ``label`` applied to ``pair``'s vehicles."""
    fields = dict(INTERVENTIONS[label])
    return Intervention(vehicles=pair, **fields)


def run_replay(task: ReplayTask) -> ReplayOutcome:
    """Replay one case (in any worker); a failing replay is an outcome with its error."""
    from rhc_toolbox.scenarios import scenario_from_dict

    try:
        scenario = scenario_from_dict(task.scenario)
        result = continue_run(
            scenario,
            task.seed,
            task.start,
            task.end,
            intervention_for(task.label, task.pair),
            diagnostics=task.diagnostics,
        )
        dt = scenario.controller.dt
        a, b = task.pair
        collided = any(
            e.pair == (a, b) and e.end >= task.start * dt for e in result.collision_events()
        )
        pair_index = result.pairs.index((a, b))
        closest = float(result.distances[task.start :, pair_index].min())
        return ReplayOutcome(task.key, task.label, collided, closest)
    except Exception as error:  # recorded, the report carries on
        return ReplayOutcome(
            task.key, task.label, True, math.nan, f"{type(error).__name__}: {error}"
        )


def case_key(cell: str, case: PassAudit) -> str:
    """A case's file-name key: cell, run, pair (1-based) and collision time."""
    a, b = case.pair
    return f"{cell}-run{case.run}-v{a + 1}v{b + 1}-t{case.reference:g}"


def replay_tasks(
    cell: str, scenario: Any, cases: Iterable[PassAudit], diagnostics: bool
) -> list[ReplayTask]:
    """Every case under every intervention."""
    dt, steps = scenario.controller.dt, scenario.steps
    data = scenario.to_dict()
    tasks = []
    for case in cases:
        start = max(0, math.floor((case.reference - REPLAY_BEFORE_S) / dt + 1e-9))
        end = min(steps, math.ceil((case.reference + REPLAY_AFTER_S) / dt - 1e-9))
        for label in INTERVENTIONS:
            tasks.append(
                ReplayTask(
                    case_key(cell, case), label, data, case.seed, start, end, case.pair, diagnostics
                )
            )
    return tasks


def _cached(path: Path) -> ReplayOutcome | None:
    try:
        data = json.loads(path.read_text())
        return ReplayOutcome(
            data["key"],
            data["label"],
            bool(data["collided"]),
            float(data["closest_m"]),
            data.get("error"),
        )
    except (OSError, ValueError, KeyError):
        return None


def _write(data: bytes, handle: BinaryIO) -> None:
    handle.write(data)


def _file(root: Path, task: ReplayTask) -> Path:
    return root / "replays" / f"{task.key}-{task.label.replace(' ', '_')}.json"


def replay_cases(
    root: Path, tasks: Sequence[ReplayTask], workers: int, progress: bool
) -> dict[tuple[str, str], ReplayOutcome]:
    """Every task's outcome: read from ``replays/`` where done, else replayed (in
    ``workers`` processes) and written there atomically as it finishes."""
    (root / "replays").mkdir(parents=True, exist_ok=True)
    done: dict[tuple[str, str], ReplayOutcome] = {}
    pending = []
    for task in tasks:
        cached = _cached(_file(root, task))
        if cached is not None and cached.error is None:
            done[(task.key, task.label)] = cached
        else:
            pending.append(task)
    bar = Progress(len(pending), "replays", "replay", enabled=progress)
    by_key = {(t.key, t.label): t for t in pending}
    try:
        for outcome in pool_outcomes(pending, workers, run_replay):
            task = by_key[(outcome.key, outcome.label)]
            data = (json.dumps(outcome.__dict__, sort_keys=True) + "\n").encode()
            atomic_write(_file(root, task), functools.partial(_write, data))
            done[(outcome.key, outcome.label)] = outcome
            bar.update()
    finally:
        bar.close()
    return done


@dataclass(frozen=True)
class InterventionResult:
    """One intervention over every case: the cases it avoided, and its contrast with the
    placebo (McNemar over the same cases; Holm-adjusted)."""

    label: str
    avoided: Rate
    against_placebo: PairedRateContrast | None
    errors: int


def judge_interventions(
    keys: Sequence[str], outcomes: Mapping[tuple[str, str], ReplayOutcome]
) -> list[InterventionResult]:
    """Each intervention's share of avoided cases, and whether it avoids more (or fewer)
    than the placebo on the same cases."""
    avoided = {
        label: [not outcomes[(key, label)].collided for key in keys] for label in INTERVENTIONS
    }
    errors = {
        label: sum(outcomes[(key, label)].error is not None for key in keys)
        for label in INTERVENTIONS
    }
    compared = [label for label in INTERVENTIONS if label not in ("none", PLACEBO)]
    raw = {label: compare_paired_rates(avoided[label], avoided[PLACEBO]) for label in compared}
    adjusted = dict(zip(compared, holm([raw[c].p_value for c in compared]), strict=True))
    out = []
    for label in INTERVENTIONS:
        contrast = raw[label].adjusted(adjusted[label]) if label in raw else None
        out.append(
            InterventionResult(label, Rate(sum(avoided[label]), len(keys)), contrast, errors[label])
        )
    return out


# --- the report ------------------------------------------------------------------------


def _p(p: float) -> str:
    return f"{p:.2g}"


def _num(x: float) -> str:
    if math.isinf(x):
        return "∞"
    return f"{x:.3g}"


def passes_report(result: StudyResult, workers: int = 1, progress: bool = False) -> list[str]:
    """The report's lines: per cell, the case-control table and the replays' table."""
    store = result.store
    lines: list[str] = []
    for cell_runs in result.cells:
        cell = cell_runs.cell
        passes: list[PassAudit] = []
        not_passes = 0
        for summary, index in zip(cell_runs.summaries, cell_runs.indices, strict=True):
            traces = store.traces(cell.key, index)
            if "pair_slack" not in traces:
                raise ValueError(
                    f"{result.root}: run {index} of {cell.key} has no pair_slack trace "
                    "(recorded before it existed): re-run the study"
                )
            found, skipped = find_passes(summary, traces, cell.scenario, index)
            passes += found
            not_passes += skipped
        cases = [p for p in passes if p.case]
        lines += [
            f"## {cell.scenario.solver.name}: {cell.title}",
            "",
            f"{len(cell_runs.summaries)} runs; {len(passes)} passes in the switch windows "
            f"({', '.join(f'{t:g} s' for t in switch_times(cell.scenario))}), of which "
            f"{len(cases)} collided (cases) and {len(passes) - len(cases)} did not "
            f"(controls); {not_passes} collision{'' if not_passes == 1 else 's'} in the "
            "windows were not passes (the pair did not swap sides) and are left out.",
            "",
        ]
        contrasts = case_control(passes)
        if contrasts:
            lines += [
                "### Case-control: what the colliding passes had that the others did not",
                "",
                "| exposure (span before the reference time) | cases exposed | controls "
                "exposed | odds ratio (95 % CI) | Fisher p (Holm) |",
                "|---|---|---|---|---|",
                *(c.row() for c in contrasts),
                "",
                *exposure_findings(contrasts),
                "",
                "In the last 2 s a colliding pair is already closer than d_safe, so its "
                "plans lie on or inside d_safe of each other and the repair acts on them: "
                "those rows describe the collision itself. The 2–10 s rows are the "
                "precursors a cause would show in.",
                "",
            ]
        else:
            lines += ["No case-control table: the cell needs both cases and controls.", ""]
        if cases:
            tasks = replay_tasks(cell.key, cell.scenario, cases, result.spec.diagnostics)
            outcomes = replay_cases(result.root, tasks, workers, progress)
            keys = list(dict.fromkeys(t.key for t in tasks))
            judged = judge_interventions(keys, outcomes)
            figure = "passes.png" if len(result.cells) == 1 else f"passes-{cell.key[:8]}.png"
            save_png(
                plot_passes(
                    {c.exposure: (_share(c.contrast.a), _share(c.contrast.b)) for c in contrasts},
                    {j.label: _share(j.avoided) for j in judged},
                ),
                result.root / figure,
            )
            lines += [
                "### Counterfactual replays: which single change avoids the collision",
                "",
                f"Each of the {len(keys)} cases replayed from {REPLAY_BEFORE_S:g} s before "
                f"its collision to {REPLAY_AFTER_S:g} s after it, the change applied to the "
                "pair's two vehicles; *avoided*: the pair did not collide in that span.",
                "",
                "| intervention | cases avoided (95 % CI) | against the placebo (McNemar, Holm) |",
                "|---|---|---|",
                *(_intervention_row(j) for j in judged),
                "",
                *intervention_findings(judged),
                "",
                f"![exposures and replays]({figure})",
                "",
            ]
    return lines


def _share(rate: Rate) -> Share:
    low, high = rate.interval()
    return rate.k, rate.n, low, high


def _intervention_row(judged: InterventionResult) -> str:
    versus = "—" if judged.against_placebo is None else judged.against_placebo.describe("case")
    failed = f" ({judged.errors} replays failed)" if judged.errors else ""
    return f"| {judged.label} | {judged.avoided.describe()}{failed} | {versus} |"


def exposure_findings(contrasts: Sequence[ExposureContrast]) -> list[str]:
    """One sentence per exposure, from its test."""
    out = []
    for c in contrasts:
        low, high = c.contrast.odds_interval
        if c.contrast.differs:
            side = "more" if c.contrast.odds_ratio > 1 else "less"
            out.append(
                f"- **{c.exposure}**: colliding passes had it {side} often than the others "
                f"(odds ratio {_num(c.contrast.odds_ratio)}, 95 % CI {_num(low)}–{_num(high)}, "
                f"Holm-adjusted p = {_p(c.contrast.p_value)})."
            )
        else:
            out.append(
                f"- **{c.exposure}**: no difference between colliding and other passes "
                f"detected ({c.contrast.a.k}/{c.contrast.a.n} vs {c.contrast.b.k}/"
                f"{c.contrast.b.n}; odds ratio 95 % CI {_num(low)}–{_num(high)} includes 1): "
                "it does not tell a collision from a pass."
            )
    return out


def intervention_findings(judged: Sequence[InterventionResult]) -> list[str]:
    """The unchanged replay's check, and which intervention avoids the largest share."""
    by = {j.label: j for j in judged}
    none = by["none"]
    out = [
        (
            f"- The unchanged replay reproduced every collision ({none.avoided.n - none.avoided.k}"
            f" of {none.avoided.n}): the replays start from the recorded state."
            if none.avoided.k == 0
            else f"- **The unchanged replay avoided {none.avoided.k} of {none.avoided.n} "
            "collisions: the replays do not reproduce the recorded runs here (another "
            "machine's recording?); the table below does not hold.**"
        )
    ]
    tested = [j for j in judged if j.against_placebo is not None]
    best = max(tested, key=lambda j: (j.avoided.k, j.label))
    low, high = best.avoided.interval()
    assert best.against_placebo is not None
    verdict = (
        "more than re-drawn random numbers alone do"
        if best.against_placebo.differs and best.against_placebo.direction > 0
        else "not detectably more than re-drawn random numbers alone do"
    )
    placebo = by[PLACEBO].avoided
    p_low, p_high = placebo.interval()
    out.append(
        f"- Re-drawn random numbers alone, with nothing else changed, avoid {placebo.k} of "
        f"{placebo.n} collisions (95 % CI {100 * p_low:.0f}–{100 * p_high:.0f} %): the "
        "share a change must beat to show it acts on the cause and not only perturbs a "
        "chaotic closed loop."
    )
    out.append(
        f"- **{best.label}** avoids the largest share: {best.avoided.k} of {best.avoided.n} "
        f"(95 % CI {100 * low:.0f}–{100 * high:.0f} %), {verdict} ({placebo.k} of "
        f"{placebo.n}; McNemar, Holm-adjusted p = {_p(best.against_placebo.p_value)})."
    )
    return out


def write_passes_report(result: StudyResult, workers: int = 1, progress: bool = False) -> None:
    """``report.md`` of a ``passes`` study, in its folder (replays in ``replays/``)."""
    quick = result.quick
    title = (
        f"# {result.spec.name} (quick): a smoke test of the report, not its findings"
        if quick
        else f"# {result.spec.name}: why a pass collides"
    )
    lines = [
        title,
        "",
        "The unit is a pass (a pair that swaps sides in a switch window); cases collide, "
        "controls do not (rhc_toolbox.experiments.passes has the definitions).",
        "",
        *passes_report(result, workers, progress),
    ]
    text = "\n".join(lines) + "\n"
    atomic_write(result.root / "report.md", lambda f: f.write(text.encode()))


__all__ = [
    "EXPOSURES",
    "INTERVENTIONS",
    "LOOKBACKS_S",
    "PLACEBO",
    "PassAudit",
    "case_control",
    "find_passes",
    "judge_interventions",
    "passes_report",
    "replay_tasks",
    "run_replay",
    "write_passes_report",
]
