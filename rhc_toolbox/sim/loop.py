"""Closed-loop distributed RHC simulation (Alg. 1): the loop object and ``simulate``.

At each step every vehicle builds its desired horizon from the reference and its
neighbors' last broadcast predictions (shifted one step), solves its own RHC problem
through the solver protocol, and applies the first input; then all vehicles broadcast
their new predictions (a synchronous, Jacobi-style exchange). The plant integrates the
true per-vehicle currents with RK4. Controllers and estimators see measurements only:
the measured poses (with the scenario's noise) and the applied inputs. One estimator
per vehicle supplies V̂_c to its controller (``predict`` with the step's known input,
then ``update`` with the new measured pose); only the ``truth`` oracle is handed the true
current, through its own channel (:meth:`~rhc_toolbox.estimation.estimators.TruthEstimator.reveal`).
A missing (non-finite) measurement makes the estimator's step predict-only, is flagged
in the result, and the controller uses the pose dead-reckoned from its last one.

A failed solve (status not ``ok`` or non-finite inputs) never reaches the plant: the
controller applies the shifted previous plan, or the terminal controller of Eq. 19
when there is none, and records the fallback.

:class:`ClosedLoop` has Gymnasium's shape: it is built once from a scenario and a
backend (the symbolic problem and the backend are built there, once), ``reset(seed)``
starts a run and ``step()`` advances one control step and returns a :class:`StepRecord`.
A :class:`Recorder` beside it collects the records into a
:class:`~rhc_toolbox.sim.result.SimulationResult`; :func:`simulate` is the two together.
"""

from __future__ import annotations

import dataclasses
import time as wall_clock
import types
from collections.abc import Callable, Collection
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from tqdm import tqdm

from rhc_toolbox import solvers as solver_registry
from rhc_toolbox.config.convert import options_of
from rhc_toolbox.config.scenario import Scenario
from rhc_toolbox.control import reach
from rhc_toolbox.control.problem import BufferedFunction, ProblemParameters, RHCProblem
from rhc_toolbox.errors import ScenarioError
from rhc_toolbox.estimation.estimators import (
    Estimator,
    EstimatorSetup,
    StepInput,
    TruthEstimator,
    make_estimator,
)
from rhc_toolbox.sim import metrics
from rhc_toolbox.sim.result import SimulationResult, Snapshot
from rhc_toolbox.solvers import Solver, SolveResult, SolveStatus
from rhc_toolbox.solvers.base import FleetJob, solve_fleet
from rhc_toolbox.stability.gains import warn_if_violated
from rhc_toolbox.world.currents import plant_step
from rhc_toolbox.world.fields import make_field
from rhc_toolbox.world.formation import (
    DesiredHorizon,
    Formation,
    ReferenceFrames,
    shift_trajectories,
)

FloatArray = npt.NDArray[np.float64]
FRAME_CHUNK = 64
"""Control steps whose reference frames the loop computes at once."""


def believed_positions(broadcasts: FloatArray, horizon: int) -> FloatArray:
    """Positions every vehicle is believed to have at steps 0..M+1 (Alg. 1 line 1).

    ``broadcasts`` are the last broadcast predictions (N, M+1, 3), made one step ago;
    each is shifted one step and extended at constant velocity. Shape (N, M+2, 2).
    """
    return shift_trajectories(broadcasts[..., :2], horizon + 2)


def vehicle_problem(
    formation: Formation,
    j: int,
    t: float,
    dt: float,
    horizon: int,
    eta: FloatArray,
    believed: FloatArray,
    current: FloatArray,
) -> tuple[ProblemParameters, DesiredHorizon]:
    """Vehicle ``j``'s RHC problem data at time ``t`` and its desired horizon (Eq. 2–4,
    desired speeds and yaw rates saturated; the raw peaks are in the horizon).

    Parameters
    ----------
    formation
        Patterns, graph and reference.
    j
        0-based vehicle index.
    t, dt, horizon
        Time t_k, step δt and M.
    eta
        Vehicle ``j``'s measured pose.
    believed
        Believed positions of all vehicles, (N, M+2, 2) (:func:`believed_positions`).
    current
        Vehicle ``j``'s current estimate V̂_c.
    """
    desired = formation.desired_horizon(j, t, dt, horizon, believed)
    return problem_parameters(desired, j, eta, believed, current), desired


def problem_parameters(
    desired: DesiredHorizon, j: int, eta: FloatArray, believed: FloatArray, current: FloatArray
) -> ProblemParameters:
    """Vehicle ``j``'s problem data from its desired horizon (see :func:`vehicle_problem`):
    its pose, desired states, current estimate and the others' believed positions."""
    horizon = len(desired.omega_d)
    return ProblemParameters(
        eta0=np.asarray(eta, dtype=float),
        eta_d=desired.eta_d,
        u_d=desired.u_d,
        omega_d=desired.omega_d,
        current=np.asarray(current, dtype=float),
        others=believed[np.arange(len(believed)) != j, : horizon + 1],
    )


def vehicle_parameters(
    formation: Formation,
    j: int,
    t: float,
    dt: float,
    horizon: int,
    eta: FloatArray,
    believed: FloatArray,
    current: FloatArray,
) -> ProblemParameters:
    """Vehicle ``j``'s RHC problem data at time ``t`` (see :func:`vehicle_problem`)."""
    return vehicle_problem(formation, j, t, dt, horizon, eta, believed, current)[0]


def initial_snapshot(scenario: Scenario, j: int = 0) -> ProblemParameters:
    """Vehicle ``j``'s problem at t = 0 of ``scenario`` (true initial current), as the
    simulator builds it: a realistic single-solve instance for benchmarks."""
    M, dt = scenario.controller.horizon, scenario.controller.dt
    formation = Formation.from_scenario(scenario)
    eta = np.array(scenario.vehicles.initial, dtype=float)
    broadcasts = np.repeat(eta[:, None, :], M + 1, axis=1)
    field = make_field(scenario.current)
    field.reset(len(eta), np.random.default_rng(scenario.seed))
    current = field.velocity(eta[:, :2], 0.0)
    return vehicle_parameters(
        formation, j, 0.0, dt, M, eta[j], believed_positions(broadcasts, M), current[j]
    )


def _fallback_plan(
    previous: FloatArray | None,
    params: ProblemParameters,
    problem: RHCProblem,
) -> FloatArray:
    """Shifted previous plan, or the Eq. 19 controller held over the horizon."""
    if previous is not None and np.isfinite(previous).all():
        return problem.split(problem.clip(problem.shift(problem.join(previous))))
    return problem.split(problem.terminal_plan(params))


SolverFactory = Callable[[RHCProblem], Solver]
EstimatorFactory = Callable[[EstimatorSetup], Estimator]


@dataclass(frozen=True)
class StepRecord:
    """What happened in one control step k of :class:`ClosedLoop`.

    Attributes
    ----------
    step
        Control step k (the step's start time is k·δt).
    estimate
        Current estimates the controllers used, shape (N, 2).
    results
        Every vehicle's :class:`~rhc_toolbox.solvers.SolveResult`.
    inputs
        Applied inputs [u, ω], shape (N, 2).
    fallbacks
        True where the fallback plan was applied, shape (N,).
    snapshots
        The vehicles' problems when this step was asked for in ``snapshot_steps``.
    desired_peaks
        Per vehicle, the raw (unsaturated) peak desired speed and |yaw rate| of its
        desired horizon, shape (N, 2).
    state
        True poses after the step, shape (N, 3).
    current_true
        True currents after the step, shape (N, 2).
    covariance_trace
        Trace of each estimator's current covariance (the V_x, V_y block of P) that
        went with ``estimate``; NaN for estimators without a covariance, shape (N,).
    measurement_missing
        True where the measurement after the step was missing (non-finite), so that
        vehicle's estimator made a predict-only step, shape (N,).
    collision_others
        How many other vehicles each vehicle's solve held in its collision terms:
        ``controller.collision_slots`` when the reachable ones fit, else N − 1, shape (N,).
    """

    step: int
    estimate: FloatArray
    results: tuple[SolveResult, ...]
    inputs: FloatArray
    fallbacks: npt.NDArray[np.bool_]
    snapshots: tuple[Snapshot, ...]
    desired_peaks: FloatArray
    state: FloatArray
    current_true: FloatArray
    covariance_trace: FloatArray
    measurement_missing: npt.NDArray[np.bool_]
    collision_others: npt.NDArray[np.int_]


def covariance_trace(estimator: Estimator) -> float:
    """Trace of the current block of ``estimator.P`` (its last 2 × 2), NaN without one."""
    P = getattr(estimator, "P", None)
    if P is None:
        return float("nan")
    block = np.asarray(P, dtype=float)[-2:, -2:]
    return float(np.trace(block))


class ClosedLoop:
    """The closed loop of Alg. 1, built once for a scenario and a backend.

    Parameters
    ----------
    scenario
        A validated :class:`~rhc_toolbox.config.scenario.Scenario`.
    solver
        A backend name overriding the scenario's (it gets every key of the scenario's
        ``[solver]`` table that applies to it), or a callable ``problem -> Solver``
        for a custom backend.
    estimator
        Override the scenario's estimator by name (its options from the scenario's
        ``[estimator]`` table), or a callable ``setup -> Estimator`` building one
        vehicle's custom estimator (:class:`~rhc_toolbox.estimation.estimators.EstimatorSetup`:
        no true current); it is called for every vehicle at every ``reset``.
    snapshot_steps
        Control steps k at which every vehicle's problem is recorded in the step's
        :attr:`StepRecord.snapshots`.

    Notes
    -----
    Building the loop checks the stability conditions of Section 3.1
    (:func:`rhc_toolbox.stability.gains.warn_if_violated`): one
    :class:`~rhc_toolbox.errors.StabilityWarning` when any fails, never an error; the
    report is kept in :attr:`gain_report`.

    Examples
    --------
    >>> loop = ClosedLoop(load_scenario("paper-square", duration=1.0), solver="pso")
    >>> loop.reset(seed=0)            # doctest: +SKIP
    >>> while not loop.done:          # doctest: +SKIP
    ...     record = loop.step()
    """

    def __init__(
        self,
        scenario: Scenario,
        solver: str | SolverFactory | None = None,
        estimator: str | EstimatorFactory | None = None,
        *,
        snapshot_steps: Collection[int] = (),
    ) -> None:
        estimator_factory: EstimatorFactory | None = estimator if callable(estimator) else None
        if callable(solver):
            factory: SolverFactory | None = solver
        else:
            factory = None
            scenario = dataclasses.replace(
                scenario, solver=scenario.solver.named(solver or scenario.solver.name)
            )
        if not callable(estimator):
            scenario = dataclasses.replace(
                scenario, estimator=scenario.estimator.named(estimator or scenario.estimator.name)
            )
        self.scenario = scenario
        self.gain_report = warn_if_violated(scenario)  # one StabilityWarning, never fails
        self.steps = scenario.steps
        outside = sorted(k for k in set(snapshot_steps) if not 0 <= k < self.steps)
        if outside:
            raise ScenarioError(
                "snapshot_steps", f"must be control steps 0..{self.steps - 1} (got {outside})"
            )
        self.snapshot_steps = frozenset(snapshot_steps)
        self.n_vehicles = scenario.vehicles.count
        self.horizon, self.dt = scenario.controller.horizon, scenario.controller.dt
        self.problem = RHCProblem.from_scenario(scenario)
        self._factory = factory
        self._problems: dict[int, RHCProblem] = {self.problem.settings.n_others: self.problem}
        self._backends: dict[int, Solver] = {}
        slots = scenario.controller.collision_slots
        self.collision_slots = slots if 0 < slots < self.n_vehicles - 1 else 0
        self._fleet_rollout = BufferedFunction(self.problem.rollout.map(self.n_vehicles))
        self.backend_for(self.problem.settings.n_others)  # built here, not inside a step
        if self.collision_slots:
            self.backend_for(self.collision_slots)
        self.solver_name = scenario.solver.name if factory is None else self.backend.name
        self._estimator_factory = estimator_factory
        self.estimator_options = scenario.estimator.options
        self.estimators = self._build_estimators()
        self.estimator_name = (
            scenario.estimator.name if estimator_factory is None else self.estimators[0].name
        )
        self.formation = Formation.from_scenario(scenario)
        self.currents = make_field(scenario.current)
        self.plant_step = BufferedFunction(plant_step(self.currents, self.dt, self.n_vehicles))
        meas = scenario.measurement
        self._noise_scale = np.array([meas.position_std, meas.position_std, meas.heading_std])
        self.seed: int | None = None
        self.k = 0

    @property
    def done(self) -> bool:
        """True when every control step of the scenario has been taken."""
        return self.seed is None or self.k >= self.steps

    def problem_for(self, n_others: int) -> RHCProblem:
        """The problem whose collision terms hold ``n_others`` other vehicles (built once)."""
        if n_others not in self._problems:
            settings = dataclasses.replace(self.problem.settings, n_others=n_others)
            self._problems[n_others] = RHCProblem(settings)
        return self._problems[n_others]

    def backend_for(self, n_others: int) -> Solver:
        """The backend of :meth:`problem_for` ``(n_others)``, built on first use (the
        loop builds those it uses, the full problem's and the pruned one's, up front)."""
        if n_others not in self._backends:
            problem = self.problem_for(n_others)
            s = self.scenario.solver
            self._backends[n_others] = (
                self._factory(problem)
                if self._factory is not None
                else solver_registry.make(s.name, problem, s.options)
            )
        return self._backends[n_others]

    @property
    def backend(self) -> Solver:
        """The backend of the first solves: the pruned problem's with ``collision_slots``
        (:mod:`rhc_toolbox.control.reach`), else the full problem's."""
        return self.backend_for(self.collision_slots or self.problem.settings.n_others)

    def _build_estimators(self) -> list[Estimator]:
        """One fresh estimator per vehicle (registered by name, or the custom factory)."""
        s = self.scenario
        setups = [
            EstimatorSetup(j, self.dt, s.current, s.measurement) for j in range(self.n_vehicles)
        ]
        if self._estimator_factory is not None:
            return [self._estimator_factory(setup) for setup in setups]
        return [make_estimator(s.estimator.name, setup, self.estimator_options) for setup in setups]

    @property
    def estimator(self) -> Estimator:
        """Vehicle 1's estimator (all vehicles run the same kind)."""
        return self.estimators[0]

    def _reveal_truth(self) -> None:
        """The oracle channel: only :class:`TruthEstimator` instances get the true current."""
        for j, est in enumerate(self.estimators):
            if type(est) is TruthEstimator:
                est.reveal(self.current_true[j])

    def _estimates(self) -> FloatArray:
        return np.array([est.current for est in self.estimators], dtype=float).reshape(-1, 2)

    def measure(self, eta: FloatArray) -> FloatArray:
        """The measurement model: true poses plus the scenario's Gaussian noise, (N, 3).

        A subclass may override it (e.g. to model dropouts with non-finite rows).
        """
        if not self._noise_scale.any():
            return eta.copy()
        noise = self._noise_rng.standard_normal(eta.shape)
        return np.asarray(eta + self._noise_scale * noise, dtype=float)

    def reset(self, seed: int | None = None) -> tuple[FloatArray, FloatArray]:
        """Start a run: initial poses, fresh currents, estimator and random streams.

        One ``SeedSequence(seed)`` spawns independent streams for the current, the
        measurement noise and each vehicle's solver: same seed → bit-identical run,
        however many runs this loop made before. The problem and the backend are not
        rebuilt; a backend with a ``reset()`` method (state across solves, e.g. IPOPT's
        remembered multipliers) has it called.

        Returns
        -------
        tuple
            The initial true poses (N, 3) and true currents (N, 2).
        """
        self.seed = self.scenario.seed if seed is None else seed
        N, M = self.n_vehicles, self.horizon
        streams = np.random.SeedSequence(self.seed).spawn(2 + N)
        current_rng, self._noise_rng = (np.random.default_rng(s) for s in streams[:2])
        self._solver_rngs = [np.random.default_rng(s) for s in streams[2:]]
        for backend in self._backends.values():
            reset_backend = getattr(backend, "reset", None)
            if callable(reset_backend):
                reset_backend()
        self.currents.reset(N, current_rng)
        self.estimators = self._build_estimators()
        self.eta = np.array(self.scenario.vehicles.initial, dtype=float)
        self.current_true = self.currents.velocity(self.eta[:, :2], 0.0)
        self.broadcasts = np.repeat(self.eta[:, None, :], M + 1, axis=1)  # still before t = 0
        self.plans: list[FloatArray | None] = [None] * N
        # row j: the other vehicles' indices, in order (as problem_parameters takes them)
        self._others_index = np.array(
            [[i for i in range(N) if i != j] for j in range(N)], dtype=np.intp
        ).reshape(N, N - 1)
        self._plan_z = np.zeros((N, self.problem.n_z))  # the plans as decision vectors
        self._frame_chunk: tuple[int, ReferenceFrames | None] = (0, None)
        self.measured = self.measure(self.eta)
        self.pose = self._control_pose(self.measured, None, None, None)
        for j, est in enumerate(self.estimators):
            est.update(self.measured[j])
        self._reveal_truth()
        self.k = 0
        return self.eta.copy(), self.current_true.copy()

    def _control_pose(
        self,
        measured: FloatArray,
        previous: FloatArray | None,
        inputs: FloatArray | None,
        estimate: FloatArray | None,
    ) -> FloatArray:
        """The pose each controller uses: its measurement, or, where that is missing,
        the previous pose dead-reckoned over δt with the applied inputs and V̂_c."""
        pose = np.array(measured, dtype=float)
        if np.isfinite(pose).all():
            return pose
        for j in np.flatnonzero(~np.isfinite(pose).all(axis=1)):  # missing (is_missing) or ψ
            if previous is None or inputs is None or estimate is None:
                raise ValueError(f"vehicle {j + 1}: the first measurement is missing")
            step = StepInput(float(inputs[j, 0]), float(inputs[j, 1]), previous[j, 2], self.dt)
            xy = previous[j, :2] + self.dt * (step.water_velocity() + estimate[j])
            pose[j] = [xy[0], xy[1], previous[j, 2] + self.dt * inputs[j, 1]]
        return pose

    def _frames(self, k: int) -> ReferenceFrames:
        """Step ``k``'s reference frames (Eq. 2's position-independent part), computed
        for ``FRAME_CHUNK`` steps at a time: the times t_k + mδt as the step forms them."""
        first, frames = self._frame_chunk
        if frames is None or not first <= k < first + len(frames.times):
            steps = np.arange(k, min(k + FRAME_CHUNK, self.steps))
            ahead = self.dt * np.arange(self.horizon + 2, dtype=np.float64)
            times = (steps * self.dt)[:, None] + ahead[None, :]  # as t = k·δt; t + mδt
            first, frames = k, self.formation.reference_frames(times)
            self._frame_chunk = (first, frames)
        return frames.at(k - first)

    def _collision_terms(
        self, params: ProblemParameters, keep: npt.NDArray[np.bool_] | None
    ) -> tuple[ProblemParameters, int]:
        """The parameters to solve with and their number of other vehicles: pruned to the
        reachable ones (``keep``) in ``collision_slots`` slots, or all N − 1 when more are
        reachable (or without slots). Exact either way (:mod:`rhc_toolbox.control.reach`)."""
        if self.collision_slots:
            pruned = reach.prune(params, self.problem.settings, self.collision_slots, keep)
            if pruned is not None:
                return pruned, self.collision_slots
        return params, self.problem.settings.n_others

    def step(self) -> StepRecord:
        """One control step of Alg. 1 for every vehicle, then one plant step."""
        if self.seed is None:
            raise RuntimeError("call reset(seed) before step()")
        if self.k >= self.steps:
            raise RuntimeError(f"the run is over ({self.steps} steps); call reset(seed)")
        k, N, M, dt = self.k, self.n_vehicles, self.horizon, self.dt
        problem = self.problem
        t = k * dt
        believed = believed_positions(self.broadcasts, M)
        estimate = self._estimates()
        traces = np.array([covariance_trace(est) for est in self.estimators])
        fallbacks = np.zeros(N, dtype=bool)
        collision_others = np.zeros(N, dtype=int)
        snapshots: list[Snapshot] = []
        horizons = self.formation.desired_horizons_at(self._frames(k), dt, believed)
        reachable = (
            reach.reachable_fleet(self.pose, estimate, believed[:, : M + 1], problem.settings)
            if self.collision_slots
            else None
        )
        peaks = np.column_stack([horizons.u_d_peak, horizons.omega_d_peak])
        others = believed[self._others_index][:, :, : M + 1]  # (N, N−1, M+1, 2)
        P, every = problem.pack_fleet(
            self.pose, horizons.eta_d, horizons.u_d, horizons.omega_d, estimate, others
        )
        groups: dict[int, list[tuple[int, FleetJob]]] = {}
        for j, params in enumerate(every):
            # the previous plan shifted (its decision vector was kept at the last step)
            warm = None if self.plans[j] is None else problem.shift(self._plan_z[j])
            if k in self.snapshot_steps:
                snapshots.append(Snapshot(k, j, params, warm))
            keep = None if reachable is None else reachable[j]
            solve_params, n_others = self._collision_terms(params, keep)
            collision_others[j] = n_others
            packed = P[j] if solve_params is params else None
            job = FleetJob(solve_params, warm, self._solver_rngs[j], packed)
            groups.setdefault(n_others, []).append((j, job))
        solved: dict[int, SolveResult] = {}
        for n_others, members in groups.items():  # one fleet-batched call per problem
            batch = solve_fleet(self.backend_for(n_others), [job for _, job in members])
            solved.update((j, result) for (j, _), result in zip(members, batch, strict=True))
        results = [solved[j] for j in range(N)]
        all_plans = np.stack([result.inputs for result in results])  # (N, M, 2)
        usable = np.isfinite(all_plans).all(axis=(1, 2))
        if not (usable.all() and all(result.status.ok for result in results)):
            usable &= np.array([result.status.ok for result in results])
            for failed in np.flatnonzero(~usable).tolist():  # fall back to a safe plan
                all_plans[failed] = _fallback_plan(self.plans[failed], every[failed], problem)
                fallbacks[failed] = True
        self.plans = list(all_plans)
        inputs = all_plans[:, 0].copy()
        plans = all_plans.transpose(0, 2, 1).reshape(N, -1)  # problem.join of each plan
        # every vehicle's broadcast prediction from one mapped rollout (fleet-batched)
        packed = problem.rollout_parameters(self.pose, estimate)
        predicted = self._fleet_rollout(plans.T, packed.T)[0].T.reshape(N, M + 1, 3)
        self._plan_z = plans
        # a vehicle whose prediction is not finite broadcasts its pose held over the horizon
        finite = np.isfinite(predicted).all(axis=(1, 2))
        if not finite.all():
            predicted[~finite] = self.pose[~finite][:, None, :]
        self.broadcasts = predicted
        theta, start = self.currents.parameters(), np.full((1, N), t)
        self.eta = self.plant_step(self.eta.T, inputs.T, theta.T, start)[0].T
        self.currents.advance()
        self.current_true = self.currents.velocity(self.eta[:, :2], (k + 1) * dt)
        previous, self.measured = self.pose, self.measure(self.eta)
        self.pose = self._control_pose(self.measured, previous, inputs, estimate)
        missing = np.asarray(~np.isfinite(self.measured[:, :2]).all(axis=1), dtype=bool)
        for j, est in enumerate(self.estimators):
            est.predict(StepInput(float(inputs[j, 0]), float(inputs[j, 1]), previous[j, 2], dt))
            est.update(self.measured[j])
        self._reveal_truth()
        self.k += 1
        return StepRecord(
            step=k,
            estimate=estimate,
            results=tuple(results),
            inputs=inputs,
            fallbacks=fallbacks,
            snapshots=tuple(snapshots),
            desired_peaks=peaks,
            state=self.eta.copy(),
            current_true=self.current_true.copy(),
            covariance_trace=traces,
            measurement_missing=missing,
            collision_others=collision_others,
        )


class Recorder:
    """Collects the :class:`StepRecord` of one run into a :class:`SimulationResult`.

    Parameters
    ----------
    loop
        The loop being recorded, already ``reset``: its initial state is taken now.
    """

    def __init__(self, loop: ClosedLoop) -> None:
        K, N = loop.steps, loop.n_vehicles
        self.loop = loop
        self.states = np.zeros((K + 1, N, 3))
        self.current_true = np.zeros((K + 1, N, 2))
        self.inputs = np.zeros((K, N, 2))
        self.estimates = np.zeros((K, N, 2))
        self.solve_times = np.zeros((K, N))
        self.costs = np.zeros((K, N))
        self.statuses = np.empty((K, N), dtype="<U16")
        self.fallbacks = np.zeros((K, N), dtype=bool)
        self.desired_peaks = np.zeros((K, N, 2))
        self.covariance_trace = np.zeros((K, N))
        self.measurement_missing = np.zeros((K, N), dtype=bool)
        self.components: dict[str, FloatArray] = {}
        self.snapshots: list[Snapshot] = []
        self.states[0] = loop.eta
        self.current_true[0] = loop.current_true

    def record(self, step: StepRecord) -> None:
        """Store one step."""
        k, K, N = step.step, self.loop.steps, self.loop.n_vehicles
        self.estimates[k] = step.estimate
        self.inputs[k] = step.inputs
        self.fallbacks[k] = step.fallbacks
        self.desired_peaks[k] = step.desired_peaks
        self.covariance_trace[k] = step.covariance_trace
        self.measurement_missing[k] = step.measurement_missing
        results = step.results
        self.solve_times[k] = [result.wall_time_s for result in results]
        self.costs[k] = [result.cost for result in results]
        self.statuses[k] = [result.status.value for result in results]
        names = dict.fromkeys(name for result in results for name in result.components_ms)
        for name in names:  # a vehicle without the component keeps 0 there
            if name not in self.components:
                self.components[name] = np.zeros((K, N))
            self.components[name][k] = [r.components_ms.get(name, 0.0) for r in results]
        self.snapshots.extend(step.snapshots)
        self.states[k + 1] = step.state
        self.current_true[k + 1] = step.current_true

    def result(self, wall_time_s: float) -> SimulationResult:
        """The finished run (Eq. 29 errors and distances computed here)."""
        loop = self.loop
        assert loop.seed is not None
        time = np.arange(loop.steps + 1, dtype=np.float64) * loop.dt
        errors = metrics.tracking_errors(
            loop.formation, time, self.states, loop.scenario.metrics.error_weights
        )
        return SimulationResult(
            scenario=loop.scenario,
            solver=loop.solver_name,
            estimator=loop.estimator_name,
            seed=loop.seed,
            time=time,
            states=self.states,
            inputs=self.inputs,
            current_true=self.current_true,
            current_estimate=self.estimates,
            errors=errors,
            distances=metrics.pairwise_distances(self.states),
            solve_times=self.solve_times,
            costs=self.costs,
            statuses=self.statuses,
            fallbacks=self.fallbacks,
            desired_speed_peak=self.desired_peaks[..., 0],
            desired_yaw_rate_peak=self.desired_peaks[..., 1],
            current_covariance_trace=self.covariance_trace,
            measurement_missing=self.measurement_missing,
            components=types.MappingProxyType(self.components),
            wall_time_s=wall_time_s,
            snapshots=tuple(self.snapshots),
            solver_options=types.MappingProxyType(options_of(loop.backend)),
            estimator_options=types.MappingProxyType(options_of(loop.estimator)),
        )


def run_loop(loop: ClosedLoop, seed: int | None = None, progress: bool = False) -> SimulationResult:
    """Reset ``loop`` with ``seed``, run it to the end and return the recorded result."""
    start = wall_clock.perf_counter()
    loop.reset(seed)
    recorder = Recorder(loop)
    label = f"{loop.scenario.name} [{loop.solver_name}]"
    for _ in tqdm(range(loop.steps), desc=label, disable=not progress, unit="step"):
        recorder.record(loop.step())
    elapsed = wall_clock.perf_counter() - start
    return dataclasses.replace(recorder.result(elapsed), loop_time_s=elapsed)


def simulate(
    scenario: Scenario,
    solver: str | SolverFactory | None = None,
    estimator: str | EstimatorFactory | None = None,
    seed: int | None = None,
    *,
    progress: bool = False,
    snapshot_steps: Collection[int] = (),
) -> SimulationResult:
    """Run the closed loop of Alg. 1 for ``scenario``.

    Parameters
    ----------
    scenario
        A validated :class:`~rhc_toolbox.config.scenario.Scenario`.
    solver
        A backend name overriding the scenario's (it gets every key of the scenario's
        ``[solver]`` table that applies to it), or a callable ``problem -> Solver``
        for a custom backend.
    estimator
        Override the scenario's estimator by name, or a callable ``setup -> Estimator``
        building one vehicle's custom estimator (see :class:`ClosedLoop`).
    seed
        Override the scenario's seed. Same seed → bit-identical run.
    progress
        Show a progress bar over the control steps.
    snapshot_steps
        Control steps k at which every vehicle's problem is recorded in
        :attr:`SimulationResult.snapshots` (for :func:`rhc_toolbox.compare_solvers`).
    """
    start = wall_clock.perf_counter()
    loop = ClosedLoop(scenario, solver, estimator, snapshot_steps=snapshot_steps)
    result = run_loop(loop, seed, progress)
    return dataclasses.replace(result, wall_time_s=wall_clock.perf_counter() - start)


__all__ = [
    "ClosedLoop",
    "EstimatorFactory",
    "Recorder",
    "SimulationResult",
    "Snapshot",
    "SolveStatus",
    "StepRecord",
    "believed_positions",
    "initial_snapshot",
    "run_loop",
    "simulate",
    "vehicle_parameters",
    "vehicle_problem",
]
