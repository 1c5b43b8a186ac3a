"""Fleet-batched solves (issue 14, item 4): one compiled call for all vehicles of a step.

Job v of ``solve_fleet`` is what ``solve`` gives for it — same inputs bit for bit, same
re-evaluated cost, the same draws from its generator — for every PSO-family backend,
with and without warm starts; backends without a fleet method fall back to one solve per
job. The closed loop solves through fleet calls; that it reproduces the recorded golden
runs bit for bit is checked in ``tests/test_golden.py``.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from rhc_toolbox import solvers
from rhc_toolbox.config import registry
from rhc_toolbox.control.problem import RHCProblem
from rhc_toolbox.solvers.base import FleetJob, solve_fleet
from tests.helpers import straight_params

SMALL = {"particles": 12, "generations": 8, "candidates": 20}
SWARMS = [spec.name for spec in registry.BACKENDS if spec.stochastic]


def jobs_for(problem: RHCProblem, seed: int, k: int, warm: bool) -> list[FleetJob]:
    base = straight_params(problem, others_far=False)
    rng = np.random.default_rng(seed)
    jobs = []
    for v in range(k):
        params = dataclasses.replace(
            base,
            eta0=np.array([*rng.uniform(-1, 1, 2), rng.uniform(-1, 1)]),
            others=base.others + rng.normal(0, 1.5, base.others.shape),
        )
        start = problem.clip(rng.uniform(-1, 2, problem.n_z)) if warm else None
        jobs.append(FleetJob(params, start, np.random.default_rng([seed, v])))
    return jobs


def copy_jobs(jobs: list[FleetJob]) -> list[FleetJob]:
    """The same jobs with generators in the same state (fresh copies)."""
    twins = []
    for job in jobs:
        twin = np.random.default_rng()
        twin.bit_generator.state = job.rng.bit_generator.state
        twins.append(dataclasses.replace(job, rng=twin))
    return twins


@pytest.mark.parametrize("name", SWARMS)
@pytest.mark.parametrize("warm", [False, True])
def test_fleet_equals_one_solve_per_vehicle(problem: RHCProblem, name: str, warm: bool) -> None:
    options = {k: v for k, v in SMALL.items() if k in registry.backend(name).option_names}
    backend = solvers.make(name, problem, warm_start=warm, **options)
    assert getattr(backend, "fleet", None) is not None  # compiled here
    jobs = jobs_for(problem, 3, 5, warm)
    single = [backend.solve(j.params, j.warm_start, j.rng) for j in copy_jobs(jobs)]
    fleet = solve_fleet(backend, jobs)
    for a, b in zip(single, fleet, strict=True):
        assert np.array_equal(a.inputs, b.inputs)
        assert a.cost == pytest.approx(b.cost, rel=1e-12, abs=1e-12) and b.status.ok
        assert a.evaluations == b.evaluations and b.wall_time_s > 0
        assert set(a.components_ms) == set(b.components_ms)


def test_generators_advance_as_in_single_solves(problem: RHCProblem) -> None:
    backend = solvers.make("pso", problem, **{k: SMALL[k] for k in ("particles", "generations")})
    jobs = jobs_for(problem, 5, 3, False)
    twins = copy_jobs(jobs)
    solve_fleet(backend, jobs)
    for twin in twins:
        backend.solve(twin.params, twin.warm_start, twin.rng)
    assert [j.rng.random() for j in jobs] == [t.rng.random() for t in twins]


def test_backends_without_a_fleet_method_solve_one_by_one(problem: RHCProblem) -> None:
    ipopt = solvers.make("ipopt", problem)
    assert not hasattr(ipopt, "solve_fleet")
    jobs = jobs_for(problem, 1, 2, False)
    results = solve_fleet(ipopt, jobs)
    for job, result in zip(jobs, results, strict=True):
        again = ipopt.solve(job.params, job.warm_start, job.rng)
        assert result.status == again.status
        np.testing.assert_allclose(result.inputs, again.inputs, atol=1e-6)


def test_vm_backends_fall_back_to_single_solves(problem: RHCProblem) -> None:
    backend = solvers.make("pso", problem, compiled=False, particles=8, generations=4)
    jobs = jobs_for(problem, 2, 2, False)
    twins = copy_jobs(jobs)
    fleet = solve_fleet(backend, jobs)
    single = [backend.solve(t.params, t.warm_start, t.rng) for t in twins]
    assert all(np.array_equal(a.inputs, b.inputs) for a, b in zip(fleet, single, strict=True))
