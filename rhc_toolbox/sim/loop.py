"""Closed-loop distributed RHC simulation (Alg. 1): the loop object and ``simulate``.

:class:`ClosedLoop` composes three parts, each testable alone: the plant
(:class:`~rhc_toolbox.sim.plant.Plant`: true currents, RK4, measurement noise), the
fleet of controllers (:class:`~rhc_toolbox.sim.fleet.ControllerFleet`: desired
horizons, broadcasts, solves, fallbacks) and the on-board sensing and estimators
(:class:`~rhc_toolbox.sim.sensing.Sensing`: controllers and estimators see measurements
only). One step is Alg. 1's outer loop: estimate, decide, move, measure.

:class:`ClosedLoop` has Gymnasium's shape: it is built once from a scenario and a
backend (the symbolic problem and the backend are built there, once), ``reset(seed)``
starts a run and ``step()`` advances one control step and returns a
:class:`~rhc_toolbox.sim.record.StepRecord`. A :class:`Recorder` beside it collects the
records into a :class:`~rhc_toolbox.sim.result.SimulationResult`; :func:`simulate` is
the two together.
"""

from __future__ import annotations

import dataclasses
import time as wall_clock
import types
from collections.abc import Collection
from typing import Any

import numpy as np
import numpy.typing as npt

from rhc_toolbox.config.convert import SeedLike, options_of, seed_value
from rhc_toolbox.control.problem import RHCProblem
from rhc_toolbox.errors import ScenarioError
from rhc_toolbox.estimation.estimators import Estimator
from rhc_toolbox.progress import track
from rhc_toolbox.scenarios import ScenarioLike, as_scenario
from rhc_toolbox.sim import metrics
from rhc_toolbox.sim.fleet import ControllerFleet, SolverFactory
from rhc_toolbox.sim.plant import Plant
from rhc_toolbox.sim.quantities import Snapshot, quantities
from rhc_toolbox.sim.record import StepRecord
from rhc_toolbox.sim.result import SimulationResult
from rhc_toolbox.sim.sensing import EstimatorFactory, Sensing
from rhc_toolbox.solvers import Solver, SolveStatus
from rhc_toolbox.stability.gains import GainReport, warn_if_violated
from rhc_toolbox.world.forecast import ForecastRun

FloatArray = npt.NDArray[np.float64]
HISTORY_EVERY = 10
"""With diagnostics, the convergence histories of every vehicle are kept at steps
0, 10, 20, … (``result.npz``: ``convergence_steps``, ``convergence_history``)."""


class ClosedLoop:
    """The closed loop of Alg. 1, built once for a scenario and a backend.

    Parameters
    ----------
    scenario
        A validated :class:`~rhc_toolbox.config.scenario.Scenario`, or a bundled
        scenario's name or a scenario file's path
        (:func:`~rhc_toolbox.scenarios.as_scenario`).
    solver
        A backend name overriding the scenario's (it gets every key of the scenario's
        ``[solver]`` table that applies to it), or a callable ``problem -> Solver``
        for a custom backend.
    estimator
        Override the scenario's estimator by name (its options from the scenario's
        ``[estimator]`` table), or a callable ``setup -> Estimator`` building one
        vehicle's custom estimator
        (:class:`~rhc_toolbox.estimation.estimators.EstimatorSetup`: no true current);
        it is called for every vehicle at every ``reset``.
    snapshot_steps
        Control steps k at which every vehicle's problem is recorded in the step's
        :attr:`StepRecord.snapshots <rhc_toolbox.sim.record.StepRecord.snapshots>`.
    diagnostics
        Ask every solve for its diagnostics (:class:`~rhc_toolbox.solvers.SolveDiagnostics`,
        in the step records' results); never changes the run.

    Attributes
    ----------
    plant, fleet, sensing
        The three parts (see the module docstring).
    gain_report
        The stability conditions of Section 3.1 for this scenario.

    Notes
    -----
    Building the loop checks the stability conditions
    (:func:`rhc_toolbox.stability.gains.warn_if_violated`, once per scenario, cached):
    one :class:`~rhc_toolbox.errors.StabilityWarning` when any fails, never an error.

    Examples
    --------
    >>> loop = ClosedLoop(load_scenario("paper-square", duration=1.0), solver="pso")
    >>> loop.reset(seed=0)            # doctest: +SKIP
    >>> while not loop.done:          # doctest: +SKIP
    ...     record = loop.step()
    """

    def __init__(
        self,
        scenario: ScenarioLike,
        solver: str | SolverFactory | None = None,
        estimator: str | EstimatorFactory | None = None,
        *,
        snapshot_steps: Collection[int] = (),
        diagnostics: bool = False,
    ) -> None:
        scenario = as_scenario(scenario)
        self.diagnostics = diagnostics
        factory: SolverFactory | None = solver if callable(solver) else None
        if factory is None:
            named = scenario.solver.named(str(solver or scenario.solver.name))
            scenario = dataclasses.replace(scenario, solver=named)
        estimator_factory: EstimatorFactory | None = estimator if callable(estimator) else None
        if estimator_factory is None:
            named_est = scenario.estimator.named(str(estimator or scenario.estimator.name))
            scenario = dataclasses.replace(scenario, estimator=named_est)
        self.scenario = scenario
        self.gain_report: GainReport = warn_if_violated(scenario)  # cached; never fails
        self.steps = scenario.steps
        outside = sorted(k for k in set(snapshot_steps) if not 0 <= k < self.steps)
        if outside:
            raise ScenarioError(
                "snapshot_steps", f"must be control steps 0..{self.steps - 1} (got {outside})"
            )
        self.n_vehicles = scenario.vehicles.count
        self.horizon, self.dt = scenario.controller.horizon, scenario.controller.dt
        self.fleet = ControllerFleet(scenario, factory, snapshot_steps, diagnostics)
        self.plant = Plant(scenario)
        self.sensing = Sensing(scenario, estimator_factory)
        forecast = self.fleet.problem.forecast
        self.forecast = None if forecast is None else ForecastRun(forecast, self.dt)
        self.solver_name = scenario.solver.name if factory is None else self.backend.name
        self.seed: int | None = None
        self.k = 0

    @property
    def problem(self) -> RHCProblem:
        """The full per-vehicle problem (N − 1 others in its collision terms)."""
        return self.fleet.problem

    @property
    def backend(self) -> Solver:
        """The backend of the first solves (:attr:`ControllerFleet.backend
        <rhc_toolbox.sim.fleet.ControllerFleet.backend>`)."""
        return self.fleet.backend

    @property
    def collision_slots(self) -> int:
        """Other vehicles a pruned solve holds (0: no pruning)."""
        return self.fleet.collision_slots

    @property
    def estimators(self) -> list[Estimator]:
        """One estimator per vehicle (built at every :meth:`reset`)."""
        return self.sensing.estimators

    @property
    def pose(self) -> FloatArray:
        """The poses the controllers use now, (N, 3)."""
        return self.sensing.pose

    @property
    def done(self) -> bool:
        """True when every control step of the scenario has been taken."""
        return self.seed is None or self.k >= self.steps

    def measure(self, eta: FloatArray) -> FloatArray:
        """The measurement model: true poses plus the scenario's Gaussian noise, (N, 3)
        (:meth:`Plant.measure <rhc_toolbox.sim.plant.Plant.measure>`).

        A subclass may override it (e.g. to model dropouts with non-finite rows).
        """
        return self.plant.measure(eta)

    def _forecast_at(self, positions: FloatArray, k: int, steps: float) -> FloatArray | None:
        """The forecast in force at step ``k`` at ``positions`` (N, 2+) and time
        ``steps``·δt, (N, 2); ``None`` without a forecast. Non-finite positions (a
        missing measurement) give non-finite values."""
        if self.forecast is None:
            return None
        xy = np.asarray(positions, dtype=float)[:, :2]
        known = np.isfinite(xy).all(axis=1)
        out = self.forecast.velocity(np.where(known[:, None], xy, 0.0), steps * self.dt, k)
        out[~known] = np.nan
        return out

    def reset(self, seed: SeedLike | None = None) -> tuple[FloatArray, FloatArray]:
        """Start a run: initial poses, fresh currents, estimators and random streams.

        One ``SeedSequence(seed)`` spawns independent streams for the current, the
        measurement noise, each vehicle's solver and the links (``[communication]``):
        same seed → bit-identical run, however many runs this loop made before. The
        problem and the backend are not rebuilt; a backend with a ``reset()`` method has
        it called.

        Returns
        -------
        tuple
            The initial true poses (N, 3) and true currents (N, 2).

        Raises
        ------
        ScenarioError
            Under ``seed``: not an integer in 0..2**64 - 1.
        """
        self.seed = self.scenario.seed if seed is None else seed_value(seed)
        # the links' and the forecast's streams are spawned last (children are numbered),
        # so the others are those of a run without them
        streams = np.random.SeedSequence(self.seed).spawn(4 + self.n_vehicles)
        current_rng, noise_rng, *solver_rngs, link_rng, forecast_rng = (
            np.random.default_rng(s) for s in streams
        )
        self.plant.reset(current_rng, noise_rng)
        self.fleet.reset(self.plant.eta, solver_rngs, link_rng)
        measured = self.measure(self.plant.eta)
        if self.forecast is not None:
            self.forecast.reset(forecast_rng)
        self.sensing.reset(measured, self.plant.current_true, self._forecast_at(measured, 0, 0))
        self.k = 0
        return self.plant.eta.copy(), self.plant.current_true.copy()

    def step(self) -> StepRecord:
        """One control step of Alg. 1 for every vehicle, then one plant step."""
        if self.seed is None:
            raise RuntimeError("call reset(seed) before step()")
        if self.k >= self.steps:
            raise RuntimeError(f"the run is over ({self.steps} steps); call reset(seed)")
        k, plant, sensing = self.k, self.plant, self.sensing
        belief = sensing.belief()  # V̂_c from the last measurement (Alg. 1: estimate)
        estimate = belief["current_estimate"]  # with a forecast: its correction ĉ
        theta = None if self.forecast is None else self.forecast.theta(k)
        decision = self.fleet.act(k, sensing.pose, estimate, theta)  # solve
        drift = self._forecast_at(sensing.pose, k, k + 0.5)  # over the step, from its start
        if self.forecast is not None:  # recorded: the current believed at the vehicle, F + ĉ
            belief["current_estimate"] = estimate + self._forecast_at(sensing.pose, k, k)
        plant.step(decision.inputs, k)  # apply the first inputs to the true world
        measured = self.measure(plant.eta)
        seen = sensing.observe(  # measure, then predict/update the estimators
            measured,
            decision.inputs,
            estimate,
            plant.current_true,
            drift,
            self._forecast_at(measured, k, k + 1),
        )
        self.k += 1
        return StepRecord(
            step=k,
            results=decision.results,
            snapshots=decision.snapshots,
            **belief,
            **decision.quantities,
            **plant.quantities(),
            **seen,
        )


class Recorder:
    """Collects the :class:`~rhc_toolbox.sim.record.StepRecord` of one run into a
    :class:`~rhc_toolbox.sim.result.SimulationResult`: every declared quantity
    (:mod:`rhc_toolbox.sim.quantities`) stacked over steps, the solvers' per-component
    times by name and, with diagnostics, every vehicle's convergence history at every
    :data:`HISTORY_EVERY`-th step (from step 0).

    Parameters
    ----------
    loop
        The loop being recorded, already ``reset``: its initial state is taken now.
    steps
        How many of its steps will be recorded, from step 0 (default: all of them); the
        result is then that of the scenario ending there (a replay's ``--for``).
    """

    def __init__(self, loop: ClosedLoop, steps: int | None = None) -> None:
        K, N = loop.steps if steps is None else steps, loop.n_vehicles
        if not 0 < K <= loop.steps:
            raise ValueError(f"steps must be in 1..{loop.steps} (got {K})")
        self.loop, self.steps = loop, K
        kept = [q for q in quantities() if loop.diagnostics or not q.diagnostic]
        self.arrays = {q.name: q.empty(K, N) for q in kept}
        self._filled = {q.name: q.filled(K, N) for q in quantities() if q not in kept}
        self._samples = tuple(q.name for q in quantities() if q.sample)
        self.arrays["states"][0] = loop.plant.eta
        self.arrays["current_true"][0] = loop.plant.current_true
        self.components: dict[str, FloatArray] = {}
        self.snapshots: list[Snapshot] = []
        self.history_steps: list[int] = []
        self.histories: list[list[FloatArray]] = []

    def record(self, step: StepRecord) -> None:
        """Store one step."""
        k, K, N = step.step, self.steps, self.loop.n_vehicles
        for name, array in self.arrays.items():
            array[k + 1 if name in self._samples else k] = getattr(step, name)
        results = step.results
        names = dict.fromkeys(name for result in results for name in result.components_ms)
        for name in names:  # a vehicle without the component keeps 0 there
            if name not in self.components:
                self.components[name] = np.zeros((K, N))
            self.components[name][k] = [r.components_ms.get(name, 0.0) for r in results]
        self.snapshots.extend(step.snapshots)
        if self.loop.diagnostics and k % HISTORY_EVERY == 0:
            self.history_steps.append(k)
            self.histories.append(
                [np.zeros(0) if r.diagnostics is None else r.diagnostics.history for r in results]
            )

    def convergence(self) -> tuple[npt.NDArray[np.int64], FloatArray]:
        """The sampled steps (S,) and histories (S, N, H), NaN after a history's end (H:
        the longest)."""
        N = self.loop.n_vehicles
        H = max((h.size for row in self.histories for h in row), default=0)
        out = np.full((len(self.histories), N, H), np.nan)
        for s, row in enumerate(self.histories):
            for v, h in enumerate(row):
                out[s, v, : h.size] = h
        return np.array(self.history_steps, dtype=np.int64), out

    def result(self, wall_time_s: float) -> SimulationResult:
        """The finished run (Eq. 29 errors and distances computed here)."""
        loop = self.loop
        assert loop.seed is not None
        time = np.arange(self.steps + 1, dtype=np.float64) * loop.dt
        states = self.arrays["states"]
        errors = metrics.tracking_errors(
            loop.fleet.formation, time, states, loop.scenario.metrics.error_weights
        )
        scenario = loop.scenario
        if self.steps < loop.steps:  # the scenario ending where the recording does
            scenario = dataclasses.replace(scenario, duration=self.steps * loop.dt)
        arrays: dict[str, Any] = {**self.arrays, **self._filled}
        steps, histories = self.convergence()
        return SimulationResult(
            scenario=scenario,
            solver=loop.solver_name,
            estimator=loop.sensing.name,
            seed=loop.seed,
            time=time,
            errors=errors,
            distances=metrics.pairwise_distances(states),
            components=types.MappingProxyType(self.components),
            wall_time_s=wall_time_s,
            snapshots=tuple(self.snapshots),
            solver_options=types.MappingProxyType(options_of(loop.backend)),
            estimator_options=types.MappingProxyType(options_of(loop.sensing.estimators[0])),
            diagnostics=loop.diagnostics,
            convergence_steps=steps,
            convergence_history=histories,
            **arrays,
        )


def run_loop(
    loop: ClosedLoop, seed: SeedLike | None = None, progress: bool = False
) -> SimulationResult:
    """Reset ``loop`` with ``seed``, run it to the end and return the recorded result."""
    start = wall_clock.perf_counter()
    loop.reset(seed)
    recorder = Recorder(loop)
    label = f"run {loop.scenario.name} [{loop.solver_name}]"
    for _ in track(range(loop.steps), loop.steps, label, "step", enabled=progress):
        recorder.record(loop.step())
    elapsed = wall_clock.perf_counter() - start
    return dataclasses.replace(recorder.result(elapsed), loop_time_s=elapsed)


def simulate(
    scenario: ScenarioLike,
    solver: str | SolverFactory | None = None,
    estimator: str | EstimatorFactory | None = None,
    seed: SeedLike | None = None,
    *,
    progress: bool = False,
    snapshot_steps: Collection[int] = (),
    diagnostics: bool = False,
) -> SimulationResult:
    """Run the closed loop of Alg. 1 for ``scenario``.

    Parameters
    ----------
    scenario
        A validated :class:`~rhc_toolbox.config.scenario.Scenario`, or a bundled
        scenario's name or a scenario file's path
        (:func:`~rhc_toolbox.scenarios.as_scenario`).
    solver
        A backend name overriding the scenario's (it gets every key of the scenario's
        ``[solver]`` table that applies to it), or a callable ``problem -> Solver``
        for a custom backend.
    estimator
        Override the scenario's estimator by name, or a callable ``setup -> Estimator``
        building one vehicle's custom estimator (see :class:`ClosedLoop`).
    seed
        Override the scenario's seed (an integer in 0..2**64 - 1). Same seed → bit-identical run.
    progress
        Show progress over the control steps on stderr (a bar on a terminal, plain
        lines otherwise: :class:`~rhc_toolbox.progress.Progress`).
    snapshot_steps
        Control steps k at which every vehicle's problem is recorded in
        :attr:`SimulationResult.snapshots` (for :func:`rhc_toolbox.compare_solvers`).
    diagnostics
        Record the per-solve diagnostics (off by default): ``close_steps`` and
        ``plan_slack`` per step and vehicle, and the convergence histories of every
        :data:`HISTORY_EVERY`-th step; the run itself is bit for bit the same.

    Raises
    ------
    ScenarioError
        For an invalid scenario name or file, or a ``seed`` that is not an integer in 0..2**64 - 1,
        before anything is built.
    """
    start = wall_clock.perf_counter()
    seed = None if seed is None else seed_value(seed)
    loop = ClosedLoop(
        scenario, solver, estimator, snapshot_steps=snapshot_steps, diagnostics=diagnostics
    )
    result = run_loop(loop, seed, progress)
    return dataclasses.replace(result, wall_time_s=wall_clock.perf_counter() - start)


__all__ = [
    "ClosedLoop",
    "EstimatorFactory",
    "Recorder",
    "SimulationResult",
    "Snapshot",
    "SolveStatus",
    "SolverFactory",
    "StepRecord",
    "run_loop",
    "simulate",
]
