"""Counterfactual replays (issue 33, item 3): a recorded run continued from an instant,
bit for bit without a change, and with one change only where it was made."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from rhc_toolbox import solvers
from rhc_toolbox.config.scenario import Scenario
from rhc_toolbox.errors import ScenarioError
from rhc_toolbox.scenarios import load_scenario
from rhc_toolbox.sim.loop import ClosedLoop, Recorder, simulate
from rhc_toolbox.sim.replay import Intervention, replay
from rhc_toolbox.sim.result import SimulationResult
from tests.helpers import assert_one_line_error, run_cli

# max_cpu_time far above any solve here: a time limit that binds makes a run depend on
# the machine's speed, and then no two runs are the same bits (a replay's neither)
SMALL = {"solver.max_cpu_time": 5.0, "solver.particles": 20, "solver.generations": 10}


def paper(solver: str, duration: float = 4.0, **changes: object) -> Scenario:
    return load_scenario(
        "paper-square", duration=duration, **{"solver.name": solver}, **SMALL, **changes
    )


@pytest.fixture(scope="module")
def recorded() -> SimulationResult:
    """smc-pso on the paper scenario for 6 s, with diagnostics."""
    return simulate(paper("smc-pso", 6.0), diagnostics=True)


@pytest.mark.parametrize("solver", solvers.available())
def test_a_replay_without_a_change_is_the_recorded_remainder_bit_for_bit(solver: str) -> None:
    run = simulate(paper(solver))
    again = replay(run, at=1.6)
    assert (again.start, again.end) == (8, run.scenario.steps)
    assert again.differences() == dict.fromkeys(again.differences(), 0)
    assert again.identical
    assert "states" in again.differences() and "solve_times" not in again.differences()


def test_a_replay_of_the_dynamic_plant_over_lossy_links_is_bit_for_bit() -> None:
    """The hull's velocities, the links' queues and their loss stream, measurement
    noise and the estimators all carry over to T."""
    scenario = paper(
        "smc-pso",
        6.0,
        **{"plant.model": "dynamic", "communication.loss": 0.3, "communication.delay": 1},
    )
    run = simulate(scenario, diagnostics=True)
    assert run.plan_age.max() > 1  # the links did lose or delay broadcasts
    again = replay(run, at=2.4, duration=2.0)
    assert again.identical, again.differences()
    assert again.result.states.shape[0] == again.end + 1 == 23


def test_a_replay_of_a_run_with_more_vehicles_is_bit_for_bit() -> None:
    run = simulate(load_scenario("swarm16-gyre", duration=2.0, **SMALL))
    assert run.states.shape[1] == 16
    assert replay(run, at=1.0).identical


def test_the_replayed_result_ends_where_the_replay_does(recorded: SimulationResult) -> None:
    part = replay(recorded, at=1.0, duration=2.0)
    assert (part.start, part.end) == (5, 15)
    result = part.result
    assert result.scenario.steps == 15 and result.time[-1] == pytest.approx(3.0)
    assert result.inputs.shape[0] == 15 and result.states.shape[0] == 16
    # the prefix is the recording's, and so is the replayed part
    assert np.array_equal(result.states, recorded.states[:16])
    assert np.array_equal(result.errors, recorded.errors[:16])


def test_a_change_for_one_vehicle_leaves_the_others_first_solve_alone(
    recorded: SimulationResult,
) -> None:
    """At T only vehicle 2's solve is another backend's; the others solve the same
    problems with the same streams, so their first inputs are the recorded ones."""
    changed = replay(recorded, at=2.0, intervention=Intervention(solver="pso", vehicles=(1,)))
    k = changed.start
    assert np.array_equal(changed.result.states[: k + 1], recorded.states[: k + 1])
    inputs, before = changed.result.inputs, recorded.inputs
    assert np.array_equal(inputs[k, [0, 2, 3]], before[k, [0, 2, 3]])
    assert not np.array_equal(inputs[k, 1], before[k, 1])
    assert changed.differences()["states"] > 0  # and the futures part from there


def test_a_swarm_backend_rebuilt_with_its_own_options_continues_the_same_bits(
    recorded: SimulationResult,
) -> None:
    """The swarms keep nothing between solves: plans, warm starts and random streams are
    the fleet's and carry over to the new backend."""
    same = Intervention(changes={"particles": 20})
    assert not same.is_none
    assert replay(recorded, at=2.0, intervention=same).identical


def test_repair_off_changes_the_run_only_from_the_first_repair_after_t() -> None:
    """smc-pso's repair off from T, on the crossing scenario's first swap (40 s): until
    the first step after T at which the recording applied a repair, the replay keeps the
    recorded bits; from T on no solve has Alg. 3."""
    scenario = load_scenario("crossing", duration=42.0, **{"solver.name": "smc-pso"}, **SMALL)
    run = simulate(scenario, diagnostics=True)
    off = replay(run, at=36.0, intervention=Intervention(changes={"repair": False}))
    applied = np.flatnonzero(run.repairs_applied[off.start :].sum(axis=1) > 0) + off.start
    assert applied.size, "the recording repaired no plan after T"
    first = int(applied[0])
    assert np.array_equal(off.result.inputs[:first], run.inputs[:first])
    assert np.all(off.result.repairs_applied[off.start :] == -1)  # -1: no Alg. 3 in the solve
    assert np.all(off.result.repairs_applied[: off.start] == run.repairs_applied[: off.start])
    assert not off.identical


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"at": 1.1}, "at: must be a multiple of the control step δt = 0.2 s (got 1.1)"),
        ({"at": 6.0}, "at: must be in [0, 6) s (got 6.0)"),
        ({"at": -0.2}, "at: must be in [0, 6) s (got -0.2)"),
        ({"at": float("nan")}, "at: must be in [0, 6) s (got nan)"),
        ({"at": 2.0, "duration": 4.2}, "for: must be in (0, 4] s (got 4.2)"),
        ({"at": 2.0, "duration": 0.0}, "for: must be in (0, 4] s (got 0.0)"),
        (
            {"at": 2.0, "intervention": Intervention(solver="pso", vehicles=(4,))},
            "vehicle: must be vehicles 0..3 of the run (got [4])",
        ),
        (
            {"at": 2.0, "intervention": Intervention(reseed=-3)},
            "reseed: must be an integer in 0..2**64 - 1 (got -3)",
        ),
        (
            {"at": 2.0, "intervention": Intervention(solver="nope")},
            "solver: unknown backend 'nope'",
        ),
        (
            {"at": 2.0, "intervention": Intervention(changes={"kernel_sigma": -1.0})},
            "solver.kernel_sigma: must be > 0",
        ),
        (
            {"at": 2.0, "intervention": Intervention(changes={"no_such_option": 1})},
            "solver.no_such_option",
        ),
    ],
)
def test_a_bad_replay_is_one_error_naming_the_field(
    recorded: SimulationResult, kwargs: dict[str, object], message: str
) -> None:
    with pytest.raises(ScenarioError) as error:
        replay(recorded, **kwargs)  # type: ignore[arg-type]
    assert str(error.value).startswith(message), str(error.value)


def test_a_run_with_a_custom_backend_or_estimator_is_refused(
    recorded: SimulationResult,
) -> None:
    """A run whose backend (or estimator) is not the one its scenario names was made
    with a factory: a replay, which rebuilds them by name, would run something else."""
    for other in ({"solver": "my-backend"}, {"estimator": "my-estimator"}):
        with pytest.raises(ScenarioError, match=r"^run: was made with a custom backend"):
            replay(dataclasses.replace(recorded, **other), at=0.2)  # type: ignore[arg-type]


def test_the_recorder_refuses_more_steps_than_the_loop_has() -> None:
    loop = ClosedLoop(paper("pso", 1.0))
    loop.reset(0)
    with pytest.raises(ValueError, match=r"steps must be in 1\.\.5 \(got 6\)"):
        Recorder(loop, steps=6)


# --- the command line ---------------------------------------------------------------


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("replay") / "run"
    proc = run_cli(
        "run", "paper-square", "--solver", "smc-pso", "--set", "duration=6", "--set",
        "solver.particles=20", "--set", "solver.generations=10", "--out", str(out), "--quiet",
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    return out


def test_replay_on_the_command_line_says_bit_for_bit_and_writes_the_run(run_dir: Path) -> None:
    out = run_dir.parent / "again"
    proc = run_cli("replay", str(run_dir), "--at", "2", "--for", "2", "--out", str(out), "--quiet")
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert lines[0] == (f"replay of {run_dir} from 2 s to 4 s (steps 10..19); intervention: none")
    assert lines[1].startswith("recorded: closest approach ")
    assert lines[2].replace("replayed", "recorded") == lines[1]
    assert lines[3] == "bit for bit: the replay equals the recording (solve times aside)"
    written = SimulationResult.load(out)
    recorded = SimulationResult.load(run_dir)
    assert np.array_equal(written.states, recorded.states[:21])
    assert json.loads((out / "summary.json").read_text())["seed"] == recorded.seed


def test_replay_with_a_change_for_one_vehicle_says_what_differs(run_dir: Path) -> None:
    out = run_dir.parent / "pso2"
    proc = run_cli(
        "replay", str(run_dir), "--at", "2", "--solver", "pso", "--vehicle", "2",
        "--out", str(out), "--quiet",
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.splitlines()[0].endswith("intervention: solver pso (vehicle 2)")
    assert "differs from the recording in: states " in proc.stdout


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--at", "2", "--set", "duration=3"], "--set: a replay changes [solver] options only"),
        (["--at", "2", "--vehicle", "5"], "--vehicle: must be vehicles 1..4 of the run (got [5])"),
        (["--at", "2", "--vehicle", "0"], "--vehicle: must be vehicles 1..4 of the run (got [0])"),
        (["--at", "2", "--set", "solver.repair=3"], "solver.repair: must be true or false (got 3)"),
        (["--at", "2.1"], "at: must be a multiple of the control step δt = 0.2 s (got 2.1)"),
        (
            ["--at", "2", "--reseed", "-1"],
            "--reseed: must be an integer in 0..2**64 - 1 (got -1)",
        ),
    ],
)
def test_a_bad_replay_command_is_one_line_and_writes_nothing(
    run_dir: Path, args: list[str], message: str
) -> None:
    out = run_dir.parent / "never"
    line = assert_one_line_error(run_cli("replay", str(run_dir), *args, "--out", str(out)))
    assert line.startswith(f"rhc-toolbox: error: {message}"), line
    assert not out.exists()


def test_replay_of_a_folder_without_a_run_is_one_line(tmp_path: Path) -> None:
    line = assert_one_line_error(run_cli("replay", str(tmp_path), "--at", "1"))
    assert line == (
        f"rhc-toolbox: error: RUN_DIR: {tmp_path}: no result.npz "
        "(give a folder written by rhc-toolbox run)"
    )
    (tmp_path / "result.npz").write_bytes(b"not a zip")
    line = assert_one_line_error(run_cli("replay", str(tmp_path), "--at", "1"))
    assert line.startswith(f"rhc-toolbox: error: RUN_DIR: {tmp_path}/result.npz cannot be read")
