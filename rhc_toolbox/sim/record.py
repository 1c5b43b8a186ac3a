"""One control step's record (:class:`StepRecord`): what :meth:`ClosedLoop.step
<rhc_toolbox.sim.loop.ClosedLoop.step>` returns and the recorder stacks.

Its per-vehicle arrays are the quantities declared once in
:class:`~rhc_toolbox.sim.quantities.VehicleQuantities`, each of shape (N, ...) here.
"""

from __future__ import annotations

from dataclasses import dataclass

from rhc_toolbox.sim.quantities import Snapshot, VehicleQuantities
from rhc_toolbox.solvers import SolveResult


@dataclass(frozen=True, kw_only=True)
class StepRecord(VehicleQuantities):
    """What happened in control step k of the closed loop.

    Attributes
    ----------
    step
        Control step k (the step's start time is k·δt).
    results
        Every vehicle's :class:`~rhc_toolbox.solvers.SolveResult` (its diagnostics
        and per-component times included).
    snapshots
        The vehicles' problems when this step was asked for in ``snapshot_steps``.
    states, current_true, inputs, current_estimate, ...
        This step's value of every per-vehicle quantity
        (:class:`~rhc_toolbox.sim.quantities.VehicleQuantities`), (N, ...): the true
        poses and currents *after* the step, the estimates the controllers used, the
        applied inputs, ...
    """

    step: int
    results: tuple[SolveResult, ...]
    snapshots: tuple[Snapshot, ...] = ()
