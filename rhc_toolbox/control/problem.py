"""The RHC problem of Eq. 9–12, written once in CasADi.

:class:`RHCProblem` builds, once per structure (:class:`ProblemSettings`), the symbolic
rollout over M Euler steps and the cost terms of Eq. 10 as separate
:class:`casadi.Function` objects of ``(z, p)``:

- ``rollout``: predicted poses η^0..η^M (3 × (M+1));
- ``errors``: body-frame errors η_e^0..η_e^M of Eq. 3 (3 × (M+1));
- ``tracking_cost``: (γ/2)|η_e^M|² + Σ_m δt(η_e^mᵀQη_e^m + u_e^mᵀRu_e^m);
- ``collision_indicator``: h^m, m = 1..M (1 when the predicted position at step m is
  closer than d_safe to any other vehicle's broadcast position at step m; step 0 is
  the measured pose, which no input can move, so it is not charged);
- ``collision_count``: Σ_{m=1}^{M} h^m;
- ``cost``: tracking_cost + δt·P·Σ_{m=1}^{M} h^m — the one cost (DESIGN.md §3) that
  every backend minimises and reports;
- ``cost_and_count``: (cost, collision_count) from one rollout, the same expression as
  ``cost`` (the swarm backends' objective with its fused collision check);
- ``tracking_and_count``: (tracking_cost, collision_count) from one rollout (the swarms'
  objective with ``objective = "tracking"``, the paper's conventional PSO);
- ``collision_margins``: |p^m − o_i^m|² − d_safe² for m = 1..M (smooth, for IPOPT);
- ``terminal_residuals``: [y_e^M, x_e^M] of the terminal region Ω (Eq. 22);
- ``poses``: the tracking cost, margins and terminal residuals on *free* poses (for a
  multiple-shooting transcription), from the same code as the rest.

``z`` is the decision vector of Eq. 17, ``[u_0..u_{M−1}, ω_0..ω_{M−1}]``; ``p`` packs a
:class:`ProblemParameters`. Backends get everything from this object; it knows no
solver.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
import numpy.typing as npt

from rhc_toolbox.config.scenario import ForecastConfig, Scenario
from rhc_toolbox.world import model
from rhc_toolbox.world.forecast import Forecast, resolve_forecast

FloatArray = npt.NDArray[np.float64]


def real_array(values: npt.ArrayLike, where: str) -> FloatArray:
    """``values`` as a float64 array, as ``numpy.asarray(values, dtype=float)`` makes it
    (numeric text included), except that complex values are refused.

    numpy drops the imaginary part of complex values with only a ``ComplexWarning``; a
    problem's parameters, decision vectors and plans are real, so a complex array is
    refused here, naming the call.

    Raises
    ------
    ValueError
        ``WHERE: expected real numbers (got dtype complex…)``, or numpy's own error for
        what does not convert at all.
    """
    array = np.asarray(values)
    if array.dtype.kind == "c":
        raise ValueError(f"{where}: expected real numbers (got dtype {array.dtype})")
    return np.asarray(array, dtype=np.float64)


@dataclass(frozen=True)
class ProblemSettings:
    """Everything that fixes the structure and constants of the symbolic problem.

    Each field but ``n_others`` is the field of the same name and type of the scenario's
    ``[controller]`` table (:class:`~rhc_toolbox.config.scenario.ControllerConfig`) or
    ``[vehicles]`` table (:class:`~rhc_toolbox.config.scenario.VehiclesConfig`: the
    input bounds of Eq. 12b–c), which validate and document it. :meth:`from_scenario`
    copies them by name, so the problem takes one more by one declaration here (a test
    holds the names and types to the tables'). They are declared, not generated, for
    the type checker and the reader, and they are only what the problem uses (not
    ``collision_slots``, the radius or the initial poses): equal settings, which
    compare and hash by value, are interchangeable problems. ``n_others`` is the number
    of other vehicles the collision terms hold: N − 1 from a scenario,
    ``dataclasses.replace(settings, n_others=slots)`` for a pruned problem. ``forecast``
    is the scenario's ``[forecast]`` with ``kind = "truth"`` resolved to the current's
    field (:func:`~rhc_toolbox.world.forecast.resolve_forecast`), or ``None``: the
    paper's prediction, V̂_c held over the horizon.
    """

    horizon: int
    dt: float
    gamma: float
    Q: tuple[float, float, float]
    R: tuple[float, float]
    collision_penalty: float
    d_safe: float
    u_min: float
    u_max: float
    omega_max: float
    K_x: float
    K_psi: float
    n_others: int
    forecast: ForecastConfig | None = None

    @classmethod
    def from_scenario(cls, scenario: Scenario) -> ProblemSettings:
        """Per-vehicle problem settings of a scenario (n_others = N − 1)."""
        tables = (scenario.controller, scenario.vehicles)
        values = {f.name: getattr(t, f.name) for t in tables for f in dataclasses.fields(t)}
        own = ("n_others", "forecast")
        taken = {f.name: values[f.name] for f in dataclasses.fields(cls) if f.name not in own}
        return cls(
            **taken, n_others=scenario.vehicles.count - 1, forecast=resolve_forecast(scenario)
        )


@dataclass(frozen=True)
class ProblemParameters:
    """Numerical data of one vehicle's RHC problem at one time step.

    Attributes
    ----------
    eta0
        Measured pose η_j(t_k), shape (3,).
    eta_d
        Desired poses at steps 0..M, shape (M+1, 3).
    u_d
        Desired speeds at steps 0..M, shape (M+1,).
    omega_d
        Desired yaw rates at steps 0..M−1, shape (M,).
    current
        Current estimate V̂_c = [V_x, V_y] held over the horizon, shape (2,); with a
        forecast, the estimate ĉ of the forecast's error added to it at every step.
    others
        Other vehicles' broadcast positions at steps 0..M, shape (N−1, M+1, 2).
    time
        t_k (s), shape (1,): the forecast's time at step 0 (only with a forecast).
    forecast
        The issued forecast's error coefficients θ, shape (n_θ,) (only with a forecast;
        :class:`~rhc_toolbox.world.forecast.Forecast`).
    """

    eta0: FloatArray
    eta_d: FloatArray
    u_d: FloatArray
    omega_d: FloatArray
    current: FloatArray
    others: FloatArray
    time: FloatArray | None = None
    forecast: FloatArray | None = None


@dataclass(frozen=True)
class ProblemSymbols:
    """The symbolic pieces of a problem, for backends that build their own Functions.

    Backends compose these expressions (and call the problem's Functions on symbolic
    arguments) instead of writing a second rollout or cost.

    Attributes
    ----------
    z, p
        Decision and parameter symbols.
    etas
        Predicted poses η^0..η^M as expressions of (z, p), each 3 × 1.
    eta_d
        Desired poses (3 × (M+1)); column m is step m.
    u_d, omega_d
        Desired speeds (M+1) and yaw rates (M).
    current
        V̂_c (2 × 1): the estimate (with a forecast, its correction ĉ).
    others
        Other vehicles' broadcast positions, 2 × (n_others·(M+1)); vehicle i at step m
        is column i·(M+1) + m.
    currents
        The predicted current at η^0..η^M (each 2 × 1): ``current`` itself at every
        step without a forecast, F(p^m, t_k + mδt) + ĉ with one
        (:meth:`RHCProblem.predicted_current`).
    """

    z: ca.SX
    p: ca.SX
    etas: tuple[ca.SX, ...]
    eta_d: ca.SX
    u_d: ca.SX
    omega_d: ca.SX
    current: ca.SX
    others: ca.SX
    currents: tuple[ca.SX, ...] = ()

    def other(self, i: int, m: int) -> ca.SX:
        """Broadcast position (2 × 1) of other vehicle ``i`` at step ``m``."""
        M = len(self.etas) - 1
        return self.others[:, i * (M + 1) + m]


@dataclass(frozen=True)
class PoseFunctions:
    """Eq. 10's terms as Functions of free poses ``eta`` (3 × (M+1), column m is η^m),
    inputs ``z`` and parameters ``p``: what a multiple-shooting transcription needs.
    At the rollout's poses each equals the problem's Function of the same name without
    the ``_poses`` suffix.

    Attributes
    ----------
    tracking_cost
        (γ/2)|η_e^M|² + Σ_m δt(η_e^mᵀQη_e^m + u_e^mᵀRu_e^m) on the given poses.
    collision_margins
        |p^m − o_i^m|² − d_safe² for m = 1..M (m-major), p^m from the given poses.
    terminal_residuals
        [y_e^M, x_e^M] on the given poses.
    """

    tracking_cost: ca.Function
    collision_margins: ca.Function
    terminal_residuals: ca.Function


class RHCProblem:
    """One vehicle's RHC problem (Eq. 10–12), built once from :class:`ProblemSettings`.

    Parameters
    ----------
    settings
        Structure and constants. Problems with equal settings are interchangeable.
    """

    def __init__(self, settings: ProblemSettings) -> None:
        self.settings = settings
        self.forecast = None if settings.forecast is None else Forecast(settings.forecast)
        M = settings.horizon
        self.n_z = 2 * M
        self.n_p = self._offsets[-1]
        self.lower = np.concatenate([np.full(M, settings.u_min), np.full(M, -settings.omega_max)])
        self.upper = np.concatenate([np.full(M, settings.u_max), np.full(M, settings.omega_max)])
        self._batches: dict[tuple[str, int, int], tuple[ca.Function, BatchEvaluator]] = {}
        self._build()

    @classmethod
    def from_scenario(cls, scenario: Scenario) -> RHCProblem:
        """The per-vehicle problem of a scenario."""
        return cls(ProblemSettings.from_scenario(scenario))

    @property
    def horizon(self) -> int:
        """Number of prediction steps M."""
        return self.settings.horizon

    # -- parameters ---------------------------------------------------------------
    @functools.cached_property
    def _fields(self) -> tuple[tuple[str, tuple[int, ...]], ...]:
        """The :class:`ProblemParameters` fields in the order of ``p``, with their shapes."""
        M, n_o = self.horizon, self.settings.n_others
        fields: tuple[tuple[str, tuple[int, ...]], ...] = (
            ("eta0", (3,)),
            ("eta_d", (M + 1, 3)),
            ("u_d", (M + 1,)),
            ("omega_d", (M,)),
            ("current", (2,)),
            ("others", (n_o, M + 1, 2)),
        )
        if self.forecast is not None:
            fields += (("time", (1,)), ("forecast", (self.forecast.n_params,)))
        return fields

    @functools.cached_property
    def _offsets(self) -> tuple[int, ...]:
        """Start of every :class:`ProblemParameters` field in ``p``, and n_p last."""
        sizes = [int(np.prod(shape)) for _, shape in self._fields]
        return tuple(int(x) for x in np.concatenate([[0], np.cumsum(sizes)]))

    def pack(self, params: ProblemParameters) -> FloatArray:
        """Flatten :class:`ProblemParameters` into the parameter vector ``p``."""
        parts = [getattr(params, name) for name, _ in self._fields]
        for array, (name, shape) in zip(parts, self._fields, strict=True):
            if np.shape(array) != shape:
                raise ValueError(
                    f"ProblemParameters.{name}: expected shape {shape}, got {np.shape(array)}"
                )
        return np.concatenate(
            [real_array(a, where).ravel() for a, where in zip(parts, self._wheres, strict=True)]
        )

    @functools.cached_property
    def _wheres(self) -> tuple[str, ...]:
        """Each :class:`ProblemParameters` field's name for an error, made once (``pack``
        runs for every solve)."""
        return tuple(f"ProblemParameters.{name}" for name, _ in self._fields)

    def pack_fleet(
        self,
        eta0: FloatArray,
        eta_d: FloatArray,
        u_d: FloatArray,
        omega_d: FloatArray,
        current: FloatArray,
        others: FloatArray,
        time: FloatArray | None = None,
        forecast: FloatArray | None = None,
    ) -> tuple[FloatArray, list[ProblemParameters]]:
        """:meth:`pack` for K vehicles at once: the fields of :class:`ProblemParameters`
        stacked on a first axis of length K (``others`` (K, n_others, M+1, 2); with a
        forecast ``time`` (K, 1) and ``forecast`` (K, n_θ)).

        Returns the parameter vectors (K × n_p), row v equal to ``pack`` of vehicle v's
        parameters, and each vehicle's :class:`ProblemParameters` as read-only views of
        its row (so the two cannot disagree).
        """
        K, M, n_o = len(eta0), self.horizon, self.settings.n_others
        parts: tuple[FloatArray | None, ...] = (eta0, eta_d, u_d, omega_d, current, others)
        if self.forecast is not None:
            parts += (time, forecast)
        given: list[FloatArray] = []
        for array, (name, shape) in zip(parts, self._fields, strict=True):
            if array is None or np.shape(array) != (K, *shape):
                got = "None" if array is None else np.shape(array)
                raise ValueError(f"pack_fleet: {name}: expected shape {(K, *shape)}, got {got}")
            given.append(array)
        P = np.concatenate([np.reshape(a, (K, -1)) for a in given], axis=1)
        P.flags.writeable = False
        o = self._offsets
        extra = self.forecast is not None
        params = [
            ProblemParameters(
                eta0=row[o[0] : o[1]],
                eta_d=row[o[1] : o[2]].reshape(M + 1, 3),
                u_d=row[o[2] : o[3]],
                omega_d=row[o[3] : o[4]],
                current=row[o[4] : o[5]],
                others=row[o[5] : o[6]].reshape(n_o, M + 1, 2),
                time=row[o[6] : o[7]] if extra else None,
                forecast=row[o[7] : o[8]] if extra else None,
            )
            for row in P
        ]
        return P, params

    def rollout_parameters(
        self,
        eta0: FloatArray,
        current: FloatArray,
        time: FloatArray | None = None,
        forecast: FloatArray | None = None,
    ) -> FloatArray:
        """Parameter vectors (K × n_p) for :attr:`rollout` of K vehicles: the rollout
        reads only η⁰ and V̂_c from ``p`` (Eq. 1 from the measured pose; with a forecast
        also t_k (K, 1) and θ (K, n_θ)), so the other entries are left zero. ``eta0`` is
        (K, 3), ``current`` (K, 2)."""
        o = self._offsets  # where each field starts in p (see pack)
        P = np.zeros((len(eta0), self.n_p))
        P[:, :3] = eta0
        P[:, o[4] : o[4] + 2] = current
        if self.forecast is not None:
            if time is None or forecast is None:
                raise ValueError("rollout_parameters: a forecast problem needs time and forecast")
            P[:, o[6] : o[7]] = np.reshape(time, (len(eta0), 1))
            P[:, o[7] : o[8]] = np.reshape(forecast, (len(eta0), -1))
        return P

    def split(self, z: npt.ArrayLike) -> FloatArray:
        """Decision vector (2M,) → inputs (M × 2) with columns [u, ω]."""
        z = real_array(z, "RHCProblem.split")
        return np.column_stack([z[: self.horizon], z[self.horizon :]])

    @staticmethod
    def join(inputs: npt.ArrayLike) -> FloatArray:
        """Inputs (M × 2) → decision vector (2M,) of Eq. 17."""
        return real_array(inputs, "RHCProblem.join").T.ravel().copy()

    @staticmethod
    def shift(z: npt.ArrayLike, blocks: int = 2) -> FloatArray:
        """Shift a stacked vector one step, repeating its last step (the warm start).

        ``z`` is ``blocks`` equal blocks of per-step values — (2M,) decision vectors
        [u; ω] of Eq. 17 by default; each block drops its first entry and repeats its
        last.
        """
        parts = real_array(z, "RHCProblem.shift").reshape(blocks, -1)
        return np.concatenate([parts[:, 1:], parts[:, -1:]], axis=1).ravel()

    # -- symbolic construction ------------------------------------------------------
    def _unpack(self, p: ca.SX) -> tuple[ca.SX, ...]:
        M, n_o = self.horizon, self.settings.n_others
        o = self._offsets
        eta0, eta_d, u_d, omega_d, current, others = (p[o[i] : o[i + 1]] for i in range(6))
        # row-major (M+1, 3) and (n_o, M+1, 2) blocks, read as CasADi column-major
        eta_d = ca.reshape(eta_d, 3, M + 1)
        others = ca.reshape(others, 2, n_o * (M + 1))
        return eta0, eta_d, u_d, omega_d, current, others

    def predicted_current(self, xy: ca.SX, m: int, p: ca.SX) -> ca.SX:
        """V̂_c at predicted position ``xy`` (2 × 1) of step ``m``: the estimate from ``p``
        held over the horizon (the paper), or with a forecast
        F(xy, t_k + mδt; θ) + ĉ (:mod:`rhc_toolbox.world.forecast`)."""
        current = self._unpack(p)[4]
        if self.forecast is None:
            return current
        o = self._offsets
        t = p[o[6]] + m * self.settings.dt
        predicted: ca.SX = self.forecast.expression(xy, t, p[o[7] : o[8]]) + current
        return predicted

    def _terms(
        self, etas: list[ca.SX], z: ca.SX, p: ca.SX
    ) -> tuple[ca.SX, list[ca.SX], list[ca.SX], list[ca.SX], list[ca.SX]]:
        """The terms of Eq. 10 on poses η^0..η^M (expressions), for inputs ``z``:
        (tracking cost, body-frame errors, input errors, indicators h^m, margins).

        Written once: on the rollout's poses (single shooting, every Function below) and
        on free pose symbols (the multiple-shooting Functions of :attr:`poses`)."""
        s = self.settings
        M, n_o, dt = s.horizon, s.n_others, s.dt
        _, eta_d, u_d, omega_d, _, others = self._unpack(p)
        Q = ca.diag(ca.DM(s.Q))
        R = ca.diag(ca.DM(s.R))
        errors = [model.body_error(etas[m], eta_d[:, m]) for m in range(M + 1)]
        running = 0
        input_errors = []
        for m in range(M):
            current = self.predicted_current(etas[m][:2], m, p)
            u_e = model.control_split(
                ca.vertcat(z[m], z[M + m]), etas[m][2], errors[m][2], u_d[m], omega_d[m], current
            )
            input_errors.append(u_e)
            running += ca.bilin(Q, errors[m]) + ca.bilin(R, u_e)
        tracking = 0.5 * s.gamma * ca.sumsqr(errors[M]) + dt * running

        d2 = s.d_safe**2
        indicator: list[ca.SX] = []
        margins: list[ca.SX] = []
        for m in range(1, M + 1):
            dist2 = [ca.sumsqr(etas[m][:2] - others[:, i * (M + 1) + m]) for i in range(n_o)]
            close = ca.if_else(ca.mmin(ca.vertcat(*dist2)) < d2, 1, 0) if dist2 else ca.SX(0)
            indicator.append(close)
            margins.extend(d - d2 for d in dist2)
        return tracking, errors, input_errors, indicator, margins

    def _build(self) -> None:
        s = self.settings
        M, dt = s.horizon, s.dt
        z = ca.SX.sym("z", self.n_z)
        p = ca.SX.sym("p", self.n_p)
        eta0, eta_d, u_d, omega_d, current, others = self._unpack(p)

        etas = [eta0]
        currents = []
        for m in range(M):
            currents.append(self.predicted_current(etas[-1][:2], m, p))
            etas.append(model.euler_step(etas[-1], ca.vertcat(z[m], z[M + m]), currents[-1], dt))
        currents.append(self.predicted_current(etas[-1][:2], M, p))
        tracking, errors, input_errors, indicator, margins = self._terms(etas, z, p)
        h = ca.vertcat(*indicator)
        count = ca.sum1(h)
        cost = tracking + dt * s.collision_penalty * count

        self.symbols = ProblemSymbols(
            z, p, tuple(etas), eta_d, u_d, omega_d, current, others, tuple(currents)
        )
        X = ca.horzcat(*etas)
        E = ca.horzcat(*errors)
        args, names = [z, p], ["z", "p"]
        opts = {"cse": True}
        self.rollout = ca.Function("rollout", args, [X], names, ["eta"], opts)
        self.errors = ca.Function("errors", args, [E], names, ["eta_e"], opts)
        self.input_errors = ca.Function(
            "input_errors", args, [ca.horzcat(*input_errors)], names, ["u_e"]
        )
        self.tracking_cost = ca.Function("tracking_cost", args, [tracking], names, ["J"], opts)
        self.collision_indicator = ca.Function("collision_indicator", args, [h], names, ["h"], opts)
        self.collision_count = ca.Function("collision_count", args, [count], names, ["n"], opts)
        self.cost = ca.Function("cost", args, [cost], names, ["J"], opts)
        self.cost_and_count = ca.Function(
            "cost_and_count", args, [cost, count], names, ["J", "n"], opts
        )
        self.tracking_and_count = ca.Function(
            "tracking_and_count", args, [tracking, count], names, ["J", "n"], opts
        )
        self.collision_margins = ca.Function(
            "collision_margins",
            args,
            [ca.vertcat(*margins) if margins else ca.SX(0, 1)],
            names,
            ["g"],
        )
        self.terminal_residuals = ca.Function(
            "terminal_residuals", args, [ca.vertcat(errors[M][1], errors[M][0])], names, ["r"]
        )

    @functools.cached_property
    def poses(self) -> PoseFunctions:
        """The cost terms on free poses, for a multiple-shooting transcription (built on
        first use from the same :meth:`_terms` as the single-shooting Functions)."""
        M = self.horizon
        X = ca.SX.sym("eta", 3, M + 1)
        z, p = self.symbols.z, self.symbols.p
        etas = [X[:, m] for m in range(M + 1)]
        tracking, errors, _, _, margins = self._terms(etas, z, p)
        args, names = [X, z, p], ["eta", "z", "p"]
        g = ca.vertcat(*margins) if margins else ca.SX(0, 1)
        residual = ca.vertcat(errors[M][1], errors[M][0])
        return PoseFunctions(
            ca.Function("tracking_cost_poses", args, [tracking], names, ["J"], {"cse": True}),
            ca.Function("collision_margins_poses", args, [g], names, ["g"]),
            ca.Function("terminal_residuals_poses", args, [residual], names, ["r"]),
        )

    # -- numerical helpers ----------------------------------------------------------
    def evaluate_cost(self, z: npt.ArrayLike, p: FloatArray) -> float:
        """The shared cost J(z, p) of Eq. 10 (collision penalty included)."""
        return float(self._cost_call(z, p)[0][0, 0])

    @functools.cached_property
    def _cost_call(self) -> BufferedFunction:
        """:attr:`cost` on bound buffers (the same evaluation, no DM conversion)."""
        return BufferedFunction(self.cost)

    def trajectory(self, z: npt.ArrayLike, p: FloatArray) -> FloatArray:
        """Predicted poses η^0..η^M for decision vector ``z``, shape (M+1, 3)."""
        return np.asarray(self.rollout(real_array(z, "RHCProblem.trajectory"), p)).T

    def terminal_plan(self, params: ProblemParameters) -> FloatArray:
        """The terminal controller of Eq. 19 (with the current compensation of Eq. 5) at
        the current pose, held over the horizon and clipped: decision vector (2M,).

        Used as IPOPT's cold start and as the simulator's fallback; zeros where the
        controller is not finite (e.g. a NaN current estimate).
        """
        first = self._terminal_call(
            params.eta0, params.eta_d[0], params.u_d[0], params.omega_d[0], self.current_now(params)
        )[0].ravel()
        first = np.where(np.isfinite(first), first, 0.0)
        M = self.horizon
        return self.clip(np.concatenate([np.full(M, first[0]), np.full(M, first[1])]))

    def current_now(self, params: ProblemParameters) -> FloatArray:
        """V̂_c at the measured pose η⁰ (step 0 of :meth:`predicted_current`), (2,)."""
        if self.forecast is None:
            return np.asarray(params.current, dtype=float)
        if params.time is None or params.forecast is None:
            raise ValueError("ProblemParameters: a forecast problem needs time and forecast")
        at = self.forecast.velocity(params.eta0[None, :2], float(params.time[0]), params.forecast)
        return np.asarray(at[0] + params.current, dtype=float)

    @functools.cached_property
    def _terminal_call(self) -> BufferedFunction:
        """Eq. 19's Function, built once, on bound buffers."""
        s = self.settings
        return BufferedFunction(model.terminal_control_function(s.K_x, s.K_psi))

    def clip(self, z: FloatArray) -> FloatArray:
        """Project decision vectors onto the input bounds of Eq. 12b–c."""
        return np.clip(z, self.lower, self.upper)

    def batch(self, function: str | ca.Function, n: int) -> BatchEvaluator:
        """A zero-copy evaluator of a ``(z, p)`` Function over ``n`` particles.

        ``function`` is the name of one of the problem's Functions ('cost',
        'tracking_cost', …) or any Function of ``(z, p)``. Built once per
        (function, n) and reused on every later call.
        """
        fun = getattr(self, function) if isinstance(function, str) else function
        key = (fun.name(), id(fun), n)
        entry = self._batches.get(key)
        # the entry holds the Function, so its id cannot be reused by another one while
        # cached (a collected Function's id could otherwise return a stale evaluator)
        if entry is None or entry[0] is not fun:
            entry = self._batches[key] = (fun, BatchEvaluator(map_particles(fun, n), n))
        return entry[1]


def map_particles(function: ca.Function, n: int) -> ca.Function:
    """``function`` of (z, p) mapped over ``n`` particles with ``p`` shared: name ``f_xn``."""
    return function.map(f"{function.name()}_x{n}", "serial", n, [1], [])


class BufferedFunction:
    """Call a dense :class:`casadi.Function` on preallocated float64 buffers.

    Bound once through :meth:`casadi.Function.buffer`, so a call copies its arguments
    into the buffers and runs the Function with no conversion to ``DM`` (DESIGN.md §5
    performance facts); the result is the same evaluation as ``function(*args)``. Each
    argument and result is a numpy array of the Function's shape (rows × columns).
    """

    def __init__(self, function: ca.Function) -> None:
        for i in range(function.n_in()):
            if not function.sparsity_in(i).is_dense():
                raise ValueError(f"{function.name()}: input {i} is not dense")
        for i in range(function.n_out()):
            if not function.sparsity_out(i).is_dense():
                raise ValueError(f"{function.name()}: output {i} is not dense")
        self.function = function
        self._name = function.name()
        self.inputs = [np.zeros(function.nnz_in(i)) for i in range(function.n_in())]
        self.outputs = [np.zeros(function.nnz_out(i)) for i in range(function.n_out())]
        self._in_shapes = [function.size_in(i)[::-1] for i in range(function.n_in())]
        self._out_shapes = [function.size_out(i)[::-1] for i in range(function.n_out())]
        # casadi's stub declares set_arg(i, buffer, size); the SWIG binding takes
        # (i, memoryview) and derives the size itself, so bind through ``Any``.
        buffer: Any
        buffer, self._trigger = function.buffer()
        for i, arg in enumerate(self.inputs):
            buffer.set_arg(i, arg.data)
        for i, res in enumerate(self.outputs):
            buffer.set_res(i, res.data)
        self._buffer = buffer

    def run(self) -> None:
        """Evaluate on what :attr:`inputs` hold now, into :attr:`outputs` (flat,
        column-major as CasADi stores them)."""
        self._trigger()

    def __call__(self, *args: npt.ArrayLike) -> list[FloatArray]:
        """``function(*args)`` as numpy arrays of the Function's output shapes."""
        for buf, shape, arg in zip(self.inputs, self._in_shapes, args, strict=True):
            np.copyto(buf.reshape(shape), real_array(arg, self._name).T)
        self._trigger()
        return [
            out.reshape(shape).T.copy()
            for out, shape in zip(self.outputs, self._out_shapes, strict=True)
        ]


class BatchEvaluator:
    """Evaluate a ``(z, p)`` Function over many particles with bound buffers.

    ``mapped`` is the Function mapped over ``n`` particles with ``p`` shared (see
    :func:`map_particles`; it may be a compiled :func:`casadi.external`), evaluated
    through a :class:`BufferedFunction`, so no per-element conversion happens on a call.
    Output ``i`` of size s_i per particle comes back as an array (n × s_i); scalar
    outputs as (n,). The particles must be (n × n_z) and ``p`` (n_p,), exactly: a
    wrong shape is a ValueError (the values are copied into the bound buffers, so any
    dtype numpy casts and any memory layout are fine).
    """

    def __init__(self, mapped: ca.Function, n: int) -> None:
        self.n = n
        self._call = BufferedFunction(mapped)
        self._z, self._p = self._call.inputs
        self._z_shape = (n, self._z.size // n) if n > 0 else (0, 0)
        self._name = mapped.name()
        self._shapes = [
            (n,) if mapped.nnz_out(i) == n else (n, mapped.nnz_out(i) // n)
            for i in range(mapped.n_out())
        ]
        self.calls = 0

    def evaluate(self, Z: FloatArray, p: FloatArray) -> list[FloatArray]:
        """All outputs for particles ``Z`` (n × n_z) at ``p``, as fresh arrays."""
        if np.shape(Z) != self._z_shape or np.shape(p) != self._p.shape:
            raise ValueError(
                f"{self._name}: expected particles of shape {self._z_shape} and p of shape "
                f"{self._p.shape}, got {np.shape(Z)} and {np.shape(p)}"
            )
        np.copyto(self._z.reshape(Z.shape), Z)
        np.copyto(self._p, p)
        self._call.run()
        self.calls += 1
        return [
            out.reshape(shape).copy()
            for out, shape in zip(self._call.outputs, self._shapes, strict=True)
        ]

    def __call__(self, Z: FloatArray, p: FloatArray) -> FloatArray:
        """The first output for particles ``Z`` (n × n_z) at ``p``."""
        return self.evaluate(Z, p)[0]
