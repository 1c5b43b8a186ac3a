"""The per-vehicle quantities of the closed loop, declared once.

:class:`VehicleQuantities` lists every quantity the loop produces per vehicle and step:
its name, per-vehicle shape, dtype, whether it is a *sample* (the state after the step,
with the initial value before step 0) and, where it has one, its ``summary.json`` entry.
One step's :class:`~rhc_toolbox.sim.record.StepRecord` holds each as an (N, ...) array;
the run's :class:`~rhc_toolbox.sim.result.SimulationResult` holds each stacked over
steps, (K, N, ...) or (K+1, N, ...) for samples. The recorder, ``result.npz``,
``summary.json`` and loading derive from this declaration: a new quantity is one field
here and one value where the loop computes it.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from rhc_toolbox.control.problem import ProblemParameters
from rhc_toolbox.sim import metrics
from rhc_toolbox.solvers.base import DEPTH_BINS, STEP_BINS, SolveDiagnostics

FloatArray = npt.NDArray[np.float64]
QuantityValues = dict[str, npt.NDArray[Any]]
"""Per-vehicle quantities by their declared names, as a part of the loop produces them."""


VEHICLES = -1
"""A :attr:`Quantity.shape` entry that is the run's number of vehicles N (a per-pair
quantity: one value per other vehicle, the vehicle itself NaN)."""


@dataclass(frozen=True)
class Quantity:
    """How one per-vehicle quantity is stored (the metadata of its field).

    Attributes
    ----------
    name
        Its field name: the attribute of a step record and a result, the key in
        ``result.npz``.
    shape
        Shape per vehicle (``()`` for a scalar).
    dtype
        numpy dtype of the stored array.
    sample
        True for a state after the step: a run stores K + 1 values (the initial one
        first), else K.
    fill
        Value for results saved before the quantity existed; ``None``: always saved.
    diagnostic
        Recorded only by runs with diagnostics (``simulate(..., diagnostics=True)``):
        saved only then (files stay the same size without); without, the run's array is
        a read-only view of ``fill`` (no memory: the record limit of
        :data:`~rhc_toolbox.config.parse.RECORD_BYTES_PER_VEHICLE_STEP` counts the other
        quantities only).
    summary_key, summarize
        Its ``summary.json`` entry and the function of the run's array that gives it
        (none when ``summary_key`` is ``None``).
    """

    name: str
    shape: tuple[int, ...] = ()
    """Per vehicle; an entry :data:`VEHICLES` is the run's number of vehicles N."""
    dtype: str = "float64"
    sample: bool = False
    fill: Any = None
    summary_key: str | None = None
    summarize: Callable[[npt.NDArray[Any]], Any] | None = None
    diagnostic: bool = False

    def dims(self, n_vehicles: int) -> tuple[int, ...]:
        """The per-vehicle shape with :data:`VEHICLES` entries made N."""
        return tuple(n_vehicles if d == VEHICLES else d for d in self.shape)

    def empty(self, steps: int, n_vehicles: int) -> npt.NDArray[Any]:
        """A zeroed run array: (steps [+ 1 for a sample], N, *shape)."""
        shape = (steps + self.sample, n_vehicles, *self.dims(n_vehicles))
        return np.zeros(shape, dtype=self.dtype)

    def filled(self, steps: int, n_vehicles: int) -> npt.NDArray[Any]:
        """A read-only run array of ``fill`` that takes no memory (a broadcast view): a
        diagnostic's array in a run without diagnostics."""
        shape = (steps + self.sample, n_vehicles, *self.dims(n_vehicles))
        return np.broadcast_to(np.asarray(self.fill, dtype=self.dtype), shape)


def _spec(
    shape: tuple[int, ...] = (),
    dtype: str = "float64",
    *,
    sample: bool = False,
    fill: Any = None,
    summary_key: str | None = None,
    summarize: Callable[[npt.NDArray[Any]], Any] | None = None,
    diagnostic: bool = False,
) -> dict[str, Any]:
    """The metadata of a field of :class:`VehicleQuantities`: its :class:`Quantity`
    (whose name is the field's)."""
    spec = {
        "shape": shape,
        "dtype": dtype,
        "sample": sample,
        "fill": fill,
        "summary_key": summary_key,
        "summarize": summarize,
        "diagnostic": diagnostic,
    }
    return {"quantity": spec}


def _count(values: npt.NDArray[Any]) -> int:
    return int(values.sum())


def _peak(values: npt.NDArray[Any]) -> float:
    return float(values.max(initial=0.0))


def _age_stats(values: npt.NDArray[Any]) -> dict[str, float]:
    return {"mean": float(values.mean()), "max": int(values.max(initial=0))}


def _status_counts(values: npt.NDArray[Any]) -> dict[str, int]:
    return {str(v): int(c) for v, c in zip(*np.unique(values, return_counts=True), strict=True)}


@dataclass(frozen=True, kw_only=True)
class VehicleQuantities:
    """Every per-vehicle quantity of the closed loop (shapes per step: N rows).

    Attributes
    ----------
    states
        True poses [x, y, ψ] after the step (sample), (N, 3).
    current_true
        True current velocities after the step (sample), (N, 2).
    inputs
        Applied inputs [u, ω], (N, 2).
    current_estimate
        Current estimates V̂_c the controllers used, (N, 2); with a ``[forecast]``, the
        current they predicted at the vehicle: the forecast there plus the estimator's
        correction.
    solve_times
        Solve wall times (s), (N,); ``summary.json``: ``solve_time_ms`` (median, p95,
        max).
    costs
        Shared cost of each solve's plan, (N,).
    statuses
        Solver status values, (N,); ``summary.json``: counts by status.
    fallbacks
        True where the fallback plan was applied, (N,); ``summary.json``: the count.
    desired_speed_peak, desired_yaw_rate_peak
        The raw peak u_jd and |ω_jd| of each desired horizon before they were saturated
        to [0, u_max] and [−ω_max, ω_max], (N,): the transients of sharp corners and
        pattern switches stay visible; ``summary.json``: the run's peak.
    current_covariance_trace
        Trace of each estimator's current covariance (the V_x, V_y block of P) that
        went with the estimate; NaN for estimators without one, (N,).
    measurement_missing
        True where the measurement after the step was missing (non-finite), so the
        estimator made a predict-only step, (N,); ``summary.json``: the count.
    collision_others
        How many other vehicles each solve held in its collision terms:
        ``controller.collision_slots`` when the reachable ones fit, else N − 1, (N,)
        (−1 in results saved before it was recorded).
    plan_age
        Age (control steps since it was broadcast) of the oldest other vehicle's plan
        each solve used, (N,): 1 over the paper's perfect links, more with a delay or
        lost broadcasts (``[communication]``); ``summary.json``: mean and max.
    close_steps
        Diagnostic (recorded with ``diagnostics=True`` only, else −1): predicted steps
        m = 1..M of the chosen plan closer than d_safe to another vehicle's broadcast,
        (N,) (:class:`~rhc_toolbox.solvers.base.SolveDiagnostics`).
    plan_slack
        Diagnostic (else NaN): the chosen plan's smallest predicted distance to another
        vehicle's broadcast minus d_safe, (N,).
    pair_slack
        Diagnostic (else NaN): the same for each other vehicle i, (N,) per vehicle j:
        ``[k, j, i]`` is the smallest predicted distance, over m = 1..M, of the plan j
        applied at step k to what j believed of i's plan, minus d_safe (NaN at i = j);
        the minimum over i is ``plan_slack`` of the applied plan (a fallback's too).
    initial_spread, initial_u0_std, initial_omega0_std, initial_close_share
        Diagnostic (NaN for IPOPT): the swarm's initial particles
        (:class:`~rhc_toolbox.solvers.base.InitialSwarm`): spread of the predicted
        terminal positions (m), standard deviations of u^0 and ω^0, share with a close
        step, (N,) each.
    repairs_attempted, repairs_applied
        Diagnostic (−1 for backends without Alg. 3): collision repairs attempted and
        applied in the solve (:class:`~rhc_toolbox.solvers.base.RepairStats`), (N,).
    repair_depth_attempted, repair_depth_applied
        Diagnostic (−1 without Alg. 3): the same by intrusion depth (bins of
        :data:`~rhc_toolbox.solvers.base.DEPTH_EDGES`), (N, DEPTH_BINS).
    repair_step_attempted, repair_step_applied
        Diagnostic (−1 without Alg. 3): the same by first close step m = 1..7, ≥ 8,
        (N, STEP_BINS).
    best_repaired
        Diagnostic: 1 when the chosen plan came out of a repair, 0 when not, −1 without
        Alg. 3, (N,).
    best_du0, best_domega0
        Diagnostic (NaN unless the plan came out of a repair): the change of its first
        inputs u^0 and ω^0 by that repair, (N,).
    """

    states: FloatArray = field(metadata=_spec((3,), sample=True))
    current_true: FloatArray = field(metadata=_spec((2,), sample=True))
    inputs: FloatArray = field(metadata=_spec((2,)))
    current_estimate: FloatArray = field(metadata=_spec((2,)))
    solve_times: FloatArray = field(
        metadata=_spec(summary_key="solve_time_ms", summarize=metrics.solve_time_stats)
    )
    costs: FloatArray = field(metadata=_spec())
    statuses: npt.NDArray[np.str_] = field(
        metadata=_spec(dtype="<U16", summary_key="statuses", summarize=_status_counts)
    )
    fallbacks: npt.NDArray[np.bool_] = field(
        metadata=_spec(dtype="bool", summary_key="fallbacks", summarize=_count)
    )
    desired_speed_peak: FloatArray = field(
        metadata=_spec(summary_key="desired_speed_peak", summarize=_peak)
    )
    desired_yaw_rate_peak: FloatArray = field(
        metadata=_spec(summary_key="desired_yaw_rate_peak", summarize=_peak)
    )
    current_covariance_trace: FloatArray = field(metadata=_spec(fill=math.nan))
    measurement_missing: npt.NDArray[np.bool_] = field(
        metadata=_spec(
            dtype="bool", fill=False, summary_key="measurement_missing", summarize=_count
        )
    )
    collision_others: npt.NDArray[np.int_] = field(metadata=_spec(dtype="int64", fill=-1))
    plan_age: npt.NDArray[np.int_] = field(
        metadata=_spec(dtype="int64", fill=1, summary_key="plan_age", summarize=_age_stats)
    )
    close_steps: npt.NDArray[np.int_] = field(
        metadata=_spec(dtype="int64", fill=-1, diagnostic=True)
    )
    plan_slack: FloatArray = field(metadata=_spec(fill=math.nan, diagnostic=True))
    pair_slack: FloatArray = field(metadata=_spec((VEHICLES,), fill=math.nan, diagnostic=True))
    initial_spread: FloatArray = field(metadata=_spec(fill=math.nan, diagnostic=True))
    initial_u0_std: FloatArray = field(metadata=_spec(fill=math.nan, diagnostic=True))
    initial_omega0_std: FloatArray = field(metadata=_spec(fill=math.nan, diagnostic=True))
    initial_close_share: FloatArray = field(metadata=_spec(fill=math.nan, diagnostic=True))
    repairs_attempted: npt.NDArray[np.int_] = field(
        metadata=_spec(dtype="int64", fill=-1, diagnostic=True)
    )
    repairs_applied: npt.NDArray[np.int_] = field(
        metadata=_spec(dtype="int64", fill=-1, diagnostic=True)
    )
    repair_depth_attempted: npt.NDArray[np.int_] = field(
        metadata=_spec((DEPTH_BINS,), dtype="int64", fill=-1, diagnostic=True)
    )
    repair_depth_applied: npt.NDArray[np.int_] = field(
        metadata=_spec((DEPTH_BINS,), dtype="int64", fill=-1, diagnostic=True)
    )
    repair_step_attempted: npt.NDArray[np.int_] = field(
        metadata=_spec((STEP_BINS,), dtype="int64", fill=-1, diagnostic=True)
    )
    repair_step_applied: npt.NDArray[np.int_] = field(
        metadata=_spec((STEP_BINS,), dtype="int64", fill=-1, diagnostic=True)
    )
    best_repaired: npt.NDArray[np.int_] = field(
        metadata=_spec(dtype="int64", fill=-1, diagnostic=True)
    )
    best_du0: FloatArray = field(metadata=_spec(fill=math.nan, diagnostic=True))
    best_domega0: FloatArray = field(metadata=_spec(fill=math.nan, diagnostic=True))


def quantities() -> Iterator[Quantity]:
    """The declared quantities, in field order."""
    for f in dataclasses.fields(VehicleQuantities):
        yield Quantity(f.name, **f.metadata["quantity"])


def quantity_values(source: VehicleQuantities) -> QuantityValues:
    """Every declared quantity of ``source`` (a step record or a result) by name."""
    return {q.name: getattr(source, q.name) for q in quantities()}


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


def diagnostic_values(found: list[SolveDiagnostics | None]) -> QuantityValues:
    """The diagnostic quantities of one step from every vehicle's
    :class:`~rhc_toolbox.solvers.base.SolveDiagnostics` (``None``: not recorded),
    with each quantity's ``fill`` where a solve has no such diagnostic."""
    fills = {q.name: q for q in quantities() if q.diagnostic}
    if all(d is None for d in found):  # a run without diagnostics: read-only views
        return {
            name: np.broadcast_to(
                np.asarray(q.fill, dtype=q.dtype), (len(found), *q.dims(len(found)))
            )
            for name, q in fills.items()
        }
    rows: list[dict[str, Any]] = []
    for d in found:
        row: dict[str, Any] = {}
        if d is not None:
            row["close_steps"], row["plan_slack"] = d.close_steps, d.slack
            if d.initial is not None:
                row["initial_spread"] = d.initial.terminal_position_std
                row["initial_u0_std"] = d.initial.u0_std
                row["initial_omega0_std"] = d.initial.omega0_std
                row["initial_close_share"] = d.initial.close_share
            if d.repair is not None:
                r = d.repair
                row["repairs_attempted"], row["repairs_applied"] = r.attempted, r.applied
                row["repair_depth_attempted"] = r.attempted_by_depth
                row["repair_depth_applied"] = r.applied_by_depth
                row["repair_step_attempted"] = r.attempted_by_step
                row["repair_step_applied"] = r.applied_by_step
                row["best_repaired"] = int(r.best_repaired)
                row["best_du0"], row["best_domega0"] = r.best_du0, r.best_domega0
        rows.append(row)
    return {
        name: np.array(
            [
                row.get(
                    name,
                    np.broadcast_to(np.asarray(q.fill, dtype=q.dtype), q.dims(len(found))),
                )
                for row in rows
            ],
            dtype=q.dtype,
        )
        for name, q in fills.items()
    }
