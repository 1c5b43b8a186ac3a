"""The frame of the gradient backends: one CasADi ``nlpsol`` plugin on a transcription
of the one problem (:mod:`rhc_toolbox.control.transcription`).

A subclass names its plugin, its transcription, the plugin's options for its own
options dataclass and how the plugin's return statuses read; this frame owns the rest,
the same for every plugin:

- the warm start: the caller's shifted previous plan (the simulator passes one) or,
  without one, the terminal controller of Eq. 19 held over the horizon; with multiple
  shooting the poses start on that plan's rollout;
- with ``warm_start_duals`` (where declared) the shifted multipliers of the same
  vehicle's previous solve (one solver serves all vehicles of a run), recognised by the
  shifted solution they were stored under;
- the status: the plugin's own statuses where listed, else CasADi's unified return
  status; an exception from CasADi or a non-finite output is ``FAILED`` or
  ``NUMERICAL_ERROR`` (the simulator then applies its fallback, the terminal plan);
- the result's cost is the one cost of Eq. 10 of the clipped plan; its diagnostics the
  plugin's objective per iteration where the plugin reports it (IPOPT's statistics,
  sqpmethod's iteration callback), else the objective at the start and at the answer.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import sys
import time
from collections import OrderedDict
from collections.abc import Iterator, Mapping, Sequence
from typing import Any, Generic, TypeVar

import casadi as ca
import numpy as np

from rhc_toolbox.config.options import NLPOptions
from rhc_toolbox.control.problem import ProblemParameters, RHCProblem
from rhc_toolbox.control.transcription import Transcription, transcribe
from rhc_toolbox.solvers.base import FloatArray, SolveDiagnostics, SolveResult, SolveStatus

UNIFIED: Mapping[str, SolveStatus] = {
    "SOLVER_RET_SUCCESS": SolveStatus.SUCCESS,
    "SOLVER_RET_LIMITED": SolveStatus.MAX_ITERATIONS,
    "SOLVER_RET_NAN": SolveStatus.NUMERICAL_ERROR,
    "SOLVER_RET_INFEASIBLE": SolveStatus.INFEASIBLE,
}
"""CasADi's unified return status → toolbox status, for statuses a plugin does not list."""
EVALUATION_KEYS = ("n_call_nlp_f", "n_call_nlp_fg")
"""Where a plugin's statistics count its objective evaluations."""


_C_STDIO = ctypes.CDLL(None)
"""The process's C library (its ``fflush``)."""


@contextlib.contextmanager
def quiet_stdout() -> Iterator[None]:
    """Send standard output to the null device for the ``with`` block, both file
    descriptor 1 and Python's ``sys.stdout`` (which CasADi's messages may be routed to):
    a plugin may print a banner when it is built (qpOASES prints its licence, whatever
    its print level)."""
    sys.stdout.flush()
    try:
        saved = os.dup(1)
    except OSError:  # no descriptor 1 (a detached process): Python's stream alone
        with open(os.devnull, "w") as null, contextlib.redirect_stdout(null):
            yield
        return
    try:
        with open(os.devnull, "w") as null, contextlib.redirect_stdout(null):
            os.dup2(null.fileno(), 1)
            yield
            _C_STDIO.fflush(None)  # what C buffered goes to the null device too
    finally:
        os.dup2(saved, 1)
        os.close(saved)


class IterationRecorder(ca.Callback):
    """An ``iteration_callback``: records the objective after every iteration and stops
    the solve (returns 1) once ``deadline`` (``time.perf_counter()`` s) has passed."""

    def __init__(self, n_x: int, n_g: int, n_p: int) -> None:
        ca.Callback.__init__(self)
        self._sizes = {"x": n_x, "lam_x": n_x, "g": n_g, "lam_g": n_g, "lam_p": n_p, "f": 1}
        self.objective: list[float] = []
        self.deadline = float("inf")
        self.stopped = False
        self.construct("rhc_iterations", {})

    def get_n_in(self) -> int:
        return int(ca.nlpsol_n_out())

    def get_n_out(self) -> int:
        return 1

    def get_name_in(self, i: int) -> str:
        return str(ca.nlpsol_out(i))

    def get_name_out(self, i: int) -> str:
        return "stop"

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        n = self._sizes.get(str(ca.nlpsol_out(i)), 0)
        return ca.Sparsity.dense(n, 1) if n else ca.Sparsity(0, 0)

    def eval(self, arg: Sequence[ca.DM]) -> list[int]:
        self.objective.append(float(arg[ca.nlpsol_out().index("f")]))
        self.stopped = time.perf_counter() > self.deadline
        return [int(self.stopped)]

    def arm(self, limit_s: float) -> None:
        """Clear the record and stop after ``limit_s`` from now."""
        self.objective.clear()
        self.stopped = False
        self.deadline = time.perf_counter() + limit_s


OptionsT = TypeVar("OptionsT", bound=NLPOptions)


class NLPBackend(Generic[OptionsT]):
    """Common frame of the gradient backends (see the module doc), generic in the
    backend's options class."""

    name = "nlp"
    plugin = ""
    transcription = "single"
    STATUS: Mapping[str, SolveStatus] = {}
    """The plugin's return statuses → toolbox statuses (others: :data:`UNIFIED`)."""
    RECORD_ITERATIONS = False
    """Attach an :class:`IterationRecorder` (history and time limit)."""
    DUAL_MEMORY = 64
    """How many vehicles' shifted multipliers are remembered (oldest dropped first)."""
    FRESH_AFTER_FAILURE = False
    """Rebuild the plugin after a failed solve and at :meth:`reset`: for a plugin that
    keeps state between calls (sqp's QP solver hot-starts from its last working set)."""
    QUIET_SOLVES = False
    """Run every call of the plugin under :func:`quiet_stdout`: for a plugin that prints
    from C whatever its print level (a rebuilt qpOASES reports its QPs' errors)."""

    def __init__(self, problem: RHCProblem, options: OptionsT) -> None:
        self.problem = problem
        self.options = options
        self.builds = 0
        self.dual_warm_starts = 0
        self._duals: OrderedDict[bytes, tuple[FloatArray, FloatArray]] = OrderedDict()
        self.nlp: Transcription = transcribe(
            problem,
            self.transcription,
            options.collision_margin,
            options.terminal_region,
            options.terminal_weight,
        )
        self._objective = ca.Function("nlp_objective", [self.nlp.x, self.nlp.p], [self.nlp.f])
        n_g = int(self.nlp.g.numel())
        self._recorder = (
            IterationRecorder(self.nlp.n_x, n_g, problem.n_p) if self.RECORD_ITERATIONS else None
        )
        self._build()

    @property
    def warm_start_duals(self) -> bool:
        """Whether multipliers are warm-started (an option of the backends declaring it)."""
        return bool(getattr(self.options, "warm_start_duals", False))

    def plugin_options(self) -> dict[str, Any]:
        """The ``nlpsol`` options of the plugin for :attr:`options`."""
        raise NotImplementedError

    def reset(self) -> None:
        """Forget remembered multipliers (and, with :attr:`FRESH_AFTER_FAILURE`, the
        plugin's own state): the next run starts as if on a fresh solver."""
        self._duals.clear()
        if self.FRESH_AFTER_FAILURE:
            self._build()

    def _build(self) -> None:
        nlp = self.nlp
        options: dict[str, Any] = {
            **self.plugin_options(),
            "print_time": False,
            "error_on_fail": False,
        }
        if self._recorder is not None:
            options["iteration_callback"] = self._recorder
        with quiet_stdout():
            self._solver = ca.nlpsol(
                f"rhc_{self.name.replace('-', '_')}",
                self.plugin,
                {"x": nlp.x, "p": nlp.p, "f": nlp.f, "g": nlp.g},
                options,
            )
        self.builds += 1

    def _status(self, stats: Mapping[str, Any], iterations: int) -> SolveStatus:
        """The toolbox status of a finished call from the plugin's statistics."""
        status = self.STATUS.get(str(stats.get("return_status")))
        if status is None:
            status = UNIFIED.get(str(stats.get("unified_return_status")), SolveStatus.FAILED)
        if self._recorder is not None and self._recorder.stopped:
            status = SolveStatus.TIME_LIMIT
        if status is SolveStatus.MAX_ITERATIONS and iterations < self.options.max_iter:
            status = SolveStatus.TIME_LIMIT  # limited before the iteration limit: the clock
        return status

    def _evaluations(self, stats: Mapping[str, Any], iterations: int) -> int:
        for key in EVALUATION_KEYS:
            if key in stats:
                return int(stats[key])
        inner = stats.get(self.plugin, {})
        if isinstance(inner, Mapping) and "eval_obj_count" in inner:
            return int(inner["eval_obj_count"])
        return iterations + 1

    def _history(
        self, stats: Mapping[str, Any], x0: FloatArray, x: FloatArray, p: FloatArray
    ) -> FloatArray:
        """The objective per iteration (see the module doc)."""
        if self._recorder is not None:
            start = float(self._objective(x0, p))
            return np.asarray([start, *self._recorder.objective], dtype=np.float64)
        recorded = stats.get("iterations", {})
        if isinstance(recorded, Mapping) and "obj" in recorded:
            return np.asarray(recorded["obj"], dtype=np.float64)
        return np.asarray([float(self._objective(x0, p)), float(self._objective(x, p))])

    def _remember_duals(self, z: FloatArray, lam_x: ca.DM, lam_g: ca.DM) -> None:
        """Store the shifted multipliers under the shifted (clipped) solution."""
        nlp, problem = self.nlp, self.problem
        lx = np.asarray(lam_x, dtype=float).ravel()[nlp.shift_x]
        lg = np.asarray(lam_g, dtype=float).ravel()[nlp.shift_g]
        self._duals[problem.shift(problem.clip(z)).tobytes()] = (lx, lg)
        while len(self._duals) > self.DUAL_MEMORY:
            self._duals.popitem(last=False)

    def _run(
        self, z0: FloatArray, p: FloatArray, diagnostics: bool
    ) -> tuple[SolveStatus, int, int, FloatArray, FloatArray]:
        """Call the plugin from plan ``z0``: (status, iterations, objective evaluations,
        plan, history)."""
        nlp, problem = self.nlp, self.problem
        x0 = nlp.initial(problem, z0, p)
        lbx, ubx = nlp.bounds(problem)
        args: dict[str, ca.DM] = {
            "x0": ca.DM(x0),
            "p": ca.DM(p),
            "lbx": ca.DM(lbx),
            "ubx": ca.DM(ubx),
            "lbg": ca.DM(nlp.lbg),
            "ubg": ca.DM(nlp.ubg),
        }
        duals = self._duals.get(np.asarray(z0, dtype=float).tobytes())
        if self.warm_start_duals and duals is not None:
            args.update({"lam_x0": ca.DM(duals[0]), "lam_g0": ca.DM(duals[1])})
            self.dual_warm_starts += 1
        if self._recorder is not None:
            self._recorder.arm(getattr(self.options, "max_cpu_time", float("inf")))
        try:
            if self.QUIET_SOLVES:
                with quiet_stdout():
                    out = self._solver(**args)
            else:
                out = self._solver(**args)
        except RuntimeError:
            return SolveStatus.FAILED, 0, 0, z0, np.zeros(0)
        stats = self._solver.stats()
        iterations = int(stats.get("iter_count", 0))
        status = self._status(stats, iterations)
        x = np.asarray(out["x"], dtype=float).ravel()
        history = self._history(stats, x0, x, p) if diagnostics else np.zeros(0)
        z = nlp.plan(x)
        if status.ok and self.warm_start_duals:
            self._remember_duals(z, out["lam_x"], out["lam_g"])
        if not status.ok and self.FRESH_AFTER_FAILURE:
            self._build()
        return status, iterations, self._evaluations(stats, iterations), z, history

    def solve(
        self,
        params: ProblemParameters,
        warm_start: FloatArray | None = None,
        rng: np.random.Generator | None = None,
        *,
        diagnostics: bool = False,
    ) -> SolveResult:
        """One solve from the warm start (``rng`` is unused: the plugins are deterministic).

        With ``diagnostics`` the result carries
        :class:`~rhc_toolbox.solvers.base.SolveDiagnostics`: the plugin's objective (the
        smooth tracking cost it minimises) per iteration, or at the start and at the
        answer where the plugin reports no iterations (empty when it was not called), and
        the clearance of the returned plan.
        """
        start = time.perf_counter()
        problem = self.problem
        p = problem.pack(params)
        z0 = problem.clip(np.asarray(warm_start, dtype=float)) if warm_start is not None else None
        if z0 is None or not np.isfinite(z0).all():
            z0 = problem.terminal_plan(params)  # finite by construction
        history = np.zeros(0)
        if np.isfinite(p).all():
            status, iterations, evaluations, z, history = self._run(z0, p, diagnostics)
        else:  # the plugin would only report NaNs from deep inside; say it here
            status, iterations, evaluations, z = SolveStatus.NUMERICAL_ERROR, 0, 0, z0
        if not np.isfinite(z).all():
            status = SolveStatus.NUMERICAL_ERROR if status.ok else status
            z = z0
        z = problem.clip(z)
        cost = problem.evaluate_cost(z, p)
        if status.ok and not np.isfinite(cost):
            status = SolveStatus.NUMERICAL_ERROR
        wall = time.perf_counter() - start
        return SolveResult(
            inputs=problem.split(z),
            cost=cost,
            status=status,
            iterations=iterations,
            evaluations=evaluations,
            wall_time_s=wall,
            diagnostics=(SolveDiagnostics.of_plan(problem, z, p, history) if diagnostics else None),
        )
