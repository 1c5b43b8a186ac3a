"""Closed-loop distributed RHC simulation (Alg. 1) and its result type.

At each step every vehicle builds its desired horizon from the reference and its
neighbors' last broadcast predictions (shifted one step), solves its own RHC problem
through the solver protocol, and applies the first input; then all vehicles broadcast
their new predictions (a synchronous, Jacobi-style exchange). The plant integrates the
true per-vehicle currents with RK4; an estimator supplies V̂_c to the controllers.

A failed solve (status not ``ok`` or non-finite inputs) never reaches the plant: the
controller applies the shifted previous plan, or the terminal controller of Eq. 19
when there is none, and records the fallback.
"""

from __future__ import annotations

import dataclasses
import json
import time as wall_clock
import types
from collections.abc import Callable, Collection, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from tqdm import tqdm

from rhc_toolbox import metrics, model
from rhc_toolbox import solvers as solver_registry
from rhc_toolbox.config import from_mapping, to_plain
from rhc_toolbox.currents import GaussMarkovCurrent
from rhc_toolbox.errors import ScenarioError
from rhc_toolbox.estimators import Observation, make_estimator
from rhc_toolbox.files import atomic_write
from rhc_toolbox.formation import Formation, shift_trajectory
from rhc_toolbox.options import ESTIMATOR_OPTIONS, SOLVER_OPTIONS
from rhc_toolbox.problem import ProblemParameters, RHCProblem
from rhc_toolbox.reference import PolylineReference
from rhc_toolbox.scenario import Scenario, scenario_from_dict
from rhc_toolbox.solvers import Solver, SolveStatus

FloatArray = npt.NDArray[np.float64]

_ARRAYS = (
    "time",
    "states",
    "inputs",
    "current_true",
    "current_estimate",
    "errors",
    "distances",
    "solve_times",
    "costs",
    "statuses",
    "fallbacks",
)
_COMPONENT = "component__"


@dataclass(frozen=True)
class Snapshot:
    """One vehicle's RHC problem at one step of a run, as its solver saw it.

    Attributes
    ----------
    step
        Control step k (t = k·δt).
    vehicle
        0-based vehicle index j.
    params
        The problem data: measured pose, desired horizon, current estimate and the
        others' believed positions.
    warm_start
        The decision vector (2M,) the solver was given (the shifted previous plan), or
        ``None`` at the first step.
    """

    step: int
    vehicle: int
    params: ProblemParameters
    warm_start: FloatArray | None


@dataclass(frozen=True)
class SimulationResult:
    """Arrays and metadata of one closed-loop run.

    Attributes
    ----------
    scenario
        The validated scenario that was run.
    solver, estimator
        Backend and estimator names.
    seed
        The run's seed.
    time
        Sample times t_k, shape (K+1,).
    states
        True poses, shape (K+1, N, 3).
    inputs
        Applied inputs [u, ω], shape (K, N, 2).
    current_true
        True current velocities, shape (K+1, N, 2).
    current_estimate
        Estimates used by the controllers, shape (K, N, 2).
    errors
        e(t) of Eq. 29, shape (K+1,).
    distances
        Pairwise distances, shape (K+1, n_pairs), columns as :attr:`pairs`.
    solve_times
        Per-vehicle solve wall times (s), shape (K, N).
    costs
        Shared cost of the applied plan's solve, shape (K, N).
    statuses
        Solver status values, shape (K, N).
    fallbacks
        True where the fallback plan was applied, shape (K, N).
    components
        Per-component solve wall times (ms) by name, each shape (K, N), for backends
        that report them (smc-pso: initialisation, collision_check, repair,
        optimisation); empty otherwise.
    wall_time_s
        Wall time of the whole run.
    snapshots
        The problems recorded at the steps asked for with ``simulate(...,
        snapshot_steps=...)``, every vehicle's (in memory only; not saved).
    """

    scenario: Scenario
    solver: str
    estimator: str
    seed: int
    time: FloatArray
    states: FloatArray
    inputs: FloatArray
    current_true: FloatArray
    current_estimate: FloatArray
    errors: FloatArray
    distances: FloatArray
    solve_times: FloatArray
    costs: FloatArray
    statuses: npt.NDArray[np.str_]
    fallbacks: npt.NDArray[np.bool_]
    components: Mapping[str, FloatArray]
    wall_time_s: float
    snapshots: tuple[Snapshot, ...] = ()

    @property
    def pairs(self) -> tuple[tuple[int, int], ...]:
        """Vehicle pairs (0-based) naming the columns of :attr:`distances`."""
        return metrics.vehicle_pairs(self.states.shape[1])

    @property
    def collision_threshold(self) -> float:
        """2ρ: a pairwise distance below it is a collision."""
        return 2.0 * self.scenario.vehicles.radius

    def collision_events(self) -> list[metrics.CollisionEvent]:
        """All collision events of the run."""
        return metrics.collision_events(
            self.time, self.distances, self.collision_threshold, self.pairs
        )

    def collisions_per_window(self) -> tuple[int, ...]:
        """0/1 collision observation per corner window (DESIGN.md §3)."""
        return metrics.collisions_per_window(
            self.time,
            self.distances,
            self.collision_threshold,
            self.scenario.metrics.collision_windows,
        )

    def summary(self) -> dict[str, Any]:
        """The ``summary.json`` content (DESIGN.md §6)."""
        s = self.scenario
        return {
            "scenario": s.name,
            "solver": self.solver,
            "estimator": self.estimator,
            "seed": self.seed,
            "duration": s.duration,
            "mean_error": float(self.errors.mean()),
            "steady_error": metrics.steady_error(self.time, self.errors, s.metrics.steady_window),
            "collisions_per_window": list(self.collisions_per_window()),
            "collision_events": [e.to_dict() for e in self.collision_events()],
            "min_distance": float(self.distances.min()) if self.distances.size else None,
            "collision_threshold": self.collision_threshold,
            "d_safe": s.controller.d_safe,
            "d_safe_formula": s.d_safe_formula,
            "solve_time_ms": metrics.solve_time_stats(self.solve_times),
            "solve_components_ms": {
                name: float(np.median(values)) for name, values in self.components.items()
            },
            "fallbacks": int(self.fallbacks.sum()),
            "statuses": {
                str(v): int(c)
                for v, c in zip(*np.unique(self.statuses, return_counts=True), strict=True)
            },
            "wall_time_s": self.wall_time_s,
        }

    def save(self, directory: str | Path) -> Path:
        """Write ``result.npz`` and ``summary.json`` into ``directory``, each atomically."""
        out = Path(directory)
        out.mkdir(parents=True, exist_ok=True)
        meta = {
            "scenario": self.scenario.to_dict(),
            "solver": self.solver,
            "estimator": self.estimator,
            "seed": self.seed,
            "wall_time_s": self.wall_time_s,
        }
        arrays = {name: getattr(self, name) for name in _ARRAYS}
        arrays.update({f"{_COMPONENT}{k}": v for k, v in self.components.items()})
        atomic_write(
            out / "result.npz", lambda f: np.savez_compressed(f, meta=json.dumps(meta), **arrays)
        )
        text = json.dumps(self.summary(), indent=2) + "\n"
        atomic_write(out / "summary.json", lambda f: f.write(text.encode()))
        return out

    @classmethod
    def load(cls, directory: str | Path) -> SimulationResult:
        """Read a result written by :meth:`save`."""
        with np.load(Path(directory) / "result.npz", allow_pickle=False) as data:
            meta = json.loads(str(data["meta"]))
            arrays = {name: data[name] for name in _ARRAYS}
            components = {
                k[len(_COMPONENT) :]: data[k] for k in data.files if k.startswith(_COMPONENT)
            }
        return cls(
            scenario=scenario_from_dict(meta["scenario"]),
            solver=meta["solver"],
            estimator=meta["estimator"],
            seed=meta["seed"],
            wall_time_s=meta["wall_time_s"],
            components=types.MappingProxyType(components),
            **arrays,
        )


def solver_options_for(scenario: Scenario, name: str) -> Any:
    """Options for backend ``name`` in ``scenario``: the scenario's ``[solver]`` options
    when it configures that backend, else the defaults with the shared fields (e.g.
    ``particles``, ``generations``) carried over."""
    configured = scenario.solver.options
    if name == scenario.solver.name:
        return configured
    cls = SOLVER_OPTIONS[name]
    own = {f.name for f in dataclasses.fields(cls)}
    shared = {k: v for k, v in to_plain(configured).items() if k in own}
    return from_mapping(cls, shared, "solver")


def believed_positions(broadcasts: FloatArray, horizon: int) -> FloatArray:
    """Positions every vehicle is believed to have at steps 0..M+1 (Alg. 1 line 1).

    ``broadcasts`` are the last broadcast predictions (N, M+1, 3), made one step ago;
    each is shifted one step and extended at constant velocity. Shape (N, M+2, 2).
    """
    return np.stack([shift_trajectory(b, horizon + 2)[:, :2] for b in broadcasts])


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
    """Vehicle ``j``'s RHC problem data at time ``t`` (Eq. 2–4 desired horizon).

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
    return ProblemParameters(
        eta0=np.asarray(eta, dtype=float),
        eta_d=desired.eta_d,
        u_d=desired.u_d,
        omega_d=desired.omega_d,
        current=np.asarray(current, dtype=float),
        others=np.delete(believed, j, axis=0)[:, : horizon + 1],
    )


def initial_snapshot(scenario: Scenario, j: int = 0) -> ProblemParameters:
    """Vehicle ``j``'s problem at t = 0 of ``scenario`` (true initial current), as the
    simulator builds it: a realistic single-solve instance for benchmarks."""
    M, dt = scenario.controller.horizon, scenario.controller.dt
    formation = Formation.from_config(
        scenario.formation, PolylineReference.from_config(scenario.reference)
    )
    eta = np.array(scenario.vehicles.initial, dtype=float)
    broadcasts = np.repeat(eta[:, None, :], M + 1, axis=1)
    current = GaussMarkovCurrent(
        scenario.current, len(eta), np.random.default_rng(scenario.seed)
    ).velocity()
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


def simulate(
    scenario: Scenario,
    solver: str | SolverFactory | None = None,
    estimator: str | None = None,
    seed: int | None = None,
    *,
    progress: bool = False,
    snapshot_steps: Collection[int] = (),
) -> SimulationResult:
    """Run the closed loop of Alg. 1 for ``scenario``.

    Parameters
    ----------
    scenario
        A validated :class:`~rhc_toolbox.scenario.Scenario`.
    solver
        A backend name overriding the scenario's (options shared with the scenario's
        configured backend carry over), or a callable ``problem -> Solver`` for a
        custom backend.
    estimator
        Override the scenario's estimator by name.
    seed
        Override the scenario's seed. Same seed → bit-identical run.
    progress
        Show a progress bar over the control steps.
    snapshot_steps
        Control steps k at which every vehicle's problem is recorded in
        :attr:`SimulationResult.snapshots` (for :func:`rhc_toolbox.compare_solvers`).
    """
    start = wall_clock.perf_counter()
    factory: SolverFactory | None = None
    if callable(solver):
        factory, solver_name = solver, ""
    else:
        solver_name = solver or scenario.solver.name
    estimator_name = estimator or scenario.estimator.name
    seed = scenario.seed if seed is None else seed
    if factory is None and solver_name not in SOLVER_OPTIONS:
        raise ScenarioError(
            "solver.name",
            f"unknown solver {solver_name!r}; available: {', '.join(solver_registry.available())}",
        )
    solver_options = None if factory is not None else solver_options_for(scenario, solver_name)
    if estimator_name not in ESTIMATOR_OPTIONS:
        raise ScenarioError(
            "estimator.name",
            f"unknown estimator {estimator_name!r}; available: {', '.join(ESTIMATOR_OPTIONS)}",
        )
    estimator_options = (
        scenario.estimator.options
        if estimator_name == scenario.estimator.name
        else ESTIMATOR_OPTIONS[estimator_name]()
    )

    N = scenario.vehicles.count
    M, dt = scenario.controller.horizon, scenario.controller.dt
    K = scenario.steps
    outside = sorted(k for k in set(snapshot_steps) if not 0 <= k < K)
    if outside:
        raise ScenarioError("snapshot_steps", f"must be control steps 0..{K - 1} (got {outside})")
    streams = np.random.SeedSequence(seed).spawn(2 + N)
    current_rng, noise_rng = (np.random.default_rng(s) for s in streams[:2])
    solver_rngs = [np.random.default_rng(s) for s in streams[2:]]

    problem = RHCProblem.from_scenario(scenario)
    backend: Solver = (
        factory(problem)
        if factory is not None
        else solver_registry.make(solver_name, problem, solver_options)
    )
    solver_name = solver_name or backend.name
    formation = Formation.from_config(
        scenario.formation, PolylineReference.from_config(scenario.reference)
    )
    plant_step = model.plant_step_function(dt, N)
    currents = GaussMarkovCurrent(scenario.current, N, current_rng)
    est = make_estimator(estimator_name, currents.velocity(), estimator_options)
    meas = scenario.measurement
    noise_scale = np.array([meas.position_std, meas.position_std, meas.heading_std])

    def measure(eta: FloatArray) -> FloatArray:
        if not noise_scale.any():
            return eta.copy()
        return np.asarray(eta + noise_scale * noise_rng.standard_normal(eta.shape), dtype=float)

    eta = np.array(scenario.vehicles.initial, dtype=float)
    states = np.zeros((K + 1, N, 3))
    current_true = np.zeros((K + 1, N, 2))
    inputs = np.zeros((K, N, 2))
    estimates = np.zeros((K, N, 2))
    solve_times = np.zeros((K, N))
    costs = np.zeros((K, N))
    statuses = np.empty((K, N), dtype="<U16")
    fallbacks = np.zeros((K, N), dtype=bool)
    components: dict[str, FloatArray] = {}
    states[0] = eta
    current_true[0] = currents.velocity()
    broadcasts = np.repeat(eta[:, None, :], M + 1, axis=1)  # stationary before t = 0
    plans: list[FloatArray | None] = [None] * N
    record = frozenset(snapshot_steps)
    snapshots: list[Snapshot] = []
    measured = measure(eta)

    for k in tqdm(
        range(K), desc=f"{scenario.name} [{solver_name}]", disable=not progress, unit="step"
    ):
        t = k * dt
        believed = believed_positions(broadcasts, M)
        new_broadcasts = np.empty_like(broadcasts)
        estimates[k] = est.x
        for j in range(N):
            params = vehicle_parameters(formation, j, t, dt, M, measured[j], believed, est.x[j])
            previous_plan = plans[j]
            warm = None if previous_plan is None else problem.shift(problem.join(previous_plan))
            if k in record:
                snapshots.append(Snapshot(k, j, params, warm))
            result = backend.solve(params, warm, solver_rngs[j])
            plan = result.inputs
            if not (result.status.ok and np.isfinite(plan).all()):
                plan = _fallback_plan(plans[j], params, problem)
                fallbacks[k, j] = True
            plans[j] = plan
            inputs[k, j] = plan[0]
            solve_times[k, j] = result.wall_time_s
            costs[k, j] = result.cost
            statuses[k, j] = result.status.value
            for name, ms in result.components_ms.items():
                components.setdefault(name, np.zeros((K, N)))[k, j] = ms
            predicted = problem.trajectory(problem.join(plan), problem.pack(params))
            new_broadcasts[j] = (
                predicted
                if np.isfinite(predicted).all()
                else np.repeat(measured[j][None], M + 1, axis=0)
            )
        broadcasts = new_broadcasts
        eta = np.asarray(plant_step(eta.T, inputs[k].T, current_true[k].T)).T
        currents.step()
        states[k + 1] = eta
        current_true[k + 1] = currents.velocity()
        previous, measured = measured, measure(eta)
        est.update(Observation(t + dt, dt, previous, measured, inputs[k], current_true[k + 1]))

    time = np.arange(K + 1, dtype=np.float64) * dt
    errors = metrics.tracking_errors(formation, time, states, scenario.metrics.error_weights)
    return SimulationResult(
        scenario=scenario,
        solver=solver_name,
        estimator=estimator_name,
        seed=seed,
        time=time,
        states=states,
        inputs=inputs,
        current_true=current_true,
        current_estimate=estimates,
        errors=errors,
        distances=metrics.pairwise_distances(states),
        solve_times=solve_times,
        costs=costs,
        statuses=statuses,
        fallbacks=fallbacks,
        components=types.MappingProxyType(components),
        wall_time_s=wall_clock.perf_counter() - start,
        snapshots=tuple(snapshots),
    )


__all__ = [
    "SimulationResult",
    "Snapshot",
    "SolveStatus",
    "believed_positions",
    "initial_snapshot",
    "simulate",
    "solver_options_for",
    "vehicle_parameters",
]
