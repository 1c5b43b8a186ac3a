"""Independent oracles for the equal-budget conversion (``experiments/budget.py``).

The existing tests convert at the paper's 50 particles and n_z = 20, mostly at round
budgets, and check what the built backends then spend or that the conversion agrees with
:func:`evaluation_range`. Here each family's options are worked out by hand from the
protocol of the module doc and the guide (``docs/guide.md``, "Equal budgets"):

- ``evaluations=N``: a swarm runs L = N // particles − 1 generations ((L + 1)·particles
  evaluations), a sampler L = (N − 2) // particles iterations (particles·L + 2), a
  gradient backend max_iter = N // (n_z + 1) (an iteration costs n_z + 1 evaluations);
- ``time=MS``: max_cpu_time = MS/1000 s for a backend with a limit of its own, else
  MS // (its median time per iteration) iterations, the median over the first
  CALIBRATION_SNAPSHOTS = 5 snapshots after one warm-up solve, a swarm's (and a
  sampler's) initial evaluation counted as one more round;

at 37 particles (so no count is a round number and particles ≠ generations), n_z = 20
and 14, and budgets 250, 1000, 2501 and 10000 (each N − 2, N − 1 or N a multiple-crossing
point for one of the formulas, so an off-by-one changes an answer).
"""

from __future__ import annotations

import dataclasses
import re
import types
from typing import Any

import numpy as np
import pytest

from rhc_toolbox import ScenarioError, load_scenario, solvers
from rhc_toolbox.config.scenario import Scenario
from rhc_toolbox.control.problem import RHCProblem
from rhc_toolbox.experiments import budget
from rhc_toolbox.experiments.budget import (
    MAX_EVALUATIONS,
    Budget,
    budget_options,
    check_budget,
    describe_seconds,
    estimated_run_seconds,
    evaluation_range,
    evaluations_per_solve,
    per_iteration_ms,
)
from tests.helpers import asymmetric_settings

SWARMS = ("pso", "rhpso", "smc-pso", "safe-pso")
SAMPLERS = ("mppi", "cem")
GRADIENTS = ("ipopt", "ipopt-ms", "sqp", "fatrop", "uno")
BUDGETS = (250, 1000, 2501, 10000)


@pytest.fixture(scope="module")
def seven() -> RHCProblem:
    """A problem with M = 7, n_z = 14 (a gradient iteration: 15 evaluations)."""
    return RHCProblem(asymmetric_settings(horizon=7))


def with_particles(paper: Scenario, name: str, particles: int = 37) -> Any:
    """The scenario's options of ``name`` with ``particles`` and 12 generations (a count
    that the conversion must replace)."""
    return dataclasses.replace(paper.solver.options_for(name), particles=particles, generations=12)


@pytest.mark.parametrize("name", SWARMS)
def test_an_evaluation_budget_gives_a_swarm_n_over_particles_minus_one_generations(
    paper: Scenario, problem: RHCProblem, name: str
) -> None:
    """Oracle: L = N // 37 − 1 and (L + 1)·37 evaluations:
    250 // 37 = 6 → L = 5, 222; 1000 // 37 = 27 → 26, 999; 2501 // 37 = 67 → 66, 2479;
    10000 // 37 = 270 → 269, 9990. (A sampler's rule would give 6 at N = 250.)"""
    options = with_particles(paper, name)
    expected = {250: (5, 222), 1000: (26, 999), 2501: (66, 2479), 10000: (269, 9990)}
    for N, (L, spent) in expected.items():
        converted = budget_options(name, options, Budget("evaluations", N), problem)
        assert (converted.generations, converted.particles) == (L, 37)
        assert evaluations_per_solve(name, converted) == spent
        assert dataclasses.replace(converted, generations=12) == options  # nothing else


@pytest.mark.parametrize("name", SAMPLERS)
def test_an_evaluation_budget_gives_a_sampler_n_minus_two_over_particles_iterations(
    paper: Scenario, problem: RHCProblem, name: str
) -> None:
    """Oracle: L = (N − 2) // 37 and 37·L + 2 evaluations:
    248 // 37 = 6, 224; 998 // 37 = 26, 964 (N // 37 and (N − 1) // 37 would be 27);
    2499 // 37 = 67, 2481; 9998 // 37 = 270, 9992."""
    options = with_particles(paper, name)
    expected = {250: (6, 224), 1000: (26, 964), 2501: (67, 2481), 10000: (270, 9992)}
    for N, (L, spent) in expected.items():
        converted = budget_options(name, options, Budget("evaluations", N), problem)
        assert (converted.generations, converted.particles) == (L, 37)
        assert evaluations_per_solve(name, converted) == spent
        assert dataclasses.replace(converted, generations=12) == options


@pytest.mark.parametrize("name", GRADIENTS)
def test_an_evaluation_budget_gives_a_gradient_backend_n_over_n_z_plus_one_iterations(
    paper: Scenario, problem: RHCProblem, seven: RHCProblem, name: str
) -> None:
    """Oracle: an iteration costs n_z + 1 evaluations (a cost and its gradient by finite
    differences), max_iter = N // (n_z + 1), rounded down: at n_z = 20 (21 per
    iteration) 250 → 11 (not 12 = round(11.9)), 1000 → 47, 2501 → 119, 10000 → 476; at
    n_z = 14 (15 per iteration) 250 → 16, 1000 → 66, 2501 → 166, 10000 → 666. The
    iterations' evaluations 21·max_iter (15·max_iter) are at most N and within one
    iteration of it."""
    options = paper.solver.options_for(name)
    expected = {
        problem: (21, {250: 11, 1000: 47, 2501: 119, 10000: 476}),
        seven: (15, {250: 16, 1000: 66, 2501: 166, 10000: 666}),
    }
    for prob, (per_iteration, counts) in expected.items():
        assert prob.n_z + 1 == per_iteration
        for N, count in counts.items():
            converted = budget_options(name, options, Budget("evaluations", N), prob)
            assert converted.max_iter == count
            assert N - per_iteration < per_iteration * count <= N
            assert dataclasses.replace(converted, max_iter=options.max_iter) == options
        assert evaluations_per_solve(name, options) is None  # stops on convergence


def test_the_evaluation_ranges_by_hand(
    paper: Scenario, problem: RHCProblem, seven: RHCProblem
) -> None:
    """Oracle: one iteration to MAX_GENERATIONS = MAX_IPOPT_ITERATIONS = 10,000 of them,
    at most 10⁷. Swarm, 37 particles: L = 1 needs 2·37 = 74, L = 10,000 allows up to
    10,002·37 − 1 = 370,073. Sampler: 37 + 2 = 39 to 10,001·37 + 1 = 370,038. Gradient:
    n_z + 1 = 21 to 10,001·21 − 1 = 210,020 (n_z = 14: 15 to 150,014). 999 particles:
    swarm 10,002·999 − 1 = 9,991,997, sampler 10,001·999 + 1 = 9,991,000; 1000
    particles: both over 10⁷, capped at 10⁷."""
    assert evaluation_range("pso", with_particles(paper, "pso"), problem.n_z) == (74, 370_073)
    assert evaluation_range("safe-pso", with_particles(paper, "safe-pso"), 14) == (74, 370_073)
    assert evaluation_range("mppi", with_particles(paper, "mppi"), problem.n_z) == (39, 370_038)
    assert evaluation_range("cem", with_particles(paper, "cem"), 14) == (39, 370_038)
    ipopt = paper.solver.options_for("ipopt")
    assert evaluation_range("ipopt", ipopt, problem.n_z) == (21, 210_020)
    assert evaluation_range("fatrop", paper.solver.options_for("fatrop"), seven.n_z) == (
        15,
        150_014,
    )
    assert evaluation_range("rhpso", with_particles(paper, "rhpso", 999), 20) == (1998, 9_991_997)
    assert evaluation_range("cem", with_particles(paper, "cem", 999), 20) == (1001, 9_991_000)
    assert evaluation_range("pso", with_particles(paper, "pso", 1000), 20)[1] == MAX_EVALUATIONS
    assert evaluation_range("mppi", with_particles(paper, "mppi", 1000), 20)[1] == MAX_EVALUATIONS


@pytest.mark.parametrize(
    ("name", "inside", "outside", "says"),
    [
        ("pso", (74, 370_073), (73, 370_074), "74..370073 evaluations per solve (one generation"),
        ("mppi", (39, 370_038), (38, 370_039), "39..370038 evaluations per solve (one iteration"),
    ],
)
def test_check_budget_refuses_just_outside_the_hand_range(
    paper: Scenario,
    problem: RHCProblem,
    name: str,
    inside: tuple[int, int],
    outside: tuple[int, int],
    says: str,
) -> None:
    """Oracle: the ranges of the test above at 37 particles, one evaluation either side:
    inside converts to 1 and 10,000 iterations, outside is refused naming the range."""
    options = with_particles(paper, name)
    for N, count in zip(inside, (1, 10_000), strict=True):
        check_budget(name, options, Budget("evaluations", N), problem.n_z)
        assert budget_options(name, options, Budget("evaluations", N), problem).generations == count
    for N in outside:
        with pytest.raises(
            ScenarioError, match=re.escape(f"outside what {name} can spend: {says}")
        ):
            check_budget(name, options, Budget("evaluations", N), problem.n_z)
        with pytest.raises(ScenarioError, match="budget"):
            budget_options(name, options, Budget("evaluations", N), problem)


@pytest.mark.parametrize(
    ("ms", "per_iteration", "count"), [(5.0, 0.3, 16), (1.0, 0.07, 14), (60.0, 0.7, 85)]
)
def test_a_time_budget_gives_ms_over_the_time_per_iteration_rounded_down(
    paper: Scenario, problem: RHCProblem, ms: float, per_iteration: float, count: int
) -> None:
    """Oracle: MS // per-iteration ms, rounded down: 5/0.3 = 16.7 → 16 (not 17),
    1/0.07 = 14.3 → 14, 60/0.7 = 85.7 → 85; as generations for a swarm and a sampler,
    max_iter for fatrop (no limit of its own); the particles untouched."""
    budget_ = Budget("time", ms)
    for name in ("pso", "smc-pso", "mppi", "cem"):
        options = with_particles(paper, name)
        converted = budget_options(name, options, budget_, problem, per_iteration)
        assert (converted.generations, converted.particles) == (count, 37)
    fatrop = paper.solver.options_for("fatrop")
    assert budget_options("fatrop", fatrop, budget_, problem, per_iteration).max_iter == count


@pytest.mark.parametrize("name", ["ipopt", "ipopt-ms", "sqp", "uno"])
def test_a_time_budget_is_a_backends_own_limit_in_seconds(
    paper: Scenario, problem: RHCProblem, name: str
) -> None:
    """Oracle: MS ms → max_cpu_time = MS/1000 s: 7.5 → 0.0075, 250 → 0.25, 0.01 → 1e−5,
    with max_iter (100) untouched and no time per iteration needed."""
    options = paper.solver.options_for(name)
    for ms, limit in ((7.5, 0.0075), (250.0, 0.25), (0.01, 1e-5)):
        converted = budget_options(name, options, Budget("time", ms), problem)
        assert converted.max_cpu_time == pytest.approx(limit, rel=1e-15)
        assert converted.max_iter == options.max_iter == 100


class ScriptedBackend:
    """A stand-in for a built backend: ``solve`` returns scripted results (iterations and
    a reported wall time, no clock read) and records the snapshot it was given."""

    def __init__(self, results: list[tuple[int, float]]) -> None:
        self.results = iter(results)
        self.seen: list[object] = []

    def solve(self, params: object, warm_start: object, rng: np.random.Generator) -> Any:
        self.seen.append(params)
        iterations, reported = next(self.results)
        return types.SimpleNamespace(iterations=iterations, wall_time_s=reported)


@pytest.mark.parametrize(
    ("name", "results", "expected"),
    [
        # swarm: 1e3·t/(iterations + 1) = 0.5, 0.6, 0.45, 0.7, 0.8 ms → median 0.6
        ("pso", [(9, 0.005), (4, 0.003), (19, 0.009), (9, 0.007), (49, 0.04)], 0.6),
        # gradient: 1e3·t/max(iterations, 1) = 0.5, 0.6, 0.45, 0.7, 0.8 ms → median 0.6
        ("ipopt", [(10, 0.005), (5, 0.003), (0, 0.00045), (10, 0.007), (50, 0.04)], 0.6),
    ],
)
def test_the_time_per_iteration_is_the_median_over_five_snapshots_after_a_warm_up(
    paper: Scenario,
    problem: RHCProblem,
    monkeypatch: pytest.MonkeyPatch,
    name: str,
    results: list[tuple[int, float]],
    expected: float,
) -> None:
    """Oracle (``solvers.make`` replaced by :class:`ScriptedBackend`): one warm-up solve on
    snapshot 0 (reported 100 s: ignored), then snapshots 0..4 of 7 (5 and 6, 1 and
    0.5 ms over 9 iterations, never solved). A swarm's solve of L generations is L + 1
    rounds (its initial evaluation counted as one more), a gradient solve of k
    iterations k rounds (at least 1: the 0-iteration solve of 0.45 ms is 0.45 ms per
    round). The scripts give per-round times 0.5, 0.6, 0.45, 0.7, 0.8 ms: the median is
    0.6 ms. Without the swarm's + 1 the median would be 0.75 (0.556, 0.75, 0.474,
    0.778, 0.816); with a + 1 for the gradient too, 0.5 (0.455, 0.5, 0.45, 0.636,
    0.784); the mean is 0.61; counting the warm-up, 0.65; all 7 snapshots, 0.5."""
    script = [(1, 100.0), *results, (9, 0.001), (9, 0.0005)]
    fake = ScriptedBackend(script)
    monkeypatch.setattr(solvers, "make", lambda *args, **kwargs: fake)
    snapshots: list[Any] = [types.SimpleNamespace(params=k, warm_start=None) for k in range(7)]
    options = paper.solver.options_for(name)
    ms = per_iteration_ms(name, problem, options, snapshots, seed=3)
    assert ms == pytest.approx(expected, rel=1e-12)
    assert fake.seen == [0, 0, 1, 2, 3, 4]
    assert budget.CALIBRATION_SNAPSHOTS == 5


def test_the_estimated_run_length_is_solves_times_evaluations_times_steps_by_hand() -> None:
    """Oracle: steps × vehicles solving × evaluations per solve × M × 39 ns. 40 s at
    δt = 0.2 is 200 steps, 4 vehicles, M = 7, 37 particles × 12 generations: mppi
    37·12 + 2 = 446 evaluations → 200·4·446·7·3.9e−8 = 0.0974064 s (one vehicle solving:
    0.0243516 s); pso (12 + 1)·37 = 481 → 0.1050504 s; ipopt: None."""
    overrides = {"solver.particles": 37, "solver.generations": 12, "controller.horizon": 7}
    for name, evaluations, total in (("mppi", 446, 0.0974064), ("pso", 481, 0.1050504)):
        scenario = load_scenario(
            "paper-square", duration=40.0, **{"solver.name": name}, **overrides
        )
        assert (scenario.steps, scenario.vehicles.count, scenario.controller.horizon) == (200, 4, 7)
        assert evaluations_per_solve(name, scenario.solver.options_for(name)) == evaluations
        assert estimated_run_seconds(scenario) == pytest.approx(total, rel=1e-12)
        assert estimated_run_seconds(scenario, 1) == pytest.approx(total / 4, rel=1e-12)
    ipopt = load_scenario("paper-square", **{"solver.name": "ipopt"})
    assert estimated_run_seconds(ipopt) is None


@pytest.mark.parametrize(
    ("value", "text"),
    [
        (45.0, "45 s"),
        (119.4, "119 s"),
        (120.0, "2 min"),
        (7199.0, "120 min"),
        (7200.0, "2.0 h"),
        (12_600.0, "3.5 h"),
        (172_799.0, "48.0 h"),
        (172_800.0, "2.0 days"),
        (181_440.0, "2.1 days"),
    ],
)
def test_a_duration_reads_in_the_unit_its_size_calls_for(value: float, text: str) -> None:
    """Oracle: under 120 s in seconds, under 2 h in minutes (7199 s = 119.98 → "120"),
    under 2 days in hours to a tenth (172,799 s = 47.9997 h → "48.0"), else days
    (181,440 s = 2.1 days)."""
    assert describe_seconds(value) == text
