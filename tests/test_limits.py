"""The size limits of a scenario and the counts of every backend (issue 20): each limit is
accepted, one past it refused naming the field and the allowed range; a backend's table
is judged by the backend that runs; the record's size formula is the recorder's."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from rhc_toolbox import ScenarioError, load_scenario
from rhc_toolbox.config import options, parse
from rhc_toolbox.config.options import ObserverOptions, SMCPSOOptions
from rhc_toolbox.config.scenario import MAX_HORIZON, MAX_VEHICLES, Scenario, VehiclesConfig
from rhc_toolbox.sim.loop import simulate
from rhc_toolbox.sim.quantities import quantities

# (scenario, overrides at the limit, the same one past it, field, allowed range in the message)
LIMITS: list[tuple[str, dict[str, Any], dict[str, Any], str, str]] = [
    ("paper-square", {"controller.horizon": 100}, {"controller.horizon": 101},
     "controller.horizon", "in 1..100 (got 101)"),
    ("paper-square", {"duration": 86400.0}, {"duration": 86400.5},
     "duration", "(0, 86400] s"),
    ("swarm16-gyre", {"vehicles.count": 64}, {"vehicles.count": 65},
     "vehicles.count", "in 1..64 (got 65)"),
    ("swarm16-gyre", {"vehicles.count": 12, "controller.horizon": 50},
     {"vehicles.count": 12, "controller.horizon": 51},
     "controller.horizon", "with 12 vehicles, horizon must be in 1..50 (got 51, size 663)"),
    ("paper-square", {"controller.dt": 0.01, "duration": 11092.37},
     {"controller.dt": 0.01, "duration": 11092.38},
     "duration", "duration must be in (0, 11092.37] s"),
    ("paper-square", {"solver.particles": 10000, "solver.candidates": 10000},
     {"solver.particles": 10001, "solver.candidates": 10001},
     "solver.particles", "in 2..10000 (got 10001)"),
    ("paper-square", {"solver.candidates": 10000}, {"solver.candidates": 10001},
     "solver.candidates", "in 2..10000 (got 10001)"),
    ("paper-square", {"solver.generations": 10000}, {"solver.generations": 10001},
     "solver.generations", "in 1..10000 (got 10001)"),
    ("paper-square", {"solver.generations": 1}, {"solver.generations": 0},
     "solver.generations", "in 1..10000 (got 0)"),
    ("paper-square", {"solver.smc_iterations": 1000}, {"solver.smc_iterations": 1001},
     "solver.smc_iterations", "in 0..1000"),
    ("paper-square", {"solver.smc_iterations": 0}, {"solver.smc_iterations": -1},
     "solver.smc_iterations", "in 0..1000"),
    ("paper-square", {"solver.name": "ipopt", "solver.max_iter": 10000},
     {"solver.name": "ipopt", "solver.max_iter": 10001},
     "solver.max_iter", "in 1..10000 (got 10001)"),
    ("paper-square", {"solver.name": "ipopt", "solver.max_iter": 1},
     {"solver.name": "ipopt", "solver.max_iter": 0},
     "solver.max_iter", "in 1..10000 (got 0)"),
]  # fmt: skip


@pytest.mark.parametrize(
    ("name", "at", "past", "field", "words"), LIMITS, ids=[f"{x[3]}={x[2]}" for x in LIMITS]
)
def test_a_limit_is_accepted_and_one_past_it_refused(
    name: str, at: dict[str, Any], past: dict[str, Any], field: str, words: str
) -> None:
    load_scenario(name, **at)
    with pytest.raises(ScenarioError) as info:
        load_scenario(name, **past)
    assert info.value.field == field
    assert words in info.value.message, info.value.message


def test_explicit_poses_are_limited_like_the_count() -> None:
    pose = (0.0, 0.0, 0.0)
    kwargs: dict[str, Any] = {"radius": 0.5, "u_min": 0.0, "u_max": 2.0, "omega_max": 1.0}
    assert VehiclesConfig(initial=(pose,) * MAX_VEHICLES, **kwargs).count == 64
    for count in (0, MAX_VEHICLES + 1):
        with pytest.raises(ScenarioError) as info:
            VehiclesConfig(initial=(pose,) * count, **kwargs)
        assert info.value.field == "initial"
        assert f"must list 1..64 vehicle poses, one per vehicle (got {count})" in str(info.value)


def test_the_product_limit_admits_each_single_limit_with_the_paper_sizes() -> None:
    assert MAX_HORIZON * (4 + 1) <= parse.PROBLEM_SIZE_LIMIT  # paper fleet, longest horizon
    assert 10 * (MAX_VEHICLES + 1) == parse.PROBLEM_SIZE_LIMIT  # paper horizon, most vehicles
    assert MAX_HORIZON * (MAX_VEHICLES + 1) > parse.PROBLEM_SIZE_LIMIT


def test_every_count_of_every_backend_and_estimator_has_bounds() -> None:
    """The count options and their limits, so that a new count gets one too."""
    counts = {
        (cls.__name__, f.name)
        for cls in (options.PSOOptions, options.SMCPSOOptions, options.IpoptOptions)
        for f in cls.__dataclass_fields__.values()
        if f.type in ("int", int) and f.name != "print_level"
    }
    assert counts == {
        ("PSOOptions", "particles"),
        ("PSOOptions", "generations"),
        ("SMCPSOOptions", "particles"),
        ("SMCPSOOptions", "generations"),
        ("SMCPSOOptions", "candidates"),
        ("SMCPSOOptions", "smc_iterations"),
        ("IpoptOptions", "max_iter"),
    }
    for estimator in (options.ObserverOptions, options.KalmanOptions):
        assert all(f.type not in ("int", int) for f in estimator.__dataclass_fields__.values())


def test_a_relation_of_another_backend_is_not_the_chosen_ones() -> None:
    """pso does not read candidates; smc-pso refuses the same table when it is chosen."""
    s = load_scenario("paper-square", **{"solver.name": "pso", "solver.particles": 200})
    assert s.solver.options.particles == 200
    with pytest.raises(ScenarioError, match=r"solver\.candidates: must be ≥ particles = 200"):
        s.solver.named("smc-pso")
    assert s.solver.named("rhpso").options.particles == 200  # reads only what pso reads
    kept = load_scenario(
        "paper-square",
        **{"solver.name": "pso", "solver.particles": 200, "solver.candidates": 150},
    )
    assert kept.solver.table["candidates"] == 150  # the table keeps the key for smc-pso
    with pytest.raises(ScenarioError) as info:
        SMCPSOOptions(particles=200)
    assert (info.value.field, info.value.related) == ("candidates", ("particles",))


def test_the_chosen_backends_error_comes_first() -> None:
    with pytest.raises(ScenarioError) as info:  # pso (registered first) would name particles
        load_scenario(
            "paper-square",
            **{"solver.name": "ipopt", "solver.max_iter": 0, "solver.particles": 1},
        )
    assert info.value.field == "solver.max_iter"
    with pytest.raises(ScenarioError) as info:  # then every value, read by whoever reads it
        load_scenario("paper-square", **{"solver.name": "ipopt", "solver.particles": 1})
    assert info.value.field == "solver.particles"


def test_an_estimators_relation_is_judged_the_same_way() -> None:
    unstable = {"estimator.lambda_c": 0.5, "estimator.K_c": 10.0}
    s = load_scenario("paper-square", **{"estimator.name": "kalman", **unstable})
    with pytest.raises(ScenarioError, match=r"estimator\.K_c: with lambda_c = 0\.5"):
        s.estimator.named("observer")
    with pytest.raises(ScenarioError) as info:
        ObserverOptions(lambda_c=0.5, K_c=10.0)
    assert info.value.related == ("lambda_c",)
    with pytest.raises(ScenarioError, match=r"estimator\.K_c: must be > 0"):
        load_scenario("paper-square", **{"estimator.name": "kalman", "estimator.K_c": 0.0})


def test_the_record_size_is_the_recorders(short: Scenario) -> None:
    declared = sum(
        int(np.prod(q.shape)) * np.dtype(q.dtype).itemsize
        for q in quantities()
        if not q.diagnostic  # without diagnostics: views of their fill, no memory
    )
    assert declared + 4 * 8 == parse.RECORD_BYTES_PER_VEHICLE_STEP
    result = simulate(short, seed=0)  # smc-pso: four component times
    assert len(result.components) == 4
    arrays = [
        value
        for value in (*vars(result).values(), *result.components.values())
        # the diagnostics' arrays are read-only views of their fill here: no memory
        if isinstance(value, np.ndarray) and value.flags.writeable
    ]
    recorded = sum(a.nbytes for a in arrays)
    K, N = short.steps, short.vehicles.count
    per_sample = sum(q.empty(0, N).nbytes for q in quantities() if q.sample)  # K + 1 of these
    extra = per_sample + 8 * (2 + N * (N - 1) // 2)  # the initial sample of each series
    assert recorded == parse.record_bytes(K, N) + extra
