"""The result of one closed-loop run (:class:`SimulationResult`).

Pure data with its derived metrics, ``summary.json`` content and atomic save/load; it
sits below the simulator, which fills it through its recorder. Its per-vehicle arrays
are the quantities declared once in :mod:`rhc_toolbox.sim.quantities`.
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
from rhc_toolbox.files import atomic_write
from rhc_toolbox.scenarios import scenario_from_dict
from rhc_toolbox.sim import metrics
from rhc_toolbox.sim.quantities import Snapshot, VehicleQuantities, quantities
from rhc_toolbox.solvers.base import DEPTH_EDGES

FloatArray = npt.NDArray[np.float64]

_RUN_ARRAYS = ("time", "errors", "distances")
"""The run's arrays that are not per-vehicle quantities."""
_COMPONENT = "component__"

HEADLINE_KEYS = (
    "scenario",
    "solver",
    "estimator",
    "seed",
    "mean_error",
    "steady_error",
    "current_rmse",
    "collisions_per_window",
    "min_distance",
    "solve_time_ms",
    "fallbacks",
    "wall_time_s",
)
"""The ``summary.json`` entries ``rhc-toolbox run`` prints: what a run is and how it went."""

CONTRACT_KEYS = (
    "scenario",
    "solver",
    "estimator",
    "seed",
    "mean_error",
    "steady_error",
    "collisions_per_window",
    "collision_events",
    "min_distance",
    "solve_time_ms",
    "wall_time_s",
    "current_speed",
    "solver_options",
    "estimator_options",
    "horizon",
    "config_hash",
    "current_rmse",
)
"""The ``summary.json`` entries DESIGN.md §6 promises users (more are welcome)."""


@dataclass(frozen=True, kw_only=True)
class SimulationResult(VehicleQuantities):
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
    errors
        e(t) of Eq. 29, shape (K+1,).
    distances
        Pairwise distances, shape (K+1, n_pairs), columns as :attr:`pairs`.
    states, current_true, inputs, current_estimate, solve_times, costs, statuses, ...
        Every per-vehicle quantity of
        :class:`~rhc_toolbox.sim.quantities.VehicleQuantities`, stacked over the run:
        (K+1, N, ...) for the states after each step (the initial one first), (K, N,
        ...) for the rest.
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
    diagnostics
        Whether the run recorded the solvers' diagnostics (``simulate(...,
        diagnostics=True)``): then ``close_steps``, ``plan_slack`` and the two arrays
        below are saved, and ``summary.json`` has a ``diagnostics`` entry
        (:func:`diagnostics_summary`); without, none of them is saved.
    convergence_steps
        The control steps whose convergence histories were kept, (S,) (every
        :data:`~rhc_toolbox.sim.loop.HISTORY_EVERY`-th step; empty without diagnostics).
    convergence_history
        Every vehicle's convergence history at those steps, (S, N, H): the best cost after
        each generation (swarms, H = L + 1) or IPOPT's objective per iteration, NaN after a
        history's end.
    """

    scenario: Scenario
    solver: str
    estimator: str
    seed: int
    time: FloatArray
    errors: FloatArray
    distances: FloatArray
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
    diagnostics: bool = False
    convergence_steps: npt.NDArray[np.int64] = dataclasses.field(
        default_factory=lambda: np.zeros(0, dtype=np.int64)
    )
    convergence_history: FloatArray = dataclasses.field(default_factory=lambda: np.zeros((0, 0, 0)))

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
        """The ``summary.json`` content (DESIGN.md §6): the run's settings and metrics,
        and the entry of every quantity that declares one
        (:class:`~rhc_toolbox.sim.quantities.VehicleQuantities`)."""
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
            "collisions_per_window": list(self.collisions_per_window()),
            "collision_events": [e.to_dict() for e in self.collision_events()],
            "min_distance": float(self.distances.min()) if self.distances.size else None,
            "input_variation": metrics.input_variation(self.inputs),
            "held_current_error": metrics.held_current_error(
                self.current_true, s.controller.horizon, s.controller.dt
            ),
            "collision_threshold": self.collision_threshold,
            "d_safe": s.controller.d_safe,
            "d_safe_formula": s.d_safe_formula,
            "solve_components_ms": {
                name: float(np.median(values)) for name, values in self.components.items()
            },
            "desired_saturated_steps": int(
                (
                    (self.desired_speed_peak > s.vehicles.u_max)
                    | (self.desired_yaw_rate_peak > s.vehicles.omega_max)
                )
                .any(axis=1)
                .sum()
            ),
            **{
                q.summary_key: q.summarize(getattr(self, q.name))
                for q in quantities()
                if q.summary_key is not None and q.summarize is not None
            },
            "wall_time_s": self.wall_time_s,
            "loop_time_s": self.loop_time_s,
            **({"diagnostics": diagnostics_summary(self)} if self.diagnostics else {}),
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
        if self.diagnostics:
            meta["diagnostics"] = True
        arrays = {name: getattr(self, name) for name in _RUN_ARRAYS}
        arrays.update(
            {
                q.name: getattr(self, q.name)
                for q in quantities()
                if self.diagnostics or not q.diagnostic
            }
        )
        if self.diagnostics:
            arrays["convergence_steps"] = self.convergence_steps
            arrays["convergence_history"] = self.convergence_history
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
            arrays = {name: data[name] for name in _RUN_ARRAYS}
            steps, n_vehicles = data["costs"].shape
            for q in quantities():
                if q.name in data.files:
                    arrays[q.name] = data[q.name]
                elif q.fill is not None:  # saved before this quantity was recorded
                    shape = (steps + q.sample, n_vehicles, *q.dims(n_vehicles))
                    arrays[q.name] = np.full(shape, q.fill, dtype=q.dtype)
                else:
                    raise KeyError(f"{directory}: result.npz has no {q.name!r} array")
            components = {
                k[len(_COMPONENT) :]: data[k] for k in data.files if k.startswith(_COMPONENT)
            }
            diagnostics = bool(meta.get("diagnostics", False))
            if diagnostics:
                arrays["convergence_steps"] = data["convergence_steps"]
                arrays["convergence_history"] = data["convergence_history"]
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
            diagnostics=diagnostics,
            **arrays,
        )


def generations_to_converge(history: FloatArray, share: float = 0.99) -> int | None:
    """The first generation (iteration) index at which a convergence history has made
    ``share`` of its whole improvement (over its finite values); ``None`` when it has
    fewer than two finite values, 0 when it did not improve."""
    h = history[np.isfinite(history)]
    if h.size < 2:
        return None
    gain = h[0] - h[-1]
    if not gain > 0:
        return 0
    reached = np.flatnonzero(h[0] - h >= share * gain)
    return int(np.flatnonzero(np.isfinite(history))[reached[0]])


def diagnostics_summary(result: SimulationResult) -> dict[str, Any]:
    """The ``summary.json`` ``diagnostics`` entry of a run with diagnostics.

    ``median_generations_to_99pct``: median over the sampled histories of
    :func:`generations_to_converge`; ``sampled_histories``: how many there are;
    ``close_plan_share``: share of the recorded plans with a close step;
    ``close_plans``: their count; ``min_plan_slack``: the smallest slack (m; ``None``
    without other vehicles); ``plans_on_d_safe``: plans whose slack is within
    :data:`ON_D_SAFE` of 0 (a repaired plan lies there); ``initial_swarm``: medians of the
    initial-swarm statistics (``None`` for IPOPT); ``repairs``: Alg. 3's totals over the
    run, by intrusion depth and by first close step, with the plans that came out of a
    repair and the largest change of their first inputs (``None`` without Alg. 3).
    """
    reached = [
        g
        for g in (
            generations_to_converge(h)
            for h in result.convergence_history.reshape(-1, result.convergence_history.shape[-1])
        )
        if g is not None
    ] if result.convergence_history.size else []  # fmt: skip
    recorded = result.close_steps[result.close_steps >= 0]
    slack = result.plan_slack[np.isfinite(result.plan_slack)]
    return {
        "history_every": (
            int(np.diff(result.convergence_steps)[0]) if result.convergence_steps.size > 1 else None
        ),
        "sampled_histories": len(reached),
        "median_generations_to_99pct": float(np.median(reached)) if reached else None,
        "close_plans": int((recorded > 0).sum()),
        "close_plan_share": float((recorded > 0).mean()) if recorded.size else None,
        "min_plan_slack": float(slack.min()) if slack.size else None,
        "plans_on_d_safe": int((np.abs(slack) < ON_D_SAFE).sum()),
        "initial_swarm": _initial_swarm_summary(result),
        "repairs": _repair_summary(result),
    }


ON_D_SAFE = 1e-4
"""A plan lies *on* d_safe when its slack is within this (m) of 0: Alg. 3 moves a
waypoint out to d_safe plus ``repair_margin`` (1e-6 m by default)."""


def _initial_swarm_summary(result: SimulationResult) -> dict[str, float] | None:
    spread = result.initial_spread[np.isfinite(result.initial_spread)]
    if not spread.size:
        return None
    return {
        "median_terminal_spread": float(np.median(spread)),
        "median_u0_std": float(np.nanmedian(result.initial_u0_std)),
        "median_omega0_std": float(np.nanmedian(result.initial_omega0_std)),
        "median_close_share": float(np.nanmedian(result.initial_close_share)),
    }


def _repair_summary(result: SimulationResult) -> dict[str, Any] | None:
    kept = result.repairs_attempted >= 0
    if not kept.any():
        return None
    repaired = result.best_repaired == 1

    def total(values: npt.NDArray[np.int64]) -> list[int]:
        return [int(v) for v in values[kept].sum(axis=0)]

    return {
        "attempted": int(result.repairs_attempted[kept].sum()),
        "applied": int(result.repairs_applied[kept].sum()),
        "depth_edges_m": list(DEPTH_EDGES),
        "attempted_by_depth": total(result.repair_depth_attempted),
        "applied_by_depth": total(result.repair_depth_applied),
        "attempted_by_step": total(result.repair_step_attempted),
        "applied_by_step": total(result.repair_step_applied),
        "repaired_plans": int(repaired.sum()),
        "max_abs_du0": float(np.abs(result.best_du0[repaired]).max()) if repaired.any() else None,
        "max_abs_domega0": (
            float(np.abs(result.best_domega0[repaired]).max()) if repaired.any() else None
        ),
    }
