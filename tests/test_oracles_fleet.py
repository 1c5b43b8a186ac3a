"""Oracles for the fleet (``sim/fleet.py``): what each vehicle's job receives — its own
warm start (the previous plan shifted by hand: each input block drops its first step and
repeats its last), its own pose, estimate and random stream, the other vehicles'
broadcasts shifted one step — on a horizon M = 6 and six vehicles whose plans all
differ, so a shift by two, a shift of one block only, or a neighbour's plan handed to
a vehicle changes a number.

The backend is scripted: vehicle v's plan at the c-th fleet call is
u_m = 0.1 + 0.2 v + 0.03 m + 0.01 c, ω_m = 0.05 (v − 2.5) + 0.01 m − 0.02 c
(m = 0 … 5), inside the bounds (u ∈ [0, 2], |ω| ≤ π/2), and a vehicle's solve can be
made to fail (NaN inputs).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Collection, Sequence

import numpy as np
import pytest

from rhc_toolbox import load_scenario
from rhc_toolbox.config.scenario import Scenario
from rhc_toolbox.control.problem import RHCProblem
from rhc_toolbox.sim.fleet import ControllerFleet, Decision
from rhc_toolbox.solvers.base import FleetJob, SolveResult, SolveStatus

M, N = 6, 6


def plan_of(call: int, v: int) -> np.ndarray:
    """Vehicle ``v``'s scripted plan (M × 2, columns [u, ω]) at fleet call ``call``."""
    m = np.arange(M)
    u = 0.1 + 0.2 * v + 0.03 * m + 0.01 * call
    omega = 0.05 * (v - 2.5) + 0.01 * m - 0.02 * call
    return np.column_stack([u, omega])


def shifted_by_hand(plan: np.ndarray) -> np.ndarray:
    """The warm start the docs define, of a plan (M × 2): z = [u_1 … u_{M−1}, u_{M−1},
    ω_1 … ω_{M−1}, ω_{M−1}]."""
    u, omega = plan[:, 0], plan[:, 1]
    return np.array([*u[1:], u[-1], *omega[1:], omega[-1]])


@dataclasses.dataclass
class Seen:
    """What one job carried into the backend."""

    warm: np.ndarray | None
    eta0: np.ndarray
    current: np.ndarray
    others: np.ndarray
    draw: float


@dataclasses.dataclass
class Scripted:
    """A backend with a fleet method that records every job and returns
    :func:`plan_of` (NaN for the (call, job) pairs in ``fail``)."""

    problem: RHCProblem
    name: str = "scripted"
    calls: list[list[Seen]] = dataclasses.field(default_factory=list)
    fail: set[tuple[int, int]] = dataclasses.field(default_factory=set)

    def solve(self, *args: object, **kwargs: object) -> SolveResult:
        raise AssertionError("the fleet solves through solve_fleet")

    def solve_fleet(self, jobs: Sequence[FleetJob]) -> list[SolveResult]:
        c = len(self.calls)
        self.calls.append(
            [
                Seen(
                    None if job.warm_start is None else np.array(job.warm_start, copy=True),
                    np.array(job.params.eta0, copy=True),
                    np.array(job.params.current, copy=True),
                    np.array(job.params.others, copy=True),
                    float(job.rng.random()),
                )
                for job in jobs
            ]
        )
        out = []
        for v in range(len(jobs)):
            failed = (c, v) in self.fail
            out.append(
                SolveResult(
                    inputs=np.full((M, 2), np.nan) if failed else plan_of(c, v),
                    cost=math.nan if failed else 1.0,
                    status=SolveStatus.FAILED if failed else SolveStatus.SUCCESS,
                    iterations=0,
                    evaluations=0,
                    wall_time_s=0.0,
                )
            )
        return out


@pytest.fixture(scope="module")
def crossing() -> Scenario:
    """Six vehicles, horizon M = 6 (the bundled scenarios use 10)."""
    scenario = load_scenario("crossing", **{"controller.horizon": M})
    assert scenario.controller.horizon == M and scenario.vehicles.count == N
    return scenario


def poses() -> np.ndarray:
    """Six distinct poses (x, y, ψ): vehicle j at (3j, −2j + 1, 0.1j)."""
    j = np.arange(N, dtype=float)
    return np.column_stack([3.0 * j, 1.0 - 2.0 * j, 0.1 * j])


def estimates() -> np.ndarray:
    """Six distinct current estimates: vehicle j's (0.01 j, −0.02 j + 0.03)."""
    j = np.arange(N, dtype=float)
    return np.column_stack([0.01 * j, 0.03 - 0.02 * j])


def run_steps(
    scenario: Scenario, steps: int, fail: Collection[tuple[int, int]] = ()
) -> tuple[ControllerFleet, Scripted, list[np.ndarray], list[Decision]]:
    """A fleet with the scripted backend run ``steps`` steps from :func:`poses`, with
    snapshots at step 1; (fleet, backend, applied inputs per step, decisions)."""
    fleet = ControllerFleet(scenario, lambda problem: Scripted(problem), snapshot_steps={1})
    backend = fleet.backend
    assert isinstance(backend, Scripted)
    backend.fail = set(fail)
    fleet.reset(poses(), [np.random.default_rng(100 + j) for j in range(N)])
    inputs, decisions = [], []
    for k in range(steps):
        decision = fleet.act(k, poses(), estimates())
        inputs.append(decision.inputs.copy())
        decisions.append(decision)
    return fleet, backend, inputs, decisions


def test_the_shift_by_hand_of_one_plan() -> None:
    """Vehicle 3's first plan: u = 0.7 + 0.03 m = (0.70, 0.73, 0.76, 0.79, 0.82, 0.85),
    ω = 0.025 + 0.01 m = (0.025, 0.035, …, 0.075); its warm start drops each block's
    first step and repeats its last: (0.73, 0.76, 0.79, 0.82, 0.85, 0.85, 0.035, 0.045,
    0.055, 0.065, 0.075, 0.075) — the fixture the fleet tests compare with."""
    np.testing.assert_allclose(
        shifted_by_hand(plan_of(0, 3)),
        [0.73, 0.76, 0.79, 0.82, 0.85, 0.85, 0.035, 0.045, 0.055, 0.065, 0.075, 0.075],
        rtol=0,
        atol=1e-15,
    )


def test_every_vehicle_is_warm_started_from_its_own_plan_shifted_one_step(
    crossing: Scenario,
) -> None:
    """Step 0: no warm start anywhere (no plan yet). Step 1: vehicle v's warm start is
    its own step-0 plan shifted by hand (M = 6: 12 numbers, each block's last repeated);
    step 2: its step-1 plan's. Every vehicle's plan differs from every other's (by
    0.2 m/s in u and 0.05 rad/s in ω), so a neighbour's plan, a shift by two steps or
    a u-block-only shift fails. The step-1 snapshots keep the same warm starts, and the
    applied input is each plan's first: (u_0, ω_0) = (0.1 + 0.2 v + 0.01 c,
    0.05 (v − 2.5) − 0.02 c)."""
    _, backend, inputs, decisions = run_steps(crossing, 3)
    assert [s.warm for s in backend.calls[0]] == [None] * N
    for c in (1, 2):
        for v, seen in enumerate(backend.calls[c]):
            assert seen.warm is not None
            np.testing.assert_allclose(seen.warm, shifted_by_hand(plan_of(c - 1, v)), atol=1e-15)
    snapshots = decisions[1].snapshots
    assert [s.vehicle for s in snapshots] == list(range(N))
    for v, snapshot in enumerate(snapshots):
        assert snapshot.warm_start is not None
        np.testing.assert_allclose(snapshot.warm_start, shifted_by_hand(plan_of(0, v)), atol=1e-15)
    for c, applied in enumerate(inputs):
        ids = np.arange(N)
        expected = np.column_stack([0.1 + 0.2 * ids + 0.01 * c, 0.05 * (ids - 2.5) - 0.02 * c])
        np.testing.assert_allclose(applied, expected, atol=1e-15)


def test_a_failed_solve_flies_the_shifted_plan_and_is_shifted_again(crossing: Scenario) -> None:
    """Vehicle 4's solve fails at step 2 (NaN inputs): it applies its step-1 plan
    shifted — first input (u_1, ω_1) = (0.1 + 0.8 + 0.03 + 0.01, 0.075 + 0.01 − 0.02)
    = (0.94, 0.065) — and at step 3 its warm start is that plan shifted once more: the
    step-1 plan shifted twice, (u_2 … u_5, u_5, u_5, ω_2 … ω_5, ω_5, ω_5); the
    others, whose solves did not fail, get their step-2 plans shifted once."""
    _, backend, inputs, decisions = run_steps(crossing, 4, fail={(2, 4)})
    assert decisions[2].quantities["fallbacks"].tolist() == [False] * 4 + [True, False]
    np.testing.assert_allclose(inputs[2][4], [0.94, 0.065], atol=1e-15)
    u, omega = plan_of(1, 4)[:, 0], plan_of(1, 4)[:, 1]
    twice = np.array([*u[2:], u[-1], u[-1], *omega[2:], omega[-1], omega[-1]])
    warm = backend.calls[3][4].warm
    assert warm is not None
    np.testing.assert_allclose(warm, twice, atol=1e-15)
    for v in (0, 1, 2, 3, 5):
        other = backend.calls[3][v].warm
        assert other is not None
        np.testing.assert_allclose(other, shifted_by_hand(plan_of(2, v)), atol=1e-15)


def test_each_job_carries_its_own_pose_estimate_and_random_stream(crossing: Scenario) -> None:
    """Job v holds vehicle v's pose (3v, 1 − 2v, 0.1v) and estimate (0.01v, 0.03 − 0.02v),
    and its draw at the c-th step is the (c + 1)-th number of vehicle v's stream
    (seeded 100 + v): the fleet hands no vehicle another's generator."""
    _, backend, _, _ = run_steps(crossing, 2)
    for c, calls in enumerate(backend.calls):
        for v, seen in enumerate(calls):
            np.testing.assert_array_equal(seen.eta0, [3.0 * v, 1.0 - 2.0 * v, 0.1 * v])
            np.testing.assert_allclose(seen.current, [0.01 * v, 0.03 - 0.02 * v], atol=1e-15)
            assert seen.draw == np.random.default_rng(100 + v).random(c + 1)[c]


def euler(pose: np.ndarray, current: np.ndarray, plan: np.ndarray, dt: float) -> np.ndarray:
    """The broadcast of a plan, by hand: Euler steps x ← x + δt (u cos ψ + c_x),
    y ← y + δt (u sin ψ + c_y), ψ ← ψ + δt ω from the pose; (M + 1, 2) positions."""
    x, y, psi = pose
    out = [(x, y)]
    for u, omega in plan:
        x, y, psi = (
            x + dt * (u * math.cos(psi) + current[0]),
            y + dt * (u * math.sin(psi) + current[1]),
            psi + dt * omega,
        )
        out.append((x, y))
    return np.array(out)


def test_the_others_are_the_other_vehicles_broadcasts_shifted_one_step(
    crossing: Scenario,
) -> None:
    """At step 1 vehicle j's job sees each other vehicle i (in index order, j left out)
    at b_i[1], …, b_i[M] and b_i[M] + (b_i[M] − b_i[M−1]), where b_i is i's step-0
    broadcast: the Euler rollout (by hand) of i's step-0 plan from its pose with its
    estimate. At step 0 every other vehicle is believed to hold its pose."""
    _, backend, _, _ = run_steps(crossing, 2)
    dt = crossing.controller.dt
    b = [euler(poses()[i], estimates()[i], plan_of(0, i), dt) for i in range(N)]
    believed = [np.vstack([bi[1:], bi[-1] + (bi[-1] - bi[-2])]) for bi in b]
    for j in range(N):
        others = [i for i in range(N) if i != j]
        step0 = backend.calls[0][j].others
        assert step0.shape == (N - 1, M + 1, 2)
        np.testing.assert_allclose(
            step0, np.repeat(poses()[others][:, None, :2], M + 1, axis=1), atol=1e-15
        )
        np.testing.assert_allclose(
            backend.calls[1][j].others, np.stack([believed[i] for i in others]), atol=1e-12
        )
