"""Replays branched from one shared prefix (``continue_branches``, a forked copy per
branch): each branch is its own ``continue_run`` bit for bit, and a branch that raises
or dies is a ``BranchFailure`` while the parent goes on."""

from __future__ import annotations

import os

import numpy as np
import pytest

from rhc_toolbox.scenarios import load_scenario
from rhc_toolbox.sim.replay import BranchFailure, Intervention, continue_branches, continue_run
from rhc_toolbox.sim.result import SimulationResult

SCENARIO = load_scenario(
    "paper-square",
    duration=4.0,
    **{"solver.name": "smc-pso", "solver.max_cpu_time": 5.0},
    **{"solver.particles": 20, "solver.generations": 10},
)
START, END = 8, 16

BRANCHES = (
    Intervention(),
    Intervention(reseed=3, vehicles=(0, 1)),
    Intervention(changes={"rank_repaired": False}, reseed=2, vehicles=(1, 2)),
    Intervention(changes={"repair_first_input": True}),
    Intervention(solver="rhpso", vehicles=(3,)),
)


def states(result: SimulationResult) -> np.ndarray:
    return np.asarray(result.states)


@pytest.fixture(scope="module")
def branched() -> list[np.ndarray | BranchFailure]:
    return continue_branches(SCENARIO, 7, START, END, BRANCHES, states, diagnostics=True)


@pytest.mark.parametrize("index", range(len(BRANCHES)))
def test_each_branch_is_its_own_continue_run_bit_for_bit(
    branched: list[np.ndarray | BranchFailure], index: int
) -> None:
    alone = continue_run(SCENARIO, 7, START, END, BRANCHES[index], diagnostics=True)
    got = branched[index]
    assert not isinstance(got, BranchFailure), got
    np.testing.assert_array_equal(got, states(alone))


def test_the_branches_differ_after_the_instant_only(
    branched: list[np.ndarray | BranchFailure],
) -> None:
    plain = branched[0]
    assert isinstance(plain, np.ndarray)
    for other in branched[1:]:
        assert isinstance(other, np.ndarray)
        np.testing.assert_array_equal(other[: START + 1], plain[: START + 1])
    assert any(not np.array_equal(o, plain) for o in branched[1:])


def test_a_failing_branch_is_a_failure_and_the_parent_goes_on() -> None:
    calls: list[int] = []

    def measure(result: SimulationResult) -> float:
        calls.append(1)  # in the child: the parent's list stays empty
        raise RuntimeError("measured badly")

    out = continue_branches(SCENARIO, 7, START, START + 1, (Intervention(),) * 2, measure)
    assert out == [BranchFailure("RuntimeError: measured badly")] * 2
    assert calls == []
    again = continue_branches(SCENARIO, 7, START, START + 1, (Intervention(),), _last_x)
    assert isinstance(again[0], float)


def _last_x(result: SimulationResult) -> float:
    return float(np.asarray(result.states)[-1, 0, 0])


def test_a_branch_that_dies_is_a_failure() -> None:
    out = continue_branches(SCENARIO, 7, START, START + 1, (Intervention(),), _exit_now)
    assert len(out) == 1 and isinstance(out[0], BranchFailure)
    assert "died" in out[0].error


def _exit_now(result: SimulationResult) -> float:
    os._exit(3)
