"""Counterfactual replays: a recorded run continued from one of its instants, with one
thing changed (issue 33).

A replay restarts the closed loop at time T of a recorded run with everything that
determines its future: the true poses and hull velocities, the current process, the
broadcasts and the links' queues, the estimators' states, every vehicle's plan and warm
start, what a backend keeps between solves (IPOPT's multipliers, a QP solver's working
set) and every random stream at its position. It gets them by re-running the recorded
run's first T seconds from its scenario and seed in the same loop: the closed loop is
deterministic on one machine (same seed → the same bits), so the loop at T *is* the
recorded one, however much hidden state its parts keep, and no part needs a way to
save and restore itself. (A recording made on another CPU is another matter: see
:mod:`rhc_toolbox.control.machine`.)

At T the :class:`Intervention`, if any, is applied: another backend or other
``[solver]`` options for all vehicles or some; the loop then continues for the chosen
time. Without an intervention the replay reproduces the recorded run's remainder bit
for bit (:attr:`Replay.identical`; tested for every backend). Solve times, which are
measured, are never compared. :func:`continue_branches` continues one instant under
several interventions from a single run of the prefix, each in a forked copy of the
process (docs/design.md says why).

Examples
--------
>>> recorded = simulate("paper-square", solver="smc-pso", diagnostics=True)  # doctest: +SKIP
>>> off = replay(recorded, at=20.0, duration=10.0,
...              intervention=Intervention(changes={"repair": False}))  # doctest: +SKIP
>>> off.result.collision_events()  # doctest: +SKIP
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import math
import os
import pickle
import signal
import time as wall_clock
import types
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from rhc_toolbox import solvers as solver_registry
from rhc_toolbox.config.convert import seed_value
from rhc_toolbox.config.scenario import Scenario, SolverConfig
from rhc_toolbox.errors import ScenarioError
from rhc_toolbox.progress import Progress
from rhc_toolbox.scenarios import scenario_from_dict
from rhc_toolbox.sim.loop import ClosedLoop, Recorder
from rhc_toolbox.sim.quantities import quantities
from rhc_toolbox.sim.result import SimulationResult

T = TypeVar("T")

MEASURED = frozenset({"solve_times"})
"""Quantities that are measured, not computed: never compared between a replay and its
recording."""

_TOLERANCE = 1e-9
"""Relative slack for "a multiple of δt" (the times a user types are decimal)."""


@dataclass(frozen=True)
class Intervention:
    """The one change a replay makes at its instant (the default: none).

    Attributes
    ----------
    solver
        The backend the changed vehicles solve with from T on (default: the run's).
    changes
        ``[solver]`` options to change for them, by option name (``{"repair": False}``,
        ``{"kernel_sigma": 0.2}``): validated against the backend's options like a
        scenario file's.
    vehicles
        The vehicles the change applies to (default: every vehicle).
    reseed
        Re-draw the changed vehicles' solver random streams at T from this number (the
        backend and its options unchanged): a perturbation that is no mechanism, the
        control group of an intervention (a chaotic closed loop may avoid a collision
        after any change).
    """

    solver: str | None = None
    changes: Mapping[str, Any] = field(default_factory=lambda: types.MappingProxyType({}))
    vehicles: tuple[int, ...] | None = None
    reseed: int | None = None

    @property
    def is_none(self) -> bool:
        """True when nothing is changed: the replay is the recorded run's continuation."""
        return self.solver is None and not self.changes and self.reseed is None

    def describe(self) -> str:
        """One line: ``"none"``, or e.g. ``"solver pso, repair=False (vehicle 2)"``
        (vehicles numbered from 1 here, as the reports number them)."""
        if self.is_none:
            return "none"
        parts = (
            ([f"solver {self.solver}"] if self.solver else [])
            + [f"{key}={value!r}" for key, value in sorted(self.changes.items())]
            + ([f"random streams re-drawn ({self.reseed})"] if self.reseed is not None else [])
        )
        numbers = [str(v + 1) for v in self.vehicles or ()]  # 1-based, as reports number them
        plural = "s" if len(numbers) > 1 else ""
        who = f" (vehicle{plural} {', '.join(numbers)})" if numbers else ""
        return ", ".join(parts) + who


@dataclass(frozen=True)
class Replay:
    """A recorded run and its replay from step :attr:`start` to step :attr:`end`.

    Attributes
    ----------
    recorded
        The recorded run.
    result
        The replayed run over [0, end·δt]: steps before :attr:`start` re-run unchanged,
        the rest under :attr:`intervention`.
    start, end
        The first replayed control step (T/δt) and the step after the last one.
    intervention
        What was changed at T.
    """

    recorded: SimulationResult
    result: SimulationResult
    start: int
    end: int
    intervention: Intervention

    def differences(self) -> dict[str, int]:
        """Per compared quantity, how many of its values over the replay's steps differ
        from the recording (NaN equal to NaN; samples from the state at ``start`` on)."""
        out: dict[str, int] = {}
        for q in quantities():
            if q.name in MEASURED or (q.diagnostic and not self.result.diagnostics):
                continue
            first, last = self.start, self.end + q.sample
            mine = getattr(self.result, q.name)[first:last]
            theirs = getattr(self.recorded, q.name)[first:last]
            if mine.dtype.kind == "f":
                same = (mine == theirs) | (np.isnan(mine) & np.isnan(theirs))
            else:
                same = mine == theirs
            out[q.name] = int(same.size - np.count_nonzero(same))
        return out

    @property
    def identical(self) -> bool:
        """True when every compared quantity equals the recording bit for bit."""
        return not any(self.differences().values())


def _step_of(value: float, dt: float, field_name: str, low: float, high: float) -> int:
    """``value`` (s) as a whole number of control steps, in ``low <= value < high`` for
    ``at`` and ``low < value <= high`` otherwise, or a one-line error naming
    ``field_name``."""
    inside = low <= value < high if field_name == "at" else low < value <= high
    if not (math.isfinite(value) and inside):
        span = f"[{low:g}, {high:g})" if field_name == "at" else f"({low:g}, {high:g}]"
        raise ScenarioError(field_name, f"must be in {span} s (got {value!r})")
    steps = round(value / dt)
    if abs(steps * dt - value) > _TOLERANCE * max(1.0, abs(value)):
        raise ScenarioError(
            field_name, f"must be a multiple of the control step δt = {dt:g} s (got {value!r})"
        )
    return steps


def changed_solver(scenario: Scenario, intervention: Intervention) -> SolverConfig:
    """The ``[solver]`` table the changed vehicles use: the run's, with the
    intervention's backend and options, validated as a scenario file's would be.

    Raises
    ------
    ScenarioError
        Naming the offending ``solver.*`` field.
    """
    data = scenario.to_dict()
    table = dict(data["solver"])
    if intervention.solver is not None:
        if intervention.solver not in solver_registry.available():
            known = ", ".join(solver_registry.available())
            raise ScenarioError(
                "solver", f"unknown backend {intervention.solver!r} (known: {known})"
            )
        table["name"] = intervention.solver
    table.update(intervention.changes)
    data["solver"] = table
    solver = scenario_from_dict(data).solver
    return solver.named(solver.name)


def check_replay(
    recorded: SimulationResult, at: float, duration: float | None, intervention: Intervention
) -> tuple[int, int, SolverConfig | None]:
    """Validate a replay before anything is built: (first step, end step, the changed
    vehicles' ``[solver]`` table or ``None``).

    Raises
    ------
    ScenarioError
        ``at``: outside [0, D) or not a multiple of δt; ``for``: not in (0, D − at];
        ``vehicle``: not a vehicle of the run; ``reseed``: not an integer in 0..2**64 - 1;
        ``solver``/``solver.*``: an unknown
        backend or an invalid option; ``run``: the run was made with a custom backend or
        estimator (a replay rebuilds them by name).
    """
    scenario = recorded.scenario
    dt, total = scenario.controller.dt, scenario.steps * scenario.controller.dt
    if recorded.solver != scenario.solver.name or recorded.estimator != scenario.estimator.name:
        raise ScenarioError(
            "run",
            f"was made with a custom backend or estimator ({recorded.solver}, "
            f"{recorded.estimator}); a replay rebuilds them from the scenario by name",
        )
    start = _step_of(at, dt, "at", 0.0, total)
    rest = (scenario.steps - start) * dt
    length = _step_of(rest if duration is None else duration, dt, "for", 0.0, rest)
    n = scenario.vehicles.count
    if intervention.vehicles is not None:
        bad = sorted(set(v for v in intervention.vehicles if not 0 <= v < n))
        if bad or not intervention.vehicles:
            raise ScenarioError(
                "vehicle",
                f"must be vehicles 0..{n - 1} of the run (got {list(intervention.vehicles)})",
            )
    reseed = intervention.reseed
    if reseed is not None:
        seed_value(reseed, "reseed")
    changes = intervention.solver is not None or intervention.changes
    solver = changed_solver(scenario, intervention) if changes else None
    return start, start + length, solver


def continue_run(
    scenario: Scenario,
    seed: int,
    start: int,
    end: int,
    intervention: Intervention,
    *,
    diagnostics: bool = False,
    progress: bool = False,
) -> SimulationResult:
    """Run ``scenario`` with ``seed`` for steps 0..``end`` − 1, ``intervention``
    applied before step ``start``: the replay itself, for callers that hold a run's
    scenario and seed rather than its recording (a study's runs). Validate first with
    :func:`check_replay` (or :func:`changed_solver`)."""
    solver = None
    if intervention.solver is not None or intervention.changes:
        solver = changed_solver(scenario, intervention)
    clock = wall_clock.perf_counter()
    label = f"replay {scenario.name} [{scenario.solver.name}]"
    with Progress(end, label, "step", enabled=progress) as bar:
        loop, recorder = _loop_at(scenario, seed, start, end, diagnostics, bar.update)
        return _finish(loop, recorder, start, end, intervention, solver, clock, bar.update)


def _loop_at(
    scenario: Scenario,
    seed: int,
    start: int,
    end: int,
    diagnostics: bool,
    on_step: Callable[[], object] | None = None,
) -> tuple[ClosedLoop, Recorder]:
    """The closed loop of ``scenario`` with ``seed`` after its first ``start`` steps,
    recording (for ``end`` steps in all; ``on_step`` called after each)."""
    loop = ClosedLoop(scenario, diagnostics=diagnostics)
    loop.reset(seed)
    recorder = Recorder(loop, steps=end)
    for _ in range(start):
        recorder.record(loop.step())
        if on_step is not None:
            on_step()
    return loop, recorder


def _finish(
    loop: ClosedLoop,
    recorder: Recorder,
    start: int,
    end: int,
    intervention: Intervention,
    solver: SolverConfig | None,
    clock: float,
    on_step: Callable[[], object] | None = None,
) -> SimulationResult:
    """Apply ``intervention`` (its ``[solver]`` table ``solver``) and run steps
    ``start``..``end`` − 1 (calling ``on_step`` after each)."""
    vehicles = range(loop.n_vehicles) if intervention.vehicles is None else intervention.vehicles
    if solver is not None:
        loop.fleet.change_backend(solver, vehicles)
    if intervention.reseed is not None:
        loop.fleet.redraw_streams(vehicles, intervention.reseed)
    for _ in range(start, end):
        recorder.record(loop.step())
        if on_step is not None:
            on_step()
    elapsed = wall_clock.perf_counter() - clock
    return dataclasses.replace(recorder.result(elapsed), loop_time_s=elapsed)


@dataclass(frozen=True)
class BranchFailure:
    """A branch of :func:`continue_branches` that raised or died: its error, one line."""

    error: str


def _in_child(work: Callable[[], T]) -> T | BranchFailure:
    """``work()`` in a forked copy of this process (its state is the parent's at the
    fork and is thrown away after): the value, pickled back, or what went wrong."""
    read, write = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: never returns into the caller's code
        os.close(read)
        try:
            payload = pickle.dumps((True, work()))
        except BaseException as error:  # reported to the parent
            payload = pickle.dumps((False, f"{type(error).__name__}: {error}"))
        try:
            with os.fdopen(write, "wb") as pipe:
                pipe.write(payload)
        finally:
            os._exit(0)
    os.close(write)
    reaped = False
    try:
        with os.fdopen(read, "rb") as pipe:
            data = pipe.read()
        _, status = os.waitpid(pid, 0)
        reaped = True
    finally:
        if not reaped:  # interrupted: do not leave the child running
            with contextlib.suppress(OSError):
                os.kill(pid, signal.SIGKILL)
                os.waitpid(pid, 0)
    if not data:
        return BranchFailure(f"the branch died (wait status {status})")
    ok, value = pickle.loads(data)
    return value if ok else BranchFailure(str(value))


def continue_branches(
    scenario: Scenario,
    seed: int,
    start: int,
    end: int,
    interventions: Sequence[Intervention],
    measure: Callable[[SimulationResult], T],
    *,
    diagnostics: bool = False,
) -> list[T | BranchFailure]:
    """:func:`continue_run` under each of ``interventions`` from one shared prefix:
    ``measure`` of each replayed run, in order.

    The first ``start`` steps are run once; each branch then continues a forked copy
    of the process holding the loop at ``start`` (``os.fork``: every part's hidden
    state is copied as it is, so a branch equals its own :func:`continue_run` bit for
    bit — tested), and only ``measure``'s value (plain data) comes back. Branches run
    one after another, so this uses one core. A branch that raises or dies is a
    :class:`BranchFailure`, the others carry on. Where the platform cannot fork, each
    branch re-runs the prefix (the same values, slower). Validate the interventions
    first (:func:`changed_solver`): each one's table is built before any step.
    """
    tables = [
        changed_solver(scenario, i) if i.solver is not None or i.changes else None
        for i in interventions
    ]
    if not hasattr(os, "fork"):  # pragma: no cover - POSIX here
        return [
            measure(continue_run(scenario, seed, start, end, i, diagnostics=diagnostics))
            for i in interventions
        ]
    clock = wall_clock.perf_counter()
    loop, recorder = _loop_at(scenario, seed, start, end, diagnostics)

    def branch(intervention: Intervention, table: SolverConfig | None) -> T:
        return measure(_finish(loop, recorder, start, end, intervention, table, clock))

    return [
        _in_child(functools.partial(branch, intervention, table))
        for intervention, table in zip(interventions, tables, strict=True)
    ]


def replay(
    recorded: SimulationResult | str | Path,
    at: float,
    duration: float | None = None,
    intervention: Intervention | None = None,
    *,
    progress: bool = False,
) -> Replay:
    """Replay a recorded run from time ``at`` for ``duration`` seconds (default: to its
    end), with ``intervention`` applied at ``at`` (default: none).

    Parameters
    ----------
    recorded
        The run, or the folder ``rhc-toolbox run`` wrote it to (``result.npz``).
    at
        The instant T (s), a multiple of δt in [0, D).
    duration
        How long to continue (s), a multiple of δt in (0, D − T].
    intervention
        The change at T (:class:`Intervention`).
    progress
        Progress over the steps on stderr.

    Returns
    -------
    Replay
        The recording and the replayed run (diagnostics as the recording had them).

    Raises
    ------
    ScenarioError
        From :func:`check_replay`, before any solver is built.
    """
    if not isinstance(recorded, SimulationResult):
        recorded = SimulationResult.load(recorded)
    intervention = intervention or Intervention()
    start, end, _ = check_replay(recorded, at, duration, intervention)
    result = continue_run(
        recorded.scenario,
        recorded.seed,
        start,
        end,
        intervention,
        diagnostics=recorded.diagnostics,
        progress=progress,
    )
    return Replay(recorded, result, start, end, intervention)


__all__ = [
    "MEASURED",
    "BranchFailure",
    "Intervention",
    "Replay",
    "changed_solver",
    "check_replay",
    "continue_branches",
    "continue_run",
    "replay",
]
