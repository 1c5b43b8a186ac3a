"""The result of one closed-loop run (:class:`SimulationResult`) and problem snapshots.

Pure data with its derived metrics, ``summary.json`` content and atomic save/load; it
sits below the simulator, which fills it through its recorder.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import types
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from rhc_toolbox.config.scenario import Scenario
from rhc_toolbox.control.problem import ProblemParameters
from rhc_toolbox.files import atomic_write
from rhc_toolbox.scenarios import scenario_from_dict
from rhc_toolbox.sim import metrics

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
    "desired_speed_peak",
    "desired_yaw_rate_peak",
    "current_covariance_trace",
    "measurement_missing",
)
_ABSENT_BEFORE_ESTIMATORS = {
    "current_covariance_trace": float("nan"),
    "measurement_missing": False,
}
"""Arrays results saved before issue 9 lack: filled with these values, shaped (K, N)."""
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
    desired_speed_peak, desired_yaw_rate_peak
        The raw peak u_jd and |ω_jd| of every vehicle's desired horizon before they were
        saturated to [0, u_max] and [−ω_max, ω_max], shape (K, N): the transients of
        sharp corners and pattern switches stay visible.
    current_covariance_trace
        Trace of each estimator's current covariance (V_x, V_y block of P) with the
        estimate of that step, shape (K, N); NaN for estimators without one.
    measurement_missing
        True where a vehicle's measurement after step k was missing (non-finite) and
        its estimator made a predict-only step, shape (K, N).
    components
        Per-component solve wall times (ms) by name, each shape (K, N), for backends
        that report them (smc-pso: initialisation, collision_check, repair,
        optimisation); empty otherwise.
    wall_time_s
        Wall time of the whole run, building the problem and the backends included.
    loop_time_s
        Wall time of the control steps alone (``reset`` and every ``step``): what the
        closed loop costs once its backends are built (NaN in results saved before it).
    snapshots
        The problems recorded at the steps asked for with ``simulate(...,
        snapshot_steps=...)``, every vehicle's (in memory only; not saved).
    solver_options, estimator_options
        The options in force of the built backend and estimator, as plain data.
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
    desired_speed_peak: FloatArray
    desired_yaw_rate_peak: FloatArray
    current_covariance_trace: FloatArray
    measurement_missing: npt.NDArray[np.bool_]
    components: Mapping[str, FloatArray]
    wall_time_s: float
    loop_time_s: float = math.nan
    snapshots: tuple[Snapshot, ...] = ()
    solver_options: Mapping[str, Any] = dataclasses.field(
        default_factory=lambda: types.MappingProxyType({})
    )
    estimator_options: Mapping[str, Any] = dataclasses.field(
        default_factory=lambda: types.MappingProxyType({})
    )

    @property
    def config_hash(self) -> str:
        """What defines this run's study cell: a hash of the resolved scenario without
        the seed, with the backend and estimator that ran and their options in force."""
        data = self.scenario.to_dict()
        data.pop("seed")
        data["solver"] = {"name": self.solver, **self.solver_options}
        data["estimator"] = {"name": self.estimator, **self.estimator_options}
        text = json.dumps(data, sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()[:16]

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

    def current_rmse(self) -> FloatArray:
        """Per-vehicle current-estimation RMSE over the whole run (m/s), shape (N,).

        √(mean over steps k of |V̂_c(k) − V_c(k)|²), V̂_c(k) the estimate the controller
        used at step k and V_c(k) the true current during that step.
        """
        K = self.current_estimate.shape[0]
        return metrics.current_rmse(self.current_estimate, self.current_true[:K])

    def summary(self) -> dict[str, Any]:
        """The ``summary.json`` content (DESIGN.md §6)."""
        s = self.scenario
        return {
            "scenario": s.name,
            "solver": self.solver,
            "estimator": self.estimator,
            "seed": self.seed,
            "duration": s.duration,
            "config_hash": self.config_hash,
            "current_speed": s.current.speed,
            "current_kind": s.current.kind,
            "horizon": s.controller.horizon,
            "solver_options": dict(self.solver_options),
            "estimator_options": dict(self.estimator_options),
            "mean_error": float(self.errors.mean()),
            "steady_error": metrics.steady_error(self.time, self.errors, s.metrics.steady_window),
            "current_rmse": {
                "per_vehicle": [float(v) for v in self.current_rmse()],
                "mean": float(np.mean(self.current_rmse())),
            },
            "position_std": s.measurement.position_std,
            "heading_std": s.measurement.heading_std,
            "measurement_missing": int(self.measurement_missing.sum()),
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
            "desired_speed_peak": float(self.desired_speed_peak.max(initial=0.0)),
            "desired_yaw_rate_peak": float(self.desired_yaw_rate_peak.max(initial=0.0)),
            "desired_saturated_steps": int(
                (
                    (self.desired_speed_peak > s.vehicles.u_max)
                    | (self.desired_yaw_rate_peak > s.vehicles.omega_max)
                )
                .any(axis=1)
                .sum()
            ),
            "statuses": {
                str(v): int(c)
                for v, c in zip(*np.unique(self.statuses, return_counts=True), strict=True)
            },
            "wall_time_s": self.wall_time_s,
            "loop_time_s": self.loop_time_s,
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
            "loop_time_s": self.loop_time_s,
            "solver_options": dict(self.solver_options),
            "estimator_options": dict(self.estimator_options),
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
            arrays = {name: data[name] for name in _ARRAYS if name in data.files}
            components = {
                k[len(_COMPONENT) :]: data[k] for k in data.files if k.startswith(_COMPONENT)
            }
        for name, fill in _ABSENT_BEFORE_ESTIMATORS.items():
            arrays.setdefault(name, np.full(arrays["costs"].shape, fill))
        return cls(
            scenario=scenario_from_dict(meta["scenario"]),
            solver=meta["solver"],
            estimator=meta["estimator"],
            seed=meta["seed"],
            wall_time_s=meta["wall_time_s"],
            loop_time_s=meta.get("loop_time_s", math.nan),
            components=types.MappingProxyType(components),
            solver_options=types.MappingProxyType(meta.get("solver_options", {})),
            estimator_options=types.MappingProxyType(meta.get("estimator_options", {})),
            **arrays,
        )
