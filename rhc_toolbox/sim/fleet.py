"""The fleet of RHC controllers (Alg. 1, lines 1–17), one per vehicle.

At each step every vehicle builds its desired horizon from the reference and its
neighbors' last broadcast predictions (shifted one step), solves its own RHC problem
through the solver protocol, and applies the first input; then all vehicles broadcast
their new predictions (a synchronous, Jacobi-style exchange). The solves of one step are
fleet-batched: one call per distinct problem (the full one, and the one pruned to the
reachable neighbors, :mod:`rhc_toolbox.control.reach`).

A failed solve (status not ``ok`` or non-finite inputs) never reaches the plant: the
controller applies the shifted previous plan, or the terminal controller of Eq. 19
when there is none, and records the fallback.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Collection
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from rhc_toolbox import solvers as solver_registry
from rhc_toolbox.config.scenario import Scenario, SolverConfig
from rhc_toolbox.control import reach
from rhc_toolbox.control.problem import BufferedFunction, ProblemParameters, RHCProblem
from rhc_toolbox.sim.links import Links
from rhc_toolbox.sim.quantities import QuantityValues, Snapshot, diagnostic_values
from rhc_toolbox.solvers import Solver, SolveResult
from rhc_toolbox.solvers.base import FleetJob, solve_fleet
from rhc_toolbox.world.fields import make_field
from rhc_toolbox.world.forecast import Forecast, resolve_forecast
from rhc_toolbox.world.formation import (
    DesiredHorizons,
    Formation,
    ReferenceFrames,
    shift_trajectories,
)

FloatArray = npt.NDArray[np.float64]
SolverFactory = Callable[[RHCProblem], Solver]
FRAME_CHUNK = 64
"""Control steps whose reference frames the fleet computes at once."""


FAR_AWAY = 1.0e6
"""Metres by which ``collision_scope = "graph"`` moves a vehicle that is not a graph
neighbour off in each direction: beyond any d_safe, so it enters no penalty."""


def believed_positions(broadcasts: FloatArray, horizon: int) -> FloatArray:
    """Positions every vehicle is believed to have at steps 0..M+1 (Alg. 1 line 1).

    ``broadcasts`` are the last broadcast predictions (N, M+1, 3), made one step ago;
    each is shifted one step and extended at constant velocity. Shape (N, M+2, 2).
    """
    return shift_trajectories(broadcasts[..., :2], horizon + 2)


def fallback_plan(
    previous: FloatArray | None, params: ProblemParameters, problem: RHCProblem
) -> FloatArray:
    """The safe plan after a failed solve: the shifted previous plan, or the Eq. 19
    controller held over the horizon."""
    if previous is not None and np.isfinite(previous).all():
        return problem.split(problem.clip(problem.shift(problem.join(previous))))
    return problem.split(problem.terminal_plan(params))


def initial_snapshot(scenario: Scenario, j: int = 0) -> ProblemParameters:
    """Vehicle ``j``'s problem at t = 0 of ``scenario`` (true initial current, no
    broadcast yet: every vehicle believed to hold its initial pose), as the fleet builds
    it: a realistic single-solve instance for benchmarks."""
    M, dt = scenario.controller.horizon, scenario.controller.dt
    formation = Formation.from_scenario(scenario)
    eta = np.array(scenario.vehicles.initial, dtype=float)
    believed = believed_positions(np.repeat(eta[:, None, :], M + 1, axis=1), M)
    field = make_field(scenario.current)
    field.reset(len(eta), np.random.default_rng(scenario.seed))
    current = field.velocity(eta[:, :2], 0.0)
    desired = formation.desired_horizon(j, 0.0, dt, M, believed)
    time = theta = None
    forecast_config = resolve_forecast(scenario)
    if forecast_config is not None:  # the oracle's correction of a forecast drawn from the seed
        forecast = Forecast(forecast_config)
        theta = forecast.draw(np.random.default_rng(scenario.seed))
        current = current - forecast.velocity(eta[:, :2], 0.0, theta)
        time = np.zeros(1)
    return ProblemParameters(
        eta0=eta[j],
        eta_d=desired.eta_d,
        u_d=desired.u_d,
        omega_d=desired.omega_d,
        current=np.asarray(current[j], dtype=float),
        others=believed[np.arange(len(believed)) != j, : M + 1],
        time=time,
        forecast=theta,
    )


@dataclass(frozen=True)
class ForecastStep:
    """One step's forecast parameters of every vehicle's problem: t_k (N, 1), the issued
    θ (N, n_θ) and its speed bound (for the pruning); ``None`` and 0 without a forecast."""

    time: FloatArray | None
    theta: FloatArray | None
    bound: float

    @classmethod
    def none(cls) -> ForecastStep:
        """No forecast: the paper's prediction."""
        return cls(None, None, 0.0)

    @classmethod
    def at(
        cls, problem: RHCProblem, t: float, theta: FloatArray | None, n_vehicles: int
    ) -> ForecastStep:
        """The parameters at time ``t`` with the issued ``theta`` (checked against the
        problem: a forecast problem needs θ, the paper's refuses one)."""
        if problem.forecast is None:
            if theta is not None:
                raise ValueError("act: a forecast was given but the scenario has none")
            return cls.none()
        if theta is None:
            raise ValueError("act: the scenario has a [forecast]; its θ must be given")
        theta = np.asarray(theta, dtype=float).reshape(-1)
        return cls(
            np.full((n_vehicles, 1), t),
            np.repeat(theta[None], n_vehicles, axis=0),
            problem.forecast.bound(theta),
        )


@dataclass(frozen=True)
class Decision:
    """What the fleet decided at one control step.

    Attributes
    ----------
    results
        Every vehicle's :class:`~rhc_toolbox.solvers.SolveResult`.
    snapshots
        The vehicles' problems, when the step was asked for.
    quantities
        The per-vehicle quantities the fleet produces, by their declared names
        (:class:`~rhc_toolbox.sim.quantities.VehicleQuantities`): ``inputs``,
        ``solve_times``, ``costs``, ``statuses``, ``fallbacks``, the desired peaks,
        ``collision_others`` and the diagnostics ``close_steps`` and ``plan_slack`` (of
        the solver's plan, also where a fallback replaced it).
    """

    results: tuple[SolveResult, ...]
    snapshots: tuple[Snapshot, ...]
    quantities: QuantityValues

    @property
    def inputs(self) -> FloatArray:
        """Inputs [u, ω] to apply, (N, 2): the first of each plan."""
        return self.quantities["inputs"]


class ControllerFleet:
    """Every vehicle's controller, built once for a scenario and a backend.

    Parameters
    ----------
    scenario
        The scenario, whose ``[solver]`` names the backend (unless ``factory`` is given).
    factory
        A callable ``problem -> Solver`` for a custom backend, or ``None``.
    snapshot_steps
        Control steps k at which every vehicle's problem is kept in the decision.
    diagnostics
        Ask every solve for its :class:`~rhc_toolbox.solvers.base.SolveDiagnostics`
        (recorded as ``close_steps`` and ``plan_slack``; −1 and NaN without).
    """

    def __init__(
        self,
        scenario: Scenario,
        factory: SolverFactory | None = None,
        snapshot_steps: Collection[int] = (),
        diagnostics: bool = False,
    ) -> None:
        self.scenario = scenario
        self.diagnostics = diagnostics
        self.n_vehicles = scenario.vehicles.count
        self.horizon, self.dt = scenario.controller.horizon, scenario.controller.dt
        self.steps = scenario.steps
        self.snapshot_steps = frozenset(snapshot_steps)
        self.problem = RHCProblem.from_scenario(scenario)
        self.formation = Formation.from_scenario(scenario)
        self._factory = factory
        self._problems: dict[int, RHCProblem] = {self.problem.settings.n_others: self.problem}
        self._backends: dict[int, Solver] = {}
        slots = scenario.controller.collision_slots
        self.collision_slots = slots if 0 < slots < self.n_vehicles - 1 else 0
        self._rollout = BufferedFunction(self.problem.rollout.map(self.n_vehicles))
        self.backend_for(self.problem.settings.n_others)  # built here, not inside a step
        if self.collision_slots:
            self.backend_for(self.collision_slots)
        N = self.n_vehicles
        # row j: the other vehicles' indices, in order
        self._others_index = np.array(
            [[i for i in range(N) if i != j] for j in range(N)], dtype=np.intp
        ).reshape(N, N - 1)
        # the graph reading (collision_scope = "graph"): which others each vehicle sees
        neighbours = [set(n) for n in self.formation.neighbors]
        self._unseen = np.array(
            [[i not in neighbours[j] for i in row] for j, row in enumerate(self._others_index)],
            dtype=bool,
        ).reshape(N, N - 1)
        self.broadcasts = np.zeros((N, self.horizon + 1, 3))
        comm = scenario.communication
        self.links = None if comm.perfect else Links(comm, N)
        self.plans: list[FloatArray | None] = [None] * N
        self._plan_z = np.zeros((N, self.problem.n_z))
        self._frame_chunk: tuple[int, ReferenceFrames | None] = (0, None)
        self._rngs: list[np.random.Generator] = []
        self._forecast = ForecastStep.none()
        self._margins: BufferedFunction | None = None  # pair_slack's, built on first use
        self._changed: frozenset[int] = frozenset()  # vehicles of change_backend
        self._changed_solver: SolverConfig | None = None
        self._changed_backends: dict[int, Solver] = {}

    def problem_for(self, n_others: int) -> RHCProblem:
        """The problem whose collision terms hold ``n_others`` other vehicles (built once)."""
        if n_others not in self._problems:
            settings = dataclasses.replace(self.problem.settings, n_others=n_others)
            self._problems[n_others] = RHCProblem(settings)
        return self._problems[n_others]

    def backend_for(self, n_others: int) -> Solver:
        """The backend of :meth:`problem_for` ``(n_others)``, built on first use (the
        fleet builds those it uses, the full problem's and the pruned one's, up front)."""
        if n_others not in self._backends:
            problem = self.problem_for(n_others)
            s = self.scenario.solver
            self._backends[n_others] = (
                self._factory(problem)
                if self._factory is not None
                else solver_registry.make(s.name, problem, s.options)
            )
        return self._backends[n_others]

    def change_backend(self, solver: SolverConfig, vehicles: Collection[int]) -> None:
        """From the next step on, ``vehicles`` solve with ``solver`` (a validated
        ``[solver]`` table), the others as before: a counterfactual replay's
        intervention (:mod:`rhc_toolbox.sim.replay`). The plans, warm starts and random
        streams carry over; what the old backend kept between solves (IPOPT's
        remembered multipliers) does not. :meth:`reset` undoes the change."""
        self._changed = frozenset(vehicles)
        self._changed_solver = solver
        self._changed_backends = {}

    def redraw_streams(self, vehicles: Collection[int], seed: int) -> None:
        """Give ``vehicles`` new solver random streams, drawn from ``seed`` and the
        vehicle's index (a replay's perturbation control, :mod:`rhc_toolbox.sim.replay`)."""
        for j in vehicles:
            self._rngs[j] = np.random.default_rng(np.random.SeedSequence([seed, j]))

    def _backend_of(self, vehicle: int, n_others: int) -> Solver:
        """The backend ``vehicle`` solves with when its collision terms hold ``n_others``."""
        if vehicle not in self._changed or self._changed_solver is None:
            return self.backend_for(n_others)
        if n_others not in self._changed_backends:
            s = self._changed_solver
            self._changed_backends[n_others] = solver_registry.make(
                s.name, self.problem_for(n_others), s.options
            )
        return self._changed_backends[n_others]

    @property
    def backend(self) -> Solver:
        """The backend of the first solves: the pruned problem's with ``collision_slots``,
        else the full problem's."""
        return self.backend_for(self.collision_slots or self.problem.settings.n_others)

    def reset(
        self,
        eta: FloatArray,
        rngs: list[np.random.Generator],
        link_rng: np.random.Generator | None = None,
    ) -> None:
        """Start a run from the true initial poses ``eta`` (N, 3), before t = 0: every
        vehicle believed to hold its pose, no plan yet; ``rngs`` are the vehicles'
        solver streams, ``link_rng`` the links' (with imperfect ``[communication]``). A
        backend with a ``reset()`` method (state across solves, e.g. IPOPT's remembered
        multipliers) has it called."""
        for backend in self._backends.values():
            reset_backend = getattr(backend, "reset", None)
            if callable(reset_backend):
                reset_backend()
        self._rngs = rngs
        self.change_backend(self.scenario.solver, ())
        self.broadcasts = np.repeat(eta[:, None, :], self.horizon + 1, axis=1)
        if self.links is not None:
            self.links.reset(self.broadcasts, link_rng or np.random.default_rng(0))
        self.plans = [None] * self.n_vehicles
        self._plan_z = np.zeros((self.n_vehicles, self.problem.n_z))
        self._frame_chunk = (0, None)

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
            pruned = reach.prune(
                params, self.problem.settings, self.collision_slots, keep, self._forecast.bound
            )
            if pruned is not None:
                return pruned, self.collision_slots
        return params, self.problem.settings.n_others

    def act(
        self, k: int, pose: FloatArray, estimate: FloatArray, forecast: FloatArray | None = None
    ) -> Decision:
        """Control step ``k`` of every vehicle from the poses ``pose`` (N, 3) its
        controller uses and its estimate V̂_c (N, 2): desired horizons, solves,
        fallbacks, then the broadcast of every new prediction. With ``[forecast]``,
        ``forecast`` is the issued forecast's θ in force (the same for every vehicle)
        and the estimates are the forecast's corrections."""
        N, M, problem = self.n_vehicles, self.horizon, self.problem
        self._forecast = ForecastStep.at(problem, k * self.dt, forecast, N)
        if self.links is None:  # the paper's exchange: every broadcast of step k − 1
            believed = believed_positions(self.broadcasts, M)
            horizons = self.formation.desired_horizons_at(self._frames(k), self.dt, believed)
            reachable = (
                reach.reachable_fleet(
                    pose, estimate, believed[:, : M + 1], problem.settings, self._forecast.bound
                )
                if self.collision_slots
                else None
            )
            others = believed[self._others_index][:, :, : M + 1]  # (N, N−1, M+1, 2)
            plan_age = np.ones(N, dtype=np.int64)
        else:
            horizons, reachable, others, plan_age = self._received(k, pose, estimate)
        others = self._read_others(others)
        P, every = problem.pack_fleet(
            pose,
            horizons.eta_d,
            horizons.u_d,
            horizons.omega_d,
            estimate,
            others,
            self._forecast.time,
            self._forecast.theta,
        )
        collision_others = np.zeros(N, dtype=int)
        snapshots: list[Snapshot] = []
        groups: dict[tuple[int, bool], list[tuple[int, FleetJob]]] = {}
        for j, params in enumerate(every):
            # the previous plan shifted (its decision vector was kept at the last step)
            warm = None if self.plans[j] is None else problem.shift(self._plan_z[j])
            if k in self.snapshot_steps:
                snapshots.append(Snapshot(k, j, params, warm))
            keep = None if reachable is None else reachable[j]
            solve_params, n_others = self._collision_terms(params, keep)
            collision_others[j] = n_others
            packed = P[j] if solve_params is params else None
            job = FleetJob(solve_params, warm, self._rngs[j], packed, self.diagnostics)
            groups.setdefault((n_others, j in self._changed), []).append((j, job))
        solved: dict[int, SolveResult] = {}
        for (n_others, _), members in groups.items():  # one fleet-batched call per backend
            backend = self._backend_of(members[0][0], n_others)
            batch = solve_fleet(backend, [job for _, job in members])
            solved.update((j, result) for (j, _), result in zip(members, batch, strict=True))
        results = tuple(solved[j] for j in range(N))
        all_plans = np.stack([result.inputs for result in results])  # (N, M, 2)
        fallbacks = np.zeros(N, dtype=bool)
        usable = np.isfinite(all_plans).all(axis=(1, 2))
        if not (usable.all() and all(result.status.ok for result in results)):
            usable &= np.array([result.status.ok for result in results])
            for failed in np.flatnonzero(~usable).tolist():  # fall back to a safe plan
                all_plans[failed] = fallback_plan(self.plans[failed], every[failed], problem)
                fallbacks[failed] = True
        self.plans = list(all_plans)
        self._broadcast(all_plans, pose, estimate)
        if self.links is not None:
            self.links.send(k, self.broadcasts)
        inputs = all_plans[:, 0].copy()
        found = [result.diagnostics for result in results]
        diagnosed = diagnostic_values(found)
        if self.diagnostics:
            diagnosed["pair_slack"] = self.pair_slack(all_plans, P)
        return Decision(
            results=results,
            snapshots=tuple(snapshots),
            quantities={
                "inputs": inputs,
                "solve_times": np.array([r.wall_time_s for r in results]),
                "costs": np.array([r.cost for r in results]),
                "statuses": np.array([r.status.value for r in results]),
                "fallbacks": fallbacks,
                "desired_speed_peak": horizons.u_d_peak,
                "desired_yaw_rate_peak": horizons.omega_d_peak,
                "collision_others": collision_others,
                "plan_age": plan_age,
                **diagnosed,
            },
        )

    def _read_others(self, others: FloatArray) -> FloatArray:
        """The other vehicles' predicted positions (N, N−1, M+1, 2) as the scenario's
        reading of the paper has its collision terms see them
        (:class:`~rhc_toolbox.config.scenario.ControllerConfig`): held at their position
        now (``neighbour_prediction = "pose"``), and only the graph neighbours in reach
        (``collision_scope = "graph"``: the rest :data:`FAR_AWAY` off)."""
        controller = self.scenario.controller
        if controller.neighbour_prediction == "pose":
            others = np.repeat(others[:, :, :1], others.shape[2], axis=2)
        if controller.collision_scope == "graph" and self._unseen.any():
            others = others.copy()
            others[self._unseen] += FAR_AWAY
        return others

    def pair_slack(self, all_plans: FloatArray, P: FloatArray) -> FloatArray:
        """(N, N): ``[j, i]`` the smallest predicted distance over m = 1..M of vehicle
        j's applied plan (``all_plans[j]``) to what j believed of vehicle i (the full
        problem's parameters ``P[j]``), minus d_safe; NaN at i = j. The diagnostic
        ``pair_slack``: ``plan_slack`` per other vehicle."""
        N, M, n_o = self.n_vehicles, self.horizon, self.problem.settings.n_others
        out = np.full((N, N), np.nan)
        if n_o == 0:
            return out
        if self._margins is None:
            self._margins = BufferedFunction(self.problem.collision_margins.map(N))
        plans = all_plans.transpose(0, 2, 1).reshape(N, -1)  # problem.join of each plan
        margins = self._margins(plans.T, P.T)[0].T.reshape(N, M, n_o).min(axis=1)
        d_safe = float(self.problem.settings.d_safe)
        slack = np.sqrt(np.maximum(margins + d_safe**2, 0.0)) - d_safe
        np.put_along_axis(out, self._others_index, slack, axis=1)
        return out

    def _received(
        self, k: int, pose: FloatArray, estimate: FloatArray
    ) -> tuple[DesiredHorizons, npt.NDArray[np.bool_] | None, FloatArray, npt.NDArray[np.int64]]:
        """Over imperfect links: every receiver's own beliefs (:class:`Links`), so its
        desired horizon, reachable set and collision terms come from the plans it has;
        (horizons, reachable or None, others (N, N−1, M+1, 2), plan age (N,))."""
        assert self.links is not None
        N, M, settings = self.n_vehicles, self.horizon, self.problem.settings
        beliefs, age = self.links.beliefs(k, M + 2)  # (receiver, sender, M+2, 2)
        frames = self._frames(k)
        per = [self.formation.desired_horizons_at(frames, self.dt, beliefs[j]) for j in range(N)]
        horizons = DesiredHorizons(
            *(
                np.stack([getattr(h, f.name)[j] for j, h in enumerate(per)])
                for f in dataclasses.fields(DesiredHorizons)
            )
        )
        reachable = (
            np.stack(
                [
                    reach.reachable_fleet(
                        pose, estimate, beliefs[j][:, : M + 1], settings, self._forecast.bound
                    )[j]
                    for j in range(N)
                ]
            )
            if self.collision_slots
            else None
        )
        receivers = np.arange(N)[:, None]
        others = beliefs[receivers, self._others_index][:, :, : M + 1]
        plan_age = np.take_along_axis(age, self._others_index, axis=1).max(axis=1, initial=1)
        return horizons, reachable, others, plan_age.astype(np.int64)

    def _broadcast(self, all_plans: FloatArray, pose: FloatArray, estimate: FloatArray) -> None:
        """Every vehicle's predicted trajectory of its plan, from one mapped rollout; a
        vehicle whose prediction is not finite broadcasts its pose held over the horizon."""
        N, M = self.n_vehicles, self.horizon
        plans = all_plans.transpose(0, 2, 1).reshape(N, -1)  # problem.join of each plan
        packed = self.problem.rollout_parameters(
            pose, estimate, self._forecast.time, self._forecast.theta
        )
        predicted = self._rollout(plans.T, packed.T)[0].T.reshape(N, M + 1, 3)
        self._plan_z = plans
        finite = np.isfinite(predicted).all(axis=(1, 2))
        if not finite.all():
            predicted[~finite] = pose[~finite][:, None, :]
        self.broadcasts = predicted
