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
:data:`REPLAY_AFTER_S`, all from one shared prefix
(:func:`~rhc_toolbox.sim.replay.continue_branches`). A replay *avoids* the collision
when the pair has no collision in the replayed span. ``none`` is the unchanged replay
(it must reproduce every collision bit for bit); every other intervention is replayed
:data:`DRAWS` times per case with the pair's random streams re-drawn, so each case gets
a share avoided per intervention: its chance of avoiding that collision from that
state. ``random streams re-drawn`` changes nothing but the random numbers: the control
group, since a chaotic closed loop can avoid a collision after any change. Each
intervention's per-case shares are compared with the placebo's on the same cases by
Wilcoxon's signed-rank test (Holm over the interventions), with a bootstrap interval of
the mean difference. Each case's replays are written to ``replays/`` when they finish,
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
    PairedContrast,
    Rate,
    RateContrast,
    compare_paired,
    compare_rates,
    holm,
    holm_adjusted,
    mean_interval,
)
from rhc_toolbox.files import atomic_write
from rhc_toolbox.plots.passes import Share, plot_passes
from rhc_toolbox.plots.style import save_png
from rhc_toolbox.progress import Progress
from rhc_toolbox.sim.replay import BranchFailure, Intervention, continue_branches
from rhc_toolbox.sim.result import ON_D_SAFE, SimulationResult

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

DRAWS = 4
"""Replays of a case under each intervention but ``none``, draw d with the pair's solver
random streams re-drawn from d (1..DRAWS): a case's share avoided over its draws
estimates that change's chance of avoiding the collision from the recorded state, and
the placebo's the chance that perturbing the random numbers alone avoids it."""

INTERVENTIONS: Mapping[str, Mapping[str, Any]] = {
    "none": {},
    PLACEBO: {},
    "repair off": {"changes": {"repair": False}},
    "repaired particles unranked": {"changes": {"rank_repaired": False}},
    "u⁰ refitted by the repair": {"changes": {"repair_first_input": True}},
    "SMC off": {"changes": {"smc_iterations": 0}},
    "rhpso": {"solver": "rhpso"},
}
"""The interventions of a case's replays, applied to the pair's two vehicles: label →
:class:`~rhc_toolbox.sim.replay.Intervention` fields (``vehicles`` is the pair; every
label but ``none`` also re-draws the streams, once per draw)."""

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
    """One case replayed under every intervention and draw (plain data: it goes to a
    worker)."""

    key: str
    scenario: Mapping[str, Any]
    seed: int
    start: int
    end: int
    pair: tuple[int, int]
    diagnostics: bool
    draws: int = DRAWS

    def arms(self) -> list[tuple[str, int]]:
        """(label, draw) of each replay: ``none`` once (draw 0), every other label at
        draws 1..``draws``."""
        others = [label for label in INTERVENTIONS if label != "none"]
        return [("none", 0)] + [(label, d) for label in others for d in range(1, self.draws + 1)]


@dataclass(frozen=True)
class ReplayOutcome:
    """Whether the case's pair still collided in one replayed span."""

    key: str
    label: str
    draw: int
    collided: bool
    closest_m: float
    error: str | None = None


@dataclass(frozen=True)
class CaseReplays:
    """Every replay of one case, in :meth:`ReplayTask.arms` order."""

    key: str
    outcomes: tuple[ReplayOutcome, ...]


def intervention_for(label: str, pair: tuple[int, int], draw: int = 0) -> Intervention:
    """The :data:`INTERVENTIONS` entry ``label`` applied to ``pair``'s vehicles, with
    the streams re-drawn from ``draw`` (none for ``none``)."""
    fields = dict(INTERVENTIONS[label])
    reseed = None if label == "none" else draw
    return Intervention(vehicles=pair, reseed=reseed, **fields)


def _pair_outcome(
    pair: tuple[int, int], start: int, dt: float, result: SimulationResult
) -> tuple[bool, float]:
    """(the pair collided from step ``start`` on, its closest distance there)."""
    a, b = pair
    collided = any(e.pair == (a, b) and e.end >= start * dt for e in result.collision_events())
    closest = float(result.distances[start:, result.pairs.index((a, b))].min())
    return collided, closest


def run_replay(task: ReplayTask) -> CaseReplays:
    """Replay one case under every arm from one shared prefix (in any worker;
    :func:`~rhc_toolbox.sim.replay.continue_branches`); a replay that fails is an
    outcome with its error, the case's other replays carry on."""
    from rhc_toolbox.scenarios import scenario_from_dict

    arms = task.arms()
    try:
        scenario = scenario_from_dict(task.scenario)
        measure = functools.partial(_pair_outcome, task.pair, task.start, scenario.controller.dt)
        interventions = [intervention_for(label, task.pair, d) for label, d in arms]
        values = continue_branches(
            scenario, task.seed, task.start, task.end, interventions, measure,
            diagnostics=task.diagnostics,
        )  # fmt: skip
    except Exception as error:  # the prefix failed: every replay carries the error
        values = [BranchFailure(f"{type(error).__name__}: {error}")] * len(arms)
    outcomes = []
    for (label, d), value in zip(arms, values, strict=True):
        if isinstance(value, BranchFailure):
            outcomes.append(ReplayOutcome(task.key, label, d, True, math.nan, value.error))
        else:
            outcomes.append(ReplayOutcome(task.key, label, d, *value))
    return CaseReplays(task.key, tuple(outcomes))


def case_key(cell: str, case: PassAudit) -> str:
    """A case's file-name key: cell, run, pair (1-based) and collision time."""
    a, b = case.pair
    return f"{cell}-run{case.run}-v{a + 1}v{b + 1}-t{case.reference:g}"


def replay_tasks(
    cell: str, scenario: Any, cases: Iterable[PassAudit], diagnostics: bool, draws: int = DRAWS
) -> list[ReplayTask]:
    """Every case, each to be replayed under every arm."""
    dt, steps = scenario.controller.dt, scenario.steps
    data = scenario.to_dict()
    tasks = []
    for case in cases:
        start = max(0, math.floor((case.reference - REPLAY_BEFORE_S) / dt + 1e-9))
        end = min(steps, math.ceil((case.reference + REPLAY_AFTER_S) / dt - 1e-9))
        tasks.append(
            ReplayTask(
                case_key(cell, case), data, case.seed, start, end, case.pair, diagnostics, draws
            )
        )
    return tasks


def _cached(path: Path, task: ReplayTask) -> CaseReplays | None:
    """The case's replays as written, if complete for ``task``'s arms and error-free."""
    try:
        data = json.loads(path.read_text())
        outcomes = tuple(
            ReplayOutcome(
                o["key"],
                o["label"],
                int(o["draw"]),
                bool(o["collided"]),
                float(o["closest_m"]),
                o.get("error"),
            )
            for o in data["outcomes"]
        )
    except (OSError, ValueError, KeyError, TypeError):
        return None
    if [(o.label, o.draw) for o in outcomes] != task.arms() or any(o.error for o in outcomes):
        return None
    return CaseReplays(task.key, outcomes)


def _write(data: bytes, handle: BinaryIO) -> None:
    handle.write(data)


def _file(root: Path, task: ReplayTask) -> Path:
    return root / "replays" / f"{task.key}.json"


def replay_cases(
    root: Path, tasks: Sequence[ReplayTask], workers: int, progress: bool
) -> dict[tuple[str, str, int], ReplayOutcome]:
    """Every replay's outcome by (case, label, draw): read from ``replays/`` where a
    case is done, else replayed (one case per task, in ``workers`` processes) and its
    file written atomically as it finishes."""
    (root / "replays").mkdir(parents=True, exist_ok=True)
    done: dict[tuple[str, str, int], ReplayOutcome] = {}
    pending = []
    for task in tasks:
        cached = _cached(_file(root, task), task)
        if cached is None:
            pending.append(task)
        else:
            done.update({(o.key, o.label, o.draw): o for o in cached.outcomes})
    bar = Progress(len(pending), "replays", "case", enabled=progress)
    by_key = {t.key: t for t in pending}
    try:
        for case in pool_outcomes(pending, workers, run_replay):
            record = {"key": case.key, "outcomes": [o.__dict__ for o in case.outcomes]}
            data = (json.dumps(record, sort_keys=True) + "\n").encode()
            atomic_write(_file(root, by_key[case.key]), functools.partial(_write, data))
            done.update({(o.key, o.label, o.draw): o for o in case.outcomes})
            bar.update()
    finally:
        bar.close()
    return done


@dataclass(frozen=True)
class InterventionResult:
    """One intervention over every case.

    Attributes
    ----------
    label
        The :data:`INTERVENTIONS` label.
    avoided
        Replays in which the pair did not collide, of all of this label's replays.
    per_case
        Each case's share of its draws avoided, in the cases' order.
    interval
        The bootstrap 95 % interval of the mean of ``per_case`` over the cases (the
        mean is ``avoided``'s share: every case has the same draws).
    against_placebo
        Its per-case shares against the placebo's on the same cases (Wilcoxon's
        signed-rank test, Holm over the interventions); None for ``none``, the placebo
        and with fewer than two cases.
    errors
        Replays that failed (counted as collided).
    """

    label: str
    avoided: Rate
    per_case: tuple[float, ...]
    interval: tuple[float, float]
    against_placebo: PairedContrast | None
    errors: int


def judge_interventions(
    keys: Sequence[str], outcomes: Mapping[tuple[str, str, int], ReplayOutcome]
) -> list[InterventionResult]:
    """Each intervention's share of avoided replays per case, and whether it avoids
    more (or fewer) than the placebo on the same cases."""
    draws: dict[str, dict[str, list[ReplayOutcome]]] = {
        label: {key: [] for key in keys} for label in INTERVENTIONS
    }
    for (key, label, _), outcome in outcomes.items():
        if key in draws[label]:
            draws[label][key].append(outcome)
    shares = {
        label: [sum(not o.collided for o in draws[label][k]) / len(draws[label][k]) for k in keys]
        for label in INTERVENTIONS
    }
    compared = [label for label in INTERVENTIONS if label not in ("none", PLACEBO)]
    raw = (
        {label: compare_paired(shares[label], shares[PLACEBO]) for label in compared}
        if len(keys) >= 2
        else {}
    )
    adjusted = dict(zip(raw, holm([c.p_value for c in raw.values()]), strict=True))
    out = []
    for label in INTERVENTIONS:
        replays = [o for k in keys for o in draws[label][k]]
        rate = Rate(sum(not o.collided for o in replays), len(replays))
        per_case = shares[label]
        interval = mean_interval(per_case) if len(per_case) >= 2 else (per_case[0],) * 2
        contrast = raw[label].adjusted(adjusted[label]) if label in raw else None
        errors = sum(o.error is not None for o in replays)
        out.append(InterventionResult(label, rate, tuple(per_case), interval, contrast, errors))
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
            keys = [t.key for t in tasks]
            judged = judge_interventions(keys, outcomes)
            figure = "passes.png" if len(result.cells) == 1 else f"passes-{cell.key[:8]}.png"
            save_png(
                plot_passes(
                    {c.exposure: (_share(c.contrast.a), _share(c.contrast.b)) for c in contrasts},
                    {j.label: (j.avoided.k, j.avoided.n, *j.interval) for j in judged},
                ),
                result.root / figure,
            )
            lines += [
                "### Counterfactual replays: which single change avoids the collision",
                "",
                f"Each of the {len(keys)} cases replayed from {REPLAY_BEFORE_S:g} s before "
                f"its collision to {REPLAY_AFTER_S:g} s after it, the change applied to the "
                "pair's two vehicles; *avoided*: the pair did not collide in that span. "
                f"Unchanged once; every other row {DRAWS} times per case, each draw with "
                "the pair's random streams re-drawn from another number, so a case's share "
                "of its draws avoided estimates the change's chance of avoiding that "
                "collision from the recorded state. The placebo re-draws the streams and "
                "changes nothing else.",
                "",
                "| intervention | replays avoided | mean share per case (95 % CI) | against "
                "the placebo, per case (Wilcoxon, Holm) |",
                "|---|---|---|---|",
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


def _percent(x: float) -> str:
    return f"{100 * x:.0f} %"


def _against(contrast: PairedContrast) -> str:
    return contrast.describe(" points", scale=100.0, pairs="cases")


def _intervention_row(judged: InterventionResult) -> str:
    if judged.against_placebo is not None:
        versus = _against(judged.against_placebo)
    elif judged.label in ("none", PLACEBO):
        versus = "—"
    else:
        versus = "too few cases to test"
    failed = f" ({judged.errors} replays failed)" if judged.errors else ""
    low, high = judged.interval
    mean = judged.avoided.k / judged.avoided.n if judged.avoided.n else math.nan
    return (
        f"| {judged.label} | {judged.avoided.k}/{judged.avoided.n}{failed} | "
        f"{_percent(mean)} (95 % CI {_percent(low)}–{_percent(high)}) | {versus} |"
    )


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
    """The unchanged replay's check, the placebo's share, which changes differ from it,
    and which avoids the largest share."""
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
    placebo = by[PLACEBO]
    p_low, p_high = placebo.interval
    out.append(
        f"- Re-drawn random numbers alone, with nothing else changed, avoid "
        f"{_percent(placebo.avoided.k / placebo.avoided.n)} of a case's replays on average "
        f"(95 % CI {_percent(p_low)}–{_percent(p_high)}): the chance a change must beat to "
        "show it acts on the cause and not only perturbs a chaotic closed loop."
    )
    tested = [j for j in judged if j.against_placebo is not None]
    if not tested:
        out.append("- Too few cases to test a change against the placebo.")
        return out
    differ = [j for j in tested if j.against_placebo is not None and j.against_placebo.differs]
    for j in differ:
        assert j.against_placebo is not None
        side = "more" if j.against_placebo.direction > 0 else "fewer"
        out.append(
            f"- **{j.label}** avoids {side} collisions than the placebo: "
            f"{_against(j.against_placebo)}, Holm-adjusted."
        )
    if not differ:
        out.append(
            f"- No change avoids detectably more or fewer collisions than the placebo "
            f"({len(tested)} changes, Holm-adjusted; each row gives its interval)."
        )
    best = max(tested, key=lambda j: (j.avoided.k, j.label))
    assert best.against_placebo is not None
    low, high = best.interval
    verdict = (
        "more than re-drawn random numbers alone do"
        if best.against_placebo.differs and best.against_placebo.direction > 0
        else "not detectably more than re-drawn random numbers alone do"
    )
    out.append(
        f"- **{best.label}** avoids the largest share: "
        f"{_percent(best.avoided.k / best.avoided.n)} of a case's replays on average "
        f"(95 % CI {_percent(low)}–{_percent(high)}), {verdict} (Wilcoxon, Holm-adjusted "
        f"p = {_p(best.against_placebo.p_value)})."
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
    "DRAWS",
    "EXPOSURES",
    "INTERVENTIONS",
    "LOOKBACKS_S",
    "PLACEBO",
    "CaseReplays",
    "PassAudit",
    "case_control",
    "find_passes",
    "judge_interventions",
    "passes_report",
    "replay_tasks",
    "run_replay",
    "write_passes_report",
]
